//! The `trials` and `artifacts` tables: claiming trials, writing their
//! outcomes exactly once, and reading them back (paged and sorted in SQL).

use super::ranks::{open_ranking, write_ranking, Open};
use super::rows::{stored_params, trial_state, Claimed, TrialAttempts, TrialRow};
use super::{Backend, Store, StoreError};
use crate::study::run::TrialOrders;
use crate::study::{Artifacts, Outcome, StudySpec};
use sqlx::Row;
use std::sync::Arc;

/// The outcomes of one study's trials in a written batch: (trial number,
/// outcome).
#[derive(Debug, Clone)]
pub struct StudyOutcomes {
    pub study_id: i64,
    pub outcomes: Vec<(i64, Outcome)>,
}

/// A completed trial's row as written: number, metrics JSON, wall time, typed
/// objectives and order amplitudes.
type Written<'a> = (i64, &'a str, f64, [Option<f64>; 2], Option<Vec<u8>>);

/// Add to a study's progress: trials done ($1) and of them failed ($2), of
/// study $3.
pub(super) const ADD_PROGRESS: &str =
    "UPDATE studies SET trials_done = trials_done + $1, trials_failed = trials_failed + $2 WHERE id = $3";

/// Completed trials written by one statement, at most (6 parameters each,
/// 1539 in all: inside PostgreSQL's 65 535 and the 32 766 of the SQLite
/// that sqlx builds in, not SQLite's oldest limit of 999).
const WRITE_CHUNK: usize = 256;

/// Write a trial's plot data (replacing any) inside `$tx`.
macro_rules! insert_artifacts {
    ($tx:expr, $trial:expr, $artifacts:expr) => {{
        let a: &Artifacts = $artifacts;
        sqlx::query(
            "INSERT INTO artifacts (trial_id, te_peaks, accel_peaks, te_trace, te_spectrum, orders) VALUES ($1, $2, $3, $4, $5, $6)
             ON CONFLICT (trial_id) DO UPDATE SET te_peaks = excluded.te_peaks, accel_peaks = excluded.accel_peaks,
             te_trace = excluded.te_trace, te_spectrum = excluded.te_spectrum, orders = excluded.orders",
        )
        .bind($trial)
        .bind(serde_json::to_string(&a.te_peaks)?)
        .bind(serde_json::to_string(&a.accel_peaks)?)
        .bind(serde_json::to_string(&a.te_trace)?)
        .bind(serde_json::to_string(&a.te_spectrum)?)
        .bind(serde_json::to_string(&a.orders)?)
        .execute(&mut *$tx)
        .await?;
    }};
}

impl Store {
    /// Study `id`'s spec as stored (read and parsed once, then kept).
    pub(super) async fn stored_spec(&self, id: i64) -> Result<Arc<StudySpec>, StoreError> {
        if let Some(spec) = self.specs.lock().expect("specs cache").get(&id) {
            return Ok(spec.clone());
        }
        let spec = Arc::new(self.study(id).await?.spec()?);
        self.specs
            .lock()
            .expect("specs cache")
            .insert(id, spec.clone());
        Ok(spec)
    }

    /// Claim up to `limit` WAITING trials, lowest study and number first,
    /// in one atomic statement: of study `only` if given, else of any study
    /// that is waiting or running. Each claim counts an attempt.
    pub async fn claim(
        &self,
        only: Option<i64>,
        limit: usize,
        worker: &str,
    ) -> Result<Vec<Claimed>, StoreError> {
        // PostgreSQL: lock the chosen rows and skip rows another worker is
        // claiming at this instant. SQLite: writers are serialised anyway.
        let lock = match self.backend {
            Backend::Sqlite(_) => "",
            Backend::Postgres(_) => "FOR UPDATE OF t SKIP LOCKED",
        };
        let sql = format!(
            "UPDATE trials SET state = 'RUNNING', started_at = {now}, heartbeat_at = {now}, worker = $1, attempts = attempts + 1
             WHERE id IN (SELECT t.id FROM trials t JOIN studies s ON s.id = t.study_id
                          WHERE t.state = 'WAITING' AND s.state IN ('WAITING', 'RUNNING') AND ($2 = 0 OR t.study_id = $2)
                          ORDER BY t.study_id, t.number LIMIT $3 {lock})
             RETURNING study_id, number, params, started_at",
            now = self.now_text()
        );
        let mut out: Vec<Claimed> = with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let rows = sqlx::query(&sql)
                .bind(worker)
                .bind(only.unwrap_or(0))
                .bind(limit as i64)
                .fetch_all(&mut *tx)
                .await?;
            let mut out = Vec::with_capacity(rows.len());
            // The claim's own time, for the studies it starts.
            let mut stamp: Option<String> = None;
            for r in &rows {
                stamp = Some(r.try_get(3)?);
                let params: String = r.try_get(2)?;
                out.push(Claimed {
                    study_id: r.try_get(0)?,
                    number: r.try_get(1)?,
                    params: stored_params(&params)?,
                });
            }
            let mut studies: Vec<i64> = out.iter().map(|c| c.study_id).collect();
            studies.dedup();
            for study in studies {
                sqlx::query(
                    "UPDATE studies SET state = 'RUNNING', started_at = COALESCE(started_at, $1) WHERE id = $2 AND state = 'WAITING'",
                )
                .bind(stamp.as_deref())
                .bind(study)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await?;
            out
        });
        out.sort_by_key(|c| (c.study_id, c.number));
        Ok(out)
    }

    /// Write a batch of outcomes, per study, and the studies' progress in
    /// one transaction. Only trials that `worker` still holds are written
    /// (a claim the reaper gave away is dropped); returns how many were.
    pub async fn complete(&self, worker: &str, batch: &[StudyOutcomes]) -> Result<u64, StoreError> {
        let mut encoded = Vec::new();
        for StudyOutcomes {
            study_id: study,
            outcomes,
        } in batch
        {
            for (number, outcome) in outcomes {
                let e = match outcome {
                    Outcome::Complete {
                        metrics,
                        artifacts,
                        wall_ms,
                    } => (
                        *study,
                        *number,
                        Ok((serde_json::to_string(metrics)?, metrics, artifacts)),
                        *wall_ms,
                    ),
                    Outcome::Failed { error, wall_ms } => {
                        (*study, *number, Err(error.clone()), *wall_ms)
                    }
                };
                encoded.push(e);
            }
        }
        // The studies whose rankings this batch updates, in id order (on
        // PostgreSQL each is locked in that order: no two writers deadlock).
        let mut ranked_studies: Vec<i64> = batch
            .iter()
            .filter(|b| {
                b.outcomes
                    .iter()
                    .any(|(_, o)| matches!(o, Outcome::Complete { .. }))
            })
            .map(|b| b.study_id)
            .collect();
        ranked_studies.sort_unstable();
        ranked_studies.dedup();
        let lock = match self.backend {
            Backend::Sqlite(_) => "",
            Backend::Postgres(_) => "FOR UPDATE",
        };
        let clock = format!("SELECT {}", self.now_text());
        let blob = match self.backend {
            Backend::Sqlite(_) => "BLOB",
            Backend::Postgres(_) => "BYTEA",
        };
        // By id: the rankings are opened (and locked) in this order.
        let mut specs = std::collections::BTreeMap::new();
        for &study in &ranked_studies {
            specs.insert(study, self.stored_spec(study).await?);
        }
        // The completed trials of each study, in chunks: one UPDATE each.
        let mut chunks: Vec<(i64, Vec<Written>)> = Vec::new();
        for (study, number, result, wall_ms) in &encoded {
            let Ok((metrics_json, metrics, artifacts)) = result else {
                continue;
            };
            // Not finite is not stored (as in the JSON, where it is null).
            let typed = specs.get(study).map_or([None, None], |spec| {
                std::array::from_fn(|k| {
                    spec.objectives
                        .get(k)
                        .and_then(|o| metrics.get(&o.metric).copied())
                        .filter(|v| v.is_finite())
                })
            });
            // Every trial's order amplitudes, whatever keeps its plot data.
            let amplitudes = artifacts
                .orders
                .as_ref()
                .map(|o| crate::study::order_amplitudes::OrderAmplitudes::of(o).encode());
            let row = (*number, metrics_json.as_str(), *wall_ms, typed, amplitudes);
            match chunks.last_mut() {
                Some((s, rows)) if s == study && rows.len() < WRITE_CHUNK => rows.push(row),
                _ => chunks.push((*study, vec![row])),
            }
        }
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            // One time for the batch, the database's.
            let finished: String = sqlx::query_scalar(&clock).fetch_one(&mut *tx).await?;
            // First the trials' rows, each locked by its own writer only;
            // the studies' rows, which every writer of a study updates,
            // are locked last (in id order), so that they are held for the
            // shortest time: writers of one study queue only for the
            // ranking, the progress and the commit.
            let mut written: std::collections::HashMap<(i64, i64), i64> = Default::default();
            for (study, rows) in &chunks {
                // (SQLite names no VALUES columns: a union of selects.)
                let tuples: Vec<String> = (0..rows.len())
                    .map(|n| {
                        let p = 4 + 6 * n;
                        format!(
                            "SELECT CAST(${} AS BIGINT) AS number, CAST(${} AS TEXT) AS metrics, CAST(${} AS DOUBLE PRECISION) AS wall_ms,
                             CAST(${} AS DOUBLE PRECISION) AS o0, CAST(${} AS DOUBLE PRECISION) AS o1, CAST(${} AS {blob}) AS oa",
                            p,
                            p + 1,
                            p + 2,
                            p + 3,
                            p + 4,
                            p + 5
                        )
                    })
                    .collect();
                let sql = format!(
                    "UPDATE trials SET state = 'COMPLETE', metrics = v.metrics, error = NULL, wall_ms = v.wall_ms, finished_at = $1,
                     objective_0 = v.o0, objective_1 = v.o1, order_amplitudes = v.oa
                     FROM ({}) AS v
                     WHERE trials.study_id = $2 AND trials.number = v.number AND trials.state = 'RUNNING' AND trials.worker = $3
                     RETURNING trials.number, trials.id",
                    tuples.join(" UNION ALL ")
                );
                let mut q = sqlx::query(&sql).bind(&finished).bind(study).bind(worker);
                for (number, metrics_json, wall_ms, [o0, o1], oa) in rows {
                    q = q.bind(number).bind(*metrics_json).bind(wall_ms).bind(o0).bind(o1).bind(oa.as_deref());
                }
                for r in q.fetch_all(&mut *tx).await? {
                    written.insert((*study, r.try_get(0)?), r.try_get(1)?);
                }
            }
            let mut progress: std::collections::BTreeMap<i64, (i64, i64)> = Default::default();
            for (study, number, result, wall_ms) in &encoded {
                if let Err(error) = result {
                    let n = sqlx::query(
                        "UPDATE trials SET state = 'FAIL', error = $1, wall_ms = $2, finished_at = $3
                         WHERE study_id = $4 AND number = $5 AND state = 'RUNNING' AND worker = $6",
                    )
                    .bind(error)
                    .bind(wall_ms)
                    .bind(&finished)
                    .bind(study)
                    .bind(number)
                    .bind(worker)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                    if n == 1 {
                        let e = progress.entry(*study).or_default();
                        e.0 += 1;
                        e.1 += 1;
                    }
                }
            }
            let mut rankings: std::collections::BTreeMap<i64, Option<Open>> = Default::default();
            for (study, spec) in &specs {
                let open = open_ranking!(tx, lock, *study, spec);
                rankings.insert(*study, open);
            }
            // In the batch's order, as they were offered before.
            for (study, number, result, _) in &encoded {
                let (Ok((_, metrics, artifacts)), Some(trial)) = (result, written.get(&(*study, *number))) else {
                    continue;
                };
                // A study ranked as it is written keeps the plot data of
                // the trials that lead (or of all, if its spec says so);
                // an older study keeps all.
                let keep = match rankings.get_mut(study) {
                    Some(Some(open)) => open.offer(*number, metrics),
                    _ => true,
                };
                if keep {
                    insert_artifacts!(tx, *trial, artifacts);
                }
                progress.entry(*study).or_default().0 += 1;
            }
            for (study, open) in &rankings {
                if let Some(open) = open {
                    write_ranking!(tx, *study, open);
                }
            }
            let mut total = 0i64;
            for (study, (done, failed)) in &progress {
                sqlx::query(ADD_PROGRESS)
                    .bind(done)
                    .bind(failed)
                    .bind(study)
                    .execute(&mut *tx)
                    .await?;
                total += done;
            }
            sqlx::query("UPDATE workers SET trials_done = trials_done + $1, heartbeat_at = $2 WHERE name = $3")
                .bind(total)
                .bind(&finished)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(total as u64)
        })
    }

    /// Store a trial's plot data (a trial opened that had none: recomputed,
    /// it is kept from then on). Returns false when the study has no such
    /// trial.
    pub async fn put_artifacts(
        &self,
        id: i64,
        number: i64,
        artifacts: &Artifacts,
    ) -> Result<bool, StoreError> {
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let trial: Option<i64> = sqlx::query(
                "SELECT id FROM trials WHERE study_id = $1 AND number = $2 AND state = 'COMPLETE'",
            )
            .bind(id)
            .bind(number)
            .fetch_optional(&mut *tx)
            .await?
            .map(|r| r.try_get(0))
            .transpose()?;
            if let Some(trial) = trial {
                insert_artifacts!(tx, trial, artifacts);
            }
            tx.commit().await?;
            Ok(trial.is_some())
        })
    }

    pub async fn trials(&self, id: i64) -> Result<Vec<TrialRow>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1 ORDER BY number")
                .bind(id)
                .fetch_all(pool)
                .await?;
            rows.iter().map(|r| trial_row!(r)).collect()
        })
    }

    /// Claims per trial number (for audits: a trial run once has 1).
    pub async fn attempts(&self, id: i64) -> Result<Vec<TrialAttempts>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT number, attempts FROM trials WHERE study_id = $1 ORDER BY number")
                .bind(id)
                .fetch_all(pool)
                .await?;
            rows.iter()
                .map(|r| {
                    Ok(TrialAttempts {
                        number: r.try_get(0)?,
                        attempts: r.try_get(1)?,
                    })
                })
                .collect()
        })
    }

    pub async fn artifacts(&self, id: i64, number: i64) -> Result<Option<Artifacts>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query(
                "SELECT a.te_peaks, a.accel_peaks, a.te_trace, a.te_spectrum, a.orders FROM artifacts a JOIN trials t ON t.id = a.trial_id
                 WHERE t.study_id = $1 AND t.number = $2",
            )
            .bind(id)
            .bind(number)
            .fetch_optional(pool)
            .await?;
            Ok(match row {
                Some(r) => {
                    let text: [String; 4] = [r.try_get(0)?, r.try_get(1)?, r.try_get(2)?, r.try_get(3)?];
                    let orders: Option<String> = r.try_get(4)?;
                    Some(Artifacts {
                        te_peaks: serde_json::from_str(&text[0])?,
                        accel_peaks: serde_json::from_str(&text[1])?,
                        te_trace: serde_json::from_str(&text[2])?,
                        te_spectrum: serde_json::from_str(&text[3])?,
                        orders: orders.map(|o| serde_json::from_str(&o)).transpose()?.flatten(),
                    })
                }
                None => None,
            })
        })
    }

    /// The orders of every done trial of a study, by trial number (one
    /// query; `None` for trials stored before order analysis).
    pub async fn trial_orders(
        &self,
        id: i64,
    ) -> Result<Vec<(i64, Option<TrialOrders>)>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(
                "SELECT t.number, a.orders FROM artifacts a JOIN trials t ON t.id = a.trial_id
                 WHERE t.study_id = $1 ORDER BY t.number",
            )
            .bind(id)
            .fetch_all(pool)
            .await?;
            rows.iter()
                .map(|r| {
                    let orders: Option<String> = r.try_get(1)?;
                    Ok((
                        r.try_get(0)?,
                        orders.map(|o| serde_json::from_str(&o)).transpose()?.flatten(),
                    ))
                })
                .collect()
        })
    }
}
