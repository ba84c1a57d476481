//! What `feedopt simulate --json` prints and `POST /v1/simulations`
//! answers: the scores of a coupled run (transmission-error statistics, the
//! labelled lines of its spectra, the drive's characteristic frequencies),
//! or of the motor-alone step test. The keys are a stable interface.

use crate::analysis::{OrderLabel, OrderLine, PeakLabel};
use serde::Serialize;

/// A spectral line in `simulate --json`.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct LineUm {
    pub hz: f64,
    pub amplitude_um: f64,
    pub label: PeakLabel,
    pub order: u32,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct LineAccel {
    pub hz: f64,
    pub amplitude_m_s2: f64,
    pub label: PeakLabel,
    pub order: u32,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct LineRpm {
    pub hz: f64,
    pub amplitude_rpm: f64,
    pub label: PeakLabel,
    pub order: u32,
}

macro_rules! line_from_peak {
    ($line:ident, $amplitude:ident) => {
        impl From<&crate::analysis::Peak> for $line {
            fn from(p: &crate::analysis::Peak) -> Self {
                $line {
                    hz: p.hz,
                    $amplitude: p.amplitude,
                    label: p.label,
                    order: p.order,
                }
            }
        }
    };
}

/// An order of a signal, in the signal's unit: the amplitude and phase at
/// its exact frequency over the whole-revolution window, or `null` with
/// the reason when the window cannot resolve it.
macro_rules! order_line {
    ($name:ident, $amplitude:ident, $doc:literal) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
        pub struct $name {
            pub label: OrderLabel,
            pub k: u32,
            pub hz: f64,
            pub $amplitude: Option<f64>,
            pub phase_deg: Option<f64>,
            /// Periods of the order in the analysis window.
            pub periods: f64,
            pub resolved: bool,
            #[serde(skip_serializing_if = "Option::is_none")]
            pub reason: Option<String>,
        }

        impl From<&OrderLine> for $name {
            fn from(o: &OrderLine) -> Self {
                $name {
                    label: o.label,
                    k: o.k,
                    hz: o.hz,
                    $amplitude: o.amplitude,
                    phase_deg: o.phase_deg,
                    periods: o.periods,
                    resolved: o.resolved,
                    reason: o.reason.clone(),
                }
            }
        }
    };
}

order_line!(
    OrderUm,
    amplitude_um,
    "An order of the transmission error, um."
);
order_line!(
    OrderAccel,
    amplitude_m_s2,
    "An order of the load acceleration, m/s^2."
);
order_line!(
    OrderRpm,
    amplitude_rpm,
    "An order of the motor speed, r/min."
);

line_from_peak!(LineUm, amplitude_um);
line_from_peak!(LineAccel, amplitude_m_s2);
line_from_peak!(LineRpm, amplitude_rpm);

/// `feedopt simulate --scenario motor-step --json`; the first four keys are stable.
#[derive(Debug, Clone, Serialize)]
pub struct MotorStepReport {
    pub overshoot_pct: f64,
    pub settling_ms: f64,
    pub speed_peaks: Vec<LineRpm>,
    pub wall_ms: f64,
    pub steps: usize,
    pub dead_time_v: Option<f64>,
    pub final_rpm: f64,
    pub f_motor_hz: f64,
}

/// `feedopt simulate --scenario paper-coupled --json`; the first eleven keys are stable.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct CoupledReport {
    pub final_displacement_mm: f64,
    pub te_mean_um: f64,
    pub te_rms_um: f64,
    pub te_pp_um: f64,
    pub te_peaks: Vec<LineUm>,
    pub accel_peaks: Vec<LineAccel>,
    pub f_shaft_hz: f64,
    pub f_mesh_hz: f64,
    pub f_motor_hz: f64,
    pub wall_ms: f64,
    pub steps: usize,
    pub speed_peaks: Vec<LineRpm>,
    pub source: String,
    pub motor_rpm: f64,
    pub speed_mm_s: f64,
    pub duration_s: f64,
    pub grade: u32,
    pub mesh_error: bool,
    pub dead_time_v: Option<f64>,
    pub friction_n: f64,
    pub step_us: f64,
    /// Under sampled control, how the plant was stepped: `forcing` or
    /// `dense` (absent under continuous control).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_step: Option<crate::drive::PlantStep>,
    pub record_hz: f64,
    pub window_start_s: f64,
    pub spectrum_resolution_hz: f64,
    pub resonances_hz: Vec<f64>,
    pub pem_mean_n_per_m: f64,
    /// Whole pinion revolutions in the analysis window (0: the run holds
    /// less than one after the start-up, and its statistics depend on where
    /// the window falls).
    pub window_revolutions: u32,
    /// Length of the analysis window, s (from `window_start_s`).
    pub window_s: f64,
    pub te_orders: Vec<OrderUm>,
    pub accel_orders: Vec<OrderAccel>,
    pub speed_orders: Vec<OrderRpm>,
}

pub fn motor_step_report(
    result: &crate::drive::MotorStepResult,
    scenario: &crate::drive::MotorStepScenario,
    wall_ms: f64,
) -> MotorStepReport {
    let omega = scenario.final_rpm / crate::motor::RPM_PER_RAD_S;
    MotorStepReport {
        overshoot_pct: result.overshoot_pct,
        settling_ms: result.settling_ms,
        speed_peaks: result.speed_peaks.iter().map(LineRpm::from).collect(),
        wall_ms,
        steps: result.steps,
        dead_time_v: scenario.dead_time_v,
        final_rpm: scenario.final_rpm,
        f_motor_hz: 6.0 * 2.0 * omega / std::f64::consts::TAU,
    }
}

#[allow(clippy::too_many_arguments)]
pub fn coupled_report(
    source: &str,
    model: &crate::drive::DriveModel,
    scenario: &crate::drive::CoupledScenario,
    run: &crate::drive::CoupledRun,
    scores: &crate::drive::CoupledScores,
    wall_ms: f64,
) -> CoupledReport {
    let c = &scores.characteristic;
    CoupledReport {
        final_displacement_mm: scores.final_displacement_mm,
        te_mean_um: scores.te_mean_um,
        te_rms_um: scores.te_rms_um,
        te_pp_um: scores.te_pp_um,
        te_peaks: scores.te_peaks.iter().map(LineUm::from).collect(),
        accel_peaks: scores.accel_peaks.iter().map(LineAccel::from).collect(),
        speed_peaks: scores.speed_peaks.iter().map(LineRpm::from).collect(),
        f_shaft_hz: c.f_shaft_hz,
        f_mesh_hz: c.f_mesh_hz,
        f_motor_hz: c.f_motor_hz,
        wall_ms,
        steps: run.steps,
        source: source.to_string(),
        motor_rpm: scenario.motor_speed_rad_s * crate::motor::RPM_PER_RAD_S,
        speed_mm_s: model.drive.feed_m_s(scenario.motor_speed_rad_s) * 1e3,
        duration_s: scenario.duration_s,
        grade: model.drive.grade,
        mesh_error: scenario.mesh_error,
        dead_time_v: scenario.dead_time_v,
        friction_n: scenario.friction_n,
        step_us: run.step_s * 1e6,
        plant_step: (scenario.control == crate::drive::servo::Control::Sampled)
            .then_some(scenario.plant_step),
        record_hz: run.record.rate_hz(),
        window_start_s: scores.window_start_s,
        spectrum_resolution_hz: scores.spectrum_resolution_hz,
        resonances_hz: c.resonances_hz.clone(),
        pem_mean_n_per_m: model.curve.mean_n_per_m,
        window_revolutions: scores.window_revolutions,
        window_s: scores.window_s,
        te_orders: scores.te_orders.iter().map(OrderUm::from).collect(),
        accel_orders: scores.accel_orders.iter().map(OrderAccel::from).collect(),
        speed_orders: scores.speed_orders.iter().map(OrderRpm::from).collect(),
    }
}

/// Down-sampled time series of a run, ready to plot: one value per time.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Series {
    pub time_s: Vec<f64>,
    pub motor_speed_rpm: Vec<f64>,
    pub transmission_error_um: Vec<f64>,
    pub load_accel_m_s2: Vec<f64>,
}

impl Series {
    /// At most `points` samples of the record, evenly strided.
    pub fn of(record: &crate::drive::Record, points: usize) -> Series {
        let stride = record.time_s.len().div_ceil(points.max(1)).max(1);
        let pick = |col: &[f64]| col.iter().step_by(stride).copied().collect::<Vec<f64>>();
        Series {
            time_s: pick(&record.time_s),
            motor_speed_rpm: pick(&record.motor_speed_rpm),
            transmission_error_um: pick(&record.transmission_error_um),
            load_accel_m_s2: pick(&record.load_accel_m_s2),
        }
    }
}

/// `POST /v1/simulations`: the coupled report and, when asked, its series.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SimulationReport {
    #[serde(flatten)]
    pub report: CoupledReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub series: Option<Series>,
}

/// Every number the coupled model's right-hand side reads, for a
/// reference implementation in another language (the compiled-Python
/// comparison in `benches/`): `feedopt simulate --scenario paper-coupled
/// --model-json FILE`. The equations are `drive::model`'s; the units are
/// in the names, SI throughout.
#[derive(Debug, Clone, Serialize)]
pub struct ModelNumbers {
    pub mechanics: crate::drive::Mechanics,
    pub motor: crate::motor::PmsmParams,
    pub control: crate::motor::VectorControl,
    /// `None`: no dead time.
    pub dead_time: Option<crate::motor::DeadTime>,
    pub pitch_radius_m: f64,
    pub cos_alpha_n: f64,
    pub mesh_damping_n_s_per_m: f64,
    pub meshing_error: crate::gear::MeshingError,
    /// Whether the meshing error is applied.
    pub mesh_error: bool,
    /// Mesh stiffness over one mesh period, sample m the mean over phases
    /// [m/M, (m+1)/M), read by linear interpolation between sample centres.
    pub stiffness_samples_n_per_m: Vec<f64>,
    /// The mean stiffness, which the exponential integrator's linear part uses.
    pub stiffness_mean_n_per_m: f64,
    pub friction_n: f64,
    pub motor_speed_rad_s: f64,
    pub duration_s: f64,
    pub record_hz: f64,
    pub window_start_s: f64,
    /// feedopt's own results for the run, to compare with.
    pub te_rms_um: f64,
    pub final_state: Vec<f64>,
}

impl ModelNumbers {
    pub fn of(
        model: &crate::drive::DriveModel,
        sc: &crate::drive::CoupledScenario,
        run: &crate::drive::CoupledRun,
        scores: &crate::drive::CoupledScores,
    ) -> Self {
        ModelNumbers {
            mechanics: model.drive.mechanics,
            motor: model.drive.motor,
            control: model.control,
            dead_time: sc.dead_time_v.map(crate::motor::DeadTime::new),
            pitch_radius_m: model.pitch_radius_m,
            cos_alpha_n: model.cos_alpha_n,
            mesh_damping_n_s_per_m: model.mesh_damping_n_s_per_m,
            meshing_error: model.meshing_error,
            mesh_error: sc.mesh_error,
            stiffness_samples_n_per_m: model.curve.samples_n_per_m().to_vec(),
            stiffness_mean_n_per_m: model.curve.mean_n_per_m,
            friction_n: sc.friction_n,
            motor_speed_rad_s: sc.motor_speed_rad_s,
            duration_s: sc.duration_s,
            record_hz: sc.record_hz,
            window_start_s: sc.window_start_s,
            te_rms_um: scores.te_rms_um,
            final_state: run.final_state.iter().copied().collect(),
        }
    }
}

/// What `feedopt simulate --scenario move|reversal|sine --json` prints: the
/// position loop's following error on a commanded motion. The keys are a
/// stable interface.
#[derive(Debug, Clone, Serialize)]
pub struct MotionReport {
    pub scenario: &'static str,
    pub control: crate::drive::servo::Control,
    pub feedback: crate::drive::servo::Feedback,
    /// Position-loop gain, 1/s.
    pub kv_per_s: f64,
    /// The speed PI the motion ran with, A/(rad/s) and A/rad (the paper's,
    /// or tuned by `--tune-ms`).
    pub speed_kp: f64,
    pub speed_ki: f64,
    pub velocity_feedforward: f64,
    pub acceleration_feedforward: f64,
    /// RMS and largest |commanded - actual carriage position| over the run, um.
    pub following_error_rms_um: f64,
    pub following_error_max_um: f64,
    /// The largest excursion within 50 ms after a velocity reversal, um
    /// (null for a move).
    pub reversal_spike_um: Option<f64>,
    /// From the command's end until the error stays within 1 um of its
    /// final value, ms (null with `settle_note` when it does not).
    pub settle_ms: Option<f64>,
    pub settle_note: Option<String>,
    /// The error at rest at the end, um.
    pub final_error_um: f64,
    pub motion: crate::drive::motion::MotionSpec,
    /// When the command comes to rest and where it reverses, s.
    pub motion_end_s: f64,
    pub reversals_s: Vec<f64>,
    /// The loops' rates and sensors (used under sampled control).
    pub loops: crate::drive::servo::ServoLoops,
    pub duration_s: f64,
    pub steps: usize,
    pub step_us: f64,
    pub wall_ms: f64,
}

/// The report of a position-loop run.
pub fn motion_report(
    model: &crate::drive::DriveModel,
    spec: &crate::drive::motion::MotionSpec,
    run: &crate::drive::MotionRun,
    wall_ms: f64,
) -> MotionReport {
    let p = &model.drive.position;
    let s = &run.scores;
    MotionReport {
        scenario: spec.kind.as_str(),
        control: run.scenario.control,
        feedback: p.feedback,
        kv_per_s: p.kv_per_s,
        speed_kp: model.control.speed.kp,
        speed_ki: model.control.speed.ki,
        velocity_feedforward: p.velocity_feedforward,
        acceleration_feedforward: p.acceleration_feedforward,
        following_error_rms_um: s.following_error_rms_um,
        following_error_max_um: s.following_error_max_um,
        reversal_spike_um: s.reversal_spike_um,
        settle_ms: s.settle_ms,
        settle_note: s.settle_note.clone(),
        final_error_um: s.final_error_um,
        motion: *spec,
        motion_end_s: run.motion.end_s,
        reversals_s: run.motion.reversals_s.clone(),
        loops: model.drive.servo,
        duration_s: run.scenario.duration_s,
        steps: run.run.steps,
        step_us: run.run.step_s * 1e6,
        wall_ms,
    }
}
