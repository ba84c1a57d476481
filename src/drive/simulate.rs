//! Scenarios, the time loop, recorded outputs and their scores
//! (MODEL.md sections 7-9).
//!
//! * [`super::motor_step`]: the motor alone (J = J_m), 500 r/min with
//!   0.2 N m, a speed step to 750.73 r/min at 0.4 s, a load step to 0.64 N m
//!   at 0.6 s. Seven states, RK4 at 5 us.
//! * [`CoupledScenario`]: the whole drive from rest at a motor speed command
//!   (750.73 r/min, 50.05 mm/s), friction 313.6 N, 10 s; ETD2 at 100 us by
//!   default, or RK4 as a reference.
//!
//! Deterministic: one thread per run, a fixed step, no data-dependent
//! branching on timing; the same inputs give bit-identical outputs.

use super::held::Etd2Held;
use super::integrate::{rk4, rk4_held, Etd2, Etd2Plant, EtdAb2};
use super::model::{ix, Inputs, Profile, SpeedProfile, State, Turns};
use super::motion::{following_scores, FollowingScores, Motion, MotionSpec};
use super::params::DriveModel;
use super::servo::{Command, Control, Digital, Measured, Plant};
use crate::budget::Budget;
use crate::motor::{DeadTime, RPM_PER_RAD_S};
use serde::{Deserialize, Serialize};

/// How to integrate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Method {
    Etd2 { step_s: f64 },
    EtdAb2 { step_s: f64 },
    Rk4 { step_s: f64 },
}

impl Default for Method {
    fn default() -> Self {
        Method::Etd2 { step_s: 100e-6 }
    }
}

impl Method {
    pub fn step_s(&self) -> f64 {
        match *self {
            Method::Etd2 { step_s } | Method::EtdAb2 { step_s } | Method::Rk4 { step_s } => step_s,
        }
    }
}

/// How the plant is stepped under sampled control: ETD2 at one
/// current-loop period either way, with the controller's held voltage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlantStep {
    /// In forcing form ([`Etd2Held`]): one 10 x 16 and one 10 x 6 product
    /// a step, the sines turned from an anchor ([`crate::numeric::Turning`]). The default.
    #[default]
    Forcing,
    /// With three dense 10 x 10 products and every sine afresh
    /// ([`Etd2Plant`]): how work stored before `forcing` ran, and reruns.
    Dense,
}

impl PlantStep {
    pub const NAMES: [&'static str; 2] = ["forcing", "dense"];

    pub fn as_str(self) -> &'static str {
        match self {
            PlantStep::Forcing => "forcing",
            PlantStep::Dense => "dense",
        }
    }
}

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("simulation diverged at t = {time_s:.6} s: {reason}")]
    Diverged { time_s: f64, reason: String },
    #[error("invalid scenario: {0}")]
    Invalid(String),
    #[error("simulation {0}")]
    OutOfBudget(#[from] crate::budget::OutOfBudget),
}

/// Recorded time series, one value per recording instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    pub time_s: Vec<f64>,
    pub motor_speed_rpm: Vec<f64>,
    pub i_d_a: Vec<f64>,
    pub i_q_a: Vec<f64>,
    pub load_position_mm: Vec<f64>,
    pub transmission_error_um: Vec<f64>,
    pub load_accel_m_s2: Vec<f64>,
}

impl Record {
    fn with_capacity(n: usize) -> Self {
        let mut record = Record::default();
        for col in [
            &mut record.time_s,
            &mut record.motor_speed_rpm,
            &mut record.i_d_a,
            &mut record.i_q_a,
            &mut record.load_position_mm,
            &mut record.transmission_error_um,
            &mut record.load_accel_m_s2,
        ] {
            col.reserve(n);
        }
        record
    }

    /// Record the state at t.
    #[inline]
    fn push(&mut self, model: &DriveModel, inputs: &Inputs, x: &State, t: f64) {
        let (te, position, accel) = model.observe_load(x, t, inputs);
        self.time_s.push(t);
        self.motor_speed_rpm.push(x[ix::OMEGA_M] * RPM_PER_RAD_S);
        self.i_d_a.push(x[ix::I_D]);
        self.i_q_a.push(x[ix::I_Q]);
        self.load_position_mm.push(position * 1e3);
        self.transmission_error_um.push(te * 1e6);
        self.load_accel_m_s2.push(accel);
    }

    /// Header and rows of the CSV export.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("time_s,motor_speed_rpm,i_d_a,i_q_a,load_position_mm,transmission_error_um,load_accel_m_s2\n");
        for k in 0..self.time_s.len() {
            s.push_str(&format!(
                "{:.7},{:.6},{:.6},{:.6},{:.9},{:.6},{:.6}\n",
                self.time_s[k],
                self.motor_speed_rpm[k],
                self.i_d_a[k],
                self.i_q_a[k],
                self.load_position_mm[k],
                self.transmission_error_um[k],
                self.load_accel_m_s2[k]
            ));
        }
        s
    }

    /// Recording rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        if self.time_s.len() < 2 {
            return 0.0;
        }
        (self.time_s.len() - 1) as f64 / (self.time_s[self.time_s.len() - 1] - self.time_s[0])
    }

    pub(crate) fn window(&self, column: &[f64], from_s: f64) -> Vec<f64> {
        self.time_s
            .iter()
            .zip(column)
            .filter(|(t, _)| **t >= from_s)
            .map(|(_, v)| *v)
            .collect()
    }
}

/// The whole drive from rest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoupledScenario {
    /// Motor speed command from t = 0, rad/s.
    pub motor_speed_rad_s: f64,
    /// Later speed commands: (time s, rad/s).
    pub speed_steps: Vec<(f64, f64)>,
    /// Extra load force on the carriage: (time s, N).
    pub load_steps: Vec<(f64, f64)>,
    pub friction_n: f64,
    pub duration_s: f64,
    pub mesh_error: bool,
    pub dead_time_v: Option<f64>,
    pub record_hz: f64,
    /// Start of the analysis window (after the start transient), s.
    pub window_start_s: f64,
    pub method: Method,
    /// The controller model: the paper's continuous one, or the sampled
    /// loops of the drive's [`super::servo::ServoLoops`] (which then set
    /// the step: one current-loop period).
    pub control: Control,
    /// A commanded motion on the motor side (rad) with the position loop
    /// closed, in place of the speed command.
    pub motion: Option<Motion>,
    /// Close the position loop on the speed command's own position
    /// (implied by a motion).
    pub position_loop: bool,
    /// Under sampled control, how the plant is stepped (with
    /// `Method::Rk4`, RK4 steps of at most its step inside each period
    /// instead: the reference).
    pub plant_step: PlantStep,
}

impl CoupledScenario {
    /// MODEL.md section 7: 750.73 r/min, 313.6 N, 10 s, from rest.
    pub fn paper() -> Self {
        Self {
            motor_speed_rad_s: 750.73 / RPM_PER_RAD_S,
            speed_steps: Vec::new(),
            load_steps: Vec::new(),
            friction_n: 313.6,
            duration_s: 10.0,
            mesh_error: true,
            dead_time_v: None,
            record_hz: 5000.0,
            window_start_s: 1.0,
            method: Method::default(),
            control: Control::Continuous,
            motion: None,
            position_loop: false,
            plant_step: PlantStep::Forcing,
        }
    }

    /// Whether the position loop is closed.
    pub fn closes_position_loop(&self) -> bool {
        self.position_loop || self.motion.is_some()
    }

    /// The step the run takes, s: the method's, or under sampled control
    /// one current-loop period of the drive.
    pub fn step_s(&self, model: &DriveModel) -> f64 {
        match self.control {
            Control::Continuous => self.method.step_s(),
            Control::Sampled => 1.0 / model.drive.servo.current_loop_hz,
        }
    }

    fn validate(&self) -> Result<(), SimError> {
        let bad = |what: &str| Err(SimError::Invalid(what.to_string()));
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return bad("duration_s must be in (0, 3600]");
        }
        let h = self.method.step_s();
        if !(h.is_finite() && h > 0.0 && h <= 1e-3) {
            return bad("the step must be in (0, 1 ms]");
        }
        if self.control == Control::Sampled && matches!(self.method, Method::EtdAb2 { .. }) {
            return bad(
                "under sampled control the plant is stepped by ETD2, or RK4 as the reference",
            );
        }
        if !(self.record_hz.is_finite() && self.record_hz > 0.0) {
            return bad("record_hz must be positive");
        }
        if !self.motor_speed_rad_s.is_finite()
            || self.motor_speed_rad_s.abs() > MOTOR_SPEED_MAX_RAD_S
        {
            return bad("the motor speed command must be within +-1000 rad/s (9549 r/min)");
        }
        if !(self.friction_n.is_finite() && self.friction_n >= 0.0) {
            return bad("friction_n must be non-negative");
        }
        if self.window_start_s >= self.duration_s {
            return bad("the analysis window starts after the run ends");
        }
        Ok(())
    }

    pub(crate) fn inputs(&self, model: &DriveModel) -> Inputs {
        let speed = match &self.motion {
            Some(m) => Profile::Motion(m.clone()),
            None => {
                let mut steps = vec![(0.0, self.motor_speed_rad_s)];
                steps.extend(self.speed_steps.iter().copied());
                SpeedProfile::new(steps).into()
            }
        };
        Inputs {
            speed,
            friction_n: self.friction_n,
            load_steps: self.load_steps.clone(),
            mesh_error: self.mesh_error,
            dead_time: self.dead_time_v.map(DeadTime::new),
            position: (self.control == Control::Continuous && self.closes_position_loop())
                .then_some(model.drive.position),
        }
    }
}

impl CoupledScenario {
    /// Past this motor speed a run has diverged: ten times the command
    /// (its peak for a motion), and at least 100 rad/s.
    fn speed_limit_rad_s(&self) -> f64 {
        let command = match &self.motion {
            Some(m) => m.peak_speed(),
            None => self.motor_speed_rad_s.abs(),
        };
        10.0 * command.max(10.0)
    }
}

/// The fastest motor speed command the model takes (9549 r/min, beyond any
/// servo motor of this class).
pub const MOTOR_SPEED_MAX_RAD_S: f64 = 1000.0;

/// A finished coupled run.
#[derive(Debug, Clone)]
pub struct CoupledRun {
    pub record: Record,
    pub steps: usize,
    pub final_state: State,
    pub step_s: f64,
}

/// Run the coupled drive. A diverging run returns an error with the time
/// and the reason, never a panic.
pub fn simulate_coupled(
    model: &DriveModel,
    scenario: &CoupledScenario,
) -> Result<CoupledRun, SimError> {
    simulate_coupled_within(model, scenario, &Budget::unlimited())
}

/// Steps between two looks at the budget (about a millisecond of work).
const BUDGET_EVERY_STEPS: usize = 4096;

/// [`simulate_coupled`] that stops when `budget` runs out.
pub fn simulate_coupled_within(
    model: &DriveModel,
    scenario: &CoupledScenario,
    budget: &Budget,
) -> Result<CoupledRun, SimError> {
    scenario.validate()?;
    #[cfg(target_arch = "x86_64")]
    if wide_loops() {
        // SAFETY: the processor has AVX2 (detected at run time).
        return unsafe { coupled_avx2(model, scenario, budget) };
    }
    coupled(model, scenario, budget)
}

thread_local! {
    /// Set while [`without_wide_loops`] runs.
    static WIDE_OFF: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether the coupled run's time loop runs compiled for AVX2: where the
/// processor has it, unless this thread turned it off
/// ([`without_wide_loops`]).
#[cfg(target_arch = "x86_64")]
fn wide_loops() -> bool {
    !WIDE_OFF.with(|off| off.get()) && crate::numeric::has_avx2()
}

/// Run `f` with this thread's coupled runs stepped by the time loop
/// compiled for the x86-64 baseline (SSE2): the benches' baseline and the
/// test's reference.
#[doc(hidden)]
pub fn without_wide_loops<R>(f: impl FnOnce() -> R) -> R {
    crate::switch::with(&WIDE_OFF, true, f)
}

/// [`coupled`] compiled for AVX2: the time loop, the plant steps and the
/// controller inlined into it use 256-bit registers where the compiler
/// vectorises (the propagator products). The same numbers to the bit as
/// the baseline build ([`crate::numeric::has_avx2`]; tests/simulate.rs). Measured on the 2-core AMD EPYC
/// (`cargo bench --bench trial`, both in one run, two runs): the sampled
/// grid trial's simulation 30.95 / 31.93 ms at the baseline, 21.32 / 21.82
/// ms here; the continuous paper run (`cargo bench --bench simulate`, one
/// run, its products inlined since, `integrate::mat_vec`) 34.1 ms at the
/// baseline, 27.2 here.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn coupled_avx2(
    model: &DriveModel,
    scenario: &CoupledScenario,
    budget: &Budget,
) -> Result<CoupledRun, SimError> {
    coupled(model, scenario, budget)
}

/// The run of a valid scenario, sampled or continuous (inlined into both
/// builds of [`simulate_coupled_within`]).
#[inline(always)]
fn coupled(
    model: &DriveModel,
    scenario: &CoupledScenario,
    budget: &Budget,
) -> Result<CoupledRun, SimError> {
    if scenario.control == Control::Sampled {
        return simulate_sampled(model, scenario, budget);
    }
    let inputs = scenario.inputs(model);
    let h = scenario.method.step_s();
    enum Stepper {
        Etd2(Box<Etd2>, Turns),
        EtdAb2(Box<EtdAb2>),
        Rk4,
    }
    let mut stepper = match scenario.method {
        Method::Etd2 { step_s } => {
            Stepper::Etd2(Box::new(Etd2::new(model, step_s)), Turns::default())
        }
        Method::EtdAb2 { step_s } => Stepper::EtdAb2(Box::new(EtdAb2::new(model, step_s))),
        Method::Rk4 { .. } => Stepper::Rk4,
    };
    // The step inlined, so that the AVX2 build compiles it for AVX2.
    run_steps(
        model,
        scenario,
        &inputs,
        h,
        budget,
        #[inline(always)]
        |_, t, x| {
            *x = match &mut stepper {
                Stepper::Etd2(e, turns) => e.step_turned(model, x, t, &inputs, turns),
                Stepper::EtdAb2(e) => e.step(model, x, t, &inputs),
                Stepper::Rk4 => rk4(model, x, t, h, &inputs),
            }
        },
    )
}

/// The time loop every coupled run shares: from rest, `h` at a time for
/// the scenario's duration (t from the step count, not by accumulation: no
/// drift over 1e5 steps), the budget looked at every
/// [`BUDGET_EVERY_STEPS`], the state checked and recorded at the
/// recording rate and at the end. `step(n, t, x)` takes x from t to t + h
/// in place.
#[inline(always)]
fn run_steps(
    model: &DriveModel,
    scenario: &CoupledScenario,
    inputs: &Inputs,
    h: f64,
    budget: &Budget,
    mut step: impl FnMut(usize, f64, &mut State),
) -> Result<CoupledRun, SimError> {
    let steps = (scenario.duration_s / h).round() as usize;
    let every = ((1.0 / scenario.record_hz) / h).round().max(1.0) as usize;
    let mut record = Record::with_capacity(steps / every + 1);
    let mut x = State::zeros();
    record.push(model, inputs, &x, 0.0);
    let limit_speed = scenario.speed_limit_rad_s();
    // Steps to the next record, counted down: (n + 1) % every == 0 was an
    // integer division a step (2.5 % of a sampled trial's time in the
    // profile).
    let mut record_in = every;
    for n in 0..steps {
        if n % BUDGET_EVERY_STEPS == 0 {
            budget.check()?;
        }
        step(n, n as f64 * h, &mut x);
        let t1 = (n + 1) as f64 * h;
        record_in -= 1;
        let due = record_in == 0;
        if due {
            record_in = every;
        }
        if due || n + 1 == steps {
            check_state(&x, t1, limit_speed)?;
            record.push(model, inputs, &x, t1);
        }
    }
    Ok(CoupledRun {
        record,
        steps,
        final_state: x,
        step_s: h,
    })
}

/// A diverging state: not finite, the motor past ten times its command, or
/// a deflection past a millimetre.
fn check_state(x: &State, t: f64, limit_speed: f64) -> Result<(), SimError> {
    let diverged = |reason: String| Err(SimError::Diverged { time_s: t, reason });
    if !x.iter().all(|v| v.is_finite()) {
        return diverged("the state is no longer finite".into());
    }
    if x[ix::OMEGA_M].abs() > limit_speed {
        return diverged(format!(
            "motor speed {:.0} rad/s is 10 times the command",
            x[ix::OMEGA_M]
        ));
    }
    if x[ix::MESH].abs() > 1e-3 || x[ix::SUPPORT].abs() > 1e-3 {
        return diverged("a deflection exceeds 1 mm".into());
    }
    Ok(())
}

/// The run under the drive's sampled loops: one ETD2 step per current-loop
/// period with the held voltage as the plant's input (its linear part has
/// no controller), the controller sampling the state at each step's start.
#[inline(always)]
fn simulate_sampled(
    model: &DriveModel,
    scenario: &CoupledScenario,
    budget: &Budget,
) -> Result<CoupledRun, SimError> {
    let drive = &model.drive;
    let loops = drive.servo;
    loops
        .validate()
        .map_err(|(field, e)| SimError::Invalid(format!("{field}: {e}")))?;
    let position = scenario.closes_position_loop().then_some(drive.position);
    if let Some(p) = &position {
        p.validate()
            .map_err(|(field, e)| SimError::Invalid(format!("{field}: {e}")))?;
    }
    let mut digital = Digital::new(
        loops,
        position,
        Plant {
            speed: model.control.speed,
            current: model.control.current_q,
            rad_per_m: drive.mechanics.ratio / model.pitch_radius_m,
            accel_current_a_s2: model.accel_current_a_s2(),
        },
    )
    .map_err(SimError::Invalid)?;
    let inputs = scenario.inputs(model);
    let h = digital.period_s();
    enum Stepper {
        Forcing(Box<Etd2Held>),
        Dense(Box<Etd2Plant>),
        Rk4 { substeps: usize },
    }
    let mut stepper = match (scenario.method, scenario.plant_step) {
        (Method::Rk4 { step_s }, _) => Stepper::Rk4 {
            substeps: (h / step_s - 1e-9).ceil().max(1.0) as usize,
        },
        (_, PlantStep::Forcing) => Stepper::Forcing(Box::new(Etd2Held::new(model, h))),
        (_, PlantStep::Dense) => Stepper::Dense(Box::new(Etd2Plant::new(model, h))),
    };
    let r_over_i = model.pitch_radius_m * model.k.inv_ratio;
    // The step inlined, so that the AVX2 build compiles it for AVX2.
    run_steps(
        model,
        scenario,
        &inputs,
        h,
        budget,
        #[inline(always)]
        |n, t, x| {
            let (omega_ref, theta_ref, alpha_ref) = inputs.speed.at3(t);
            let theta_m = theta_ref - x[ix::LAG];
            let te = r_over_i * (x[ix::LAG] + x[ix::TWIST]) + x[ix::MESH] + x[ix::SUPPORT];
            let u = digital.sample(
                n,
                &Measured {
                    motor_angle_rad: theta_m,
                    carriage_m: r_over_i * theta_ref - te,
                    current: crate::motor::transforms::Dq {
                        d: x[ix::I_D],
                        q: x[ix::I_Q],
                    },
                },
                &Command {
                    speed_rad_s: omega_ref,
                    angle_rad: theta_ref,
                    accel_rad_s2: alpha_ref,
                },
            );
            match &mut stepper {
                Stepper::Forcing(e) => {
                    e.step_in_place(model, x, t, &inputs, u, (omega_ref, theta_ref))
                }
                Stepper::Dense(e) => *x = e.step(model, x, t, &inputs, u),
                Stepper::Rk4 { substeps } => *x = rk4_held(model, x, t, h, *substeps, &inputs, u),
            }
        },
    )
}

/// A position-loop run: the motion of `spec` on this drive with the
/// position loop closed as the drive's [`super::servo::PositionLoop`]
/// says, under `control`, with its following-error scores.
pub fn simulate_motion(
    model: &DriveModel,
    spec: &MotionSpec,
    base: &CoupledScenario,
    budget: &Budget,
) -> Result<MotionRun, SimError> {
    spec.validate()
        .map_err(|(field, e)| SimError::Invalid(format!("{field}: {e}")))?;
    let carriage = spec.carriage();
    let rad_per_m = model.drive.mechanics.ratio / model.pitch_radius_m;
    let motion = carriage.scaled(rad_per_m);
    if motion.peak_speed() > MOTOR_SPEED_MAX_RAD_S {
        return Err(SimError::Invalid(format!(
            "feed_mm_s: {} mm/s needs more than the model's {} r/min of the motor",
            crate::range::num(spec.feed_mm_s),
            crate::range::num(MOTOR_SPEED_MAX_RAD_S * RPM_PER_RAD_S)
        )));
    }
    let scenario = CoupledScenario {
        motor_speed_rad_s: 0.0,
        speed_steps: Vec::new(),
        duration_s: spec.duration_s(),
        window_start_s: 0.0,
        motion: Some(motion),
        ..base.clone()
    };
    let run = simulate_coupled_within(model, &scenario, budget)?;
    let scores = following_scores(
        &run.record.time_s,
        &run.record.transmission_error_um,
        &carriage,
    );
    Ok(MotionRun {
        run,
        scores,
        motion: carriage,
        scenario,
    })
}

/// A finished position-loop run.
#[derive(Debug, Clone)]
pub struct MotionRun {
    pub run: CoupledRun,
    pub scores: FollowingScores,
    /// The commanded motion on the carriage (m).
    pub motion: Motion,
    pub scenario: CoupledScenario,
}
