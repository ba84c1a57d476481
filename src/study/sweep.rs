//! Speed sweeps: one design run at a list of feeds, a study whose one
//! varying parameter is `scenario.feed_mm_s`; and the crossings of its
//! orders with the drive's resonances.
//!
//! Every order's frequency is proportional to the feed (the pinion turns at
//! v / C for pitch circumference C; mesh, sidebands and 6 f_e are fixed
//! multiples of that), while the resonances (the oscillatory modes of the
//! linearised closed-loop drive, the speed loop's own mode included) do not
//! depend on it. So an order k f(v) = c v crosses a resonance f_r at exactly
//! v* = f_r / c: a crossing is that feed when it lies inside the swept
//! range. It is computed from the model, never read off a spectrum.

use super::controller::ControllerSpace;
use super::param::{Param, SpecError};
use super::plot_data::{Keep, PlotData};
use super::scenario::ScenarioSpec;
use super::space::{Direction, GearSpace, Objective, SamplerSpec, StudySpec};
use crate::analysis::{OrderLabel, OrderLine};
use crate::gear::GearDesign;
use crate::range::num;
use serde::Serialize;
use std::collections::BTreeMap;

/// Feeds a sweep may take.
pub const MAX_FEEDS: usize = 1000;

/// The feeds of `A:B:STEP` (mm/s), A and B included when B - A is a whole
/// number of steps.
pub fn parse_feeds(text: &str) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = text.split(':').collect();
    let bad = || {
        format!(
            "'{}': expected A:B:STEP in mm/s, e.g. 10:100:5",
            text.chars().take(40).collect::<String>()
        )
    };
    let [a, b, step] = parts.as_slice() else {
        return Err(bad());
    };
    let (a, b, step): (f64, f64, f64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
        step.trim().parse().map_err(|_| bad())?,
    );
    if !(a.is_finite() && b.is_finite() && step.is_finite() && step > 0.0 && b >= a) {
        return Err(format!(
            "{}: B must not be below A and STEP must be positive",
            bad()
        ));
    }
    let n = ((b - a) / step + 1e-9).floor() as usize + 1;
    if n > MAX_FEEDS {
        return Err(format!("{n} feeds: at most {MAX_FEEDS}"));
    }
    // Rounded to the step's decimals so 0.1 steps read 10.3, not 10.300000000000001.
    Ok((0..n)
        .map(|k| ((a + k as f64 * step) * 1e9).round() / 1e9)
        .collect())
}

/// What a sweep runs: one design, its grade, the feeds and how many whole
/// revolutions at each.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    pub name: String,
    pub design: GearDesign,
    pub grade: u32,
    pub feeds_mm_s: Vec<f64>,
    pub revolutions: u32,
    pub dead_time_v: Option<f64>,
    /// The controller model (absent: sampled, the default of new work).
    pub control: Option<crate::drive::servo::Control>,
    pub controller: ControllerSpace,
}

impl SweepSpec {
    /// The equivalent study: the feed as `choices`, everything else fixed,
    /// a grid over the feeds, minimising TE RMS (the ranking is incidental:
    /// a sweep is read feed by feed).
    pub fn study(&self) -> Result<StudySpec, SpecError> {
        let d = &self.design;
        let basic = d.profile_shift() == 0.0
            && d.addendum_factor() == 1.0
            && d.dedendum_factor() == 1.25
            && d.youngs_modulus_pa() == 2.06e11
            && d.poisson_ratio() == 0.25;
        if !basic {
            return Err(SpecError::new(
                "design",
                "a sweep takes a steel pinion on the basic rack (no profile shift, addendum 1, dedendum 1.25), as study spaces do",
            ));
        }
        if self.feeds_mm_s.is_empty() {
            return Err(SpecError::new("feeds", "needs at least one feed"));
        }
        let fixed = |v: f64| Param::Fixed(v);
        let spec = StudySpec {
            name: self.name.clone(),
            scenario: ScenarioSpec {
                feed_mm_s: if self.feeds_mm_s.len() == 1 {
                    fixed(self.feeds_mm_s[0])
                } else {
                    Param::Choices {
                        choices: self.feeds_mm_s.clone(),
                    }
                },
                duration_s: None,
                revolutions: Some(self.revolutions),
                dead_time_v: self.dead_time_v,
                control: self.control,
                ..ScenarioSpec::default()
            }
            .with_stored_defaults(),
            gear: GearSpace {
                module_mm: fixed(d.normal_module_m() * 1e3),
                pressure_angle_deg: fixed(d.normal_pressure_angle_rad().to_degrees()),
                helix_deg: fixed(d.helix_angle_rad().to_degrees()),
                teeth: fixed(d.teeth() as f64),
                face_width_mm: fixed(d.face_width_m() * 1e3),
                bore_radius_mm: fixed(d.bore_radius_m() * 1e3),
                mate: d.mate(),
                grade: fixed(self.grade as f64),
            },
            controller: self.controller.clone(),
            objectives: vec![Objective {
                metric: "te_rms_um".into(),
                direction: Direction::Min,
            }],
            constraints: Vec::new(),
            sampler: SamplerSpec::grid(self.feeds_mm_s.len()),
            grade_costs: BTreeMap::new(),
            // The waterfall draws every feed's spectrum.
            plot_data: PlotData {
                keep: Keep::All,
                ..PlotData::default()
            },
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// Whether a study is a sweep: its feed varies and nothing else does.
pub fn is_sweep(spec: &StudySpec) -> Result<(), String> {
    let varying: Vec<&str> = spec
        .parameters()
        .into_iter()
        .filter(|(_, p)| !p.is_fixed())
        .map(|(n, _)| n)
        .collect();
    let others: Vec<&str> = varying
        .iter()
        .copied()
        .filter(|n| *n != "feed_mm_s")
        .collect();
    let feed_varies = others.len() < varying.len();
    match (feed_varies, others.as_slice()) {
        (true, []) => Ok(()),
        (false, []) => Err("the study does not vary the feed: it is no sweep".into()),
        (false, others) => Err(format!(
            "the study varies {} and not the feed: it is no sweep",
            others.join(", ")
        )),
        (true, others) => Err(format!(
            "the study varies {} besides the feed: it is no sweep, a sweep varies the feed alone",
            others.join(", ")
        )),
    }
}

/// An order meeting a resonance at a feed inside the swept range.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Crossing {
    pub label: OrderLabel,
    pub k: u32,
    pub resonance_hz: f64,
    /// The feed at which the order's frequency equals the resonance.
    pub feed_mm_s: f64,
    /// The swept feed nearest to it, and the order's amplitude there
    /// (`null` when unresolved), um of transmission error.
    pub nearest_feed_mm_s: f64,
    pub amplitude_um: Option<f64>,
}

/// The crossings of a sweep, from each feed's orders: the order's
/// frequency per unit feed is read from any feed (it is exactly
/// proportional), the resonances from the orders labelled so.
pub fn crossings(feeds: &[(f64, Vec<OrderLine>)]) -> Vec<Crossing> {
    let Some((v0, first)) = feeds.first() else {
        return Vec::new();
    };
    let (lo, hi) = feeds
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (v, _)| {
            (a.min(*v), b.max(*v))
        });
    let resonances: Vec<f64> = first
        .iter()
        .filter(|o| o.label == OrderLabel::Resonance)
        .map(|o| o.hz)
        .collect();
    let mut out = Vec::new();
    for o in first.iter().filter(|o| o.label != OrderLabel::Resonance) {
        let per_feed = o.hz / v0;
        for &f_r in &resonances {
            let v = f_r / per_feed;
            if v < lo || v > hi {
                continue;
            }
            let (nearest, lines) = feeds
                .iter()
                .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
                .expect("feeds is not empty");
            let amplitude = lines
                .iter()
                .find(|l| l.label == o.label && l.k == o.k)
                .and_then(|l| l.amplitude);
            out.push(Crossing {
                label: o.label,
                k: o.k,
                resonance_hz: f_r,
                feed_mm_s: v,
                nearest_feed_mm_s: *nearest,
                amplitude_um: amplitude,
            });
        }
    }
    out.sort_by(|a, b| a.feed_mm_s.total_cmp(&b.feed_mm_s));
    out
}

/// A one-line description of a crossing, for tables and logs.
pub fn describe(c: &Crossing) -> String {
    format!(
        "{} k={} meets the {} Hz mode at {} mm/s",
        c.label.as_str(),
        c.k,
        num(c.resonance_hz),
        num(c.feed_mm_s)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feeds_parse_with_both_ends() {
        assert_eq!(parse_feeds("10:100:5").unwrap().len(), 19);
        assert_eq!(parse_feeds("10:100:5").unwrap()[18], 100.0);
        assert_eq!(
            parse_feeds("10:11:0.3").unwrap(),
            vec![10.0, 10.3, 10.6, 10.9]
        );
        assert_eq!(parse_feeds("50:50:1").unwrap(), vec![50.0]);
        for bad in [
            "10:100",
            "a:b:c",
            "100:10:5",
            "10:100:0",
            "10:100:-1",
            "0:1e9:1e-3",
        ] {
            assert!(parse_feeds(bad).is_err(), "{bad}");
        }
    }

    fn line(label: OrderLabel, k: u32, hz: f64, amplitude: f64) -> OrderLine {
        OrderLine {
            label,
            k,
            hz,
            amplitude: Some(amplitude),
            phase_deg: Some(0.0),
            periods: 10.0,
            resolved: true,
            reason: None,
        }
    }

    #[test]
    fn a_crossing_is_where_the_order_meets_the_mode() {
        // Mesh at 0.15 Hz per mm/s (30 teeth, 200 mm), a 10.5 Hz mode:
        // they meet at 70 mm/s.
        let at = |v: f64| {
            (
                v,
                vec![
                    line(OrderLabel::Mesh, 1, 0.15 * v, 7.0 + v / 100.0),
                    line(OrderLabel::Resonance, 1, 10.5, 0.0),
                ],
            )
        };
        let feeds: Vec<_> = [40.0, 55.0, 68.0, 85.0, 100.0]
            .iter()
            .map(|v| at(*v))
            .collect();
        let c = crossings(&feeds);
        assert_eq!(c.len(), 1, "{c:?}");
        assert!((c[0].feed_mm_s - 70.0).abs() < 1e-12);
        assert_eq!(c[0].nearest_feed_mm_s, 68.0);
        assert_eq!(c[0].amplitude_um, Some(7.68));
        // Outside the range: none.
        assert!(crossings(&feeds[..2]).is_empty());
    }
}
