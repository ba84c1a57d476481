//! The parallel-coordinates plot of a study: one vertical axis per varying
//! parameter, one per objective and one for the first constraint's metric;
//! every finished trial a polyline across them. Feasible trials are solid
//! and coloured by the first objective (dark is best), infeasible ones grey
//! and dashed; failed trials have no metrics and are left out (the caption
//! says how many). A log-distributed parameter gets a log axis, integer and
//! choice parameters an axis labelled with their values.
//!
//! Thousands of trials stay readable (thin, translucent lines) and the SVG
//! bounded: at most [`MAX_LINES`] polylines, the best trial and the Pareto
//! front always among them, the rest summarised as "N more trials not
//! drawn".

use super::plot::{esc, fmt_tick, log_ticks, ticks};
use crate::store::TrialRow;
use crate::study::pareto::violation;
use crate::study::space::{Direction, Param, StudySpec};
use crate::study::TrialState;
use std::collections::BTreeSet;
use std::fmt::Write as _;

/// Polylines drawn at most; the rest are counted in the caption.
pub const MAX_LINES: usize = 2000;

/// How an axis maps values to heights.
#[derive(Debug, Clone, PartialEq)]
pub enum Scale {
    Linear,
    /// log10 of the value (a log-distributed parameter).
    Log,
    /// Integer values, ticks at integers.
    Integer,
    /// A parameter's choices, sorted, evenly spaced and labelled.
    Choices(Vec<f64>),
}

/// What an axis shows.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    Parameter,
    Objective(Direction),
    /// The first constraint's metric and its limits.
    Constraint {
        min: Option<f64>,
        max: Option<f64>,
    },
}

/// One vertical axis: its name, scale and the range it spans.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub name: String,
    pub role: Role,
    pub scale: Scale,
    pub lo: f64,
    pub hi: f64,
}

impl Axis {
    fn new(name: &str, role: Role, scale: Scale) -> Axis {
        Axis {
            name: name.to_string(),
            role,
            scale,
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }

    /// Widen the range to hold `v`.
    fn include(&mut self, v: f64) {
        if v.is_finite() && (self.scale != Scale::Log || v > 0.0) {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        }
    }

    /// Where `v` sits on the axis: 0 at the bottom, 1 at the top.
    pub fn frac(&self, v: f64) -> f64 {
        let f = match &self.scale {
            Scale::Choices(c) => {
                if c.len() <= 1 {
                    return 0.5;
                }
                let k = c
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (a.1 - v).abs().total_cmp(&(b.1 - v).abs()))
                    .map_or(0, |(k, _)| k);
                k as f64 / (c.len() - 1) as f64
            }
            Scale::Log => {
                if !(self.lo > 0.0 && self.hi > self.lo * (1.0 + 1e-12)) {
                    return 0.5;
                }
                let v = v.max(self.lo);
                (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
            }
            Scale::Linear | Scale::Integer => {
                let span = self.hi - self.lo;
                if !(span > 1e-12 * self.hi.abs().max(self.lo.abs()).max(1e-300)) {
                    return 0.5;
                }
                (v - self.lo) / span
            }
        };
        f.clamp(0.0, 1.0)
    }

    /// Tick values and their labels.
    pub fn ticks(&self) -> Vec<(f64, String)> {
        if !(self.lo.is_finite() && self.hi.is_finite()) {
            return Vec::new();
        }
        let label = |v: f64| (v, fmt_tick(v));
        match &self.scale {
            Scale::Choices(c) => {
                let every = c.len().div_ceil(15).max(1);
                c.iter().step_by(every).map(|v| label(*v)).collect()
            }
            _ if self.hi - self.lo <= 1e-12 * self.hi.abs().max(1e-300) => vec![label(self.lo)],
            Scale::Log => {
                let mut t = log_ticks(self.lo, self.hi);
                if t.len() < 2 {
                    // A span inside one 1-2-5 step: label its ends.
                    t = vec![self.lo, self.hi];
                }
                t.into_iter().map(label).collect()
            }
            Scale::Integer => {
                let (lo, hi) = (self.lo.ceil(), self.hi.floor());
                if hi - lo <= 14.0 {
                    (0..=(hi - lo) as i64)
                        .map(|k| label(lo + k as f64))
                        .collect()
                } else {
                    let mut t: Vec<f64> = ticks(lo, hi, 6).into_iter().map(f64::round).collect();
                    t.dedup();
                    t.into_iter().map(label).collect()
                }
            }
            Scale::Linear => ticks(self.lo, self.hi, 5).into_iter().map(label).collect(),
        }
    }

    /// The name as shown under the axis, second line: scale or direction.
    fn subtitle(&self) -> String {
        match (&self.role, &self.scale) {
            (Role::Objective(Direction::Min), _) => "objective, min".into(),
            (Role::Objective(Direction::Max), _) => "objective, max".into(),
            (Role::Constraint { min, max }, _) => {
                let mut s = Vec::new();
                if let Some(m) = min {
                    s.push(format!("&gt;= {}", fmt_tick(*m)));
                }
                if let Some(m) = max {
                    s.push(format!("&lt;= {}", fmt_tick(*m)));
                }
                format!("constraint {}", s.join(", "))
            }
            (_, Scale::Log) => "(log)".into(),
            (_, Scale::Integer) => "(integer)".into(),
            (_, Scale::Choices(_)) => "(choices)".into(),
            (_, Scale::Linear) => String::new(),
        }
    }
}

/// A finished trial as a polyline: its value on every axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub number: i64,
    pub values: Vec<f64>,
    pub feasible: bool,
    /// The first objective, to be minimised (negated for `max`).
    pub score: f64,
}

/// What the plot is drawn from: the axes, the trials that have a value on
/// each, and the counts the caption gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub axes: Vec<Axis>,
    pub lines: Vec<Line>,
    /// Trials that failed (no metrics).
    pub failed: usize,
    /// Done trials without a finite value on some axis.
    pub incomplete: usize,
    /// Queued or running trials.
    pub pending: usize,
}

/// The axes of a spec (parameter ranges from the spec; metric ranges still
/// empty): varying parameters in the spec's order, the objectives, then
/// the first constraint's metric unless it is an objective.
pub fn axes(spec: &StudySpec) -> Vec<Axis> {
    let mut out = Vec::new();
    for (name, p) in spec.parameters() {
        let mut a = match p {
            Param::Fixed(_) => continue,
            Param::Range { log: true, .. } => Axis::new(name, Role::Parameter, Scale::Log),
            Param::Range { int: true, .. } => Axis::new(name, Role::Parameter, Scale::Integer),
            Param::Range { .. } => Axis::new(name, Role::Parameter, Scale::Linear),
            Param::Choices { choices } => {
                let mut c = choices.clone();
                c.retain(|v| v.is_finite());
                c.sort_by(f64::total_cmp);
                c.dedup();
                Axis::new(name, Role::Parameter, Scale::Choices(c))
            }
        };
        let (lo, hi) = p.bounds();
        a.include(lo);
        a.include(hi);
        out.push(a);
    }
    for o in &spec.objectives {
        out.push(Axis::new(
            &o.metric,
            Role::Objective(o.direction),
            Scale::Linear,
        ));
    }
    if let Some(c) = spec.constraints.first() {
        if !spec.objectives.iter().any(|o| o.metric == c.metric) {
            let mut a = Axis::new(
                &c.metric,
                Role::Constraint {
                    min: c.min,
                    max: c.max,
                },
                Scale::Linear,
            );
            // The limits are on the axis, so the feasible side shows.
            c.min.into_iter().chain(c.max).for_each(|v| a.include(v));
            out.push(a);
        }
    }
    out
}

/// The axes, fitted to the finished trials, and the trials as lines.
pub fn layout(spec: &StudySpec, trials: &[TrialRow]) -> Layout {
    let mut axes = axes(spec);
    let mut lines = Vec::new();
    let (mut failed, mut incomplete, mut pending) = (0, 0, 0);
    let minimise = spec
        .objectives
        .first()
        .is_none_or(|o| o.direction == Direction::Min);
    for t in trials {
        match t.state {
            TrialState::Failed => failed += 1,
            TrialState::Queued | TrialState::Running => pending += 1,
            TrialState::Done => {
                let Some(m) = &t.metrics else {
                    incomplete += 1;
                    continue;
                };
                let params = &t.params;
                let values: Option<Vec<f64>> = axes
                    .iter()
                    .map(|a| {
                        let v = match a.role {
                            Role::Parameter => params.get(&a.name),
                            _ => m.get(&a.name),
                        }
                        .copied()?;
                        (v.is_finite() && (a.scale != Scale::Log || v > 0.0)).then_some(v)
                    })
                    .collect();
                let Some(values) = values else {
                    incomplete += 1;
                    continue;
                };
                let first = spec
                    .objectives
                    .first()
                    .and_then(|o| m.get(&o.metric))
                    .copied()
                    .unwrap_or(f64::INFINITY);
                lines.push(Line {
                    number: t.number,
                    values,
                    feasible: violation(spec, m) == 0.0,
                    score: if minimise { first } else { -first },
                });
            }
        }
    }
    for l in &lines {
        for (a, v) in axes.iter_mut().zip(&l.values) {
            a.include(*v);
        }
    }
    Layout {
        axes,
        lines,
        failed,
        incomplete,
        pending,
    }
}

/// Which lines to draw (indices into `lines`), at most `cap`: every line
/// when they fit; else the pinned trials (best, Pareto front), the best
/// feasible ones up to a quarter of the cap, and an even sample (in trial
/// order) of the rest.
pub fn select(lines: &[Line], pinned: &[i64], cap: usize) -> Vec<usize> {
    if lines.len() <= cap {
        return (0..lines.len()).collect();
    }
    let pinned: BTreeSet<i64> = pinned.iter().copied().collect();
    let mut chosen: Vec<usize> = (0..lines.len())
        .filter(|&i| pinned.contains(&lines[i].number))
        .take(cap)
        .collect();
    let mut taken = vec![false; lines.len()];
    chosen.iter().for_each(|&i| taken[i] = true);
    let mut by_score: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].feasible && !taken[i])
        .collect();
    by_score.sort_by(|&a, &b| {
        lines[a]
            .score
            .total_cmp(&lines[b].score)
            .then(lines[a].number.cmp(&lines[b].number))
    });
    for i in by_score {
        if chosen.len() >= (cap / 4).max(pinned.len().min(cap)) {
            break;
        }
        taken[i] = true;
        chosen.push(i);
    }
    let rest: Vec<usize> = (0..lines.len()).filter(|&i| !taken[i]).collect();
    let k = cap.saturating_sub(chosen.len()).min(rest.len());
    chosen.extend((0..k).map(|j| rest[j * rest.len() / k]));
    chosen
}

/// The colour ramp (viridis): 0 dark purple (best), 1 yellow (worst).
pub fn ramp(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// The plot and its caption. `pinned`: trials always drawn, on top and
/// thicker (the best trial, the Pareto front).
pub fn parallel_coordinates(
    spec: &StudySpec,
    trials: &[TrialRow],
    pinned: &[i64],
    cap: usize,
) -> String {
    let Layout {
        axes,
        lines,
        failed,
        incomplete,
        pending,
    } = layout(spec, trials);
    let title = "parallel coordinates: every finished trial";
    let n = axes.len().max(1);
    let spacing = 130.0;
    let (left, right, top, bottom) = (70.0, 150.0, 40.0, 62.0);
    let w = (left + right + spacing * (n - 1) as f64).clamp(640.0, 1800.0);
    let h = 400.0;
    let plot_w = w - left - right;
    let ax_x = |k: usize| {
        if n == 1 {
            left + plot_w / 2.0
        } else {
            left + plot_w * k as f64 / (n - 1) as f64
        }
    };
    let y_of = |f: f64| top + (1.0 - f) * (h - top - bottom);
    let mut out = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" class="plot parallel" width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img" aria-label="{title}">"#
    );
    let _ = write!(
        out,
        r#"<text x="{}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{title}</text>"#,
        w / 2.0
    );
    let drawn = select(&lines, pinned, cap);
    if axes.is_empty() || lines.is_empty() {
        let _ = write!(
            out,
            r##"<text x="{}" y="{}" text-anchor="middle" fill="#888">no finished trials yet</text></svg>"##,
            w / 2.0,
            h / 2.0
        );
    } else {
        // The colour of a feasible line: its first objective among the
        // drawn feasible ones, 0 best.
        let (s0, s1) = drawn
            .iter()
            .map(|&i| &lines[i])
            .filter(|l| l.feasible && l.score.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), l| {
                (a.min(l.score), b.max(l.score))
            });
        let shade = |score: f64| {
            if s1 > s0 {
                (score - s0) / (s1 - s0)
            } else {
                0.0
            }
        };
        let pinned: BTreeSet<i64> = pinned.iter().copied().collect();
        // Infeasible underneath, then feasible worst to best, pinned on top.
        let mut order = drawn.clone();
        order.sort_by(|&a, &b| {
            let (la, lb) = (&lines[a], &lines[b]);
            (la.feasible, pinned.contains(&la.number))
                .cmp(&(lb.feasible, pinned.contains(&lb.number)))
                .then(lb.score.total_cmp(&la.score))
                .then(la.number.cmp(&lb.number))
        });
        let opacity = (0.9 * (30.0 / drawn.len().max(1) as f64).sqrt()).clamp(0.15, 0.9);
        let _ = write!(
            out,
            r#"<g class="trials" fill="none" stroke-width="1" stroke-opacity="{opacity:.2}">"#
        );
        let obj0 = spec.objectives.first().map(|o| o.metric.as_str());
        let obj_axis = obj0.and_then(|m| {
            axes.iter()
                .position(|a| matches!(a.role, Role::Objective(_)) && a.name == m)
        });
        for &i in &order {
            let l = &lines[i];
            let pts: Vec<String> = axes
                .iter()
                .zip(&l.values)
                .enumerate()
                .map(|(k, (a, v))| format!("{:.1},{:.1}", ax_x(k), y_of(a.frac(*v))))
                .collect();
            let (class, style) = if l.feasible {
                (
                    "trial feasible",
                    format!(r#" stroke="{}""#, ramp(shade(l.score))),
                )
            } else {
                (
                    "trial infeasible",
                    r##" stroke="#9a9a9a" stroke-dasharray="4 3""##.to_string(),
                )
            };
            let emphasis = if pinned.contains(&l.number) {
                r#" stroke-width="2.5" stroke-opacity="1" data-best="""#
            } else {
                ""
            };
            let what = match (obj_axis, obj0) {
                (Some(k), Some(m)) => format!(", {m} {}", fmt_tick(l.values[k])),
                _ => String::new(),
            };
            let _ = write!(
                out,
                r#"<polyline class="{class}" data-number="{}"{style}{emphasis} points="{}"><title>trial {}{}{}</title></polyline>"#,
                l.number,
                pts.join(" "),
                l.number,
                esc(&what),
                if l.feasible { "" } else { " (infeasible)" }
            );
        }
        out.push_str("</g>");
        // The axes over the lines.
        for (k, a) in axes.iter().enumerate() {
            let x = ax_x(k);
            let log = if a.scale == Scale::Log { " log" } else { "" };
            let _ = write!(
                out,
                r##"<g class="axis{log}" data-name="{}"><line x1="{x:.1}" y1="{top}" x2="{x:.1}" y2="{}" stroke="#333"/>"##,
                esc(&a.name),
                h - bottom
            );
            for (v, text) in a.ticks() {
                let y = y_of(a.frac(v));
                let _ = write!(
                    out,
                    r##"<line x1="{:.1}" y1="{y:.1}" x2="{x:.1}" y2="{y:.1}" stroke="#333"/><text x="{:.1}" y="{:.1}" text-anchor="end" font-size="10" paint-order="stroke" stroke="#fff" stroke-width="3">{}</text>"##,
                    x - 4.0,
                    x - 6.0,
                    y + 3.5,
                    esc(&text)
                );
            }
            if let Role::Constraint { min, max } = &a.role {
                for limit in min.iter().chain(max.iter()) {
                    let y = y_of(a.frac(*limit));
                    let _ = write!(
                        out,
                        r##"<line class="limit" x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#c00" stroke-width="2"/>"##,
                        x - 10.0,
                        x + 10.0
                    );
                }
            }
            let _ = write!(
                out,
                r#"<text x="{x:.1}" y="{}" text-anchor="middle" font-size="11" font-weight="bold">{}</text><text x="{x:.1}" y="{}" text-anchor="middle" font-size="10">{}</text></g>"#,
                h - bottom + 18.0,
                esc(&a.name),
                h - bottom + 32.0,
                a.subtitle()
            );
        }
        // Legend: the ramp, best at the top, and the infeasible line.
        let lx = w - right + 40.0;
        let _ = write!(
            out,
            r##"<defs><linearGradient id="parallel-ramp" x1="0" y1="0" x2="0" y2="1">{}</linearGradient></defs><rect x="{lx}" y="{top}" width="12" height="120" fill="url(#parallel-ramp)"/>"##,
            (0..=4)
                .map(|k| format!(
                    r#"<stop offset="{}" stop-color="{}"/>"#,
                    k as f64 / 4.0,
                    ramp(k as f64 / 4.0)
                ))
                .collect::<String>()
        );
        let unsign = |s: f64| match spec.objectives.first().map(|o| o.direction) {
            Some(Direction::Max) => -s,
            _ => s,
        };
        let legend = [
            (
                top + 10.0,
                format!(
                    "best {}",
                    if s0.is_finite() {
                        fmt_tick(unsign(s0))
                    } else {
                        String::new()
                    }
                ),
            ),
            (
                top + 120.0,
                format!(
                    "worst {}",
                    if s1.is_finite() {
                        fmt_tick(unsign(s1))
                    } else {
                        String::new()
                    }
                ),
            ),
            (top + 145.0, format!("colour: {}", obj0.unwrap_or(""))),
        ];
        for (y, text) in legend {
            let _ = write!(
                out,
                r#"<text x="{}" y="{y:.1}" font-size="10">{}</text>"#,
                lx + 16.0,
                esc(&text)
            );
        }
        let _ = write!(
            out,
            r##"<line x1="{lx}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#9a9a9a" stroke-dasharray="4 3" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" font-size="10">infeasible</text>"##,
            lx + 24.0,
            lx + 28.0,
            top + 168.0 + 3.5,
            y = top + 168.0
        );
        out.push_str("</svg>");
    }
    // The caption: what is drawn and what is not.
    let feasible = lines.iter().filter(|l| l.feasible).count();
    let mut caption = format!(
        "{} finished trials: {} feasible (solid, coloured by {}; dark is best), {} infeasible (grey, dashed).",
        lines.len(),
        feasible,
        esc(spec.objectives.first().map_or("", |o| o.metric.as_str())),
        lines.len() - feasible
    );
    if lines.len() > drawn.len() {
        let _ = write!(
            caption,
            " {} drawn (the best trial{}, the best feasible ones and an even sample of the rest); <span class=\"not-drawn\">{} more trials not drawn</span>.",
            drawn.len(),
            if spec.objectives.len() >= 2 { ", the Pareto front" } else { "" },
            lines.len() - drawn.len()
        );
    }
    if failed > 0 {
        let _ = write!(
            caption,
            " {failed} failed trial{} left out (no metrics).",
            if failed == 1 { "" } else { "s" }
        );
    }
    if incomplete > 0 {
        let _ = write!(
            caption,
            " {incomplete} done trial{} left out: no finite value on some axis.",
            if incomplete == 1 { "" } else { "s" }
        );
    }
    if pending > 0 {
        let _ = write!(caption, " {pending} not finished yet.");
    }
    let _ = write!(out, r#"<p class="caption parallel">{caption}</p>"#);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::Metrics;

    fn spec() -> StudySpec {
        serde_json::from_str(
            r#"{"name":"p","scenario":{"feed_mm_s":200,"revolutions":1},
                "gear":{"helix_deg":{"range":[12,28]},"teeth":{"range":[20,40],"int":true},"grade":{"choices":[7,5,6]}},
                "controller":{"speed_kp":{"range":[0.005,0.05],"log":true},"speed_ki":5,"current_kp":200,"current_ki":10000},
                "objectives":[{"metric":"te_rms_um","direction":"min"}],
                "constraints":[{"metric":"ms","max":1.6}],
                "sampler":{"kind":"lhs","trials":24}}"#,
        )
        .unwrap()
    }

    fn trial(number: i64, state: TrialState, kp: f64, rms: f64, ms: f64) -> TrialRow {
        let params = [
            ("helix_deg", 12.0 + (number % 16) as f64),
            ("teeth", 20.0 + (number % 21) as f64),
            ("grade", 5.0 + (number % 3) as f64),
            ("speed_kp", kp),
            ("speed_ki", 5.0),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
        let metrics: Option<Metrics> = (state == TrialState::Done).then(|| {
            [("te_rms_um", rms), ("ms", ms)]
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect()
        });
        TrialRow {
            number,
            state,
            params,
            metrics,
            error: (state == TrialState::Failed).then(|| "diverged".into()),
            wall_ms: Some(1.0),
        }
    }

    #[test]
    fn axes_follow_the_spec_and_its_distributions() {
        let a = axes(&spec());
        let names: Vec<&str> = a.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            ["helix_deg", "teeth", "grade", "speed_kp", "te_rms_um", "ms"]
        );
        assert_eq!(a[0].scale, Scale::Linear);
        assert_eq!(a[1].scale, Scale::Integer);
        assert_eq!(a[2].scale, Scale::Choices(vec![5.0, 6.0, 7.0]));
        assert_eq!(a[3].scale, Scale::Log);
        assert_eq!(a[4].role, Role::Objective(Direction::Min));
        assert_eq!(
            a[5].role,
            Role::Constraint {
                min: None,
                max: Some(1.6)
            }
        );
        // Parameter ranges are the spec's; the constraint's holds its limit.
        assert_eq!((a[0].lo, a[0].hi), (12.0, 28.0));
        assert_eq!((a[5].lo, a[5].hi), (1.6, 1.6));
        // Integer and choice axes are labelled with their values.
        let teeth: Vec<String> = a[1].ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(teeth.first().map(String::as_str), Some("20"));
        assert!(teeth.iter().all(|t| t.parse::<i64>().is_ok()), "{teeth:?}");
        let grades: Vec<String> = a[2].ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(grades, ["5", "6", "7"]);
        assert_eq!(a[2].frac(6.0), 0.5);
    }

    #[test]
    fn a_log_axis_maps_the_geometric_mean_to_the_middle_and_ticks_decades() {
        let a = &axes(&spec())[3];
        let mid = (0.005f64 * 0.05).sqrt();
        assert!((a.frac(mid) - 0.5).abs() < 1e-12);
        assert!((a.frac(0.005)).abs() < 1e-12 && (a.frac(0.05) - 1.0).abs() < 1e-12);
        // 0.01 is a third of the way up on a log axis, not a ninth.
        assert!((a.frac(0.01) - 2f64.ln() / 10f64.ln()).abs() < 1e-12);
        let labels: Vec<String> = a.ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["0.005", "0.01", "0.02", "0.05"]);
    }

    #[test]
    fn feasible_lines_are_solid_infeasible_dashed_failed_left_out() {
        let trials = vec![
            trial(0, TrialState::Done, 0.01, 9.0, 1.2),
            trial(1, TrialState::Done, 0.02, 8.5, 2.0),
            trial(2, TrialState::Failed, 0.03, 0.0, 0.0),
            trial(3, TrialState::Done, 0.04, 9.5, 1.0),
            trial(4, TrialState::Queued, 0.04, 0.0, 0.0),
        ];
        let svg = parallel_coordinates(&spec(), &trials, &[0], MAX_LINES);
        assert_eq!(svg.matches(r#"class="trial feasible""#).count(), 2);
        assert_eq!(svg.matches(r#"class="trial infeasible""#).count(), 1);
        let infeasible = svg
            .split(r#"class="trial infeasible""#)
            .nth(1)
            .unwrap()
            .split("</polyline>")
            .next()
            .unwrap();
        assert!(infeasible.contains("stroke-dasharray") && infeasible.contains("<title>trial 1"));
        let feasible = svg.split(r#"class="trial feasible""#).nth(1).unwrap();
        assert!(!feasible
            .split("</polyline>")
            .next()
            .unwrap()
            .contains("dasharray"));
        // The best trial (0) is drawn on top, in the darkest colour.
        let last = svg.rsplit(r#"class="trial "#).next().unwrap();
        let last = last.split("</polyline>").next().unwrap();
        assert!(
            last.contains(r#"data-number="0""#) && last.contains(&ramp(0.0)),
            "{last}"
        );
        assert!(last.contains("data-best"), "{last}");
        assert!(svg.contains("1 failed trial left out") && svg.contains("1 not finished yet"));
        assert!(svg.contains(r#"class="axis log" data-name="speed_kp""#));
        assert!(!svg.contains("not drawn"));
        // Each polyline crosses every axis.
        let pts = feasible
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert_eq!(pts.split(' ').count(), 6);
    }

    #[test]
    fn thousands_of_trials_are_capped_and_the_best_is_always_drawn() {
        // 5000 trials; the best (by far) is the last one.
        let trials: Vec<TrialRow> = (0..5000)
            .map(|n| {
                let rms = if n == 4999 {
                    1.0
                } else {
                    5.0 + (n % 97) as f64
                };
                // Odd trials violate the constraint, but for the best one.
                let ms = if n % 2 == 0 || n == 4999 { 1.0 } else { 2.0 };
                trial(n, TrialState::Done, 0.005 + 0.00001 * n as f64, rms, ms)
            })
            .collect();
        let svg = parallel_coordinates(&spec(), &trials, &[4999], MAX_LINES);
        assert_eq!(svg.matches(r#"class="trial "#).count(), MAX_LINES);
        assert!(svg.contains("3000 more trials not drawn"), "caption");
        assert!(svg.contains(r#"data-number="4999""#));
        // Bounded: about 2000 short polylines.
        assert!(svg.len() < 800_000, "{} bytes", svg.len());
        let l = layout(&spec(), &trials);
        let chosen = select(&l.lines, &[4999], 100);
        assert_eq!(chosen.len(), 100);
        let mut unique = chosen.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 100, "no line twice");
        assert_eq!(l.lines[chosen[0]].number, 4999);
        // Infeasible trials still appear in the sample.
        assert!(chosen.iter().any(|&i| !l.lines[i].feasible));
    }

    #[test]
    fn the_ramp_runs_dark_to_light() {
        assert_eq!(ramp(0.0), "#440154");
        assert_eq!(ramp(1.0), "#fde725");
        assert_eq!(ramp(f64::NAN), "#fde725");
    }
}
