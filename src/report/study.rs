//! Studies and trials as users read them: the summary `feedopt study run
//! --json` prints, the study view the REST API answers, trials with their
//! parameter values, and the CSV export. Built from store rows; no I/O.

use crate::store::{StudyRow, TrialRow};
use crate::study::ranking::Ranking;
use crate::study::{pareto, Metrics, StudySpec, StudyState, TrialState};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Progress of a running study.
#[derive(Debug, Clone, Copy, Serialize, utoipa::ToSchema)]
pub struct Progress {
    pub total: i64,
    pub done: i64,
    pub failed: i64,
    pub elapsed_s: f64,
}

/// What `study run` and `study show` print with `--json`.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Summary {
    pub study_id: i64,
    pub state: StudyState,
    pub trials: i64,
    pub completed: i64,
    pub failed: i64,
    pub best: Option<BestTrial>,
    pub pareto: Vec<i64>,
    pub wall_s: f64,
    /// Time spent in database calls during this run, s.
    pub db_s: f64,
    /// The sampler that chose the trials (`auto` says what it ran).
    pub sampler: String,
    /// Why the study stopped before its budget (`null` when it did not).
    pub stop_reason: Option<String>,
}

/// A spec's sampler as users read it: its kind, and for `auto` the kind it
/// runs, with the batch for adaptive ones: `tpe, batches of 8`,
/// `auto (gp), batches of 8 (the first of 6, the start-up)`.
pub fn sampler_label(spec: &StudySpec) -> String {
    use crate::study::ask::{describe, Shape, Varying};
    let kind = spec.sampler.kind;
    if !kind.is_adaptive() {
        return kind.as_str().to_string();
    }
    let shape = Shape::of(spec, &Varying::of(spec).space);
    let name = match kind {
        crate::study::space::SamplerKind::Auto => {
            format!("auto ({})", describe(shape))
        }
        k => k.as_str().to_string(),
    };
    let batch = spec.sampler.batch_size();
    let first = crate::study::ask::first_batch_len(spec, shape);
    if first < batch {
        format!("{name}, batches of {batch} (the first of {first}, the start-up)")
    } else {
        format!("{name}, batches of {batch}")
    }
}

/// The best feasible trial on the first objective: its parameter values by
/// name and its metrics.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct BestTrial {
    pub number: i64,
    /// Parameter values by name.
    #[schema(inline)]
    pub params: BTreeMap<String, f64>,
    /// Metric values by name (see `objectives[].metric` for the names).
    #[schema(inline)]
    pub metrics: Metrics,
}

impl Summary {
    /// The best trial and Pareto front of a study's completed trials.
    pub fn of(row: &StudyRow, spec: &StudySpec, trials: &[TrialRow]) -> Summary {
        let complete: Vec<(i64, Metrics)> = trials
            .iter()
            .filter(|t| t.state == TrialState::Done)
            .filter_map(|t| t.metrics.clone().map(|m| (t.number, m)))
            .collect();
        let best = pareto::best(spec, &complete).and_then(|n| {
            let t = trials.iter().find(|t| t.number == n)?;
            Some(BestTrial {
                number: n,
                params: t.params.clone(),
                metrics: t.metrics.clone().unwrap_or_default(),
            })
        });
        let front = if spec.objectives.len() >= 2 {
            pareto::pareto(spec, &complete)
        } else {
            best.iter().map(|b| b.number).collect()
        };
        Summary {
            study_id: row.id,
            state: row.state,
            trials: row.trials_total,
            completed: complete.len() as i64,
            failed: trials
                .iter()
                .filter(|t| t.state == TrialState::Failed)
                .count() as i64,
            best,
            pareto: front,
            wall_s: 0.0,
            db_s: 0.0,
            sampler: sampler_label(spec),
            stop_reason: row.stop_reason.clone(),
        }
    }
}

impl Summary {
    /// The summary of a study ranked as it was written: the best trial
    /// and the front from its ranking, the counts from the study row,
    /// `trials` holding (at least) the ranking's best and front.
    pub fn of_ranking(
        row: &StudyRow,
        spec: &StudySpec,
        ranking: &Ranking,
        trials: &[TrialRow],
    ) -> Summary {
        let best = ranking.best().and_then(|n| {
            let t = trials.iter().find(|t| t.number == n)?;
            Some(BestTrial {
                number: n,
                params: t.params.clone(),
                metrics: t.metrics.clone().unwrap_or_default(),
            })
        });
        Summary {
            study_id: row.id,
            state: row.state,
            trials: row.trials_total,
            completed: row.trials_done - row.trials_failed,
            failed: row.trials_failed,
            best,
            pareto: ranking.front(),
            wall_s: 0.0,
            db_s: 0.0,
            sampler: sampler_label(spec),
            stop_reason: row.stop_reason.clone(),
        }
    }
}

/// A study as the REST API lists it. Times are seconds since the epoch.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct StudyView {
    pub id: i64,
    pub name: String,
    pub state: StudyState,
    pub trials_total: i64,
    pub trials_done: i64,
    pub trials_failed: i64,
    /// Finished trials over all trials, 0..=1.
    pub progress: f64,
    pub created_at: f64,
    pub started_at: Option<f64>,
    pub finished_at: Option<f64>,
    /// The sampler: `lhs`, `tpe, batches of 8`, `auto (gp), batches of 8
    /// (the first of 6, the start-up)`.
    pub sampler: String,
    /// Why the study stopped before its budget (`null` when it did not).
    pub stop_reason: Option<String>,
}

impl From<&StudyRow> for StudyView {
    fn from(r: &StudyRow) -> Self {
        StudyView {
            id: r.id,
            name: r.name.clone(),
            state: r.state,
            trials_total: r.trials_total,
            trials_done: r.trials_done,
            trials_failed: r.trials_failed,
            progress: if r.trials_total > 0 {
                r.trials_done as f64 / r.trials_total as f64
            } else {
                0.0
            },
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
            sampler: r.spec().map_or_else(|_| "?".into(), |s| sampler_label(&s)),
            stop_reason: r.stop_reason.clone(),
        }
    }
}

/// A trial as users read it: `study export --json`, the REST trial pages
/// and the Pareto front (parameter values by name, without their
/// distributions).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct TrialView {
    pub number: i64,
    pub state: TrialState,
    /// Parameter values by name.
    #[schema(inline)]
    pub params: BTreeMap<String, f64>,
    /// Metric values by name; `null` unless the trial is done.
    #[schema(inline)]
    pub metrics: Option<Metrics>,
    pub error: Option<String>,
    pub wall_ms: Option<f64>,
}

pub fn trial_views(trials: &[TrialRow]) -> Vec<TrialView> {
    trials.iter().map(TrialView::from).collect()
}

impl From<&TrialRow> for TrialView {
    fn from(t: &TrialRow) -> Self {
        TrialView {
            number: t.number,
            state: t.state,
            params: t.params.clone(),
            metrics: t.metrics.clone(),
            error: t.error.clone(),
            wall_ms: t.wall_ms,
        }
    }
}

/// The columns of a trials CSV: number, state, the parameters, the
/// metrics, wall time and error.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvLayout {
    pub params: Vec<String>,
    /// Sorted.
    pub metrics: Vec<String>,
}

impl CsvLayout {
    /// The header line (with its newline).
    pub fn header(&self) -> String {
        format!(
            "number,state,{},{},wall_ms,error\n",
            self.params.join(","),
            self.metrics.join(",")
        )
    }

    /// One trial's line (with its newline).
    pub fn row(&self, r: &TrialView, out: &mut String) {
        let p: Vec<String> = self
            .params
            .iter()
            .map(|k| r.params.get(k).map_or(String::new(), |v| v.to_string()))
            .collect();
        let m: Vec<String> = self
            .metrics
            .iter()
            .map(|k| {
                r.metrics
                    .as_ref()
                    .and_then(|m| m.get(k))
                    .map_or(String::new(), |v| v.to_string())
            })
            .collect();
        let err = r.error.as_deref().unwrap_or("").replace(['"', '\n'], " ");
        let _ = writeln!(
            out,
            "{},{},{},{},{},\"{}\"",
            r.number,
            r.state,
            p.join(","),
            m.join(","),
            r.wall_ms.map_or(String::new(), |v| format!("{v:.3}")),
            err
        );
    }
}

/// The trials as CSV: number, state, every parameter (the first trial's),
/// every metric any trial has (sorted), wall time and error.
pub fn trials_csv(rows: &[TrialView]) -> String {
    let params: Vec<String> = rows
        .first()
        .map(|r| r.params.keys().cloned().collect())
        .unwrap_or_default();
    let mut metrics: Vec<String> = rows
        .iter()
        .flat_map(|r| r.metrics.iter().flat_map(|m| m.keys().cloned()))
        .collect();
    metrics.sort();
    metrics.dedup();
    let layout = CsvLayout { params, metrics };
    let mut s = layout.header();
    for r in rows {
        layout.row(r, &mut s);
    }
    s
}
