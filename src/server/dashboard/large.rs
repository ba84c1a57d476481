//! The plots of a study page for studies too large to draw point by point:
//! the trials stream from the store in keyset pages into density grids
//! (the objective history, the two objectives, each varying parameter
//! against the first), a one-in-k sample for the parallel coordinates, and
//! the best-so-far line; the best trial and the front, from the study's
//! ranking, are drawn on top. Memory and page size are those of the grids
//! and the sample, whatever the number of trials; every plot says how many
//! trials it shows.

use super::density::{grid_series, Grid};
use super::plot::{Plot, Series};
use super::{parallel, COLORS};
use crate::report::study::Summary;
use crate::server::{ApiError, AppState};
use crate::study::pareto::violation;
use crate::study::space::{Direction, Param};
use crate::study::{StudySpec, TrialState};
use std::fmt::Write as _;

/// Finished trials above which a study page draws densities.
pub const LARGE_STUDY_TRIALS: i64 = 5000;

/// Trials read per page while the grids fill.
const PAGE_ROWS: usize = 2000;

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
    let mut history = Grid::new((0.0, (total - 1).max(1) as f64), range0, false);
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
    // One trial in `stride` for the parallel coordinates, at most MAX_LINES.
    let stride = (total as usize).div_ceil(parallel::MAX_LINES).max(1) as i64;
    let mut sample = Vec::new();
    let mut best_line: Vec<(f64, f64)> = Vec::new();
    let mut best: Option<f64> = None;
    let minimise = spec.objectives[0].direction == Direction::Min;
    let mut after = None;
    loop {
        let rows = store.trials_after(id, after, PAGE_ROWS).await?;
        for t in &rows {
            if t.number % stride == 0 {
                sample.push(t.clone());
            }
            let Some(m) = t.metrics.as_ref().filter(|_| t.state == TrialState::Done) else {
                continue;
            };
            let Some(v0) = m.get(obj0).copied() else {
                continue;
            };
            history.add(t.number as f64, v0);
            if let (Some(g), Some(v1)) = (pair.as_mut(), obj1.and_then(|o| m.get(o))) {
                g.add(v0, *v1);
            }
            for ((name, _), g) in varying.iter().zip(by_param.iter_mut()) {
                if let Some(x) = t.params.get(*name) {
                    g.add(*x, v0);
                }
            }
            // The best feasible so far (an infeasible trial never improves
            // it), a point where it changes.
            if v0.is_finite() && violation(spec, m) == 0.0 {
                let better = best.is_none_or(|b| if minimise { v0 < b } else { v0 > b });
                if better {
                    if let Some(b) = best {
                        best_line.push((t.number as f64, b));
                    }
                    best = Some(v0);
                    best_line.push((t.number as f64, v0));
                }
            }
        }
        after = rows.last().map(|r| r.number);
        if rows.len() < PAGE_ROWS {
            break;
        }
    }
    if let Some(b) = best {
        best_line.push(((total - 1) as f64, b));
    }
    // The best and the front on top.
    let mut pinned = summary.pareto.clone();
    pinned.extend(summary.best.as_ref().map(|b| b.number));
    let leaders = store.trials_numbered(id, &pinned).await?;
    let mut out = String::new();
    let _ = write!(
        out,
        "<p class=\"density-note\">{total} trials: the plots below count them into bins (darker holds more) instead of drawing each; the best trial and the Pareto front are drawn on top.</p>"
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
            "objective history: {obj0} ({} trials, binned)",
            history.inside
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
            &format!("Pareto front ({} trials, binned)", g.inside),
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
        "<p class=\"sample-note\">Parallel coordinates: every {stride}th trial ({} of {total}) and the best and the front.</p>",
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
            &format!("{name} against {obj0} ({} trials, binned)", g.inside),
            name,
            obj0,
            &grid_series(&shades),
            log(p),
        ));
    }
    Ok(out)
}
