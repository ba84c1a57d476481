//! The `studies` table: creating a study with all its trials, reading
//! studies, and moving their state (start, finish, cancel).

use super::rows::{optional_time, study_state, time, StudyRow, STUDY_COLUMNS};
use super::{Backend, Store, StoreError};
use crate::study::{Params, StudySpec, StudyState};
use sqlx::Row;

/// Trials inserted per statement (4 parameters each, under SQLite's
/// oldest limit of 999).
pub(super) const INSERT_CHUNK: usize = 240;

/// Trials' parameters as stored: `{"name": value}`. The distributions are
/// the spec's, stored once with it (releases before issue 17 stored each
/// value with its distribution, `{"name": {"value": v, "distribution":
/// ...}}`, 600 bytes a trial instead of 250; both read back).
pub(super) fn encode_trials(trials: &[Params]) -> Result<Vec<String>, serde_json::Error> {
    trials.iter().map(serde_json::to_string).collect()
}

/// Insert encoded trials WAITING, numbered from `first`, in `batch`.
macro_rules! insert_trials {
    ($tx:expr, $id:expr, $first:expr, $batch:expr, $rows:expr) => {{
        let rows: &[String] = $rows;
        for (chunk_no, chunk) in rows.chunks(INSERT_CHUNK).enumerate() {
            let values: Vec<String> = (0..chunk.len())
                .map(|i| {
                    format!(
                        "(${}, ${}, ${}, ${}, 'WAITING')",
                        4 * i + 1,
                        4 * i + 2,
                        4 * i + 3,
                        4 * i + 4
                    )
                })
                .collect();
            let sql = format!(
                "INSERT INTO trials (study_id, number, params, batch, state) VALUES {}",
                values.join(", ")
            );
            let mut q = sqlx::query(&sql);
            for (i, params) in chunk.iter().enumerate() {
                q = q
                    .bind($id)
                    .bind($first + (chunk_no * INSERT_CHUNK + i) as i64)
                    .bind(params)
                    .bind($batch);
            }
            q.execute(&mut **$tx).await?;
        }
    }};
}
pub(super) use insert_trials;

impl Store {
    /// Create a study with its first trials WAITING, in one transaction:
    /// every trial of a grid, random or LHS study; the first batch of an
    /// adaptive one, whose budget is `trials_total`.
    pub async fn create_study(
        &self,
        spec: &StudySpec,
        trials: &[Params],
    ) -> Result<i64, StoreError> {
        // Stored with today's defaults spelled out (sampled control), so a
        // later default never changes what this study runs.
        let spec = &spec.clone().with_stored_defaults();
        let rows = encode_trials(trials)?;
        let spec_json = serde_json::to_string(spec)?;
        let adaptive = spec.sampler.kind.is_adaptive();
        let total = if adaptive {
            spec.sampler.trials
        } else {
            trials.len()
        };
        let batch = adaptive.then_some(0i64);
        let insert = format!(
            "INSERT INTO studies (name, spec, state, created_at, trials_total, ranked, best_line) VALUES ($1, $2, 'WAITING', {}, $3, 1, 1) RETURNING id",
            self.now_text()
        );
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let id: i64 = sqlx::query(&insert)
            .bind(&spec.name)
            .bind(&spec_json)
            .bind(total as i64)
            .fetch_one(&mut *tx)
            .await?
            .try_get(0)?;
            insert_trials!(&mut tx, id, 0i64, batch, &rows);
            tx.commit().await?;
            Ok(id)
        })
    }

    pub async fn study(&self, id: i64) -> Result<StudyRow, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies WHERE id = $1");
        with_pool!(self, pool => {
            let row = sqlx::query(&sql)
                .bind(id)
                .fetch_optional(pool)
                .await?
                .ok_or(StoreError::NotFound { what: "study", id })?;
            study_row!(&row)
        })
    }

    pub async fn studies(&self) -> Result<Vec<StudyRow>, StoreError> {
        let sql = format!("SELECT {STUDY_COLUMNS} FROM studies ORDER BY id");
        with_pool!(self, pool => {
            let rows = sqlx::query(&sql).fetch_all(pool).await?;
            rows.iter().map(|r| study_row!(r)).collect()
        })
    }

    /// Mark a study RUNNING (a cancelled or finished one stays as it is).
    pub async fn start(&self, id: i64) -> Result<(), StoreError> {
        let sql = format!(
            "UPDATE studies SET state = 'RUNNING', started_at = COALESCE(started_at, {}) WHERE id = $1 AND state IN ('WAITING', 'RUNNING')",
            self.now_text()
        );
        with_pool!(self, pool => {
            sqlx::query(&sql)
            .bind(id)
            .execute(pool)
            .await?;
        });
        Ok(())
    }

    /// Mark COMPLETE every queued or running study with no trial left
    /// waiting or running and none left to suggest (its budget created, or
    /// stopped early); returns how many.
    pub async fn finish_studies(&self) -> Result<u64, StoreError> {
        let sql = format!(
            "UPDATE studies SET state = 'COMPLETE', finished_at = {} WHERE state IN ('WAITING', 'RUNNING')
             AND NOT EXISTS (SELECT 1 FROM trials t WHERE t.study_id = studies.id AND t.state IN ('WAITING', 'RUNNING'))
             AND (stop_reason IS NOT NULL OR (SELECT COUNT(*) FROM trials t WHERE t.study_id = studies.id) >= trials_total)",
            self.now_text()
        );
        with_pool!(self, pool => {
            Ok(sqlx::query(&sql)
            .execute(pool)
            .await?
            .rows_affected())
        })
    }

    /// Cancel a study that has not finished: `Ok(false)` if it had.
    pub async fn cancel(&self, id: i64) -> Result<bool, StoreError> {
        self.study(id).await?;
        let sql = format!(
            "UPDATE studies SET state = 'CANCELLED', finished_at = {} WHERE id = $1 AND state IN ('WAITING', 'RUNNING')",
            self.now_text()
        );
        let n = with_pool!(self, pool => {
            sqlx::query(&sql)
                .bind(id)
                .execute(pool)
                .await?
                .rows_affected()
        });
        Ok(n == 1)
    }

    /// Studies queued or running, oldest first.
    pub async fn pending_studies(&self) -> Result<Vec<i64>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT id FROM studies WHERE state IN ('WAITING', 'RUNNING') ORDER BY id")
                .fetch_all(pool)
                .await?;
            rows.iter().map(|r| Ok(r.try_get(0)?)).collect()
        })
    }

    pub async fn state(&self, id: i64) -> Result<StudyState, StoreError> {
        Ok(self.study(id).await?.state)
    }

    /// Mark the study finished when no trial is left waiting or running
    /// and none is left to suggest (an adaptive study's budget created, or
    /// stopped early).
    pub async fn finish_if_done(&self, id: i64) -> Result<bool, StoreError> {
        let finish = format!(
            "UPDATE studies SET state = 'COMPLETE', finished_at = {} WHERE id = $1 AND state IN ('WAITING', 'RUNNING')",
            self.now_text()
        );
        with_pool!(self, pool => {
            let r = sqlx::query(
                "SELECT (SELECT COUNT(*) FROM trials WHERE study_id = $1 AND state IN ('WAITING', 'RUNNING')),
                        (SELECT COUNT(*) FROM trials WHERE study_id = $1) >= s.trials_total OR s.stop_reason IS NOT NULL
                 FROM studies s WHERE s.id = $1",
            )
            .bind(id)
            .fetch_optional(pool)
            .await?
            .ok_or(StoreError::NotFound { what: "study", id })?;
            let busy: i64 = r.try_get(0)?;
            let all_made: bool = r.try_get(1)?;
            let left = busy + i64::from(!all_made);
            if left == 0 {
                sqlx::query(&finish)
                    .bind(id)
                    .execute(pool)
                    .await?;
            }
            Ok(left == 0)
        })
    }
}
