//! The run a simulation or a trial makes, as users write it (mm/s, s, N,
//! V), with the one validation every edge uses: `feedopt simulate`,
//! `POST /v1/simulations`, grade comparisons, sweeps and study trials all
//! check a [`ScenarioSpec`] here, against the same ranges.
//!
//! Its length is either `duration_s` or `revolutions`: the start-up
//! ([`START_UP_S`]) plus that many whole pinion revolutions at the feed, so
//! the analysis window measures exactly what the scores need however the
//! gear and the feed change the revolution time (one revolution of the
//! paper's pinion, 200 mm of travel, takes 4 s at 50 mm/s and 20 s at
//! 10 mm/s). The feed may be a design-space parameter: a speed sweep.
//!
//! Edges may add budgets on top (a study trial at most
//! [`super::space::MAX_TRIAL_DURATION_S`] simulated seconds, a synchronous
//! request at most 30 s), but the physical ranges are these.

use super::param::{Param, SpecError};
use crate::drive::servo::Control;
use crate::drive::{CoupledScenario, FeedDrive, PlantStep, MOTOR_SPEED_MAX_RAD_S};
use crate::motor::RPM_PER_RAD_S;
use crate::range::{num, Range};
use serde::{Deserialize, Serialize};

/// Carriage feed.
pub const FEED_MM_S: Range = Range::closed(0.1, 1000.0, "mm/s");
/// Simulated time: the analysis window starts at 1 s and needs half a
/// second at least.
pub const DURATION_S: Range = Range::closed(1.5, 600.0, "s");
/// Whole pinion revolutions after the start-up.
pub const REVOLUTIONS: Range = Range::closed(1.0, 1000.0, "");
/// Coulomb friction on the carriage.
pub const FRICTION_N: Range = Range::closed(0.0, 1e5, "N");
/// Inverter dead-time voltage U_dt (0: off).
pub const DEAD_TIME_V: Range = Range::closed(0.0, 50.0, "V");
/// The start-up before the analysis window, s (the speed loop's 10 Hz mode
/// has decayed by a factor of about e^-20 by then).
pub const START_UP_S: f64 = 1.0;
/// Duration when neither `duration_s` nor `revolutions` is given, s.
pub const DEFAULT_DURATION_S: f64 = 5.0;
/// Recording slack after the last revolution: two samples at 5 kHz.
const SLACK_S: f64 = 2.0 / 5000.0;

/// The run each trial simulates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Carriage feed, 0.1..=1000 mm/s: a number, or (in a study) a
    /// `range` or `choices` for a speed sweep.
    #[serde(default = "default_feed")]
    pub feed_mm_s: Param,
    /// Simulated time from rest, 1.5..=600 s (a study trial: at most 60 s);
    /// 5 s when neither this nor `revolutions` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Instead of `duration_s`: the 1 s start-up plus this many whole
    /// pinion revolutions at the feed, 1..=1000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revolutions: Option<u32>,
    /// Coulomb friction on the carriage, 0..=1e5 N.
    #[serde(default = "default_friction")]
    pub friction_n: f64,
    #[serde(default = "default_true")]
    pub mesh_error: bool,
    /// Inverter dead-time voltage, 0..=50 V (absent or 0: off).
    #[serde(default)]
    pub dead_time_v: Option<f64>,
    /// The controller model: `sampled` (the drive's digital loops at their
    /// rates, with computation delay and quantised sensors; the default of
    /// new studies, sweeps and comparisons) or `continuous` (the paper's
    /// ideal cascade). A stored study records which it ran; one stored
    /// before this field existed ran, and reads as, continuous.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<Control>,
    /// Close the position loop on the feed (the carriage follows a
    /// position command at the feed, through the servo's k_v, feed-forward
    /// and feedback): the transmission error is then the following error.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub position_loop: bool,
    /// Under sampled control, how the plant is stepped over each
    /// current-loop period: `forcing` (ETD2 in forcing form with one
    /// forcing evaluation a step, the default of new work) or `dense` (the
    /// previous ETD2RK step: two evaluations and three dense products a
    /// step). Both are second order; on the paper run they agree to 5e-7
    /// in TE RMS. A sampled study stored before this field existed ran,
    /// and reruns, `dense`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_step: Option<PlantStep>,
}

fn default_feed() -> Param {
    Param::Fixed(50.0)
}
fn default_friction() -> f64 {
    313.6
}
fn default_true() -> bool {
    true
}

impl Default for ScenarioSpec {
    fn default() -> Self {
        Self {
            feed_mm_s: default_feed(),
            duration_s: None,
            revolutions: None,
            friction_n: default_friction(),
            mesh_error: true,
            dead_time_v: None,
            control: None,
            position_loop: false,
            plant_step: None,
        }
    }
}

/// One revolution of a pinion of pitch circumference `circumference_m` at
/// `feed_mm_s`, s.
pub fn revolution_s(circumference_m: f64, feed_mm_s: f64) -> f64 {
    circumference_m / (feed_mm_s * 1e-3)
}

impl ScenarioSpec {
    /// The controller model a run of this scenario uses (see `control`):
    /// sampled unless it says otherwise.
    pub fn control_model(&self) -> Control {
        self.control.unwrap_or(Control::Sampled)
    }

    /// Fill in the defaults of new work (studies, sweeps, comparisons)
    /// before it is stored, so that a later default never changes what
    /// stored work runs: sampled control, the drive as it runs (its tuner
    /// tunes on the sampled drive's own speed loop, `tune.plant` `drive`),
    /// and under sampled control the `forcing` plant step.
    pub fn with_stored_defaults(mut self) -> Self {
        if *self.control.get_or_insert(Control::Sampled) == Control::Sampled {
            self.plant_step.get_or_insert(PlantStep::Forcing);
        }
        self
    }

    /// A scenario read back from the store: new work is stored with its
    /// control spelled out ([`Self::with_stored_defaults`]), so one without
    /// it was stored before the field existed and ran, as it reruns, the
    /// continuous model; a sampled one without its plant step ran `dense`.
    pub fn as_stored(mut self) -> Self {
        if *self.control.get_or_insert(Control::Continuous) == Control::Sampled {
            self.plant_step.get_or_insert(PlantStep::Dense);
        }
        self
    }

    /// A fixed feed and duration under the paper's continuous model (as
    /// the single runs of the CLI and the API default to).
    pub fn fixed(feed_mm_s: f64, duration_s: f64) -> Self {
        Self {
            feed_mm_s: Param::Fixed(feed_mm_s),
            duration_s: Some(duration_s),
            control: Some(Control::Continuous),
            ..Self::default()
        }
    }

    /// Check every field against its range; the error names the field
    /// (`feed_mm_s`, ...; callers prefix it with where the scenario sits).
    pub fn validate(&self) -> Result<(), SpecError> {
        let check = |field: &str, range: &Range, v: f64| {
            range
                .check(v)
                .map(|_| ())
                .map_err(|e| SpecError::new(field, e.to_string()))
        };
        self.feed_mm_s.check("feed_mm_s", FEED_MM_S)?;
        match (self.duration_s, self.revolutions) {
            (Some(_), Some(_)) => {
                return Err(SpecError::new(
                    "revolutions",
                    "give duration_s or revolutions, not both",
                ))
            }
            (Some(d), None) => check("duration_s", &DURATION_S, d)?,
            (None, Some(n)) => check("revolutions", &REVOLUTIONS, n as f64)?,
            (None, None) => {}
        }
        check("friction_n", &FRICTION_N, self.friction_n)?;
        if let Some(v) = self.dead_time_v {
            check("dead_time_v", &DEAD_TIME_V, v)?;
        }
        if self.plant_step.is_some() && self.control_model() != Control::Sampled {
            return Err(SpecError::new(
                "plant_step",
                "chooses how the plant is stepped under sampled control; this scenario's control is continuous",
            ));
        }
        Ok(())
    }

    /// The feed when it is not swept.
    pub fn fixed_feed_mm_s(&self) -> Option<f64> {
        self.feed_mm_s.fixed()
    }

    /// Simulated seconds at a feed on a pinion of this circumference.
    pub fn duration_for(&self, circumference_m: f64, feed_mm_s: f64) -> f64 {
        match (self.revolutions, self.duration_s) {
            (Some(n), _) => {
                START_UP_S + n as f64 * revolution_s(circumference_m, feed_mm_s) + SLACK_S
            }
            (None, Some(d)) => d,
            (None, None) => DEFAULT_DURATION_S,
        }
    }

    /// The fewest whole revolutions any run of this scenario holds after
    /// the start-up, over pinions up to `circumference_max_m` and the feeds
    /// it can take.
    pub fn revolutions_at_least(&self, circumference_max_m: f64) -> u32 {
        match self.revolutions {
            Some(n) => n,
            None => {
                let (v_min, _) = self.feed_mm_s.bounds();
                let d = self.duration_s.unwrap_or(DEFAULT_DURATION_S);
                let revs = (d - START_UP_S) / revolution_s(circumference_max_m, v_min);
                (revs + 1e-9).floor().max(0.0) as u32
            }
        }
    }

    /// The longest run of this scenario over pinions up to
    /// `circumference_max_m`, s.
    pub fn longest_duration_s(&self, circumference_max_m: f64) -> f64 {
        let (v_min, _) = self.feed_mm_s.bounds();
        self.duration_for(circumference_max_m, v_min)
    }

    /// The coupled scenario on a drive at a feed (the paper's recording
    /// rate, start-up and integrator). The feed must be one the drive can
    /// reach: through its pinion and reducer the motor would otherwise run
    /// past the model's speed limit.
    pub fn to_coupled(
        &self,
        drive: &FeedDrive,
        feed_mm_s: f64,
    ) -> Result<CoupledScenario, SpecError> {
        let motor_rad_s = drive.motor_rad_s(feed_mm_s * 1e-3);
        if motor_rad_s.abs() > MOTOR_SPEED_MAX_RAD_S {
            return Err(SpecError::new(
                "feed_mm_s",
                format!(
                    "{} mm/s needs {} r/min of the motor through this pinion and reducer; the model stops at {} r/min ({} mm/s here)",
                    num(feed_mm_s),
                    num(motor_rad_s * RPM_PER_RAD_S),
                    num(MOTOR_SPEED_MAX_RAD_S * RPM_PER_RAD_S),
                    num(drive.feed_m_s(MOTOR_SPEED_MAX_RAD_S) * 1e3)
                ),
            ));
        }
        let circumference = drive.gear.geometry().pitch_circumference_m;
        let duration_s = self.duration_for(circumference, feed_mm_s);
        if let Some(n) = self.revolutions {
            DURATION_S.check(duration_s).map_err(|_| {
                SpecError::new(
                    "revolutions",
                    format!(
                        "{n} revolutions at {} mm/s take {} s; a run is at most {} s",
                        num(feed_mm_s),
                        num(duration_s),
                        num(DURATION_S.max)
                    ),
                )
            })?;
        }
        Ok(CoupledScenario {
            motor_speed_rad_s: motor_rad_s,
            duration_s,
            friction_n: self.friction_n,
            mesh_error: self.mesh_error,
            dead_time_v: self.dead_time_v.filter(|v| *v > 0.0),
            window_start_s: START_UP_S,
            control: self.control_model(),
            position_loop: self.position_loop,
            plant_step: self.plant_step.unwrap_or_default(),
            ..CoupledScenario::paper()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_is_checked_with_its_name_and_a_readable_number() {
        assert!(ScenarioSpec::default().validate().is_ok());
        let bad = |f: fn(&mut ScenarioSpec)| {
            let mut s = ScenarioSpec::default();
            f(&mut s);
            s.validate().unwrap_err()
        };
        let e = bad(|s| s.feed_mm_s = Param::Fixed(0.0));
        assert_eq!(e.field, "feed_mm_s");
        let e = bad(|s| s.duration_s = Some(1e300));
        assert_eq!(e.to_string(), "duration_s: 1e300 s exceeds 600 s");
        assert_eq!(bad(|s| s.friction_n = -1.0).field, "friction_n");
        assert_eq!(bad(|s| s.friction_n = f64::NAN).field, "friction_n");
        assert_eq!(bad(|s| s.dead_time_v = Some(51.0)).field, "dead_time_v");
        assert_eq!(bad(|s| s.revolutions = Some(0)).field, "revolutions");
        let e = bad(|s| {
            s.revolutions = Some(2);
            s.duration_s = Some(5.0);
        });
        assert!(e.detail.contains("not both"), "{e}");
        let e = bad(|s| {
            s.control = Some(Control::Continuous);
            s.plant_step = Some(PlantStep::Dense);
        });
        assert_eq!(e.field, "plant_step");
        let e = bad(|s| {
            s.feed_mm_s = Param::Range {
                range: [5.0, 2000.0],
                log: false,
                int: false,
            }
        });
        assert_eq!(e.field, "feed_mm_s.range[1]");
    }

    /// New sampled work is stored with the forcing plant step; sampled work
    /// stored before the field reruns dense, as it ran; continuous work
    /// has none.
    #[test]
    fn new_sampled_work_steps_in_forcing_form_and_stored_work_as_it_ran() {
        let drive = FeedDrive::paper();
        let new = ScenarioSpec::default().with_stored_defaults();
        assert_eq!(new.plant_step, Some(PlantStep::Forcing));
        let text = serde_json::to_string(&new).unwrap();
        assert!(text.contains(r#""plant_step":"forcing""#), "{text}");
        let back: ScenarioSpec = serde_json::from_str(&text).unwrap();
        assert_eq!(back.as_stored().plant_step, Some(PlantStep::Forcing));
        let old: ScenarioSpec = serde_json::from_str(r#"{"control":"sampled"}"#).unwrap();
        let old = old.as_stored();
        assert_eq!(old.plant_step, Some(PlantStep::Dense));
        assert_eq!(
            old.to_coupled(&drive, 50.0).unwrap().plant_step,
            PlantStep::Dense
        );
        assert_eq!(
            ScenarioSpec::fixed(50.0, 5.0)
                .with_stored_defaults()
                .plant_step,
            None
        );
        let old: ScenarioSpec = serde_json::from_str("{}").unwrap();
        assert_eq!(old.as_stored().plant_step, None);
    }

    #[test]
    fn the_coupled_scenario_runs_at_the_feed_for_whole_revolutions() {
        let drive = FeedDrive::paper();
        let c = drive.gear.geometry().pitch_circumference_m;
        let spec = ScenarioSpec::fixed(30.0, 5.0);
        let sc = spec.to_coupled(&drive, 30.0).unwrap();
        assert!((drive.feed_m_s(sc.motor_speed_rad_s) - 0.030).abs() < 1e-15);
        assert_eq!(sc.duration_s, 5.0);
        // Two revolutions of the 200 mm pinion at 50 mm/s: 1 + 8 s.
        let revs = ScenarioSpec {
            revolutions: Some(2),
            ..ScenarioSpec::default()
        };
        let sc = revs.to_coupled(&drive, 50.0).unwrap();
        assert!((sc.duration_s - (1.0 + 2.0 * c / 0.05 + SLACK_S)).abs() < 1e-12);
        assert!((c - 0.2).abs() < 1e-5);
        // 1000 mm/s on the paper's 31.8 mm pinion and 50:1 reducer is
        // 15 000 r/min of the motor: refused, with the drive's own limit.
        let e = spec.to_coupled(&drive, 1000.0).unwrap_err();
        assert_eq!(e.field, "feed_mm_s");
        assert!(
            e.detail.contains("15000 r/min") && e.detail.contains("9549.3"),
            "{e}"
        );
        // 1000 revolutions at 1 mm/s would take 200 000 s.
        let long = ScenarioSpec {
            revolutions: Some(1000),
            ..ScenarioSpec::default()
        };
        assert_eq!(
            long.to_coupled(&drive, 1.0).unwrap_err().field,
            "revolutions"
        );
    }

    #[test]
    fn a_duration_holds_whole_revolutions_at_the_slowest_feed() {
        let sweep = ScenarioSpec {
            feed_mm_s: Param::Choices {
                choices: vec![30.0, 50.0, 70.0],
            },
            duration_s: Some(10.0),
            ..ScenarioSpec::default()
        };
        // At 30 mm/s a 200 mm revolution takes 6.67 s: 9 s after the start-up hold one.
        assert_eq!(sweep.revolutions_at_least(0.2), 1);
        assert_eq!(ScenarioSpec::fixed(50.0, 3.0).revolutions_at_least(0.2), 0);
        assert_eq!(ScenarioSpec::fixed(50.0, 9.0).revolutions_at_least(0.2), 2);
    }
}
