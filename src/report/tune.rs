//! What `feedopt tune --json` prints and `POST /v1/tuning/pi` answers: the
//! speed PI's gains with their margins and predictions. The first twelve
//! keys are a stable interface.

use serde::Serialize;

/// `feedopt tune --json`: the first twelve keys are stable.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct TuneReport {
    pub kp: f64,
    pub ki: f64,
    pub ms: f64,
    /// `null` when the loop gain never crosses 1 (no gain crossover).
    pub phase_margin_deg: Option<f64>,
    /// `null` when the phase never reaches -180 deg (infinite margin).
    pub gain_margin_db: Option<f64>,
    /// `null` when the loop gain never crosses 1.
    pub crossover_rad_s: Option<f64>,
    pub iterations: usize,
    pub qp_solves: usize,
    pub stable: bool,
    pub current_kp: f64,
    pub current_ki: f64,
    pub wall_ms: f64,
    pub source: String,
    pub plant: crate::tuning::PlantModel,
    pub ms_target: f64,
    pub delay_us: f64,
    pub setpoint_weight: f64,
    pub ms_frequency_rad_s: Option<f64>,
    /// `null` without integral action (k_i = 0: the error never integrates away).
    pub load_step_ie_rad_per_n_m: Option<f64>,
    /// `null` when the step response does not settle within its horizon,
    /// or on the `drive` plant, which predicts none (a simulation's
    /// start-up gives it).
    pub step_overshoot_pct: Option<f64>,
    pub grid_points: usize,
    /// Why the tuner stopped: converged, iteration_limit, refinement_limit,
    /// or given_gains (`--kp --ki`: nothing was tuned).
    pub stopped: crate::tuning::TuneStop,
}

pub fn tune_report(
    source: &str,
    target: &crate::tuning::TuneTarget,
    t: &crate::tuning::TunedGains,
    wall_ms: f64,
) -> TuneReport {
    let m = &t.margins;
    TuneReport {
        kp: t.kp,
        ki: t.ki,
        ms: m.ms,
        phase_margin_deg: finite(m.phase_margin_deg),
        gain_margin_db: m.gain_margin_db,
        crossover_rad_s: finite(m.crossover_rad_s),
        iterations: t.iterations,
        qp_solves: t.qp_solves,
        stable: m.stable,
        current_kp: t.current_kp,
        current_ki: t.current_ki,
        wall_ms,
        source: source.to_string(),
        plant: target.plant,
        ms_target: target.ms,
        delay_us: target.delay_s * 1e6,
        setpoint_weight: target.setpoint_weight,
        ms_frequency_rad_s: finite(m.ms_frequency_rad_s),
        load_step_ie_rad_per_n_m: finite(m.load_step_ie_rad_per_n_m),
        step_overshoot_pct: finite(m.step_overshoot_pct),
        grid_points: t.grid_points,
        stopped: t.stopped,
    }
}

/// A number that exists, or `None` (never a NaN that JSON would print as
/// `null` behind the schema's back).
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
