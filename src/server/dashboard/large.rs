//! The plots of a study page for studies too large to draw point by point:
//! density grids (the objective history, the two objectives, each varying
//! parameter against the first) of the study's trials, or of every s-th
//! trial in number order above [`DENSITY_TRIALS`] (read by number through
//! the index, the typed objective columns and the parameters alone); a
//! one-in-k sample for the parallel coordinates; the best-so-far line from
//! the steps the study's ranking keeps; the best trial and the front, from
//! the same ranking, drawn on top. The page's reads, memory and size are
//! those of the sample, the grids and the ranking, whatever the number of
//! trials; every plot says how many trials it shows, and of how many.

use super::density::{grid_series, Grid};
use super::plot::{Plot, Series};
use super::{parallel, COLORS};
use crate::report::study::Summary;
use crate::server::{ApiError, AppState};
use crate::store::Store;
use crate::study::pareto::violation;
use crate::study::space::{Direction, Param};
use crate::study::{StudySpec, TrialState};
use std::fmt::Write as _;

/// Finished trials above which a study page draws densities.
pub const LARGE_STUDY_TRIALS: i64 = 5000;

/// Trials the density grids count at most: above it they count every s-th
/// trial by number (s the least that keeps them at or below this), and
/// say so.
pub const DENSITY_TRIALS: i64 = 20_000;

/// Trials read per page while an older study's best-so-far line is drawn
/// from its trials.
const PAGE_ROWS: usize = 2000;

/// "1st", "2nd", "3rd", "4th", "11th", "21st", ...
fn ordinal(n: i64) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

/// The least s for which every s-th of `finished` trials is at most
/// `at_most` of them (1 when all are).
fn stride_for(finished: i64, at_most: usize) -> i64 {
    (finished.max(0) as u64).div_ceil(at_most as u64).max(1) as i64
}

/// Every `stride`-th trial number below `end`, at most twice `at_most` of
/// them: trials are claimed lowest number first, so a running study's
/// finished trials lie among its first numbers.
fn every(end: i64, stride: i64, at_most: usize) -> Vec<i64> {
    (0..end)
        .step_by(stride as usize)
        .take(2 * at_most)
        .collect()
}

/// The trials a plot counts: "12 000 trials" or "19 998 of 1 000 000
/// finished trials, every 50th by number".
fn counted(inside: u64, stride: i64, finished: i64) -> String {
    if stride == 1 {
        format!("{inside} trials")
    } else {
        format!(
            "{inside} of {finished} finished trials, every {} by number",
            ordinal(stride)
        )
    }
}

/// The steps of the best-so-far line of a study whose ranking does not
/// keep them (created before it did): from every trial, in number order.
pub async fn line_from_trials(
    store: &Store,
    id: i64,
    spec: &StudySpec,
) -> Result<Vec<(i64, f64)>, ApiError> {
    let obj0 = spec.objectives[0].metric.as_str();
    let minimise = spec.objectives[0].direction == Direction::Min;
    let mut steps = Vec::new();
    let mut best: Option<f64> = None;
    let mut after = None;
    loop {
        let rows = store.trials_after(id, after, PAGE_ROWS).await?;
        for t in &rows {
            let Some(m) = t.metrics.as_ref().filter(|_| t.state == TrialState::Done) else {
                continue;
            };
            let Some(&v0) = m.get(obj0) else {
                continue;
            };
            // An infeasible trial never improves it.
            if v0.is_finite()
                && violation(spec, m) == 0.0
                && best.is_none_or(|b| if minimise { v0 < b } else { v0 > b })
            {
                best = Some(v0);
                steps.push((t.number, v0));
            }
        }
        after = rows.last().map(|r| r.number);
        if rows.len() < PAGE_ROWS {
            break;
        }
    }
    Ok(steps)
}

fn plot(title: &str, x: &str, y: &str, series: &[Series], log_x: bool) -> String {
    Plot {
        title,
        x_label: x,
        y_label: y,
        series,
        labels: &[],
        markers: &[],
        log_x,
        log_y: false,
    }
    .svg()
}

pub async fn plots(
    state: &AppState,
    id: i64,
    spec: &StudySpec,
    summary: &Summary,
) -> Result<String, ApiError> {
    let store = &state.store;
    let total = store.trials_count(id).await?;
    let obj0 = spec.objectives[0].metric.as_str();
    let obj1 = spec.objectives.get(1).map(|o| o.metric.as_str());
    let Some(range0) = store.objective_range(id, 0).await? else {
        return Ok("<p>No trial has finished with a value of the first objective yet.</p>".into());
    };
    let range1 = store.objective_range(id, 1).await?;
    // The grids count every `stride`-th trial by number: all of them up
    // to DENSITY_TRIALS finished.
    let finished = summary.completed + summary.failed;
    let stride = stride_for(finished, DENSITY_TRIALS as usize);
    let numbers = every(total, stride, DENSITY_TRIALS as usize);
    let points = store.trial_points(id, &numbers).await?;
    let kept = store
        .ranking(id, spec)
        .await?
        .and_then(|r| r.best_line(spec));
    let steps = match kept {
        Some(steps) => steps,
        None => line_from_trials(store, id, spec).await?,
    };
    // The trial numbers the plots span: up to the last one read that is
    // done (the study's last, once it has finished).
    let horizon = if finished >= total {
        total
    } else {
        points
            .iter()
            .rev()
            .find(|p| p.objectives[0].is_some())
            .map_or(total, |p| p.number + 1)
            .max(steps.last().map_or(0, |s| s.0 + 1))
    };
    let mut history = Grid::new((0.0, (horizon - 1).max(1) as f64), range0, false);
    let mut pair = range1.map(|r1| Grid::new(range0, r1, false));
    let varying: Vec<(&str, &Param)> = spec
        .parameters()
        .into_iter()
        .filter(|(_, p)| !p.is_fixed())
        .collect();
    let log = |p: &Param| matches!(p, Param::Range { log: true, .. });
    let mut by_param: Vec<Grid> = varying
        .iter()
        .map(|(_, p)| Grid::new(p.bounds(), range0, log(p)))
        .collect();
    for p in points {
        let [Some(v0), v1] = p.objectives else {
            continue;
        };
        history.add(p.number as f64, v0);
        if let (Some(g), Some(v1)) = (pair.as_mut(), v1) {
            g.add(v0, v1);
        }
        for ((name, _), g) in varying.iter().zip(by_param.iter_mut()) {
            if let Some(x) = p.params.get(*name) {
                g.add(*x, v0);
            }
        }
    }
    // One trial in `lines` for the parallel coordinates, at most MAX_LINES
    // of the finished.
    let lines = stride_for(finished, parallel::MAX_LINES);
    let mut sample = store
        .trials_numbered(id, &every(horizon, lines, parallel::MAX_LINES))
        .await?;
    sample.retain(|t| matches!(t.state, TrialState::Done | TrialState::Failed));
    // The best feasible so far: a point where it changes, held to the end.
    let mut best_line: Vec<(f64, f64)> = Vec::new();
    for (k, &(number, v)) in steps.iter().enumerate() {
        if k > 0 {
            best_line.push((number as f64, steps[k - 1].1));
        }
        best_line.push((number as f64, v));
    }
    if let Some(&(_, b)) = steps.last() {
        best_line.push(((horizon - 1) as f64, b));
    }
    // The best and the front on top.
    let mut pinned = summary.pareto.clone();
    pinned.extend(summary.best.as_ref().map(|b| b.number));
    let leaders = store.trials_numbered(id, &pinned).await?;
    let mut out = String::new();
    let counts = if stride == 1 {
        format!("{finished} finished trials: the plots below count them into bins")
    } else {
        format!(
            "{finished} finished trials: the plots below count every {} trial by number (the {} of them done) into bins",
            ordinal(stride),
            history.inside
        )
    };
    let _ = write!(
        out,
        "<p class=\"density-note\">{counts} (darker holds more) instead of drawing each; the best-so-far line, the best trial and the Pareto front are drawn on top, from every trial.</p>"
    );
    let shades = history.series();
    let mut series = grid_series(&shades);
    series.push(Series {
        name: "best feasible so far",
        points: best_line,
        color: COLORS[1],
        line: true,
    });
    out.push_str(&plot(
        &format!(
            "objective history: {obj0} ({}, binned)",
            counted(history.inside, stride, finished)
        ),
        "trial number",
        obj0,
        &series,
        false,
    ));
    if let (Some(g), Some(o1)) = (&pair, obj1) {
        let shades = g.series();
        let mut series = grid_series(&shades);
        let mut front: Vec<(f64, f64)> = leaders
            .iter()
            .filter(|t| summary.pareto.contains(&t.number))
            .filter_map(|t| {
                let m = t.metrics.as_ref()?;
                Some((*m.get(obj0)?, *m.get(o1)?))
            })
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Series {
            name: "Pareto front",
            points: front,
            color: COLORS[1],
            line: true,
        });
        out.push_str(&plot(
            &format!(
                "Pareto front ({}, binned)",
                counted(g.inside, stride, finished)
            ),
            obj0,
            o1,
            &series,
            false,
        ));
    }
    let mut shown = sample;
    for t in leaders {
        if !shown.iter().any(|s| s.number == t.number) {
            shown.push(t);
        }
    }
    let _ = write!(
        out,
        "<p class=\"sample-note\">Parallel coordinates: every {} trial by number ({} of {finished} finished) and the best and the front.</p>",
        ordinal(lines),
        shown.len()
    );
    out.push_str(&parallel::parallel_coordinates(
        spec,
        &shown,
        &pinned,
        parallel::MAX_LINES + pinned.len(),
    ));
    for ((name, p), g) in varying.iter().zip(&by_param) {
        let shades = g.series();
        out.push_str(&plot(
            &format!(
                "{name} against {obj0} ({}, binned)",
                counted(g.inside, stride, finished)
            ),
            name,
            obj0,
            &grid_series(&shades),
            log(p),
        ));
    }
    Ok(out)
}
