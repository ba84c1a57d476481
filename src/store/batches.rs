//! The next batch of an adaptive study: which studies need one, the lease
//! that lets exactly one process suggest for a study at a time (taken over
//! when its holder stops renewing it), and the batch written with the
//! lease released in one transaction.

use super::rows::{stored_params, trial_state};
#[allow(unused_imports)]
use super::studies::INSERT_CHUNK as _;
use super::studies::{encode_trials, insert_trials, INSERT_CHUNK};
use super::{Backend, Store, StoreError};
use crate::study::ask::{next_batch, Next, Varying};
use crate::study::sampler::adaptive::Observed;
use crate::study::{Metrics, StudySpec, TrialState};
use sqlx::Row;

/// How long a suggester's lease lasts (a batch takes milliseconds; a
/// holder that died is replaced after this).
pub const LEASE_S: f64 = 10.0;

/// What one call to [`Store::suggest_next`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Suggested {
    /// Created this many trials (batch `batch`).
    Batch { batch: i64, trials: usize },
    /// Stopped the study early, for this reason.
    Stopped(String),
    /// Nothing to do: trials still queued or running, the budget created,
    /// or another process holds the lease.
    Nothing,
}

impl Store {
    /// Open adaptive studies (of `only`, if given) with no trial queued or
    /// running, fewer trials than their budget and no early stop: they
    /// need their next batch.
    pub async fn studies_needing_batch(&self, only: Option<i64>) -> Result<Vec<i64>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(
                "SELECT s.id FROM studies s WHERE s.state IN ('WAITING', 'RUNNING') AND s.stop_reason IS NULL
                   AND ($1 = 0 OR s.id = $1)
                   AND EXISTS (SELECT 1 FROM trials t WHERE t.study_id = s.id AND t.batch IS NOT NULL)
                   AND NOT EXISTS (SELECT 1 FROM trials t WHERE t.study_id = s.id AND t.state IN ('WAITING', 'RUNNING'))
                   AND (SELECT COUNT(*) FROM trials t WHERE t.study_id = s.id) < s.trials_total
                 ORDER BY s.id",
            )
            .bind(only.unwrap_or(0))
            .fetch_all(pool)
            .await?;
            rows.iter().map(|r| Ok(r.try_get(0)?)).collect()
        })
    }

    /// Suggest and create study `id`'s next batch as `holder`, if it needs
    /// one and no other process holds its lease. The batch is a function
    /// of the spec, the seed and the finished trials, so a process that
    /// takes over a dead holder's lease writes what the holder would have.
    pub async fn suggest_next(&self, id: i64, holder: &str) -> Result<Suggested, StoreError> {
        // The lease's time is the database's, whatever this machine's clock says.
        let sql = format!(
            "UPDATE studies SET suggester = $1, suggester_until = {now} + $2
             WHERE id = $3 AND state IN ('WAITING', 'RUNNING') AND stop_reason IS NULL
               AND (suggester IS NULL OR suggester = $1 OR suggester_until < {now})",
            now = self.now_s()
        );
        let taken = with_pool!(self, pool => {
            sqlx::query(&sql)
            .bind(holder)
            .bind(LEASE_S)
            .bind(id)
            .execute(pool)
            .await?
            .rows_affected()
        });
        if taken != 1 {
            return Ok(Suggested::Nothing);
        }
        let result = self.suggest_held(id).await;
        // Release the lease whatever happened (a batch written released it
        // already; this is a no-op then).
        self.release_lease(id, holder).await?;
        result
    }

    async fn release_lease(&self, id: i64, holder: &str) -> Result<(), StoreError> {
        with_pool!(self, pool => {
            sqlx::query("UPDATE studies SET suggester = NULL, suggester_until = NULL WHERE id = $1 AND suggester = $2")
                .bind(id)
                .bind(holder)
                .execute(pool)
                .await?;
        });
        Ok(())
    }

    /// Record why a study stops before its budget.
    async fn stop(&self, id: i64, reason: String) -> Result<Suggested, StoreError> {
        with_pool!(self, pool => {
            sqlx::query("UPDATE studies SET stop_reason = $1 WHERE id = $2 AND stop_reason IS NULL")
                .bind(&reason)
                .bind(id)
                .execute(pool)
                .await?;
        });
        Ok(Suggested::Stopped(reason))
    }

    async fn suggest_held(&self, id: i64) -> Result<Suggested, StoreError> {
        let row = self.study(id).await?;
        let spec: StudySpec = row.spec()?;
        type Raw = (i64, String, String, Option<String>, Option<i64>);
        let rows: Vec<Raw> = with_pool!(self, pool => {
            let rows = sqlx::query("SELECT number, state, params, metrics, batch FROM trials WHERE study_id = $1 ORDER BY number")
                .bind(id)
                .fetch_all(pool)
                .await?;
            rows.iter()
                .map(|r| Ok((r.try_get(0)?, r.try_get(1)?, r.try_get(2)?, r.try_get(3)?, r.try_get(4)?)))
                .collect::<Result<Vec<Raw>, StoreError>>()?
        });
        let mut history: Vec<(crate::study::Params, Option<Metrics>)> =
            Vec::with_capacity(rows.len());
        let mut last_batch = -1i64;
        for (k, (number, state, params, metrics, batch)) in rows.iter().enumerate() {
            let state = trial_state(state)?;
            if *number != k as i64 || !state.is_finished() {
                // A gap or an unfinished trial: not this process's turn.
                return Ok(Suggested::Nothing);
            }
            let metrics = match (state, metrics) {
                (TrialState::Done, Some(m)) => Some(serde_json::from_str::<Metrics>(m)?),
                _ => None,
            };
            last_batch = last_batch.max(batch.unwrap_or(-1));
            history.push((stored_params(params)?, metrics));
        }
        let created = history.len();
        let batch = last_batch + 1;
        let next = {
            let spec = spec.clone();
            tokio::task::spawn_blocking(move || {
                let v = Varying::of(&spec);
                let observed: Vec<Observed> = history
                    .iter()
                    .map(|(p, m)| v.observe(&spec, p, m.as_ref()))
                    .collect();
                next_batch(&spec, &observed, batch as u64)
            })
            .await
            .map_err(|e| StoreError::Corrupt {
                what: "sampler",
                value: e.to_string(),
            })?
        };
        match next {
            Next::Full => Ok(Suggested::Nothing),
            Next::Stop(reason) => self.stop(id, reason).await,
            Next::Batch(trials) if trials.is_empty() => {
                self.stop(id, "the sampler suggested nothing".into()).await
            }
            Next::Batch(trials) => {
                let encoded = encode_trials(&trials)?;
                let first = created as i64;
                let written: Result<(), StoreError> = with_pool!(self, pool => {
                    async {
                        let mut tx = pool.begin().await?;
                        insert_trials!(&mut tx, id, first, Some(batch), &encoded);
                        sqlx::query("UPDATE studies SET suggester = NULL, suggester_until = NULL WHERE id = $1")
                            .bind(id)
                            .execute(&mut *tx)
                            .await?;
                        tx.commit().await?;
                        Ok(())
                    }
                    .await
                });
                match written {
                    Ok(()) => Ok(Suggested::Batch {
                        batch,
                        trials: trials.len(),
                    }),
                    // Another process wrote the same batch first (its lease
                    // had run out): the trials exist, which is all we want.
                    Err(StoreError::Sqlx(e)) if is_unique_violation(&e) => Ok(Suggested::Nothing),
                    Err(e) => Err(e),
                }
            }
        }
    }
}

fn is_unique_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_unique_violation())
}
