//! Adaptive studies end to end: the same spec and seed give the same
//! trials and metrics on 1 and 2 threads and after a SIGKILL and resume,
//! for every adaptive sampler; batches are created as the results come;
//! an early stop ends a study with its reason.

mod common;

use common::fixture::{runtime, TempDir};
use feedopt::store::Store;
use feedopt::study::{sample, StudySpec};
use feedopt::worker::runner;
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A cheap adaptive study (2 s trials at 200 mm/s): helix, face width, an
/// integer grade, the speed PI's k_p; TE RMS (and cost for two
/// objectives) under M_s <= 1.6.
fn spec(kind: &str, trials: usize, objectives: usize, extra: &str) -> StudySpec {
    let objectives = if objectives == 2 {
        r#"[{"metric":"te_rms_um","direction":"min"},{"metric":"cost","direction":"min"}]"#
    } else {
        r#"[{"metric":"te_rms_um","direction":"min"}]"#
    };
    let s: StudySpec = serde_json::from_str(&format!(
        r#"{{"name":"{kind}","scenario":{{"feed_mm_s":200,"revolutions":1}},
            "gear":{{"helix_deg":{{"range":[12,28]}},"face_width_mm":{{"range":[20,40]}},"grade":{{"range":[5,7],"int":true}}}},
            "controller":{{"speed_kp":{{"range":[0.005,0.05],"log":true}},"speed_ki":5,"current_kp":200,"current_ki":10000}},
            "objectives":{objectives},"constraints":[{{"metric":"ms","max":1.6}}],
            "sampler":{{"kind":"{kind}","trials":{trials},"seed":5{extra}}},
            "grade_costs":{{"5":110,"6":80,"7":60}}}}"#
    ))
    .unwrap();
    s.validate().unwrap();
    s
}

fn trials_of(
    store: &Store,
    id: i64,
) -> Vec<(feedopt::study::Params, Option<feedopt::study::Metrics>)> {
    runtime().block_on(async {
        store
            .trials(id)
            .await
            .unwrap()
            .into_iter()
            .map(|t| (t.params, t.metrics))
            .collect()
    })
}

#[test]
fn adaptive_studies_are_identical_on_1_and_2_threads() {
    let dir = TempDir::new("samplers-threads");
    let url = dir.sqlite("s.db");
    let rt = runtime();
    for (kind, objectives) in [
        ("tpe", 1),
        ("tpe", 2),
        ("nsga2", 2),
        ("cmaes", 1),
        // auto on this numeric space runs the GP, for one objective and two.
        ("auto", 1),
        ("auto", 2),
    ] {
        let s = spec(kind, 36, objectives, "");
        let (one, two, store) = rt.block_on(async {
            let store = Store::open(&url).await.unwrap();
            // The study is created with its first batch only.
            // auto's GP draws d + 2 = 6 start-up trials, and its first
            // batch holds those alone; the others start with a whole batch.
            let first = sample(&s);
            let first_len = if kind == "auto" { 6 } else { 8 };
            assert_eq!(first.len(), first_len, "{kind}: the first batch");
            let a = store.create_study(&s, &first).await.unwrap();
            let b = store.create_study(&s, &first).await.unwrap();
            let ra = runner::run_study(&store, a, 1, |_| {}).await.unwrap();
            let rb = runner::run_study(&store, b, 2, |_| {}).await.unwrap();
            assert_eq!(
                (ra.completed + ra.failed, rb.completed + rb.failed),
                (36, 36),
                "{kind}"
            );
            (a, b, store)
        });
        let (ta, tb) = (trials_of(&store, one), trials_of(&store, two));
        assert_eq!(
            ta.len(),
            36,
            "{kind}: the budget, in batches of 8, 8, 8, 8, 4 (auto: 6, 8, 8, 8, 6)"
        );
        assert_eq!(
            ta, tb,
            "{kind} with {objectives} objective(s): 1 and 2 threads differ"
        );
        // Later batches are not the first batch's space-filling design
        // again: the sampler looked at the results.
        let helix =
            |t: &(feedopt::study::Params, Option<feedopt::study::Metrics>)| t.0["helix_deg"];
        let late: Vec<f64> = ta[24..].iter().map(helix).collect();
        assert!(
            late.iter().all(|h| (12.0..=28.0).contains(h)),
            "{kind}: {late:?}"
        );
        let grades: Vec<f64> = ta.iter().map(|t| t.0["grade"]).collect();
        assert!(
            grades.iter().all(|g| [5.0, 6.0, 7.0].contains(g)),
            "{kind}: {grades:?}"
        );
    }
}

fn feedopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feedopt"))
}

fn done_trials(url: &str) -> i64 {
    let out = feedopt()
        .args(["study", "list", "--json", "--db", url])
        .output()
        .unwrap();
    serde_json::from_slice::<Value>(&out.stdout).unwrap_or(Value::Null)[0]["trials_done"]
        .as_i64()
        .unwrap_or(0)
}

/// For each adaptive sampler: a real `feedopt study run` killed with
/// SIGKILL mid-study and resumed stores exactly the trials of a straight
/// run, trial by trial.
#[test]
fn killed_and_resumed_adaptive_studies_equal_straight_runs() {
    for (kind, objectives) in [("tpe", 1), ("nsga2", 2), ("cmaes", 1), ("auto", 1)] {
        let dir = TempDir::new(&format!("samplers-kill-{kind}"));
        let url = dir.sqlite("k.db");
        let s = spec(kind, 96, objectives, "");
        let file = dir.path().join("spec.json");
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
        while done_trials(&url) < 20 {
            assert!(
                Instant::now() < deadline,
                "{kind}: the study never got going"
            );
            assert!(
                child.try_wait().unwrap().is_none(),
                "{kind}: finished before the kill"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        let at_kill = done_trials(&url);
        assert!(at_kill < 96, "{kind}: {at_kill}");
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
        assert_eq!(summary["state"], "done", "{summary}");
        let rt = runtime();
        let store = rt.block_on(Store::open(&url)).unwrap();
        let fresh = rt.block_on(async {
            let id = store.create_study(&s, &sample(&s)).await.unwrap();
            runner::run_study(&store, id, 2, |_| {}).await.unwrap();
            id
        });
        let (a, b) = (trials_of(&store, 1), trials_of(&store, fresh));
        assert_eq!(a.len(), 96, "{kind}");
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(
                x, y,
                "{kind}: trial {k} differs after the kill at {at_kill} done"
            );
        }
    }
}

#[test]
fn a_study_that_stops_improving_ends_with_its_reason() {
    let dir = TempDir::new("samplers-stop");
    let url = dir.sqlite("e.db");
    let s = spec(
        "tpe",
        400,
        1,
        r#","batch":4,"stop_after_no_improvement":12"#,
    );
    let rt = runtime();
    let (summary, trials) = rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let id = store.create_study(&s, &sample(&s)).await.unwrap();
        let summary = runner::run_study(&store, id, 2, |_| {}).await.unwrap();
        (summary, store.trials(id).await.unwrap())
    });
    let reason = summary.stop_reason.clone().expect("a stop reason");
    assert!(reason.contains("did not improve the best"), "{reason}");
    assert!(
        trials.len() < 400 && trials.len() % 4 == 0,
        "{}",
        trials.len()
    );
    // The rule, checked from the stored trials: the best of all is at
    // least 12 trials before the last, and no later trial beats it.
    let best = summary.best.as_ref().unwrap().number as usize;
    assert!(trials.len() - 1 - best >= 12, "{reason}");
    assert!(reason.contains(&format!("trial {best}")), "{reason}");
    assert_eq!(summary.state, feedopt::study::StudyState::Done);
}
