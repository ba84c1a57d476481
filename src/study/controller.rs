//! The controller of a design: PI gains over ranges, or "tune the speed PI
//! by QP" ([`TuneSpec`], the one conversion from what users write to the
//! tuner's [`TuneTarget`], shared by studies, grade comparisons,
//! `POST /v1/tuning/pi` and `feedopt tune`).

use super::param::{Param, SpecError};
use crate::tuning::{PlantModel, TuneTarget};
use serde::{Deserialize, Serialize};

/// The controller: gains over ranges, or "tune the speed PI".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum ControllerSpace {
    Tune {
        tune: TuneSpec,
        #[serde(default, skip_serializing_if = "is_default")]
        servo: ServoSpace,
    },
    Gains(GainSpace),
}

fn is_default(s: &ServoSpace) -> bool {
    *s == ServoSpace::default()
}

impl ControllerSpace {
    /// The servo's space (rates, position loop, feedback).
    pub fn servo(&self) -> &ServoSpace {
        match self {
            ControllerSpace::Tune { servo, .. } => servo,
            ControllerSpace::Gains(g) => &g.servo,
        }
    }
}

impl Default for ControllerSpace {
    fn default() -> Self {
        ControllerSpace::Gains(GainSpace::default())
    }
}

/// A tuning target as users write it (microseconds, a plant name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(try_from = "TuneSpecWire")]
pub struct TuneSpec {
    /// Maximum sensitivity M_s, (1, 10].
    pub ms: f64,
    /// Loop delay, 0 or 1..=100000 us.
    #[serde(default)]
    pub delay_us: f64,
    /// The plant the tuner sees: `drive` (the default: each trial's own
    /// drive linearised at its feed, with its drive-train mode and its
    /// loops as the scenario's control runs them), `rigid` or `two-mass`
    /// (closed forms without the drive-train mode; under sampled control
    /// the loop delay of the sampled loops is added to `delay_us`, and a
    /// tuned loop the drive cannot keep stable fails its trial). Specs
    /// stored before `drive` existed keep the plant they were tuned on;
    /// specs written before this field said `"two_mass": true`, which is
    /// still read.
    #[serde(default)]
    pub plant: PlantModel,
    /// Set-point weight b of the proportional term, 0..=1, for the step
    /// prediction.
    #[serde(default = "one")]
    pub setpoint_weight: f64,
    /// Design the current PIs by pole-zero cancellation at this bandwidth
    /// first, 10..=1e6 rad/s (absent: keep the drive's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_bandwidth_rad_s: Option<f64>,
    /// Tune the position loop too: the largest k_v whose loop keeps its
    /// maximum sensitivity within this bound, (1, 10] (absent: the
    /// servo space's `position_kv_per_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_ms: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// What a [`TuneSpec`] is read from: today's fields and the old
/// `two_mass` flag.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TuneSpecWire {
    ms: f64,
    #[serde(default)]
    delay_us: f64,
    #[serde(default)]
    plant: Option<PlantModel>,
    #[serde(default)]
    two_mass: Option<bool>,
    #[serde(default = "one")]
    setpoint_weight: f64,
    #[serde(default)]
    current_bandwidth_rad_s: Option<f64>,
    #[serde(default)]
    position_ms: Option<f64>,
}

impl TryFrom<TuneSpecWire> for TuneSpec {
    type Error = String;
    fn try_from(w: TuneSpecWire) -> Result<Self, String> {
        let from_flag = |two_mass: bool| {
            if two_mass {
                PlantModel::TwoMass
            } else {
                PlantModel::Rigid
            }
        };
        let plant = match (w.plant, w.two_mass) {
            (Some(p), Some(flag)) if p != from_flag(flag) => {
                return Err(format!(
                    "plant '{p}' and two_mass {flag} disagree; give plant only"
                ))
            }
            (Some(p), _) => p,
            (None, Some(flag)) => from_flag(flag),
            (None, None) => PlantModel::Drive,
        };
        Ok(TuneSpec {
            ms: w.ms,
            delay_us: w.delay_us,
            plant,
            setpoint_weight: w.setpoint_weight,
            current_bandwidth_rad_s: w.current_bandwidth_rad_s,
            position_ms: w.position_ms,
        })
    }
}

impl TuneSpec {
    /// The tuner's target in SI units, checked against its ranges.
    pub fn target(&self) -> Result<TuneTarget, SpecError> {
        let target = TuneTarget {
            ms: self.ms,
            plant: self.plant,
            delay_s: self.delay_us * 1e-6,
            setpoint_weight: self.setpoint_weight,
            current_bandwidth_rad_s: self.current_bandwidth_rad_s,
        };
        target.validate().map_err(|e| match e {
            crate::tuning::TuneError::Invalid { field, detail } => SpecError::new(field, detail),
            other => SpecError::new("tune", other.to_string()),
        })?;
        Ok(target)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GainSpace {
    /// Speed PI proportional gain, 0..=1e3 A per rad/s.
    #[serde(default = "p_skp")]
    pub speed_kp: Param,
    /// Speed PI integral gain, 0..=1e6 A per rad.
    #[serde(default = "p_ski")]
    pub speed_ki: Param,
    /// Current PI proportional gain, 0..=1e5 V/A.
    #[serde(default = "p_ckp")]
    pub current_kp: Param,
    /// Current PI integral gain, 0..=1e8 V/(A s).
    #[serde(default = "p_cki")]
    pub current_ki: Param,
    /// The digital servo's rates, position loop and feedback.
    #[serde(default, skip_serializing_if = "is_default")]
    pub servo: ServoSpace,
}

fn p_skp() -> Param {
    Param::Fixed(0.013)
}
fn p_ski() -> Param {
    Param::Fixed(1.3)
}
fn p_ckp() -> Param {
    Param::Fixed(200.0)
}
fn p_cki() -> Param {
    Param::Fixed(10_000.0)
}

impl Default for GainSpace {
    fn default() -> Self {
        Self {
            speed_kp: p_skp(),
            speed_ki: p_ski(),
            current_kp: p_ckp(),
            current_ki: p_cki(),
            servo: ServoSpace::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn old_specs_with_two_mass_still_load_as_the_plant() {
        let old: TuneSpec = serde_json::from_str(r#"{"ms": 1.4, "two_mass": true}"#).unwrap();
        assert_eq!(old.plant, PlantModel::TwoMass);
        let new: TuneSpec = serde_json::from_str(r#"{"ms": 1.4, "plant": "two-mass"}"#).unwrap();
        assert_eq!(new, old);
        let written = serde_json::to_value(&new).unwrap();
        assert_eq!(written["plant"], "two-mass");
        assert!(written.get("two_mass").is_none());
        assert!(serde_json::from_str::<TuneSpec>(
            r#"{"ms": 1.4, "plant": "rigid", "two_mass": true}"#
        )
        .is_err());
        assert!(serde_json::from_str::<TuneSpec>(r#"{"ms": 1.4, "nope": 1}"#).is_err());
    }

    #[test]
    fn the_target_is_checked_with_readable_numbers() {
        let spec = |json: &str| serde_json::from_str::<TuneSpec>(json).unwrap();
        let e = spec(r#"{"ms": 1.4, "current_bandwidth_rad_s": 2.2250738585e-313}"#)
            .target()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "current_bandwidth_rad_s: 2.22507e-313 rad/s is below 10 rad/s"
        );
        let e = spec(r#"{"ms": 1e300}"#).target().unwrap_err();
        assert_eq!(e.to_string(), "ms: 1e300 exceeds 10");
        let e = spec(r#"{"ms": 1.4, "delay_us": 1e-300}"#)
            .target()
            .unwrap_err();
        assert_eq!(e.field, "delay_us");
        let t = spec(r#"{"ms": 1.4, "delay_us": 250}"#).target().unwrap();
        assert!((t.delay_s - 250e-6).abs() < 1e-18);
    }
}

/// The digital servo's side of a design space: the position loop, its
/// feed-forward, the loop rates and the position feedback. Each is a
/// number, a `range` or `choices` (the feedback: `"semi_closed"`,
/// `"full_closed"` or a list of them); a fixed one is not a trial
/// parameter (it draws no random number, so older specs sample as they
/// did). The rates act under sampled control, the position loop when the
/// scenario closes it (`scenario.position_loop`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ServoSpace {
    /// Position-loop gain k_v, 0..=1000 1/s (default 20). Replaced by the
    /// tuner's when `tune.position_ms` is given.
    #[serde(default = "p_kv")]
    pub position_kv_per_s: Param,
    /// Speed feed-forward, 0..=1 of the commanded speed (default 1).
    #[serde(default = "p_one")]
    pub velocity_feedforward: Param,
    /// Acceleration feed-forward, 0..=1 of J alpha / K_t (default 1).
    #[serde(default = "p_one")]
    pub acceleration_feedforward: Param,
    /// Current-loop rate, 1e3..=1e5 Hz (default 16 000).
    #[serde(default = "p_current_hz")]
    pub current_loop_hz: Param,
    /// Speed-loop rate, 100..=1e5 Hz, dividing the current loop's (default 8000).
    #[serde(default = "p_speed_hz")]
    pub speed_loop_hz: Param,
    /// Position-loop rate, 10..=1e5 Hz, dividing the speed loop's (default 4000).
    #[serde(default = "p_position_hz")]
    pub position_loop_hz: Param,
    /// `"semi_closed"` (motor encoder), `"full_closed"` (linear scale) or
    /// both as a list; a trial's parameter is 0 for semi-closed, 1 for
    /// full-closed.
    #[serde(default = "p_semi", with = "feedback_param")]
    #[schema(value_type = Object)]
    pub position_feedback: Param,
}

fn p_kv() -> Param {
    Param::Fixed(crate::drive::servo::DEFAULT_KV_PER_S)
}
fn p_one() -> Param {
    Param::Fixed(1.0)
}
fn p_current_hz() -> Param {
    Param::Fixed(16_000.0)
}
fn p_speed_hz() -> Param {
    Param::Fixed(8_000.0)
}
fn p_position_hz() -> Param {
    Param::Fixed(4_000.0)
}
fn p_semi() -> Param {
    Param::Fixed(0.0)
}

impl Default for ServoSpace {
    fn default() -> Self {
        Self {
            position_kv_per_s: p_kv(),
            velocity_feedforward: p_one(),
            acceleration_feedforward: p_one(),
            current_loop_hz: p_current_hz(),
            speed_loop_hz: p_speed_hz(),
            position_loop_hz: p_position_hz(),
            position_feedback: p_semi(),
        }
    }
}

impl ServoSpace {
    /// Every setting by its trial parameter's name.
    pub fn params(&self) -> Vec<(&'static str, &Param)> {
        vec![
            ("position_kv_per_s", &self.position_kv_per_s),
            ("velocity_feedforward", &self.velocity_feedforward),
            ("acceleration_feedforward", &self.acceleration_feedforward),
            ("current_loop_hz", &self.current_loop_hz),
            ("speed_loop_hz", &self.speed_loop_hz),
            ("position_loop_hz", &self.position_loop_hz),
            ("position_feedback", &self.position_feedback),
        ]
    }
}

/// The range of a servo setting (by its parameter name).
pub fn servo_range(name: &str) -> crate::range::Range {
    use crate::drive::servo::limits::*;
    match name {
        "position_kv_per_s" => KV_PER_S,
        "velocity_feedforward" | "acceleration_feedforward" => FEEDFORWARD,
        "current_loop_hz" => CURRENT_LOOP_HZ,
        "speed_loop_hz" => SPEED_LOOP_HZ,
        "position_loop_hz" => POSITION_LOOP_HZ,
        _ => crate::range::Range::closed(0.0, 1.0, ""),
    }
}

/// The feedback's trial value: 0 semi-closed, 1 full-closed.
pub fn feedback_of(value: f64) -> crate::drive::servo::Feedback {
    if value >= 0.5 {
        crate::drive::servo::Feedback::FullClosed
    } else {
        crate::drive::servo::Feedback::SemiClosed
    }
}

/// `position_feedback` as users write it (names) and as the samplers see
/// it (0 and 1).
mod feedback_param {
    use super::Param;
    use crate::drive::servo::Feedback;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Wire {
        One(Feedback),
        Many(Vec<Feedback>),
    }

    fn value(f: Feedback) -> f64 {
        match f {
            Feedback::SemiClosed => 0.0,
            Feedback::FullClosed => 1.0,
        }
    }

    pub fn serialize<S: Serializer>(p: &Param, s: S) -> Result<S::Ok, S::Error> {
        let name = |v: f64| super::feedback_of(v);
        match p {
            Param::Choices { choices } => {
                Wire::Many(choices.iter().map(|v| name(*v)).collect()).serialize(s)
            }
            other => Wire::One(name(other.at(0.0))).serialize(s),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Param, D::Error> {
        match Wire::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "position_feedback: give \"semi_closed\", \"full_closed\" or a list of them",
            )
        })? {
            Wire::One(f) => Ok(Param::Fixed(value(f))),
            Wire::Many(list) if list.is_empty() => Err(serde::de::Error::custom(
                "position_feedback: the list is empty",
            )),
            Wire::Many(list) => {
                let mut choices: Vec<f64> = list.into_iter().map(value).collect();
                choices.dedup();
                Ok(if choices.len() == 1 {
                    Param::Fixed(choices[0])
                } else {
                    Param::Choices { choices }
                })
            }
        }
    }
}
