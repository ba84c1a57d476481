//! Studies end to end: determinism across thread counts, failures recorded
//! without stopping the study, stored results equal to single evaluations,
//! migrations on empty and existing files, and a real process killed with
//! SIGKILL mid-study and resumed: every trial exactly once.

mod common;

use common::fixture::{runtime, SpecBuilder, TempDir};
use feedopt::store::Store;
use feedopt::study::{evaluate, sample, Outcome, StudySpec};
use feedopt::worker::runner;
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A temp dir (removed when dropped) and the URL of a database in it.
fn temp_db(tag: &str) -> (TempDir, String) {
    let dir = TempDir::new(&format!("study-{tag}"));
    let url = dir.sqlite("studies.db");
    (dir, url)
}

fn spec(trials: usize, extra_gear: &str) -> StudySpec {
    SpecBuilder::new(trials).gear(extra_gear).spec()
}

#[test]
fn same_spec_and_seed_give_identical_metrics_on_1_and_2_threads() {
    let rt = runtime();
    let (_dir, url) = temp_db("det");
    rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let s = spec(12, "");
        let a = store.create_study(&s, &sample(&s)).await.unwrap();
        let b = store.create_study(&s, &sample(&s)).await.unwrap();
        runner::run_study(&store, a, 1, |_| {}).await.unwrap();
        let summary = runner::run_study(&store, b, 2, |_| {}).await.unwrap();
        assert_eq!(summary.completed, 12);
        let (ta, tb) = (
            store.trials(a).await.unwrap(),
            store.trials(b).await.unwrap(),
        );
        for (x, y) in ta.iter().zip(&tb) {
            assert_eq!(x.params, y.params);
            assert_eq!(x.metrics, y.metrics, "trial {}", x.number);
        }
        // Stored results equal a single evaluation of the same design.
        let t = &ta[5];
        let params = feedopt::study::sample(&s)[5].clone();
        match evaluate(&s, &params) {
            Outcome::Complete { metrics, .. } => assert_eq!(Some(metrics), t.metrics),
            Outcome::Failed { error, .. } => panic!("{error}"),
        }
        // Artifacts for plots are stored with each trial.
        let art = store.artifacts(a, 0).await.unwrap().unwrap();
        assert!(art.te_trace.len() > 100 && art.te_spectrum.len() > 10 && !art.te_peaks.is_empty());
    });
}

/// The designs of a helix x grade grid tuned on the drive: each helix's
/// first trial makes its tune and the other grades find it on the thread,
/// and every trial stores what it stores with every tune made afresh.
#[test]
fn a_grid_of_grades_tunes_once_per_helix_and_stores_the_fresh_results() {
    use feedopt::tuning::drive_loop::Reuse;
    let s: StudySpec = serde_json::from_str(
        r#"{"name":"reuse","scenario":{"feed_mm_s":100,"revolutions":1},
            "gear":{"helix_deg":{"choices":[15,25]},"grade":{"choices":[5,6,7]}},
            "controller":{"tune":{"ms":1.4}},
            "objectives":[{"metric":"te_rms_um","direction":"min"}],
            "sampler":{"kind":"grid","trials":6,"seed":1}}"#,
    )
    .unwrap();
    let complete = |o: Outcome| match o {
        Outcome::Complete { metrics, .. } => serde_json::to_string(&metrics).unwrap(),
        Outcome::Failed { error, .. } => panic!("{error}"),
    };
    let (found, made) = Reuse::counts();
    let mut kps = Vec::new();
    for params in sample(&s) {
        let reused = complete(evaluate(&s, &params));
        let fresh = complete(Reuse::without(|| evaluate(&s, &params)));
        assert_eq!(reused, fresh, "{params:?}");
        let metrics: Value = serde_json::from_str(&reused).unwrap();
        kps.push((params["helix_deg"], metrics["speed_kp"].as_f64().unwrap()));
    }
    let (found, made) = (Reuse::counts().0 - found, Reuse::counts().1 - made);
    assert_eq!(
        (found, made),
        (4, 2),
        "one tune per helix, found for the other grades"
    );
    // The tunes differ between the helices (their mesh stiffness) and not
    // between the grades of one.
    for (h, kp) in &kps {
        for (h2, kp2) in &kps {
            assert_eq!(h == h2, kp == kp2, "helix {h} against {h2}");
        }
    }
}

#[test]
fn a_failed_trial_is_recorded_and_the_study_completes() {
    let rt = runtime();
    let (_dir, url) = temp_db("fail");
    rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        // 8 teeth are undercut: those trials fail with the reason.
        let s = spec(6, r#","teeth":{"choices":[8,30]}"#);
        let id = store.create_study(&s, &sample(&s)).await.unwrap();
        let summary = runner::run_study(&store, id, 2, |_| {}).await.unwrap();
        assert_eq!(summary.state, feedopt::study::StudyState::Done);
        assert!(summary.failed > 0 && summary.completed > 0, "{summary:?}");
        assert_eq!(summary.failed + summary.completed, 6);
        let trials = store.trials(id).await.unwrap();
        let failed = trials
            .iter()
            .find(|t| t.state == feedopt::study::TrialState::Failed)
            .unwrap();
        assert!(
            failed.error.as_deref().unwrap().contains("teeth"),
            "{:?}",
            failed.error
        );
        assert!(failed.metrics.is_none());
    });
}

#[test]
fn migrations_apply_to_an_empty_and_to_an_existing_file() {
    let rt = runtime();
    let (_dir, url) = temp_db("mig");
    rt.block_on(async {
        let s = spec(2, "");
        let id = {
            let store = Store::open(&url).await.unwrap();
            store.create_study(&s, &sample(&s)).await.unwrap()
        };
        let again = Store::open(&url).await.unwrap();
        assert_eq!(again.study(id).await.unwrap().trials_total, 2);
        let (applied, known) = again.migrations().await.unwrap();
        assert_eq!(applied as usize, known);
        assert_eq!(known, feedopt::store::SQLITE_MIGRATOR.iter().count());
    });
}

fn feedopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feedopt"))
}

fn study_list(url: &str) -> Value {
    let out = feedopt()
        .args(["study", "list", "--json", "--db", url])
        .output()
        .unwrap();
    serde_json::from_slice(&out.stdout).unwrap_or(Value::Null)
}

/// A real child process killed with SIGKILL mid-study, then resumed.
#[test]
fn killed_mid_study_resumes_with_every_trial_exactly_once() {
    let (dir, url) = temp_db("kill");
    let file = dir.path().join("spec.json");
    let s = spec(160, "");
    std::fs::write(&file, serde_json::to_string(&s).unwrap()).unwrap();
    let mut child = feedopt()
        .args([
            "study",
            "run",
            file.to_str().unwrap(),
            "--db",
            &url,
            "--threads",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let done = study_list(&url)[0]["trials_done"].as_i64().unwrap_or(0);
        if done >= 12 {
            break;
        }
        assert!(Instant::now() < deadline, "the study never got going");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the study finished before it could be killed"
        );
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let at_kill = study_list(&url)[0].clone();
    assert!(at_kill["trials_done"].as_i64().unwrap() < 160, "{at_kill}");
    let out = feedopt()
        .args(["study", "resume", "1", "--db", &url, "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["state"], "done");
    assert_eq!(summary["completed"], 160);
    let out = feedopt()
        .args(["study", "export", "1", "--db", &url, "--json"])
        .output()
        .unwrap();
    let rows: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    let mut numbers: Vec<i64> = rows.iter().map(|r| r["number"].as_i64().unwrap()).collect();
    numbers.sort();
    assert_eq!(numbers, (0..160).collect::<Vec<_>>());
    assert!(rows
        .iter()
        .all(|r| r["state"] == "done" && r["metrics"]["te_rms_um"].is_number()));
    // The same study run straight through gives the same metrics.
    let rt = runtime();
    rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let fresh = store.create_study(&s, &sample(&s)).await.unwrap();
        runner::run_study(&store, fresh, 2, |_| {}).await.unwrap();
        let (a, b) = (
            store.trials(1).await.unwrap(),
            store.trials(fresh).await.unwrap(),
        );
        assert!(a.iter().zip(&b).all(|(x, y)| x.metrics == y.metrics));
    });
}

#[test]
fn study_cli_json_keys_and_bad_specs() {
    let (dir, url) = temp_db("cli");
    let file = dir.path().join("spec.json");
    std::fs::write(&file, serde_json::to_string(&spec(4, "")).unwrap()).unwrap();
    let out = feedopt()
        .args([
            "study",
            "run",
            file.to_str().unwrap(),
            "--db",
            &url,
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "study_id",
        "state",
        "trials",
        "completed",
        "failed",
        "best",
        "pareto",
        "wall_s",
    ] {
        assert!(!v[key].is_null(), "{key}");
    }
    for key in ["number", "params", "metrics"] {
        assert!(!v["best"][key].is_null(), "best.{key}");
    }
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"name":"b","gear":{"helix_deg":{"range":[50,60]}},"objectives":[{"metric":"te_rms_um","direction":"min"}],"sampler":{"kind":"grid","trials":2}}"#,
    )
    .unwrap();
    let out = feedopt()
        .args(["study", "run", bad.to_str().unwrap(), "--db", &url])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("space.gear.helix_deg.range: lower bound 50 exceeds the limit 45"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1);
    let out = feedopt()
        .args(["study", "show", "99", "--db", &url])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// `feedopt grades compare EXAMPLE ARGS --json`, which must succeed, as JSON.
fn compare_json(example: &str, args: &[&str]) -> Value {
    let file = format!("{}/api/examples/{example}", env!("CARGO_MANIFEST_DIR"));
    let out = feedopt()
        .args(["grades", "compare", &file])
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn grade_comparison_recommends_the_cheapest_grade_that_meets_the_tolerance() {
    let v = compare_json("grade-comparison.json", &[]);
    let rows = v["grades"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    for key in [
        "grade",
        "cost",
        "te_rms_um",
        "te_pp_um",
        "fp_um",
        "fi_prime_um",
        "meets_tolerance",
    ] {
        assert!(!rows[0][key].is_null(), "{key}");
    }
    // TE RMS grows with the grade (coarser tolerances); the recommendation is
    // the cheapest row that meets 15 um.
    let rms: Vec<f64> = rows
        .iter()
        .map(|r| r["te_rms_um"].as_f64().unwrap())
        .collect();
    assert!(rms.windows(2).all(|w| w[1] > w[0]), "{rms:?}");
    let want = rows
        .iter()
        .filter(|r| r["te_rms_um"].as_f64().unwrap() <= 15.0)
        .min_by(|a, b| {
            a["cost"]
                .as_f64()
                .unwrap()
                .total_cmp(&b["cost"].as_f64().unwrap())
        })
        .map(|r| r["grade"].clone())
        .unwrap();
    assert_eq!(v["recommended_grade"], want);
}

/// `grades compare` on the options example with `--samples`: the keys the
/// issue names, the samples per option as asked, the recommendation by
/// cost / yield among those meeting the target, by hand; `--samples` on a
/// grade list is refused in one line.
#[test]
fn options_comparison_prints_yields_and_the_recommendation() {
    let v = compare_json("manufacturing-options.json", &["--samples", "40"]);
    let options = v["options"].as_array().unwrap();
    assert_eq!(options.len(), 6);
    for o in options {
        for key in [
            "name",
            "cost",
            "yield",
            "yield_ci95",
            "cost_per_good_axis",
            "te_rms_um_p50",
            "te_rms_um_p95",
            "samples",
            "meets_target",
        ] {
            assert!(o.get(key).is_some(), "{key}");
        }
        assert_eq!(o["samples"], 40);
        let ci = o["yield_ci95"].as_array().unwrap();
        let y = o["yield"].as_f64().unwrap();
        assert!(ci[0].as_f64().unwrap() <= y && y <= ci[1].as_f64().unwrap());
    }
    let target = v["target_yield"].as_f64().unwrap();
    let want = options
        .iter()
        .filter(|o| o["yield"].as_f64().unwrap() >= target)
        .min_by(|a, b| {
            let cpga = |o: &Value| o["cost"].as_f64().unwrap() / o["yield"].as_f64().unwrap();
            cpga(a).total_cmp(&cpga(b))
        })
        .map(|o| o["name"].clone())
        .unwrap_or(Value::Null);
    assert_eq!(v["recommended_option"], want);
    let grades = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/examples/grade-comparison.json"
    );
    let out = feedopt()
        .args(["grades", "compare", grades, "--samples", "40"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--samples") && err.trim_end().lines().count() == 1,
        "{err}"
    );
}

/// The examples measure what they optimise: each example study's trials,
/// re-run with four times as many whole revolutions, give the same stored
/// metrics. Over whole revolutions the runout's phase cannot move the
/// statistics, so what is left is the start-up's tail: under 0.1 %
/// (measured 1e-5; a 3 s window at 50 mm/s, half a revolution, missed the
/// 12.2 um shaft line entirely).
#[test]
fn example_studies_store_what_a_long_run_of_the_same_design_gives() {
    for name in ["grade-study", "controller-study"] {
        let text = std::fs::read_to_string(format!(
            "{}/api/examples/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        let spec: StudySpec = serde_json::from_str(&text).unwrap();
        spec.validate().unwrap();
        let n = spec
            .scenario
            .revolutions
            .expect("examples give revolutions");
        let mut long = spec.clone();
        long.scenario.revolutions = Some(4 * n);
        let trials = sample(&spec);
        let mut worst = [0.0f64; 3];
        for params in trials.iter().step_by(trials.len().div_ceil(6)) {
            let (Outcome::Complete { metrics: a, .. }, Outcome::Complete { metrics: b, .. }) =
                (evaluate(&spec, params), evaluate(&long, params))
            else {
                panic!("{name}: an example trial failed");
            };
            assert_eq!(
                (a["window_revolutions"], b["window_revolutions"]),
                (n as f64, 4.0 * n as f64)
            );
            for (w, key) in worst
                .iter_mut()
                .zip(["te_rms_um", "shaft_line_um", "mesh_line_um"])
            {
                let (x, y) = (a[key], b[key]);
                let rel = (x - y).abs() / y;
                *w = w.max(rel);
                assert!(
                    rel < 1e-3,
                    "{name} {params:?}: {key} {x} against {y} in the long run"
                );
            }
            // And the shaft line is the runout's: 0.5 F_p cos(alpha_n).
            let runout = 0.5 * a["fp_um"] * 20f64.to_radians().cos();
            assert!(
                (a["shaft_line_um"] - runout).abs() < 5e-3 * runout,
                "{name}: shaft {} against 0.5 F_p cos(alpha_n) = {runout}",
                a["shaft_line_um"]
            );
        }
        eprintln!("{name}: worst relative difference to 4x the revolutions: TE RMS {:.2e}, shaft {:.2e}, mesh {:.2e}", worst[0], worst[1], worst[2]);
    }
}
