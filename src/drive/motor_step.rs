//! The motor-alone step test (MODEL.md section 7): 500 r/min with 0.2 N m,
//! a speed step to 750.73 r/min at 0.4 s, a load step to 0.64 N m at
//! 0.6 s. Seven states, RK4 at 5 us under the paper's continuous cascade,
//! or the motor under the digital one.

use super::servo::{Command, Control, Digital, Measured, Plant, ServoLoops};
use super::simulate::{Record, SimError};
use crate::analysis::{step_response, Characteristic, Peak, Spectrum};
use crate::motor::{DeadTime, MotorAlone, MotorState, RPM_PER_RAD_S};
use serde::Serialize;
use std::f64::consts::TAU;

/// The motor-alone step test.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotorStepScenario {
    pub initial_rpm: f64,
    pub final_rpm: f64,
    pub step_time_s: f64,
    pub initial_load_n_m: f64,
    pub final_load_n_m: f64,
    pub load_step_time_s: f64,
    pub duration_s: f64,
    pub dead_time_v: Option<f64>,
    pub step_s: f64,
    pub record_hz: f64,
    /// The speed spectrum is taken from here to the end (steady state).
    pub spectrum_start_s: f64,
}

impl MotorStepScenario {
    pub fn paper() -> Self {
        Self {
            initial_rpm: 500.0,
            final_rpm: 750.73,
            step_time_s: 0.4,
            initial_load_n_m: 0.2,
            final_load_n_m: 0.64,
            load_step_time_s: 0.6,
            duration_s: 0.8,
            dead_time_v: None,
            step_s: 5e-6,
            record_hz: 10_000.0,
            spectrum_start_s: 0.65,
        }
    }
}

/// Results of the motor-alone step.
#[derive(Debug, Clone, Serialize)]
pub struct MotorStepResult {
    pub overshoot_pct: f64,
    pub settling_ms: f64,
    pub speed_peaks: Vec<Peak>,
    pub steps: usize,
    #[serde(skip)]
    pub record: Record,
}

pub fn simulate_motor_step(
    sys: &MotorAlone,
    s: &MotorStepScenario,
) -> Result<MotorStepResult, SimError> {
    simulate_motor_step_with(sys, s, Control::Continuous, &ServoLoops::default())
}

/// [`simulate_motor_step`] under a controller model: `Sampled` runs the
/// motor under the digital cascade of `loops` (speed and current loops at
/// their rates, one sample of computation delay, the quantised encoder and
/// its filtered differenced speed), RK4 within each current period at the
/// largest step <= the scenario's that divides it, recorded every whole
/// number of current periods nearest the scenario's record period (8 kHz
/// for the paper's 10 kHz: the spectrum reads the record's own rate).
pub fn simulate_motor_step_with(
    sys: &MotorAlone,
    s: &MotorStepScenario,
    control: Control,
    loops: &ServoLoops,
) -> Result<MotorStepResult, SimError> {
    if !(s.duration_s > s.spectrum_start_s
        && s.duration_s <= 60.0
        && s.step_s > 0.0
        && s.step_s <= 20e-6)
    {
        return Err(SimError::Invalid(
            "motor-step needs duration beyond the spectrum start (<= 60 s) and a step <= 20 us"
                .into(),
        ));
    }
    let mut sys = *sys;
    sys.dead_time = s.dead_time_v.map(DeadTime::new);
    let h = s.step_s;
    let steps = (s.duration_s / h).round() as usize;
    let every = ((1.0 / s.record_hz) / h).round().max(1.0) as usize;
    let mut x = MotorState::default();
    let mut rec = Record::default();
    let command_at = |t: f64| {
        let w = if t < s.step_time_s {
            s.initial_rpm
        } else {
            s.final_rpm
        } / RPM_PER_RAD_S;
        let load = if t < s.load_step_time_s {
            s.initial_load_n_m
        } else {
            s.final_load_n_m
        };
        (w, load)
    };
    if control == Control::Sampled {
        return motor_step_sampled(&sys, s, loops, command_at);
    }

    for n in 0..steps {
        let t = n as f64 * h;
        let (w, load) = command_at(t);
        x = sys.rk4_step(&x, h, w, load);
        if (n + 1) % every == 0 {
            if !x.speed_rad_s.is_finite() || !x.current.q.is_finite() {
                return Err(SimError::Diverged {
                    time_s: t + h,
                    reason: "the state is no longer finite".into(),
                });
            }
            push_motor(&mut rec, t + h, &x);
        }
    }
    Ok(motor_step_scores(&sys, s, rec, steps))
}

/// The sampled motor-step run (see [`simulate_motor_step_with`]).
fn motor_step_sampled(
    sys: &MotorAlone,
    s: &MotorStepScenario,
    loops: &ServoLoops,
    command_at: impl Fn(f64) -> (f64, f64),
) -> Result<MotorStepResult, SimError> {
    loops
        .validate()
        .map_err(|(field, e)| SimError::Invalid(format!("servo {field}: {e}")))?;
    let tc = 1.0 / loops.current_loop_hz;
    let sub = (tc / s.step_s).ceil().max(1.0) as usize;
    let h = tc / sub as f64;
    let periods = (s.duration_s / tc).round() as usize;
    let every = ((1.0 / s.record_hz) / tc).round().max(1.0) as usize;
    let mut digital = Digital::new(
        *loops,
        None,
        Plant {
            speed: sys.control.speed,
            current: sys.control.current_q,
            // No position loop and no feed-forward here.
            rad_per_m: 1.0,
            accel_current_a_s2: 0.0,
        },
    )
    .map_err(SimError::Invalid)?;
    let mut x = MotorState::default();
    let mut rec = Record::default();
    for n in 0..periods {
        let t = n as f64 * tc;
        let (w, load) = command_at(t);
        let measured = Measured {
            motor_angle_rad: x.angle_rad,
            carriage_m: 0.0,
            current: x.current,
        };
        let command = Command {
            speed_rad_s: w,
            angle_rad: 0.0,
            accel_rad_s2: 0.0,
        };
        let u = digital.sample(n, &measured, &command);
        for _ in 0..sub {
            x = sys.rk4_held_step(&x, h, u, load);
        }
        if (n + 1) % every == 0 {
            if !x.speed_rad_s.is_finite()
                || !x.current.q.is_finite()
                || x.speed_rad_s.abs() > 10.0 * w.abs().max(1.0)
            {
                return Err(SimError::Diverged {
                    time_s: t + tc,
                    reason: format!(
                        "motor speed {:.0} rad/s against a command of {:.0}",
                        x.speed_rad_s, w
                    ),
                });
            }
            push_motor(&mut rec, t + tc, &x);
        }
    }
    Ok(motor_step_scores(sys, s, rec, periods * sub))
}

/// One sample of the motor alone (it has no carriage: those columns are 0).
fn push_motor(rec: &mut Record, t: f64, x: &MotorState) {
    rec.time_s.push(t);
    rec.motor_speed_rpm.push(x.speed_rad_s * RPM_PER_RAD_S);
    rec.i_d_a.push(x.current.d);
    rec.i_q_a.push(x.current.q);
    rec.load_position_mm.push(0.0);
    rec.transmission_error_um.push(0.0);
    rec.load_accel_m_s2.push(0.0);
}

/// The motor-step run's step response and labelled speed spectrum.
fn motor_step_scores(
    sys: &MotorAlone,
    s: &MotorStepScenario,
    rec: Record,
    steps: usize,
) -> MotorStepResult {
    let step = step_response(
        &rec.time_s,
        &rec.motor_speed_rpm,
        s.step_time_s,
        s.load_step_time_s,
        s.final_rpm,
        0.02,
    );
    let spectrum = Spectrum::of(
        &rec.window(&rec.motor_speed_rpm, s.spectrum_start_s),
        rec.rate_hz(),
    );
    let omega = s.final_rpm / RPM_PER_RAD_S;
    let f_motor = 6.0 * sys.motor.pole_pairs as f64 * omega / TAU;
    let c = Characteristic {
        f_shaft_hz: 0.0,
        f_mesh_hz: 0.0,
        f_motor_hz: f_motor,
        resonances_hz: Vec::new(),
        resonance_bandwidths_hz: Vec::new(),
        f_segment_hz: None,
    };
    MotorStepResult {
        overshoot_pct: step.overshoot_pct,
        settling_ms: step.settling_ms,
        speed_peaks: c.labelled_peaks(&spectrum, 1e-3, 10),
        steps,
        record: rec,
    }
}
