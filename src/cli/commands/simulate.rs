//! `feedopt simulate`: the paper's section-7 scenarios, with `--json`,
//! `--csv` for the recorded series, or a table. The coupled run is checked
//! as a [`ScenarioSpec`], as every other edge checks it.

use crate::cli::args::{Scenario, SimulateArgs};
use crate::cli::{emit, print_json, render, CliError};
use feedopt::drive::motion::{MotionKind, MotionSpec};
use feedopt::drive::servo::Control;
use feedopt::drive::{
    score_coupled, simulate_coupled, simulate_motor_step_with, CoupledScenario, FeedDrive, Method,
    MotorStepScenario,
};
use feedopt::drive::{simulate_motion, Record};
use feedopt::gear::GearDesign;
use feedopt::motor::{MotorAlone, RPM_PER_RAD_S};
use feedopt::range::num;
use feedopt::report::simulate::{coupled_report, motion_report, motor_step_report, ModelNumbers};
use feedopt::study::param::Param;
use feedopt::study::ScenarioSpec;

/// The coupled run's default duration, s (the paper's).
const COUPLED_DURATION_S: f64 = 10.0;

pub fn run(args: &SimulateArgs) -> Result<(), CliError> {
    let dead_time = args.dead_time_v.filter(|v| *v > 0.0);
    let started = std::time::Instant::now();
    let motion_scenario = matches!(
        args.scenario,
        Scenario::Move | Scenario::Reversal | Scenario::Sine
    );
    if !motion_scenario && (args.tune_ms.is_some() || args.position_ms.is_some()) {
        return Err(CliError::Usage(format!(
            "{}: only the motions (move, reversal, sine) tune their loops",
            if args.tune_ms.is_some() {
                "--tune-ms"
            } else {
                "--position-ms"
            }
        )));
    }
    let (json, text, record) = match args.scenario {
        Scenario::MotorStep => {
            if args.plant_step.is_some() {
                return Err(CliError::Usage(
                    "--plant-step: the motor-step test runs the motor alone, not the drive's plant"
                        .into(),
                ));
            }
            if args.model_json.is_some() {
                return Err(CliError::Usage(
                    "--model-json: only the paper-coupled scenario has the drive's model".into(),
                ));
            }
            if args.revolutions.is_some() {
                return Err(CliError::Usage(
                    "--revolutions: the motor-step test has no pinion; give --duration-s".into(),
                ));
            }
            let mut sc = MotorStepScenario::paper();
            sc.dead_time_v = dead_time;
            if let Some(rpm) = args.motor_rpm {
                sc.final_rpm = rpm;
            }
            if let Some(d) = args.duration_s {
                let shortest = sc.spectrum_start_s + 0.01;
                if d <= shortest {
                    return Err(CliError::Usage(format!(
                        "--duration-s: {} s is too short for motor-step; give more than {} s",
                        num(d),
                        num(shortest)
                    )));
                }
                sc.duration_s = d;
            }
            let result = simulate_motor_step_with(
                &MotorAlone::paper(),
                &sc,
                args.control.unwrap_or(Control::Continuous),
                &feedopt::drive::servo::ServoLoops::default(),
            )?;
            let wall_ms = started.elapsed().as_secs_f64() * 1e3;
            let report = motor_step_report(&result, &sc, wall_ms);
            (
                serde_json::to_value(&report).expect("reports serialise"),
                render::motor_step(&report),
                result.record,
            )
        }
        Scenario::PaperCoupled => {
            let mut drive = FeedDrive::with_gear(GearDesign::preset(args.preset));
            drive.grade = args.grade;
            let model = drive.model()?;
            // The motor speed command: the flag's, or the paper's 750.73
            // r/min; it is kept exactly, and checked as a feed.
            let motor_rad_s = match (args.speed_mm_s, args.motor_rpm) {
                (Some(v), _) => drive.motor_rad_s(v * 1e-3),
                (None, Some(rpm)) => rpm / RPM_PER_RAD_S,
                (None, None) => CoupledScenario::paper().motor_speed_rad_s,
            };
            let feed_mm_s = drive.feed_m_s(motor_rad_s) * 1e3;
            let spec = ScenarioSpec {
                feed_mm_s: Param::Fixed(feed_mm_s),
                duration_s: match (args.duration_s, args.revolutions) {
                    (None, None) => Some(COUPLED_DURATION_S),
                    (d, _) => d,
                },
                revolutions: args.revolutions,
                mesh_error: !args.no_mesh_error,
                dead_time_v: args.dead_time_v,
                // The paper's scenario keeps the paper's continuous
                // model unless --control sampled asks.
                control: Some(args.control.unwrap_or(Control::Continuous)),
                ..ScenarioSpec::default()
            };
            spec.validate().map_err(|e| {
                let flag = match e.field.as_str() {
                    "feed_mm_s" if args.motor_rpm.is_some() => "--motor-rpm (as a feed)",
                    "feed_mm_s" => "--speed-mm-s",
                    "duration_s" => "--duration-s",
                    "revolutions" => "--revolutions",
                    "dead_time_v" => "--dead-time-v",
                    other => other,
                };
                CliError::Usage(format!("{flag}: {}", e.detail))
            })?;
            let mut sc = spec.to_coupled(&drive, feed_mm_s).map_err(|e| {
                let flag = if e.field == "revolutions" {
                    "--revolutions"
                } else {
                    "--speed-mm-s"
                };
                CliError::Usage(format!("{flag}: {}", e.detail))
            })?;
            sc.motor_speed_rad_s = motor_rad_s;
            if let Some(step) = args.plant_step {
                if sc.control != Control::Sampled {
                    return Err(CliError::Usage(
                        "--plant-step: the plant step is chosen under --control sampled".into(),
                    ));
                }
                sc.plant_step = step;
            }
            if let Some(us) = args.step_us {
                if sc.control == Control::Sampled {
                    return Err(CliError::Usage(
                        "--step-us: under sampled control the step is one current-loop period"
                            .into(),
                    ));
                }
                sc.method = Method::Etd2 { step_s: us * 1e-6 };
            }
            let run = simulate_coupled(&model, &sc)?;
            let scores = score_coupled(&model, &sc, &run);
            if let Some(path) = &args.model_json {
                let numbers = ModelNumbers::of(&model, &sc, &run, &scores);
                let text = serde_json::to_string_pretty(&numbers).expect("numbers serialise");
                std::fs::write(path, text).map_err(|e| CliError::Io {
                    what: format!("--model-json {}", path.display()),
                    source: e,
                })?;
            }
            let wall_ms = started.elapsed().as_secs_f64() * 1e3;
            let report = coupled_report(
                &format!("preset {}", args.preset),
                &model,
                &sc,
                &run,
                &scores,
                wall_ms,
            );
            (
                serde_json::to_value(&report).expect("reports serialise"),
                render::coupled(&report),
                run.record,
            )
        }
        Scenario::Move | Scenario::Reversal | Scenario::Sine => motion(args, started)?,
    };
    if let Some(path) = &args.csv {
        std::fs::write(path, record.to_csv()).map_err(|e| CliError::Io {
            what: format!("--csv {}", path.display()),
            source: e,
        })?;
    }
    if args.json {
        print_json(&json);
    } else {
        emit(&text);
    }
    Ok(())
}

/// A position-loop motion on the paper drive (sampled control unless
/// `--control continuous`).
fn motion(
    args: &SimulateArgs,
    started: std::time::Instant,
) -> Result<(serde_json::Value, String, Record), CliError> {
    let usage = |flag: &str, why: &str| Err(CliError::Usage(format!("{flag}: {why}")));
    if args.revolutions.is_some() {
        return usage(
            "--revolutions",
            "a motion's length is its distance and dwell",
        );
    }
    if args.duration_s.is_some() {
        return usage("--duration-s", "a motion lasts its command and a dwell");
    }
    if args.motor_rpm.is_some() {
        return usage("--motor-rpm", "give the feed with --speed-mm-s");
    }
    if args.model_json.is_some() || args.step_us.is_some() {
        return usage(
            if args.step_us.is_some() {
                "--step-us"
            } else {
                "--model-json"
            },
            "only the paper-coupled scenario takes it",
        );
    }
    let kind = match args.scenario {
        Scenario::Move => MotionKind::Move,
        Scenario::Reversal => MotionKind::Reversal,
        _ => MotionKind::Sine,
    };
    let mut spec = MotionSpec::of(kind);
    if let Some(v) = args.speed_mm_s {
        spec.feed_mm_s = v;
    }
    if let Some(a) = args.accel_m_s2 {
        spec.accel_m_s2 = a;
    }
    if let Some(d) = args.distance_mm {
        spec.distance_mm = d;
    }
    if let Some(r) = args.radius_mm {
        spec.radius_mm = r;
    }
    spec.validate()
        .map_err(|(field, why)| CliError::Usage(format!("--{}: {why}", field.replace('_', "-"))))?;
    let mut drive = FeedDrive::with_gear(GearDesign::preset(args.preset));
    drive.grade = args.grade;
    drive.position.feedback = args.feedback;
    if let Some(kv) = args.kv_per_s {
        drive.position.kv_per_s = kv;
    }
    let mut model = drive.model()?;
    let control = args.control.unwrap_or(Control::Sampled);
    if args.plant_step.is_some() && control != Control::Sampled {
        return usage(
            "--plant-step",
            "the plant step is chosen under --control sampled",
        );
    }
    let base = CoupledScenario {
        mesh_error: !args.no_mesh_error,
        dead_time_v: args.dead_time_v.filter(|v| *v > 0.0),
        control,
        plant_step: args.plant_step.unwrap_or_default(),
        ..CoupledScenario::paper()
    };
    // Tuned for the drive that runs the motion: the speed PI on its own
    // speed loop, then k_v on its position loop, both about the feed.
    let op = feedopt::drive::frf::OperatingPoint::at_feed(
        &model,
        spec.feed_mm_s * 1e-3,
        base.friction_n,
    );
    let tuning = |e: feedopt::tuning::TuneError| CliError::Usage(format!("tuning: {e}"));
    if let Some(ms) = args.tune_ms {
        let target = feedopt::tuning::TuneTarget {
            ms,
            plant: feedopt::tuning::PlantModel::Drive,
            ..Default::default()
        };
        let tuned = feedopt::tuning::tune_drive_within(
            &model,
            &op,
            base.control,
            &target,
            &feedopt::budget::Budget::unlimited(),
        )
        .map_err(tuning)?;
        let mut gains = model.drive.gains;
        gains.speed_kp = tuned.kp;
        gains.speed_ki = tuned.ki;
        model.set_gains(gains);
    }
    if let Some(ms) = args.position_ms {
        let plant = feedopt::drive::frf::PositionLoopPlant::new(
            &model,
            &op,
            base.control,
            model.drive.position.feedback,
        );
        model.drive.position.kv_per_s = feedopt::tuning::position::tune_kv(&plant, ms)
            .map_err(tuning)?
            .kv_per_s;
    }
    let run = simulate_motion(&model, &spec, &base, &feedopt::budget::Budget::unlimited())?;
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let report = motion_report(&model, &spec, &run, wall_ms);
    Ok((
        serde_json::to_value(&report).expect("reports serialise"),
        render::motion(&report),
        run.run.record,
    ))
}
