//! Evaluation of one trial (a pure function of the spec and its parameter
//! values) and of many in parallel on a rayon pool. A trial that cannot be
//! built, diverges or cannot be tuned is a failed trial with its reason.

use super::sampler::Params;
use super::space::{ControllerSpace, StudySpec};
use crate::analysis::{step_response, OrderLabel, OrderLine, Peak, Spectrum};
use crate::budget::Budget;
use crate::drive::{score_trial, simulate_coupled_within, FeedDrive};
use crate::gear::{GearDesign, GearSpec};
use crate::motor::RPM_PER_RAD_S;
use crate::tuning::{analyse, tune_within, PlantModel, SpeedPlant};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub type Metrics = BTreeMap<String, f64>;

/// Plot data kept with each completed trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, utoipa::ToSchema)]
pub struct Artifacts {
    pub te_peaks: Vec<Peak>,
    pub accel_peaks: Vec<Peak>,
    /// Down-sampled transmission error: (time s, um), at most 500 points.
    pub te_trace: Vec<(f64, f64)>,
    /// TE amplitude spectrum up to 200 Hz, about 500 points in groups of
    /// equal width in log frequency, each the largest bin of its group, so
    /// lines survive the decimation (Hz, um).
    pub te_spectrum: Vec<(f64, f64)>,
    /// Every order of each signal, resolved or not (`None` for trials
    /// stored before order analysis).
    pub orders: Option<TrialOrders>,
}

/// The orders of a trial's three signals: transmission error (um), load
/// acceleration (m/s^2), motor speed (r/min).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, utoipa::ToSchema)]
pub struct TrialOrders {
    pub te: Vec<OrderLine>,
    pub accel: Vec<OrderLine>,
    pub speed: Vec<OrderLine>,
}

/// The outcome of one trial.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Complete {
        metrics: Metrics,
        artifacts: Artifacts,
        wall_ms: f64,
    },
    Failed {
        error: String,
        wall_ms: f64,
    },
}

/// The amplitude of an order's fundamental, if resolved.
fn line(orders: &[OrderLine], label: OrderLabel) -> Option<f64> {
    orders
        .iter()
        .find(|o| o.label == label && o.k == 1)
        .and_then(|o| o.amplitude)
}

/// Evaluate one trial. Deterministic: the same spec and values give the
/// same metrics, whatever thread runs it.
pub fn evaluate(spec: &StudySpec, params: &Params) -> Outcome {
    evaluate_within(spec, params, &Budget::unlimited())
}

/// [`evaluate`] that stops when `budget` runs out (a failed trial that
/// says so). Studies never set one: their trials are deterministic.
pub fn evaluate_within(spec: &StudySpec, params: &Params, budget: &Budget) -> Outcome {
    evaluate_profiled(spec, params, budget).0
}

/// The wall time of each phase of a trial, ms, in the order they ran
/// (a failed trial's up to its failure). Taking the laps costs some 0.1 us.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Phases(pub Vec<(&'static str, f64)>);

impl Phases {
    fn lap(&mut self, name: &'static str, since: &mut std::time::Instant) {
        let now = std::time::Instant::now();
        self.0.push((name, (now - *since).as_secs_f64() * 1e3));
        *since = now;
    }
}

/// [`evaluate_within`] with the time of each phase (the profile bench's).
pub fn evaluate_profiled(spec: &StudySpec, params: &Params, budget: &Budget) -> (Outcome, Phases) {
    let started = std::time::Instant::now();
    let mut phases = Phases::default();
    let result = evaluate_inner(spec, params, budget, &mut phases);
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let outcome = match result {
        Ok((metrics, artifacts)) => Outcome::Complete {
            metrics,
            artifacts,
            wall_ms,
        },
        Err(error) => Outcome::Failed { error, wall_ms },
    };
    (outcome, phases)
}

/// A parameter's value, or the error that names it.
fn param(p: &Params, name: &str) -> Result<f64, String> {
    p.get(name)
        .copied()
        .ok_or_else(|| format!("missing parameter {name}"))
}

/// The drive of a trial's gear parameters (the paper's mechanics and
/// motor, the spec's mate), with the paper's gains.
pub(crate) fn trial_drive(spec: &StudySpec, p: &Params) -> Result<FeedDrive, String> {
    let get = |name: &str| param(p, name);
    let teeth = get("teeth")?;
    let grade = get("grade")?;
    if teeth.fract() != 0.0 || grade.fract() != 0.0 {
        return Err("teeth and grade must be integers".into());
    }
    let gear_spec = GearSpec {
        module_mm: get("module_mm")?,
        pressure_angle_deg: get("pressure_angle_deg")?,
        helix_deg: get("helix_deg")?,
        teeth: teeth as u32,
        face_width_mm: get("face_width_mm")?,
        youngs_modulus_pa: 2.06e11,
        poisson_ratio: 0.25,
        bore_radius_mm: Some(get("bore_radius_mm")?),
        profile_shift: 0.0,
        addendum_factor: 1.0,
        dedendum_factor: 1.25,
        mate: spec.gear.mate,
    };
    let gear = GearDesign::new(&gear_spec).map_err(|e| format!("invalid design: {e}"))?;
    let mut drive = FeedDrive::with_gear(gear);
    drive.grade = grade as u32;
    Ok(drive)
}

/// Set the trial's servo: loop rates, position loop and feedback, from its
/// parameters where they vary and the space's fixed values elsewhere.
fn apply_servo(spec: &StudySpec, p: &Params, drive: &mut FeedDrive) -> Result<(), String> {
    let space = spec.controller.servo();
    let value = |name: &'static str| -> Result<f64, String> {
        let fixed = space
            .params()
            .into_iter()
            .find(|(n, _)| *n == name)
            .and_then(|(_, p)| p.fixed());
        match fixed {
            Some(v) => Ok(v),
            None => param(p, name),
        }
    };
    drive.servo.current_loop_hz = value("current_loop_hz")?;
    drive.servo.speed_loop_hz = value("speed_loop_hz")?;
    drive.servo.position_loop_hz = value("position_loop_hz")?;
    drive.position.kv_per_s = value("position_kv_per_s")?;
    drive.position.velocity_feedforward = value("velocity_feedforward")?;
    drive.position.acceleration_feedforward = value("acceleration_feedforward")?;
    drive.position.feedback = crate::study::controller::feedback_of(value("position_feedback")?);
    if spec.scenario.control_model() == crate::drive::servo::Control::Sampled {
        drive
            .servo
            .validate()
            .map_err(|(field, e)| format!("servo {field}: {e}"))?;
    }
    Ok(())
}

/// Whether the study asks for a frequency-response metric (they cost a
/// few tens of milliseconds, as much as a trial's run, so only then).
fn wants_frf(spec: &StudySpec) -> bool {
    spec.objectives
        .iter()
        .map(|o| o.metric.as_str())
        .chain(spec.constraints.iter().map(|c| c.metric.as_str()))
        .any(|m| super::space::FRF_METRICS.contains(&m))
}

/// The frequency responses at the trial's feed (1 Hz to 2 kHz, 20 points
/// a decade) under its controller model and feedback. A metric the
/// responses cannot give (no -3 dB point below 2 kHz, a loop without a
/// crossover) is left out: its trial reports it missing, not a made-up 0.
fn frf_metrics(
    model: &crate::drive::DriveModel,
    scenario: &crate::drive::CoupledScenario,
    feed_mm_s: f64,
    metrics: &mut Metrics,
) {
    use crate::drive::frf::{frequency_response, log_frequencies, OperatingPoint};
    let op = OperatingPoint::at_feed(model, feed_mm_s * 1e-3, scenario.friction_n);
    let freqs = log_frequencies(1.0, 2000.0, 20);
    let frf = frequency_response(
        model,
        &op,
        scenario.control,
        model.drive.position.feedback,
        &freqs,
    );
    let mut put = |name: &str, v: Option<f64>| {
        if let Some(v) = v.filter(|v| v.is_finite()) {
            metrics.insert(name.into(), v);
        }
    };
    put("bandwidth_hz", frf.bandwidth_hz);
    put("first_resonance_hz", frf.first_resonance_hz);
    put(
        "compliance_peak_um_per_n",
        Some(frf.compliance_peak_um_per_n),
    );
    put(
        "dynamic_stiffness_n_per_um",
        Some(frf.dynamic_stiffness_n_per_um),
    );
    let find = |name: &str| frf.loops.iter().find(|l| l.name == name);
    put(
        "speed_crossover_hz",
        find("speed").and_then(|l| l.crossover_hz),
    );
    put(
        "position_crossover_hz",
        find("position").and_then(|l| l.crossover_hz),
    );
    put(
        "position_phase_margin_deg",
        find("position").and_then(|l| l.phase_margin_deg),
    );
}

/// Tune the position loop's k_v when the spec asks (`tune.position_ms`),
/// on the trial's own drive (its tuned speed loop) at its feed, under its
/// controller model and feedback. Returns whether it did.
fn tune_position(
    spec: &StudySpec,
    model: &mut crate::drive::DriveModel,
    feed_mm_s: f64,
) -> Result<bool, String> {
    let ControllerSpace::Tune { tune, .. } = &spec.controller else {
        return Ok(false);
    };
    let Some(ms) = tune.position_ms else {
        return Ok(false);
    };
    use crate::drive::frf::{OperatingPoint, PositionLoopPlant};
    let op = OperatingPoint::at_feed(model, feed_mm_s * 1e-3, spec.scenario.friction_n);
    let plant = PositionLoopPlant::new(
        model,
        &op,
        spec.scenario.control_model(),
        model.drive.position.feedback,
    );
    let tuned = crate::tuning::position::tune_kv(&plant, ms)
        .map_err(|e| format!("position tuning failed: {e}"))?;
    model.drive.position.kv_per_s = tuned.kv_per_s;
    Ok(true)
}

/// The steady feed a trial's loops are linearised about, mm/s: its swept
/// feed, the scenario's fixed one, or the paper's 50 mm/s.
fn operating_feed_mm_s(spec: &StudySpec, p: &Params) -> f64 {
    p.get("feed_mm_s")
        .copied()
        .or(spec.scenario.fixed_feed_mm_s())
        .unwrap_or(50.0)
}

/// The trial's speed loop on its own linearised drive under sampled
/// control: the margins it stores (the closed-form plants lack the
/// drive-train mode and the sampled blocks), and a failed trial that says
/// why when the loop is unstable there.
fn margins_on_the_drive(
    spec: &StudySpec,
    p: &Params,
    drive: &FeedDrive,
) -> Result<crate::tuning::Margins, String> {
    use crate::drive::frf::OperatingPoint;
    let model = drive.model().map_err(|e| format!("accuracy grade: {e}"))?;
    let op = OperatingPoint::at_feed(
        &model,
        operating_feed_mm_s(spec, p) * 1e-3,
        spec.scenario.friction_n,
    );
    let (kp, ki) = (drive.gains.speed_kp, drive.gains.speed_ki);
    let m = crate::tuning::analyse_on_drive(&model, &op, spec.scenario.control_model(), kp, ki)
        .map_err(|e| e.to_string())?;
    if m.stable {
        return Ok(m);
    }
    let why = if m.phase_margin_deg <= 0.0 {
        format!(
            "phase margin {:.1} deg at its {:.1} Hz crossover",
            m.phase_margin_deg,
            m.crossover_rad_s / std::f64::consts::TAU
        )
    } else if !m.crossover_rad_s.is_finite() {
        "its loop gain stays above 1 up to the speed loop's Nyquist frequency".to_string()
    } else {
        format!(
            "its Nyquist plot encircles -1 (M_s {:.2} at {:.1} Hz)",
            m.ms,
            m.ms_frequency_rad_s / std::f64::consts::TAU
        )
    };
    Err(format!(
        "the speed PI (kp {kp:.4e} A/(rad/s), ki {ki:.4e} A/rad) leaves the sampled drive's speed loop unstable: {why}{}",
        match &spec.controller {
            ControllerSpace::Tune { .. } =>
                " (the tuner's closed-form plant has no drive-train mode; tune on plant \"drive\")",
            ControllerSpace::Gains(_) => "",
        }
    ))
}

/// The delay the sampled loops add to a closed-form tuning plant (0 under
/// continuous control, and for the drive's own loop, which has them).
fn control_delay_s(spec: &StudySpec, drive: &FeedDrive) -> f64 {
    match spec.scenario.control_model() {
        crate::drive::servo::Control::Continuous => 0.0,
        crate::drive::servo::Control::Sampled => drive.servo.speed_loop_delay_s(),
    }
}

/// Set the trial's controller: its gains, or the tuner's. Returns the
/// speed loop's margins when they are known here: the tuner's on the
/// drive's own loop, those of the drive under sampled control (where a
/// loop it cannot keep stable fails the trial), or the tuner's on the
/// rigid plant at the tuning delay with b = 1 (the margins a continuous
/// trial reports).
pub(crate) fn apply_controller(
    spec: &StudySpec,
    p: &Params,
    drive: &mut FeedDrive,
    budget: &Budget,
) -> Result<Option<crate::tuning::Margins>, String> {
    use crate::drive::servo::Control;
    apply_servo(spec, p, drive)?;
    let control = spec.scenario.control_model();
    let get = |name: &str| param(p, name);
    match &spec.controller {
        ControllerSpace::Gains(_) => {
            drive.gains.speed_kp = get("speed_kp")?;
            drive.gains.speed_ki = get("speed_ki")?;
            drive.gains.current_kp = get("current_kp")?;
            drive.gains.current_ki = get("current_ki")?;
            match control {
                Control::Sampled => margins_on_the_drive(spec, p, drive).map(Some),
                Control::Continuous => Ok(None),
            }
        }
        ControllerSpace::Tune { tune: t, .. } => {
            let mut target = t.target().map_err(|e| format!("tuning target: {e}"))?;
            let on_drive = target.plant == PlantModel::Drive;
            let tuned = if on_drive {
                use crate::drive::frf::OperatingPoint;
                let model = drive.model().map_err(|e| format!("accuracy grade: {e}"))?;
                let op = OperatingPoint::at_feed(
                    &model,
                    operating_feed_mm_s(spec, p) * 1e-3,
                    spec.scenario.friction_n,
                );
                crate::tuning::tune_drive_within(&model, &op, control, &target, budget)
            } else {
                target.delay_s += control_delay_s(spec, drive);
                tune_within(drive, &target, budget)
            }
            .map_err(|e| format!("tuning failed: {e}"))?;
            drive.gains.speed_kp = tuned.kp;
            drive.gains.speed_ki = tuned.ki;
            drive.gains.current_kp = tuned.current_kp;
            drive.gains.current_ki = tuned.current_ki;
            if on_drive {
                return Ok(Some(tuned.margins));
            }
            match control {
                Control::Sampled => margins_on_the_drive(spec, p, drive).map(Some),
                Control::Continuous => Ok((target.plant == PlantModel::Rigid
                    && target.setpoint_weight == 1.0)
                    .then_some(tuned.margins)),
            }
        }
    }
}

fn evaluate_inner(
    spec: &StudySpec,
    p: &Params,
    budget: &Budget,
    phases: &mut Phases,
) -> Result<(Metrics, Artifacts), String> {
    let mut since = std::time::Instant::now();
    let mut drive = trial_drive(spec, p)?;
    phases.lap("gear design", &mut since);
    let mut metrics = Metrics::new();
    // The tuner's own margins when they are those of the plant below (the
    // rigid plant at the tuning delay, b = 1): the scan is not run twice.
    let tuned_margins = apply_controller(spec, p, &mut drive, budget)?;
    phases.lap("tuning", &mut since);
    let margins = tuned_margins.unwrap_or_else(|| {
        analyse(
            &SpeedPlant::from_drive(
                &drive,
                PlantModel::Rigid,
                match &spec.controller {
                    ControllerSpace::Tune { tune, .. } => tune.delay_us * 1e-6,
                    _ => 0.0,
                } + control_delay_s(spec, &drive),
            ),
            drive.gains.speed_kp,
            drive.gains.speed_ki,
            1.0,
        )
    });
    phases.lap("margins", &mut since);
    // The tuner's model built this gear's stiffness curve on this thread:
    // this build takes it (`FeedDrive::model`).
    let mut model = drive.model().map_err(|e| format!("accuracy grade: {e}"))?;
    phases.lap("model (stiffness curve, meshing error)", &mut since);
    // A swept feed is the trial's parameter; a fixed one the scenario's
    // (trials stored before feeds could vary have none).
    let feed_mm_s = p
        .get("feed_mm_s")
        .copied()
        .or(spec.scenario.fixed_feed_mm_s())
        .ok_or("missing parameter feed_mm_s")?;
    let tuned_kv = tune_position(spec, &mut model, feed_mm_s)?;
    drive.position = model.drive.position;
    let scenario = spec
        .scenario
        .to_coupled(&drive, feed_mm_s)
        .map_err(|e| format!("scenario.{e}"))?;
    let run = simulate_coupled_within(&model, &scenario, budget).map_err(|e| e.to_string())?;
    phases.lap(
        "simulation (propagators, integration, recording)",
        &mut since,
    );
    let scores = score_trial(&model, &scenario, &run);
    phases.lap("scores (window, order fits, spectra)", &mut since);
    let rec = &run.record;
    // Start-up: overshoot and settling of the motor speed from rest to the command.
    let target_rpm = scenario.motor_speed_rad_s * RPM_PER_RAD_S;
    let start = step_response(
        &rec.time_s,
        &rec.motor_speed_rpm,
        0.0,
        scenario.window_start_s,
        target_rpm,
        0.02,
    );
    let tol = crate::gear::accuracy::design_tolerances(&drive.gear, drive.grade)
        .map_err(|e| e.to_string())?;
    metrics.insert("te_rms_um".into(), scores.te_rms_um);
    metrics.insert("te_pp_um".into(), scores.te_pp_um);
    metrics.insert("te_mean_um".into(), scores.te_mean_um);
    metrics.insert(
        "window_revolutions".into(),
        scores.window_revolutions as f64,
    );
    // A line is a metric only when its order is resolved: an unresolved
    // order has no number, and a study that needs one is refused up front.
    let lines = [
        ("shaft_line_um", &scores.te_orders, OrderLabel::Shaft),
        ("mesh_line_um", &scores.te_orders, OrderLabel::Mesh),
        (
            "motor_line_m_s2",
            &scores.accel_orders,
            OrderLabel::Motor6fe,
        ),
    ];
    for (name, orders, label) in lines {
        if let Some(a) = line(orders, label) {
            metrics.insert(name.into(), a);
        }
    }
    metrics.insert("overshoot_pct".into(), start.overshoot_pct);
    metrics.insert("settling_ms".into(), start.settling_ms);
    metrics.insert("pem_mean_n_per_m".into(), model.curve.mean_n_per_m);
    metrics.insert("fp_um".into(), tol.fp_um);
    metrics.insert("fi_prime_um".into(), tol.fi_prime_um);
    metrics.insert("speed_kp".into(), drive.gains.speed_kp);
    metrics.insert("speed_ki".into(), drive.gains.speed_ki);
    metrics.insert("ms".into(), margins.ms);
    metrics.insert("phase_margin_deg".into(), margins.phase_margin_deg);
    if let Some(cost) = spec.grade_costs.get(&drive.grade.to_string()) {
        metrics.insert("cost".into(), *cost);
    }
    if scenario.closes_position_loop() || tuned_kv {
        metrics.insert("kv_per_s".into(), drive.position.kv_per_s);
    }
    if wants_frf(spec) {
        frf_metrics(&model, &scenario, feed_mm_s, &mut metrics);
    }
    if metrics.values().any(|v| !v.is_finite()) {
        let bad: Vec<&String> = metrics
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(k, _)| k)
            .collect();
        return Err(format!("non-finite metrics: {bad:?}"));
    }
    phases.lap("metrics (start-up, tolerances)", &mut since);
    let artifacts = artifacts_of(rec, &scores);
    phases.lap("artifacts (trace, spectrum, decimation)", &mut since);
    Ok((metrics, artifacts))
}

fn artifacts_of(rec: &crate::drive::Record, scores: &crate::drive::CoupledScores) -> Artifacts {
    let n = rec.time_s.len();
    let stride = n.div_ceil(500).max(1);
    let te_trace = (0..n)
        .step_by(stride)
        .map(|k| (rec.time_s[k], rec.transmission_error_um[k]))
        .collect();
    // The spectrum of the scores' own window (whole revolutions), over its
    // last 7-smooth number of samples (at most 1.6 % fewer near 40 000):
    // a mixed-radix FFT planned once per thread for the few lengths a
    // study's windows fall on, not Bluestein's for every design's length.
    let first = rec
        .time_s
        .partition_point(|t| *t < scores.window_start_s - 0.5 / rec.rate_hz());
    let samples = (scores.window_s * rec.rate_hz()).round() as usize;
    let window = &rec.transmission_error_um[first..(first + samples).min(rec.time_s.len())];
    let spectrum = Spectrum::of_smooth_tail(window, rec.rate_hz());
    let bins: Vec<(f64, f64)> = spectrum
        .amplitudes
        .iter()
        .enumerate()
        .map(|(k, a)| (spectrum.frequency_hz(k), *a))
        .take_while(|(f, _)| *f <= 200.0)
        .collect();
    let te_spectrum = decimate_log(&bins, 500);
    Artifacts {
        te_peaks: scores.te_peaks.clone(),
        accel_peaks: scores.accel_peaks.clone(),
        te_trace,
        te_spectrum,
        orders: Some(TrialOrders {
            te: scores.te_orders.clone(),
            accel: scores.accel_orders.clone(),
            speed: scores.speed_orders.clone(),
        }),
    }
}

/// At most about `points` of a spectrum, for plots on a log frequency
/// axis: bins in groups of equal width in log frequency (every bin its own
/// group at the low end, where the shaft and mesh lines are), each group
/// kept as its largest bin so that lines survive.
fn decimate_log(bins: &[(f64, f64)], points: usize) -> Vec<(f64, f64)> {
    let positive: Vec<&(f64, f64)> = bins.iter().filter(|(f, _)| *f > 0.0).collect();
    let (Some(first), Some(last)) = (positive.first(), positive.last()) else {
        return Vec::new();
    };
    let ratio = (last.0 / first.0).max(1.0).powf(1.0 / points as f64);
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points + 1);
    let mut group_end = first.0 * ratio;
    for &&(f, a) in &positive {
        match out.last_mut() {
            Some(last) if f < group_end => {
                if a > last.1 {
                    *last = (f, a);
                }
            }
            _ => {
                out.push((f, a));
                while group_end <= f {
                    group_end *= ratio;
                }
            }
        }
    }
    out
}

/// Evaluate trials in parallel on `pool`; the output keeps the input order.
pub fn evaluate_all(
    pool: &rayon::ThreadPool,
    spec: &StudySpec,
    trials: &[(i64, Params)],
) -> Vec<(i64, Outcome)> {
    pool.install(|| {
        trials
            .par_iter()
            .map(|(number, params)| (*number, evaluate(spec, params)))
            .collect()
    })
}
