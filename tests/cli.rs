//! The command line as users and external checks meet it: the `--json` keys
//! are a stable interface, and bad input gives exit code 2 and one line.

mod common;

use common::fixture::TempDir;
use serde_json::Value;
use std::process::{Command, Output};

fn feedopt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_feedopt"))
        .args(args)
        .output()
        .expect("run feedopt")
}

fn json(args: &[&str]) -> Value {
    let out = feedopt(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("missing number {key} in {v}"))
}

fn one_line_error(args: &[&str]) -> String {
    let out = feedopt(args);
    assert_eq!(out.status.code(), Some(2), "{args:?} should exit 2");
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "one line, got: {err}");
    err
}

#[test]
fn stiffness_json_has_the_stable_keys_for_both_presets() {
    for (preset, eps_alpha) in [("paper", 1.5258), ("paper-rack", 1.6556)] {
        let v = json(&["stiffness", "--preset", preset, "--json"]);
        for key in [
            "eps_alpha",
            "eps_beta",
            "eps_gamma",
            "pitch_radius_mm",
            "pem_mean_n_per_m",
            "pem_min_n_per_m",
            "pem_max_n_per_m",
            "iso6336_n_per_m",
            "deviation_pct",
            "slices",
        ] {
            assert!(v[key].is_number(), "{preset}: {key}");
        }
        assert!((num(&v, "eps_alpha") - eps_alpha).abs() < 5e-5);
        assert!((num(&v, "eps_beta") - 1.4896).abs() < 5e-5);
        assert!((num(&v, "eps_gamma") - eps_alpha - 1.4896).abs() < 1e-4);
        assert!((num(&v, "pitch_radius_mm") - 31.8310).abs() < 5e-5);
        assert_eq!(v["slices"], 50);
        let curve = v["curve"].as_array().unwrap();
        assert_eq!(curve.len(), 256);
        let values: Vec<f64> = curve
            .iter()
            .map(|p| p["stiffness_n_per_m"].as_f64().unwrap())
            .collect();
        let phases: Vec<f64> = curve
            .iter()
            .map(|p| p["mesh_phase"].as_f64().unwrap())
            .collect();
        assert!(phases.windows(2).all(|w| w[1] > w[0]) && phases[0] >= 0.0 && phases[255] < 1.0);
        let mean = values.iter().sum::<f64>() / 256.0;
        assert!((mean - num(&v, "pem_mean_n_per_m")).abs() < 1e-6 * mean);
        let min = values.iter().cloned().fold(f64::INFINITY, f64::min);
        assert_eq!(min, num(&v, "pem_min_n_per_m"));
        let dev = (num(&v, "pem_mean_n_per_m") - num(&v, "iso6336_n_per_m"))
            / num(&v, "iso6336_n_per_m")
            * 100.0;
        assert!((dev - num(&v, "deviation_pct")).abs() < 1e-9);
    }
}

#[test]
fn slices_flag_changes_the_curve_not_the_mean() {
    let a = json(&[
        "stiffness",
        "--preset",
        "paper-rack",
        "--slices",
        "10",
        "--json",
    ]);
    let b = json(&[
        "stiffness",
        "--preset",
        "paper-rack",
        "--slices",
        "200",
        "--json",
    ]);
    assert_eq!(a["slices"], 10);
    assert!(
        (num(&a, "pem_mean_n_per_m") - num(&b, "pem_mean_n_per_m")).abs()
            < 1e-6 * num(&b, "pem_mean_n_per_m")
    );
    assert!(
        num(&a, "pem_max_n_per_m") - num(&a, "pem_min_n_per_m")
            > num(&b, "pem_max_n_per_m") - num(&b, "pem_min_n_per_m")
    );
}

#[test]
fn tolerances_json_for_grades_3_to_10() {
    let v = json(&[
        "tolerances",
        "--preset",
        "paper",
        "--grades",
        "3-10",
        "--json",
    ]);
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 8);
    let keys = [
        "grade",
        "fpt_um",
        "fp_um",
        "f_alpha_um",
        "f_beta_um",
        "fi_prime_over_k_um",
        "k",
        "fi_prime_um",
    ];
    for (row, grade) in rows.iter().zip(3..) {
        assert_eq!(row["grade"], grade);
        for key in keys {
            assert!(row[key].is_number(), "{key}");
        }
        assert_eq!(row.as_object().unwrap().len(), keys.len());
    }
    let six = &rows[3];
    assert_eq!(num(six, "fp_um"), 26.0);
    assert!((num(six, "fi_prime_um") - 10.24).abs() < 0.005);
    let one = json(&[
        "tolerances",
        "--preset",
        "paper-rack",
        "--grade",
        "6",
        "--json",
    ]);
    assert!((num(&one[0], "fi_prime_um") - 10.0).abs() < 0.01);
}

#[test]
fn a_design_file_is_read_and_validated() {
    let tmp = TempDir::new("cli-design");
    let dir = tmp.path();
    let good = dir.join("good.json");
    std::fs::write(
        &good,
        r#"{"module_mm": 3, "helix_deg": 19.5283, "teeth": 24, "face_width_mm": 40, "bore_radius_mm": 12, "mate": {"type": "rack"}}"#,
    )
    .unwrap();
    let v = json(&["stiffness", "--design", good.to_str().unwrap(), "--json"]);
    assert!(
        (num(&v, "pitch_radius_mm") - 3.0 * 24.0 / (2.0 * 19.5283f64.to_radians().cos())).abs()
            < 1e-9
    );

    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"module_mm": 2, "helix_deg": 50, "teeth": 30, "face_width_mm": 28}"#,
    )
    .unwrap();
    let err = one_line_error(&["stiffness", "--design", bad.to_str().unwrap()]);
    assert!(err.contains("helix_deg") && err.contains("45"), "{err}");

    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{ not json").unwrap();
    one_line_error(&["tolerances", "--design", broken.to_str().unwrap()]);
    one_line_error(&[
        "stiffness",
        "--design",
        dir.join("missing.json").to_str().unwrap(),
    ]);
}

#[test]
fn bad_flags_exit_2_with_one_line() {
    one_line_error(&["stiffness", "--preset", "nope"]);
    one_line_error(&["stiffness", "--slices", "0"]);
    one_line_error(&["stiffness", "--bogus"]);
    one_line_error(&["tolerances", "--grade", "13"]);
    one_line_error(&["tolerances", "--grades", "9-3"]);
    one_line_error(&["tolerances", "--grade", "6", "--grades", "3-10"]);
    one_line_error(&["frobnicate"]);
    one_line_error(&[]);
    // Workers: a database is required, and must be one feedopt knows.
    one_line_error(&["work"]);
    let err = one_line_error(&["work", "--db", "mysql://db/feedopt"]);
    assert!(
        err.contains("sqlite://") && err.contains("postgres://"),
        "{err}"
    );
    let err = one_line_error(&["work", "--db", "sqlite://x.db", "--stale-after-s", "0.5"]);
    assert!(err.contains("--stale-after-s"), "{err}");
    one_line_error(&["work", "--db", "sqlite://x.db", "--max-attempts", "0"]);
    one_line_error(&[
        "study",
        "run",
        "x.json",
        "--no-local-workers",
        "--threads",
        "2",
    ]);
}

#[test]
fn human_tables_and_the_report_print() {
    let out = feedopt(&["report"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("5.0925e8") && text.contains("paper-rack"),
        "{text}"
    );
    let out = feedopt(&["stiffness"]);
    assert!(String::from_utf8(out.stdout)
        .unwrap()
        .contains("Potential-energy method"));
    let v = json(&["report", "--json"]);
    assert!(v["paper"]["pem_mean_n_per_m"].is_number() && v["grade_6_paper"]["fp_um"] == 26.0);
}

#[test]
fn a_closed_pipe_is_not_a_panic() {
    use std::process::Stdio;
    // 65 536 curve points are megabytes of JSON, far past a pipe's buffer.
    let mut child = Command::new(env!("CARGO_BIN_EXE_feedopt"))
        .args(["stiffness", "--positions", "65536", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "{:?} {err}", out.status);
}

#[test]
fn simulate_motor_step_json() {
    let v = json(&["simulate", "--scenario", "motor-step", "--json"]);
    for key in ["overshoot_pct", "settling_ms", "wall_ms"] {
        assert!(v[key].is_number(), "{key}");
    }
    assert!((num(&v, "overshoot_pct") - 3.2).abs() < 0.3);
    assert!(v["speed_peaks"].is_array());
    let dead = json(&[
        "simulate",
        "--scenario",
        "motor-step",
        "--dead-time-v",
        "6.2",
        "--json",
    ]);
    let top = &dead["speed_peaks"][0];
    assert_eq!(top["label"], "motor_6fe");
    assert!((num(top, "hz") - 150.15).abs() < 1.0);
    assert!(num(top, "amplitude_rpm") > 0.1);
}

#[test]
fn simulate_paper_coupled_json_and_csv() {
    let tmp = TempDir::new("cli-sim");
    let dir = tmp.path();
    let csv = dir.join("run.csv");
    let model = dir.join("model.json");
    let v = json(&[
        "simulate",
        "--scenario",
        "paper-coupled",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
        "--model-json",
        model.to_str().unwrap(),
    ]);
    // The model's numbers for a reference implementation: the paper's
    // 300 kg carriage and 1:50 reducer, the curve, and this run's TE.
    let m: Value = serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(num(&m["mechanics"], "load_mass_kg"), 300.0);
    assert_eq!(num(&m["mechanics"], "ratio"), 50.0);
    let samples = m["stiffness_samples_n_per_m"].as_array().unwrap();
    let mean = samples.iter().map(|s| s.as_f64().unwrap()).sum::<f64>() / samples.len() as f64;
    assert!((mean / num(&m, "stiffness_mean_n_per_m") - 1.0).abs() < 1e-12);
    assert_eq!(num(&m, "te_rms_um"), num(&v, "te_rms_um"));
    assert_eq!(m["final_state"].as_array().unwrap().len(), 13);
    for key in [
        "final_displacement_mm",
        "te_mean_um",
        "te_rms_um",
        "te_pp_um",
        "f_shaft_hz",
        "f_mesh_hz",
        "f_motor_hz",
        "wall_ms",
        "steps",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    assert!((num(&v, "final_displacement_mm") - 500.3).abs() < 0.1);
    assert!(
        (num(&v, "f_shaft_hz") - 0.2502).abs() < 1e-3
            && (num(&v, "f_mesh_hz") - 7.507).abs() < 0.01
    );
    assert!((num(&v, "f_motor_hz") - 150.15).abs() < 0.01);
    let te = v["te_peaks"].as_array().unwrap();
    assert_eq!(te[0]["label"], "shaft");
    assert!(te[0]["amplitude_um"].is_number() && te[0]["hz"].is_number());
    assert!(te
        .windows(2)
        .all(|w| num(&w[0], "amplitude_um") >= num(&w[1], "amplitude_um")));
    assert!(v["accel_peaks"][0]["amplitude_m_s2"].is_number());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time_s,motor_speed_rpm,i_d_a,i_q_a,load_position_mm,transmission_error_um,load_accel_m_s2"
    );
    assert_eq!(lines.count(), 50_001);
    let off = json(&["simulate", "--no-mesh-error", "--duration-s", "3", "--json"]);
    assert!(num(&off, "te_rms_um") * 20.0 < num(&v, "te_rms_um"));
    let slow = json(&[
        "simulate",
        "--speed-mm-s",
        "30",
        "--duration-s",
        "3",
        "--json",
    ]);
    assert!((num(&slow, "f_shaft_hz") - 0.15).abs() < 1e-6);
}

#[test]
fn simulate_rejects_bad_input_in_one_line() {
    one_line_error(&["simulate", "--speed-mm-s", "-1"]);
    one_line_error(&["simulate", "--speed-mm-s", "30", "--motor-rpm", "500"]);
    one_line_error(&["simulate", "--scenario", "bogus"]);
    one_line_error(&["simulate", "--duration-s", "0.5"]);
    one_line_error(&["simulate", "--grade", "0"]);
    one_line_error(&["simulate", "--dead-time-v", "nan"]);
    one_line_error(&["simulate", "--preset", "nope"]);
    one_line_error(&[
        "simulate",
        "--scenario",
        "motor-step",
        "--model-json",
        "m.json",
    ]);
}

#[test]
fn tune_json_has_the_stable_keys() {
    for args in [
        vec!["tune", "--json"],
        vec![
            "tune",
            "--plant",
            "two-mass",
            "--ms",
            "2.0",
            "--delay-us",
            "250",
            "--json",
        ],
    ] {
        let v = json(&args);
        for key in [
            "kp",
            "ki",
            "ms",
            "phase_margin_deg",
            "crossover_rad_s",
            "iterations",
            "qp_solves",
            "current_kp",
            "current_ki",
            "wall_ms",
        ] {
            assert!(v[key].is_number(), "{key}");
        }
        assert!(v["gain_margin_db"].is_number() || v["gain_margin_db"].is_null());
        assert_eq!(v["stable"], true);
        assert!(num(&v, "ki") > 0.0 && num(&v, "kp") > 0.0);
        assert!(num(&v, "ms") <= num(&v, "ms_target") * 1.001);
    }
}

#[test]
fn tune_rejects_infeasible_requests_in_one_line() {
    one_line_error(&["tune", "--ms", "1"]);
    one_line_error(&["tune", "--ms", "0.5", "--json"]);
    one_line_error(&["tune", "--plant", "three-mass"]);
    one_line_error(&["tune", "--delay-us", "-5"]);
    one_line_error(&["tune", "--setpoint-weight", "2"]);
}

#[test]
fn tune_analyses_given_gains() {
    let v = json(&["tune", "--kp", "0.013", "--ki", "1.3", "--json"]);
    assert!(
        (num(&v, "ms") - 1.58).abs() < 0.02 && (num(&v, "phase_margin_deg") - 37.0).abs() < 1.5
    );
    assert_eq!(v["iterations"], 0);
    let err = one_line_error(&["tune", "--kp", "0.013"]);
    assert!(err.contains("--ki"), "{err}");
}

/// Run with a deadline; a command still running after it is killed and
/// reported.
fn feedopt_within(args: &[&str], limit: std::time::Duration) -> Output {
    use std::process::Stdio;
    let started = std::time::Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_feedopt"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("{args:?} was still running after {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Hostile numbers (subnormals, 1e300, NaN, below and above every range)
/// end in one readable line and exit 2 at once: no input holds a core.
#[test]
fn hostile_numbers_are_refused_at_once_with_readable_numbers() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["tune", "--current-bandwidth-rad-s", "2.2250738585e-313"],
            "2.22507e-313 rad/s is below 10 rad/s",
        ),
        (&["tune", "--delay-us", "1e-300"], "1e-300 us is below 1 us"),
        (&["tune", "--ms", "1e300"], "1e300 exceeds 10"),
        (&["tune", "--ms", "NaN"], "not a number"),
        (&["tune", "--setpoint-weight=-1e-320"], "below 0"),
        (&["tune", "--kp", "1e308", "--ki", "1"], "exceeds 1000"),
        (
            &["simulate", "--speed-mm-s", "1e300"],
            "1e300 mm/s exceeds 1000 mm/s",
        ),
        (&["simulate", "--speed-mm-s", "900"], "the model stops at"),
        (&["simulate", "--motor-rpm", "1e-300"], "below 0.1 mm/s"),
        (&["simulate", "--duration-s", "1e300"], "exceeds 600 s"),
        (&["simulate", "--step-us", "1e-300"], "below 1 us"),
        (&["simulate", "--dead-time-v", "inf"], "exceeds 50 V"),
        (
            &["simulate", "--plant-step", "dense"],
            "--plant-step: the plant step is chosen under --control sampled",
        ),
        (
            &[
                "simulate",
                "--scenario",
                "motor-step",
                "--plant-step",
                "dense",
            ],
            "the motor-step test runs the motor alone",
        ),
        (&["stiffness", "--feed-mm-s=-1e-300"], "below 0 mm/s"),
        (&["serve", "--request-budget-s", "1e-9"], "below 0.1 s"),
        (
            &["work", "--db", "sqlite://x.db", "--stale-after-s", "1e300"],
            "outside 1..=86400 s",
        ),
    ];
    for (args, says) in cases {
        let out = feedopt_within(args, std::time::Duration::from_secs(5));
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(err.len() < 300, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// A database that cannot be opened is infrastructure: exit 1, not the
/// input's 2.
#[test]
fn an_unreachable_database_exits_1() {
    let tmp = TempDir::new("cli-db");
    let dir = tmp.path();
    // A database "inside" a regular file cannot be created.
    std::fs::write(dir.join("file"), "").unwrap();
    let inside = format!("sqlite://{}", dir.join("file").join("x.db").display());
    let out = feedopt_within(
        &["study", "list", "--db", &inside],
        std::time::Duration::from_secs(30),
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // An id that does not exist is the input's fault: exit 2.
    let url = format!("sqlite://{}", dir.join("x.db").display());
    let out = feedopt(&["study", "show", "7", "--db", &url]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("study 7 not found"));
}
