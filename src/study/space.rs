//! Design studies: the spec users write (JSON), its parameters and their
//! distributions, and validation that names the field before anything runs.
//!
//! A parameter is a fixed value, a `range` (float or integer, optionally
//! log-scaled) or a list of `choices`:
//!   "helix_deg": 19.5283
//!   "helix_deg": { "range": [10, 30] }
//!   "teeth": { "range": [20, 40], "int": true }
//!   "speed_ki": { "range": [0.1, 100], "log": true }
//!   "grade": { "choices": [4, 5, 6, 7] }

pub use super::controller::{ControllerSpace, GainSpace, TuneSpec};
pub use super::param::{Param, SpecError, MAX_CHOICES};
use super::plot_data::{PlotData, TOP_K_MAX};
pub use super::scenario::ScenarioSpec;
use crate::gear::{limits, Mate};
use crate::range::{num, Range};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The gear design space (the paper's pinion where a field is left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GearSpace {
    #[serde(default = "p_module")]
    pub module_mm: Param,
    #[serde(default = "p_pressure")]
    pub pressure_angle_deg: Param,
    #[serde(default = "p_helix")]
    pub helix_deg: Param,
    #[serde(default = "p_teeth")]
    pub teeth: Param,
    #[serde(default = "p_face")]
    pub face_width_mm: Param,
    #[serde(default = "p_bore")]
    pub bore_radius_mm: Param,
    #[serde(default = "p_mate")]
    pub mate: Mate,
    #[serde(default = "p_grade")]
    pub grade: Param,
}

fn p_module() -> Param {
    Param::Fixed(2.0)
}
fn p_pressure() -> Param {
    Param::Fixed(20.0)
}
fn p_helix() -> Param {
    Param::Fixed(19.5283)
}
fn p_teeth() -> Param {
    Param::Fixed(30.0)
}
fn p_face() -> Param {
    Param::Fixed(28.0)
}
fn p_bore() -> Param {
    Param::Fixed(8.0)
}
fn p_mate() -> Mate {
    Mate::Gear { teeth: 30 }
}
fn p_grade() -> Param {
    Param::Fixed(6.0)
}

impl GearSpace {
    /// The largest pitch circumference pi z m_n / cos(beta) the space
    /// holds, m: its longest revolution per unit of travel.
    pub fn circumference_max_m(&self) -> f64 {
        let (_, m) = self.module_mm.bounds();
        let (_, z) = self.teeth.bounds();
        let (_, beta) = self.helix_deg.bounds();
        std::f64::consts::PI * z * m * 1e-3 / beta.to_radians().cos()
    }
}

impl Default for GearSpace {
    fn default() -> Self {
        Self {
            module_mm: p_module(),
            pressure_angle_deg: p_pressure(),
            helix_deg: p_helix(),
            teeth: p_teeth(),
            face_width_mm: p_face(),
            bore_radius_mm: p_bore(),
            mate: p_mate(),
            grade: p_grade(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    Min,
    Max,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Objective {
    pub metric: String,
    pub direction: Direction,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    pub metric: String,
    #[serde(default)]
    pub max: Option<f64>,
    #[serde(default)]
    pub min: Option<f64>,
}

/// How a study's trials are chosen. `grid`, `random` and `lhs` draw every
/// trial up front; `tpe`, `nsga2` and `cmaes` suggest each batch from the
/// results of the earlier ones; `auto` (the default) runs a Gaussian
/// process on one or two objectives over numeric parameters, else TPE
/// (README, "Samplers").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    Grid,
    Random,
    Lhs,
    Tpe,
    Nsga2,
    Cmaes,
    #[default]
    Auto,
}

impl SamplerKind {
    /// Whether it looks at results (suggests batch by batch).
    pub fn is_adaptive(self) -> bool {
        matches!(
            self,
            SamplerKind::Tpe | SamplerKind::Nsga2 | SamplerKind::Cmaes | SamplerKind::Auto
        )
    }

    pub fn as_str(self) -> &'static str {
        match self {
            SamplerKind::Grid => "grid",
            SamplerKind::Random => "random",
            SamplerKind::Lhs => "lhs",
            SamplerKind::Tpe => "tpe",
            SamplerKind::Nsga2 => "nsga2",
            SamplerKind::Cmaes => "cmaes",
            SamplerKind::Auto => "auto",
        }
    }
}

/// Suggestions per batch of an adaptive sampler when the spec gives none.
pub const DEFAULT_BATCH: usize = 8;
/// The largest batch.
pub const MAX_BATCH: usize = 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SamplerSpec {
    #[serde(default)]
    pub kind: SamplerKind,
    /// The budget: at most this many trials.
    pub trials: usize,
    #[serde(default)]
    pub seed: u64,
    /// Adaptive samplers: trials suggested together, 1..=1024 (default 8),
    /// whatever the threads or workers; each batch is drawn from the seed
    /// and every earlier batch's results. The first batch holds only the
    /// sampler's space-filling start-up trials when they are fewer (auto's
    /// GP: d + 2, 5 to 8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<usize>,
    /// Adaptive samplers: end the study when this many trials in a row
    /// have not improved the best (one objective) or the front (several).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_after_no_improvement: Option<usize>,
}

impl SamplerSpec {
    /// A grid of `trials` (the built studies of sweeps and comparisons).
    pub fn grid(trials: usize) -> Self {
        Self {
            kind: SamplerKind::Grid,
            trials,
            seed: 0,
            batch: None,
            stop_after_no_improvement: None,
        }
    }

    /// Trials per batch (adaptive samplers).
    pub fn batch_size(&self) -> usize {
        self.batch.unwrap_or(DEFAULT_BATCH)
    }
}

/// A whole study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    pub name: String,
    #[serde(default)]
    pub scenario: ScenarioSpec,
    #[serde(default)]
    pub gear: GearSpace,
    #[serde(default)]
    pub controller: ControllerSpace,
    pub objectives: Vec<Objective>,
    #[serde(default)]
    pub constraints: Vec<Constraint>,
    pub sampler: SamplerSpec,
    /// Cost per part for each grade ("6": 80.0); the `cost` metric.
    #[serde(default)]
    pub grade_costs: BTreeMap<String, f64>,
    /// Which trials keep their plot data in the store (default: those
    /// that lead; any other is recomputed when opened).
    #[serde(default, skip_serializing_if = "PlotData::is_default")]
    pub plot_data: PlotData,
}

/// The parameters a trial can have, by name: the gear's, then the
/// controller's gains (absent when the controller is tuned).
pub const PARAMETERS: &[&str] = &[
    "module_mm",
    "pressure_angle_deg",
    "helix_deg",
    "teeth",
    "face_width_mm",
    "bore_radius_mm",
    "grade",
    "speed_kp",
    "speed_ki",
    "current_kp",
    "current_ki",
    "feed_mm_s",
    "position_kv_per_s",
    "velocity_feedforward",
    "acceleration_feedforward",
    "current_loop_hz",
    "speed_loop_hz",
    "position_loop_hz",
    "position_feedback",
];

/// The metrics of every trial (its run, scores, tolerances and gains).
const TRIAL_METRICS: [&str; 19] = [
    "te_rms_um",
    "te_pp_um",
    "te_mean_um",
    "shaft_line_um",
    "mesh_line_um",
    "motor_line_m_s2",
    "overshoot_pct",
    "settling_ms",
    "pem_mean_n_per_m",
    "window_revolutions",
    "fp_um",
    "fi_prime_um",
    "speed_kp",
    "speed_ki",
    "ms",
    "phase_margin_deg",
    "cost",
    "wall_ms",
    "kv_per_s",
];

/// The metrics of the linearised drive's frequency responses, which a
/// trial computes only when an objective or constraint names one.
pub const FRF_METRICS: [&str; 7] = [
    "bandwidth_hz",
    "first_resonance_hz",
    "compliance_peak_um_per_n",
    "dynamic_stiffness_n_per_um",
    "speed_crossover_hz",
    "position_crossover_hz",
    "position_phase_margin_deg",
];

/// Metrics a trial reports (objectives and constraints must name one):
/// the trial's, then the frequency responses'.
pub const METRICS: &[&str] =
    &concat_names::<{ TRIAL_METRICS.len() + FRF_METRICS.len() }>(&TRIAL_METRICS, &FRF_METRICS);

/// Two lists of names as one array of `N` = their lengths' sum (a const
/// fn, so that each name is written once).
const fn concat_names<const N: usize>(a: &[&'static str], b: &[&'static str]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut k = 0;
    while k < a.len() {
        out[k] = a[k];
        k += 1;
    }
    while k < N {
        out[k] = b[k - a.len()];
        k += 1;
    }
    out
}

/// Hard limits a study may ask for: trials, and simulated seconds per
/// trial (a budget on top of the scenario's own range).
pub const MAX_TRIALS: usize = 100_000;
pub const MAX_OBJECTIVES: usize = 4;
/// Characters in a study's name.
pub const NAME_MAX_CHARS: usize = 200;
/// Cost per part of a grade (any currency).
pub const COST: Range = Range::closed(0.0, 1e9, "");
pub const MAX_TRIAL_DURATION_S: f64 = 60.0;

fn err(field: impl Into<String>, detail: impl Into<String>) -> SpecError {
    SpecError::new(field, detail)
}

fn check_param(path: &str, p: &Param, range: Range) -> Result<(), SpecError> {
    p.check(path, range)
}

impl StudySpec {
    /// The spec as it is stored: the defaults of stored work filled in
    /// (sampled control), so that a later default never changes what a
    /// stored study runs.
    pub fn with_stored_defaults(mut self) -> Self {
        self.scenario = self.scenario.with_stored_defaults();
        self
    }

    /// A spec read back from the store ([`ScenarioSpec::as_stored`]).
    pub fn as_stored(mut self) -> Self {
        self.scenario = self.scenario.as_stored();
        self
    }

    /// Validate everything before anything runs.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.name.trim().is_empty() || self.name.chars().count() > NAME_MAX_CHARS {
            return Err(err(
                "name",
                format!("must be 1 to {NAME_MAX_CHARS} characters, not all blank"),
            ));
        }
        self.scenario.validate().map_err(|e| e.within("scenario"))?;
        let longest = self
            .scenario
            .longest_duration_s(self.gear.circumference_max_m());
        if longest > MAX_TRIAL_DURATION_S {
            let field = if self.scenario.revolutions.is_some() {
                "scenario.revolutions"
            } else {
                "scenario.duration_s"
            };
            return Err(err(
                field,
                format!(
                    "the longest trial takes {} s (slowest feed, largest pinion); a study trial is at most {MAX_TRIAL_DURATION_S} s",
                    num(longest)
                ),
            ));
        }
        let g = &self.gear;
        check_param("space.gear.module_mm", &g.module_mm, limits::MODULE_MM)?;
        check_param(
            "space.gear.pressure_angle_deg",
            &g.pressure_angle_deg,
            limits::PRESSURE_ANGLE_DEG,
        )?;
        check_param("space.gear.helix_deg", &g.helix_deg, limits::HELIX_DEG)?;
        check_param("space.gear.teeth", &g.teeth, limits::TEETH)?;
        check_param(
            "space.gear.face_width_mm",
            &g.face_width_mm,
            limits::FACE_WIDTH_MM,
        )?;
        check_param(
            "space.gear.bore_radius_mm",
            &g.bore_radius_mm,
            limits::BORE_RADIUS_MM,
        )?;
        check_param("space.gear.grade", &g.grade, crate::gear::accuracy::GRADE)?;
        match &self.controller {
            ControllerSpace::Gains(c) => {
                use crate::tuning::limits::*;
                check_param("space.controller.speed_kp", &c.speed_kp, SPEED_KP)?;
                check_param("space.controller.speed_ki", &c.speed_ki, SPEED_KI)?;
                check_param("space.controller.current_kp", &c.current_kp, CURRENT_KP)?;
                check_param("space.controller.current_ki", &c.current_ki, CURRENT_KI)?;
            }
            ControllerSpace::Tune { tune, .. } => {
                tune.target()
                    .map_err(|e| e.within("space.controller.tune"))?;
                if let Some(ms) = tune.position_ms {
                    crate::tuning::limits::MS
                        .check(ms)
                        .map_err(|e| err("space.controller.tune.position_ms", e.to_string()))?;
                }
            }
        }
        for (name, p) in self.controller.servo().params() {
            let range = crate::study::controller::servo_range(name);
            check_param(&format!("space.controller.servo.{name}"), p, range)?;
        }
        if self.objectives.is_empty() {
            return Err(err("objectives", "needs at least one objective"));
        }
        for (k, o) in self.objectives.iter().enumerate() {
            if !METRICS.contains(&o.metric.as_str()) {
                return Err(err(
                    format!("objectives[{k}].metric"),
                    format!(
                        "unknown metric '{}' (one of: {})",
                        o.metric,
                        METRICS.join(", ")
                    ),
                ));
            }
        }
        for (k, c) in self.constraints.iter().enumerate() {
            if !METRICS.contains(&c.metric.as_str()) {
                return Err(err(
                    format!("constraints[{k}].metric"),
                    format!("unknown metric '{}'", c.metric),
                ));
            }
            if c.max.is_none() && c.min.is_none() {
                return Err(err(format!("constraints[{k}]"), "needs max or min"));
            }
        }
        if self.sampler.trials == 0 || self.sampler.trials > MAX_TRIALS {
            return Err(err(
                "sampler.trials",
                format!("{} is outside 1..={MAX_TRIALS}", self.sampler.trials),
            ));
        }
        if let Some(b) = self.sampler.batch {
            if !(1..=MAX_BATCH).contains(&b) {
                return Err(err(
                    "sampler.batch",
                    format!("{b} is outside 1..={MAX_BATCH}"),
                ));
            }
            if !self.sampler.kind.is_adaptive() {
                return Err(err(
                    "sampler.batch",
                    format!(
                        "only adaptive samplers (tpe, nsga2, cmaes, auto) suggest in batches; {} draws every trial up front",
                        self.sampler.kind.as_str()
                    ),
                ));
            }
        }
        if let Some(k) = self.sampler.stop_after_no_improvement {
            if k == 0 || k > MAX_TRIALS {
                return Err(err(
                    "sampler.stop_after_no_improvement",
                    format!("{k} is outside 1..={MAX_TRIALS}"),
                ));
            }
            if !self.sampler.kind.is_adaptive() {
                return Err(err(
                    "sampler.stop_after_no_improvement",
                    "only adaptive samplers (tpe, nsga2, cmaes, auto) can stop early",
                ));
            }
        }
        if self.sampler.kind == SamplerKind::Cmaes {
            if self.objectives.len() > 1 {
                return Err(err(
                    "sampler.kind",
                    "cmaes optimises one objective; use nsga2 or tpe for several",
                ));
            }
            if let Some((name, _)) = self
                .parameters()
                .into_iter()
                .find(|(_, p)| matches!(p, Param::Choices { .. }))
            {
                return Err(err(
                    "sampler.kind",
                    format!("cmaes cannot search the categorical parameter {name} (choices); use tpe or nsga2"),
                ));
            }
        }
        if self.objectives.len() > MAX_OBJECTIVES {
            return Err(err(
                "objectives",
                format!("at most {MAX_OBJECTIVES} objectives"),
            ));
        }
        if self.constraints.len() > METRICS.len() * 2 {
            return Err(err(
                "constraints",
                format!("at most {} constraints", METRICS.len() * 2),
            ));
        }
        for (grade, cost) in &self.grade_costs {
            let ok = grade.parse::<u32>().is_ok_and(|q| (1..=12).contains(&q));
            if !ok {
                return Err(err(format!("grade_costs.{grade}"), "keys are grades 1..12"));
            }
            COST.check(*cost)
                .map_err(|e| err(format!("grade_costs.{grade}"), e.to_string()))?;
        }
        let uses_cost = self.objectives.iter().any(|o| o.metric == "cost")
            || self.constraints.iter().any(|c| c.metric == "cost");
        let k = self.plot_data.top_k;
        if !(1..=TOP_K_MAX).contains(&k) {
            return Err(err(
                "plot_data.top_k",
                format!("must be 1..={TOP_K_MAX}, not {k}"),
            ));
        }
        if uses_cost && self.grade_costs.is_empty() {
            return Err(err("grade_costs", "the cost metric needs grade costs"));
        }
        let used = self
            .objectives
            .iter()
            .enumerate()
            .map(|(k, o)| (format!("objectives[{k}].metric"), o.metric.as_str()))
            .chain(
                self.constraints
                    .iter()
                    .enumerate()
                    .map(|(k, c)| (format!("constraints[{k}].metric"), c.metric.as_str())),
            );
        for (field, metric) in used {
            self.check_resolvable(metric)
                .map_err(|detail| err(field, detail))?;
        }
        Ok(())
    }

    /// Whether every trial's scenario can measure `metric`; else why not,
    /// and the shortest scenario that would.
    pub fn check_resolvable(&self, metric: &str) -> Result<(), String> {
        let s = &self.scenario;
        let needs_revolution = matches!(
            metric,
            "te_rms_um"
                | "te_pp_um"
                | "te_mean_um"
                | "shaft_line_um"
                | "mesh_line_um"
                | "motor_line_m_s2"
        );
        if metric == "motor_line_m_s2" && s.dead_time_v.is_none_or(|v| v <= 0.0) {
            return Err(
                "motor_line_m_s2: the motor model makes no 6 f_e line without inverter dead time; set scenario.dead_time_v (e.g. 6.2 V)".into(),
            );
        }
        if !needs_revolution {
            return Ok(());
        }
        let c = self.gear.circumference_max_m();
        if s.revolutions_at_least(c) >= 1 {
            return Ok(());
        }
        let (v_min, _) = s.feed_mm_s.bounds();
        let rev = super::scenario::revolution_s(c, v_min);
        let shortest = super::scenario::START_UP_S + rev;
        Err(format!(
            "{metric} needs at least one whole pinion revolution after the {} s start-up; at {} mm/s a revolution of the {} mm pinion circumference takes {} s, so the {} s scenario holds none: give \"revolutions\": 1 or more, or duration_s of at least {} s",
            num(super::scenario::START_UP_S),
            num(v_min),
            num(c * 1e3),
            num(rev),
            num(s.duration_s.unwrap_or(super::scenario::DEFAULT_DURATION_S)),
            num((shortest * 100.0).ceil() / 100.0)
        ))
    }

    /// The varying parameters, by name, in a fixed order.
    pub fn parameters(&self) -> Vec<(&'static str, &Param)> {
        let g = &self.gear;
        let mut v: Vec<(&'static str, &Param)> = vec![
            ("module_mm", &g.module_mm),
            ("pressure_angle_deg", &g.pressure_angle_deg),
            ("helix_deg", &g.helix_deg),
            ("teeth", &g.teeth),
            ("face_width_mm", &g.face_width_mm),
            ("bore_radius_mm", &g.bore_radius_mm),
            ("grade", &g.grade),
        ];
        if let ControllerSpace::Gains(c) = &self.controller {
            v.push(("speed_kp", &c.speed_kp));
            v.push(("speed_ki", &c.speed_ki));
            v.push(("current_kp", &c.current_kp));
            v.push(("current_ki", &c.current_ki));
        }
        // The servo's settings are parameters only where they vary (older
        // specs sample as they did).
        v.extend(
            self.controller
                .servo()
                .params()
                .into_iter()
                .filter(|(_, p)| p.fixed().is_none()),
        );
        // A swept feed is a parameter too; a fixed one is the scenario's
        // (and, left out, draws no random number: older specs sample as
        // they did).
        if self.scenario.feed_mm_s.fixed().is_none() {
            v.push(("feed_mm_s", &self.scenario.feed_mm_s));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(json: &str) -> StudySpec {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn validation_names_the_field_and_the_limit() {
        let s = spec(
            r#"{"name":"x","gear":{"helix_deg":{"range":[50,60]}},"objectives":[{"metric":"te_rms_um","direction":"min"}],"sampler":{"kind":"random","trials":4}}"#,
        );
        let e = s.validate().unwrap_err();
        assert_eq!(
            e.to_string(),
            "space.gear.helix_deg.range: lower bound 50 exceeds the limit 45"
        );
        let s = spec(
            r#"{"name":"x","objectives":[{"metric":"nope","direction":"min"}],"sampler":{"kind":"grid","trials":4}}"#,
        );
        assert_eq!(s.validate().unwrap_err().field, "objectives[0].metric");
        let s = spec(
            r#"{"name":"x","objectives":[{"metric":"cost","direction":"min"}],"sampler":{"kind":"grid","trials":4}}"#,
        );
        assert_eq!(s.validate().unwrap_err().field, "grade_costs");
    }

    #[test]
    fn parameters_map_unit_interval_to_values() {
        let r = Param::Range {
            range: [4.0, 9.0],
            log: false,
            int: true,
        };
        let values: Vec<f64> = (0..6).map(|k| r.at((k as f64 + 0.5) / 6.0)).collect();
        assert_eq!(values, vec![4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(r.levels(), Some(6));
        let l = Param::Range {
            range: [0.1, 10.0],
            log: true,
            int: false,
        };
        assert!((l.at(0.5) - 1.0).abs() < 1e-12);
        let c = Param::Choices {
            choices: vec![1.0, 2.0, 3.0],
        };
        assert_eq!(c.at(0.99), 3.0);
        assert_eq!(c.at(0.0), 1.0);
    }
}
