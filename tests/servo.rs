//! The digital servo through the edges: sampled control punishing gains no
//! real drive survives, semi- against full-closed position loops tuned and
//! compared in a study, the motion scenarios' and `feedopt frf`'s stable
//! JSON keys, and the continuous model untouched when selected.

mod common;

use common::fixture::TempDir;
use feedopt::study::{evaluate, sample, Metrics, Outcome, StudySpec};
use serde_json::Value;
use std::process::Command;

fn feedopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feedopt"))
}

fn json_of(args: &[&str]) -> Value {
    let out = feedopt().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn spec(json: &str) -> StudySpec {
    let s: StudySpec = serde_json::from_str(json).unwrap();
    s.validate().unwrap();
    s
}

/// The issue's new user: speed_kp = 900 A/(rad/s) (M_s 19.5) beats sane
/// gains under the continuous model; under sampled control the loop
/// diverges within milliseconds, and the study stores a failed trial that
/// says so.
#[test]
fn a_high_gain_speed_loop_fails_under_sampled_control_with_its_reason() {
    let study = |control: &str| {
        format!(
            r#"{{"name": "kp 900", "scenario": {{"feed_mm_s": 50, "duration_s": 2, "control": "{control}"}},
               "controller": {{"speed_kp": 900}},
               "objectives": [{{"metric": "overshoot_pct", "direction": "min"}}],
               "sampler": {{"kind": "grid", "trials": 1}}}}"#
        )
    };
    let continuous = spec(&study("continuous"));
    match evaluate(&continuous, &sample(&continuous)[0]) {
        // The ideal controller runs it to the end (and scores it well).
        Outcome::Complete { metrics, .. } => {
            assert!(metrics["overshoot_pct"].is_finite(), "{metrics:?}");
        }
        other => panic!("continuous: {other:?}"),
    }
    let dir = TempDir::new("servo-kp900");
    let path = dir.path().join("study.json");
    std::fs::write(&path, study("sampled")).unwrap();
    let db = dir.sqlite("s.db");
    let out = feedopt()
        .args(["study", "run", path.to_str().unwrap(), "--db", &db])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = feedopt()
        .args(["study", "export", "1", "--db", &db])
        .output()
        .unwrap();
    let text = String::from_utf8(csv.stdout).unwrap();
    let row = text.lines().nth(1).expect("one trial");
    // Flagged before it runs: on the sampled drive's own speed loop the
    // gain is still above 1 at the loop's Nyquist frequency.
    assert!(
        row.contains("failed")
            && row.contains("leaves the sampled drive's speed loop unstable")
            && row.contains("Nyquist frequency"),
        "{row}"
    );
    // And the run itself diverges within milliseconds, as the flag says.
    let mut drive = feedopt::drive::FeedDrive::paper();
    drive.gains.speed_kp = 900.0;
    let mut scenario = feedopt::drive::CoupledScenario::paper();
    scenario.duration_s = 2.0;
    scenario.control = feedopt::drive::servo::Control::Sampled;
    let error = feedopt::drive::simulate_coupled(&drive.model().unwrap(), &scenario)
        .expect_err("kp 900 diverges under sampled control")
        .to_string();
    assert!(error.contains("simulation diverged at t = 0.00"), "{error}");
}

/// A study over the new controller space, each design tuned (speed PI for
/// M_s 1.4 on the sampled drive's own speed loop, k_v for M_s 1.4 on its
/// own position loop):
/// the full-closed loop, reading the carriage, takes out the transmission
/// error's low orders that the semi-closed one cannot see, so its
/// following error is smaller by more than the semi-closed run's mesh line.
/// Semi- against full-closed on the paper drive's gains (speed PI 0.013 /
/// 1.3, k_v 20 1/s), sampled.
const PAPER_FEEDBACK_STUDY: &str = r#"{"name": "semi against full closed, paper gains",
    "scenario": {"feed_mm_s": 50, "revolutions": 1, "position_loop": true},
    "controller": {"servo": {"position_feedback": ["semi_closed", "full_closed"]}},
    "objectives": [{"metric": "te_rms_um", "direction": "min"}],
    "sampler": {"kind": "grid", "trials": 2}}"#;

/// Semi- against full-closed, each tuned: the study of the tests below.
const FEEDBACK_STUDY: &str = r#"{"name": "semi against full closed",
    "scenario": {"feed_mm_s": 50, "revolutions": 1, "position_loop": true, "control": "sampled"},
    "controller": {"tune": {"ms": 1.4, "position_ms": 1.4},
                   "servo": {"position_feedback": ["semi_closed", "full_closed"]}},
    "objectives": [{"metric": "te_rms_um", "direction": "min"},
                   {"metric": "bandwidth_hz", "direction": "max"}],
    "sampler": {"kind": "grid", "trials": 2}}"#;

/// Both feedbacks' trials of a study, in that order, with their metrics.
fn semi_and_full(json: &str) -> (Metrics, Metrics) {
    let s = spec(json);
    let trials = sample(&s);
    assert_eq!(trials.len(), 2);
    let metrics: Vec<_> = trials
        .iter()
        .map(|p| match evaluate(&s, p) {
            Outcome::Complete { metrics, .. } => (p["position_feedback"], metrics),
            other => panic!("{p:?}: {other:?}"),
        })
        .collect();
    assert_eq!((metrics[0].0, metrics[1].0), (0.0, 1.0));
    let (semi, full) = (metrics[0].1.clone(), metrics[1].1.clone());
    eprintln!(
        "semi: FE {:.3} um, mesh line {:.3}, shaft line {:.3}, k_v {:.2}; full: FE {:.3}, mesh {:.3}, shaft {:.3}, k_v {:.2}",
        semi["te_rms_um"], semi["mesh_line_um"], semi["shaft_line_um"], semi["kv_per_s"],
        full["te_rms_um"], full["mesh_line_um"], full["shaft_line_um"], full["kv_per_s"]
    );
    (semi, full)
}

/// The shaft line is what the scale removes: the position loop closed on
/// the carriage leaves |S_p| = w / |j w + k_v| of it (a P loop around a
/// speed loop whose crossover, 6 to 12 Hz, is 25 to 120 times the shaft
/// frequency, 0.1 to 0.25 Hz, so the speed loop is all but ideal there).
/// The semi-closed loop never sees it. Within 2 % (measured 0.1 %).
fn assert_scale_removes_the_shaft_line(semi: &Metrics, full: &Metrics, feed_mm_s: f64) {
    let circumference_mm = std::f64::consts::PI * 2.0 * 30.0 / 19.5283f64.to_radians().cos();
    let w = std::f64::consts::TAU * feed_mm_s / circumference_mm;
    let s_p = w / (w * w + full["kv_per_s"].powi(2)).sqrt();
    let ratio = full["shaft_line_um"] / semi["shaft_line_um"];
    eprintln!("shaft line full / semi {ratio:.4}, |S_p(j w_shaft)| {s_p:.4}");
    assert!((ratio / s_p - 1.0).abs() < 0.02, "{ratio} against {s_p}");
}

/// What the scale takes out is the power of the lines it sees and nothing
/// else: FE_full^2 = FE_semi^2 - (a_shaft,semi^2 - a_shaft,full^2) / 2 -
/// (a_mesh,semi^2 - a_mesh,full^2) / 2, the rest of the error unchanged.
/// Within 1 % on FE_full (measured under 0.01 %).
fn assert_the_drop_is_the_lines_power(semi: &Metrics, full: &Metrics) {
    let power = |m: &Metrics, key: &str| 0.5 * m[key].powi(2);
    let predicted = (semi["te_rms_um"].powi(2)
        - (power(semi, "shaft_line_um") - power(full, "shaft_line_um"))
        - (power(semi, "mesh_line_um") - power(full, "mesh_line_um")))
    .sqrt();
    eprintln!(
        "FE full {:.4} um, from the semi-closed FE less the lines' power {predicted:.4} um",
        full["te_rms_um"]
    );
    assert!(
        (full["te_rms_um"] / predicted - 1.0).abs() < 0.01,
        "{predicted}"
    );
}

/// The issue's check on the paper drive (its speed gains, k_v 20 1/s and
/// both feed-forwards, sampled). At 20 mm/s the mesh line (3 Hz) lies
/// within the position loop's bandwidth (k_v / 2 pi = 3.2 Hz) and the
/// scale takes out part of it with the shaft line: the full-closed
/// following error is smaller by more than the semi-closed mesh line
/// (measured 6.9 against 5.0 um). At the paper's 50 mm/s the mesh line
/// (7.5 Hz) is beyond the position loop and near the speed loop's
/// sensitivity peak (12 Hz, M_s 1.61), 7.8 um, and the scale can take out
/// only the shaft line's power: the error falls by 5.1 um, less than that
/// line, exactly as the lines' power accounts for.
#[test]
fn full_closed_beats_semi_closed_by_more_than_the_mesh_line() {
    let at = |feed: u32| {
        semi_and_full(
            &PAPER_FEEDBACK_STUDY.replace("\"feed_mm_s\": 50", &format!("\"feed_mm_s\": {feed}")),
        )
    };
    let (semi, full) = at(20);
    assert!(
        semi["te_rms_um"] - full["te_rms_um"] >= semi["mesh_line_um"],
        "semi {semi:?} full {full:?}"
    );
    assert_the_drop_is_the_lines_power(&semi, &full);
    assert_scale_removes_the_shaft_line(&semi, &full, 20.0);
    let (semi, full) = at(50);
    assert!(full["te_rms_um"] < 0.6 * semi["te_rms_um"]);
    assert!(semi["te_rms_um"] - full["te_rms_um"] < semi["mesh_line_um"]);
    assert_the_drop_is_the_lines_power(&semi, &full);
    assert_scale_removes_the_shaft_line(&semi, &full, 50.0);
}

/// Each tuned (speed PI for M_s 1.4 on the sampled drive's own loop, k_v
/// for M_s 1.4): the soft speed loop the drive-train mode allows (ki 0.35
/// A/rad, crossover 6.3 Hz) leaves k_v near 8 1/s, and the scale takes
/// the shaft line down to |S_p| of it. The mesh line (7.5 Hz, at the speed
/// loop's crossover) is beyond either position loop, so the following
/// errors differ by the shaft line's share: full-closed is smaller, by
/// about the semi-closed mesh line (5.2 against 5.4 um), not more.
#[test]
fn tuned_full_closed_takes_out_the_shaft_line() {
    let (semi, full) = semi_and_full(FEEDBACK_STUDY);
    assert!(
        full["te_rms_um"] < 0.5 * semi["te_rms_um"],
        "semi {semi:?} full {full:?}"
    );
    assert_the_drop_is_the_lines_power(&semi, &full);
    assert_scale_removes_the_shaft_line(&semi, &full, 50.0);
    for m in [&semi, &full] {
        // k_v tuned on each loop's own plant; the frequency responses
        // computed because an objective asks for one.
        assert!(m["kv_per_s"] > 1.0 && m["kv_per_s"] < 1000.0, "{m:?}");
        assert!(m.contains_key("bandwidth_hz") && m.contains_key("compliance_peak_um_per_n"));
    }
}

#[test]
fn the_motion_scenarios_keep_their_keys_and_their_physics() {
    for scenario in ["move", "reversal", "sine"] {
        for feedback in ["semi_closed", "full_closed"] {
            let v = json_of(&[
                "simulate",
                "--scenario",
                scenario,
                "--feedback",
                feedback,
                "--json",
            ]);
            for key in [
                "following_error_rms_um",
                "following_error_max_um",
                "reversal_spike_um",
                "settle_ms",
                "kv_per_s",
            ] {
                assert!(v.get(key).is_some(), "{scenario} {feedback}: no {key}");
            }
            assert_eq!(v["control"], "sampled");
            assert_eq!(v["feedback"], feedback);
            assert_eq!(v["kv_per_s"], 20.0);
            let rms = v["following_error_rms_um"].as_f64().unwrap();
            let max = v["following_error_max_um"].as_f64().unwrap();
            assert!(rms > 0.0 && max >= rms, "{v}");
            // A reversal has a spike, and the error at a reversal is part
            // of the run's largest.
            match scenario {
                "move" => assert!(v["reversal_spike_um"].is_null()),
                _ => {
                    let spike = v["reversal_spike_um"].as_f64().unwrap();
                    assert!(spike > 0.0 && spike <= 2.0 * max, "{v}");
                }
            }
            // Settled, or null with the reason.
            assert!(
                v["settle_ms"].is_number() || v["settle_note"].is_string(),
                "{v}"
            );
        }
    }
    let fast = json_of(&[
        "simulate",
        "--scenario",
        "move",
        "--kv-per-s",
        "40",
        "--json",
    ]);
    assert_eq!(fast["kv_per_s"], 40.0);
}

#[test]
fn frf_keeps_its_keys() {
    for feedback in ["semi_closed", "full_closed"] {
        let v = json_of(&["frf", "--feedback", feedback, "--json"]);
        for key in [
            "bandwidth_hz",
            "first_resonance_hz",
            "compliance_peak_um_per_n",
        ] {
            assert!(v[key].is_number(), "{feedback}: {key} in {v}");
        }
        let names: Vec<&str> = v["loops"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| {
                for key in ["crossover_hz", "gain_margin_db", "phase_margin_deg"] {
                    assert!(l.get(key).is_some(), "{l}");
                }
                l["name"].as_str().unwrap()
            })
            .collect();
        assert_eq!(names, ["current", "speed", "position"]);
        let points = v["points"].as_array().unwrap();
        // 1 Hz to 2 kHz at 20 a decade, both ends.
        assert_eq!(points.len(), 68);
        for key in ["hz", "position_db", "position_deg", "compliance_um_per_n"] {
            assert!(points[0][key].is_number(), "{key}");
        }
        assert!((points[0]["hz"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    }
    let tuned = json_of(&["frf", "--position-ms", "1.4", "--json"]);
    assert!((tuned["position_tuning"]["ms"].as_f64().unwrap() - 1.4).abs() < 1e-3);
}

/// Selected explicitly, the continuous model is today's model: the same
/// output to the byte (wall time aside).
#[test]
fn continuous_control_when_selected_is_the_default_to_the_byte() {
    let strip = |mut v: Value| {
        v.as_object_mut().unwrap().remove("wall_ms");
        v
    };
    let base = [
        "simulate",
        "--duration-s",
        "3",
        "--dead-time-v",
        "6.2",
        "--json",
    ];
    let with = |extra: &[&'static str]| [&base[..], extra].concat();
    let default = strip(json_of(&base));
    assert_eq!(default, strip(json_of(&with(&["--control", "continuous"]))));
    let sampled = strip(json_of(&with(&["--control", "sampled"])));
    assert_ne!(default, sampled);
    // Under sampled control the forcing plant step is the default, and
    // the dense one a flag away.
    let forcing = with(&["--control", "sampled", "--plant-step", "forcing"]);
    assert_eq!(sampled, strip(json_of(&forcing)));
    let dense = strip(json_of(&with(&[
        "--control",
        "sampled",
        "--plant-step",
        "dense",
    ])));
    assert_ne!(sampled, dense);
    assert_eq!(sampled["plant_step"], "forcing");
    assert_eq!(dense["plant_step"], "dense");
    assert!(default.get("plant_step").is_none());
    let te = |v: &Value| v["te_rms_um"].as_f64().expect("te_rms_um");
    assert!((te(&sampled) - te(&dense)).abs() < 1e-4 * te(&dense));
}

/// The motions tune their loops for the drive that runs them: the speed PI
/// on the sampled drive's own speed loop at the motion's feed (the gains
/// of `feedopt tune --plant drive`, whose default point is the same 50
/// mm/s against 313.6 N, to the bit), then k_v on its position loop. At
/// speed M_s 2 the integral gain is 4.2 times the paper's, and the
/// friction's reversal spike falls from 363 to 112 um.
#[test]
fn motions_tune_their_loops_for_the_drive_that_runs_them() {
    let tuned = json_of(&["tune", "--plant", "drive", "--json"]);
    let ms14 = json_of(&[
        "simulate",
        "--scenario",
        "reversal",
        "--tune-ms",
        "1.4",
        "--json",
    ]);
    assert_eq!(ms14["speed_kp"], tuned["kp"]);
    assert_eq!(ms14["speed_ki"], tuned["ki"]);
    let paper = json_of(&["simulate", "--scenario", "reversal", "--json"]);
    assert_eq!(paper["speed_kp"].as_f64(), Some(0.013));
    let ms2 = json_of(&[
        "simulate",
        "--scenario",
        "reversal",
        "--tune-ms",
        "2",
        "--position-ms",
        "1.4",
        "--json",
    ]);
    let spike = |v: &Value| v["reversal_spike_um"].as_f64().unwrap();
    eprintln!(
        "reversal spike: paper gains {:.1} um, tuned M_s 2 {:.1} um (k_v {:.2})",
        spike(&paper),
        spike(&ms2),
        ms2["kv_per_s"]
    );
    // The friction's flip, dT = 2 F_c r / i at the motor, is taken out by
    // the speed integrator, whose integrated error is dT / (K_t k_i): with
    // the paper's k_i that is the spike's size (the position loop's
    // correction and the proportional term take a little off).
    let drive = feedopt::drive::FeedDrive::paper();
    let r_m = drive.gear.geometry().pitch_radius_m;
    let dt_n_m = 2.0 * 313.6 * r_m / drive.mechanics.ratio;
    let integral_um = |ki: f64| {
        dt_n_m / (drive.motor.torque_constant_n_m_per_a() * ki) * r_m / drive.mechanics.ratio * 1e6
    };
    eprintln!(
        "dT / (K_t k_i) at the carriage: {:.1} um for the paper's k_i",
        integral_um(1.3)
    );
    assert!((spike(&paper) / integral_um(1.3) - 1.0).abs() < 0.1);
    // A k_i 4.2 times larger scales that part by 1 / 4.2 = 0.24; half is
    // the bound with the proportional term's share left to it.
    assert!(ms2["speed_ki"].as_f64().unwrap() > 2.0 * 1.3);
    assert!(spike(&ms2) < 0.5 * spike(&paper));
    let kv = ms2["kv_per_s"].as_f64().unwrap();
    assert!(kv > 1.0 && kv < 1000.0, "{kv}");
    let out = feedopt()
        .args([
            "simulate",
            "--scenario",
            "paper-coupled",
            "--tune-ms",
            "1.4",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tune-ms"));
}

/// The paper's motor-step test keeps the continuous model by default (to
/// the byte) and runs under the digital cascade when asked: the one-sample
/// delay and the holds add phase lag at the speed loop's crossover, so the
/// 500 -> 750.73 r/min step overshoots a little more (3.33 against 3.20 %)
/// and settles about as fast.
#[test]
fn motor_step_runs_sampled_when_asked() {
    let base = ["simulate", "--scenario", "motor-step", "--json"];
    let strip = |mut v: Value| {
        v.as_object_mut().unwrap().remove("wall_ms");
        v
    };
    let default = strip(json_of(&base));
    let mut continuous = base.to_vec();
    continuous.extend(["--control", "continuous"]);
    assert_eq!(default, strip(json_of(&continuous)));
    let mut sampled = base.to_vec();
    sampled.extend(["--control", "sampled"]);
    let sampled = strip(json_of(&sampled));
    let (oc, os) = (
        default["overshoot_pct"].as_f64().unwrap(),
        sampled["overshoot_pct"].as_f64().unwrap(),
    );
    let (sc, ss) = (
        default["settling_ms"].as_f64().unwrap(),
        sampled["settling_ms"].as_f64().unwrap(),
    );
    eprintln!("motor step: overshoot {oc:.3} -> {os:.3} %, settling {sc:.1} -> {ss:.1} ms");
    assert!(os > oc && os < oc + 1.0, "{oc} {os}");
    assert!((ss / sc - 1.0).abs() < 0.2, "{sc} {ss}");
}

/// The same study through the CLI and through REST: both store the
/// library's metrics, trial by trial (the feedback a parameter, 0 and 1).
#[test]
fn the_feedback_study_runs_through_the_cli_and_rest() {
    let s = spec(FEEDBACK_STUDY);
    let want: Vec<_> = sample(&s)
        .iter()
        .map(|p| match evaluate(&s, p) {
            Outcome::Complete { metrics, .. } => metrics["te_rms_um"],
            other => panic!("{other:?}"),
        })
        .collect();
    let dir = TempDir::new("servo-feedback");
    let path = dir.path().join("study.json");
    std::fs::write(&path, FEEDBACK_STUDY).unwrap();
    let cli = json_of(&[
        "study",
        "run",
        path.to_str().unwrap(),
        "--db",
        &dir.sqlite("cli.db"),
        "--json",
    ]);
    assert_eq!(
        (cli["completed"].as_u64(), cli["failed"].as_u64()),
        (Some(2), Some(0)),
        "{cli}"
    );

    let db = dir.sqlite("rest.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &db], None);
    let (status, _, body) =
        common::http::request(&addr, "POST", "/v1/studies", Some(FEEDBACK_STUDY), &[]);
    assert_eq!(status, 202, "{body}");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let trials = loop {
        let (_, _, body) = common::http::request(&addr, "GET", "/v1/studies/1/trials", None, &[]);
        let v: Value = serde_json::from_str(&body).unwrap();
        let rows = v["trials"].as_array().cloned().unwrap_or_default();
        if rows.len() == 2 && rows.iter().all(|t| t["state"] == "done") {
            break rows;
        }
        assert!(std::time::Instant::now() < deadline, "not done: {body}");
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let _ = server.kill();
    let _ = server.wait();
    for (t, want) in trials.iter().zip(&want) {
        assert_eq!(t["metrics"]["te_rms_um"].as_f64(), Some(*want), "{t}");
        assert!(t["metrics"]["kv_per_s"].as_f64().unwrap() > 1.0, "{t}");
    }
    assert_eq!(trials[1]["params"]["position_feedback"], 1.0);
}
