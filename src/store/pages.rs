//! Reading a study's trials a page at a time: in number order (a range of
//! the (study, number) index), sorted by one of the study's first two
//! objectives (its typed column's index) or by any other metric (the
//! stored JSON), keyset pages for the exports, and the counts and ranges
//! that pages and plots need.

use super::rows::{stored_params, trial_state, TrialRow};
use super::{Backend, Store, StoreError};
use crate::study::order_amplitudes::OrderAmplitudes;
use sqlx::Row;

/// The typed objective columns, by the objective's place in its spec.
const OBJECTIVE_COLUMNS: [&str; 2] = ["objective_0", "objective_1"];

/// What a density plot needs of a trial: its number, its parameters and
/// the values of its study's first two objectives (`None` unless it is
/// done with a finite value).
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPoint {
    pub number: i64,
    pub params: crate::study::Params,
    pub objectives: [Option<f64>; 2],
}

/// Trial numbers per query of a read by number on SQLite (1001
/// parameters: inside the 32 766 of the SQLite that sqlx builds in).
const NUMBERS_CHUNK: usize = 1000;

/// The `$columns` of study `$id`'s trials numbered `$numbers` (those that
/// do not exist are left out; each once), in number order, each
/// row made by the macro `$make` (a `Result`). On SQLite in IN lists; on
/// PostgreSQL one lateral lookup of the (study_id, number) index a number:
/// a long IN list, or a plain join, leaves the plan to the table's
/// statistics, which after a bulk write (before autovacuum analyses it)
/// chose a scan of the whole study (155 ms a list of 1000 at 100 000
/// trials; 134 ms for all 20 000 numbers as lookups).
macro_rules! numbered_rows {
    ($store:expr, $id:expr, $numbers:expr, $columns:expr, $make:ident) => {{
        let mut numbers: Vec<i64> = $numbers.to_vec();
        numbers.sort_unstable();
        numbers.dedup();
        let mut out = Vec::with_capacity(numbers.len());
        match &$store.backend {
            Backend::Sqlite(pool) => {
                for chunk in numbers.chunks(NUMBERS_CHUNK) {
                    let marks: Vec<String> =
                        (0..chunk.len()).map(|i| format!("${}", i + 2)).collect();
                    let sql = format!(
                        "SELECT {} FROM trials WHERE study_id = $1 AND number IN ({}) ORDER BY number",
                        $columns,
                        marks.join(", ")
                    );
                    let mut q = sqlx::query(&sql).bind($id);
                    for n in chunk {
                        q = q.bind(*n);
                    }
                    for r in q.fetch_all(pool).await? {
                        out.push($make!(&r)?);
                    }
                }
            }
            Backend::Postgres(pool) => {
                let sql = format!(
                    "SELECT t.* FROM UNNEST(CAST($2 AS BIGINT[])) AS s(number)
                     CROSS JOIN LATERAL (SELECT {} FROM trials WHERE study_id = $1 AND number = s.number LIMIT 1) AS t
                     ORDER BY t.number",
                    $columns
                );
                for r in sqlx::query(&sql).bind($id).bind(&numbers).fetch_all(pool).await? {
                    out.push($make!(&r)?);
                }
            }
        }
        out
    }};
}

/// A [`TrialPoint`] from `SELECT number, params, objective_0, objective_1`.
macro_rules! point_row {
    ($r:expr) => {{
        let r = $r;
        let params: String = r.try_get(1)?;
        Ok::<_, StoreError>(TrialPoint {
            number: r.try_get(0)?,
            params: stored_params(&params)?,
            objectives: [r.try_get(2)?, r.try_get(3)?],
        })
    }};
}

impl Store {
    /// A metric's value as a number, from the stored JSON text: the SQL
    /// expression (its key bound as `$2`) and the key to bind.
    fn metric_value(&self, metric: &str) -> (&'static str, String) {
        match self.backend {
            Backend::Sqlite(_) => ("json_extract(metrics, $2)", format!("$.{metric}")),
            Backend::Postgres(_) => (
                "CAST(CAST(metrics AS jsonb) ->> $2 AS DOUBLE PRECISION)",
                metric.to_string(),
            ),
        }
    }

    /// One page of a study's trials, sorted in SQL: by number, or by a
    /// metric (bound as a parameter, never interpolated) with trials that
    /// lack it last. Returns (total, page).
    pub async fn trials_page(
        &self,
        id: i64,
        offset: usize,
        limit: usize,
        metric: Option<&str>,
        desc: bool,
    ) -> Result<(i64, Vec<TrialRow>), StoreError> {
        let dir = if desc { "DESC" } else { "ASC" };
        if let Some(m) = metric {
            let spec = self.stored_spec(id).await?;
            let typed = spec.objectives.iter().take(OBJECTIVE_COLUMNS.len());
            if let Some(k) = typed.into_iter().position(|o| o.metric == m) {
                return self
                    .objective_page(id, OBJECTIVE_COLUMNS[k], offset, limit, dir)
                    .await;
            }
        }
        // The metric's value as a number, from the stored JSON text.
        let (value, key) = match metric {
            Some(m) => {
                let (value, key) = self.metric_value(m);
                (value, Some(key))
            }
            None => ("", None),
        };
        // In number order a page is a range of numbers (a study's trials
        // are numbered 0, 1, 2, ... as they are created, none ever deleted:
        // the row at offset k is trial k), read through the (study_id,
        // number) index whatever the offset; SQL's OFFSET would walk every
        // row before it.
        let total = self.trials_count(id).await?;
        let sql = match key {
            Some(_) => format!(
                "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1
                 ORDER BY {value} IS NULL, {value} {dir}, number LIMIT $3 OFFSET $4"
            ),
            None if desc => "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1
                 AND number <= $3 ORDER BY number DESC LIMIT $2"
                .to_string(),
            None => "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1
                 AND number >= $3 ORDER BY number LIMIT $2"
                .to_string(),
        };
        let from = if desc {
            total - 1 - offset as i64
        } else {
            offset as i64
        };
        with_pool!(self, pool => {
            let q = sqlx::query(&sql).bind(id);
            let rows = match &key {
                Some(key) => q.bind(key).bind(limit as i64).bind(offset as i64),
                None => q.bind(limit as i64).bind(from),
            }
            .fetch_all(pool)
            .await?;
            let page = rows.iter().map(|r| trial_row!(r)).collect::<Result<Vec<_>, _>>()?;
            Ok((total, page))
        })
    }

    /// A page sorted by one of the study's first two objectives, read
    /// through its typed column's index: the trials with a value in `dir`
    /// order (ties by number), then those without (failed, not yet done)
    /// by number; the same order as the JSON sort of any other metric.
    async fn objective_page(
        &self,
        id: i64,
        column: &str,
        offset: usize,
        limit: usize,
        dir: &str,
    ) -> Result<(i64, Vec<TrialRow>), StoreError> {
        let total = self.trials_count(id).await?;
        let valued = format!(
            "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1 AND {column} IS NOT NULL
             ORDER BY {column} {dir}, number LIMIT $2 OFFSET $3"
        );
        let count =
            format!("SELECT COUNT(*) FROM trials WHERE study_id = $1 AND {column} IS NOT NULL");
        let rest = format!(
            "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1 AND {column} IS NULL
             ORDER BY number LIMIT $2 OFFSET $3"
        );
        with_pool!(self, pool => {
            let rows = sqlx::query(&valued)
                .bind(id)
                .bind(limit as i64)
                .bind(offset as i64)
                .fetch_all(pool)
                .await?;
            let mut page = rows.iter().map(|r| trial_row!(r)).collect::<Result<Vec<_>, _>>()?;
            if page.len() < limit {
                // The page runs past the trials with a value.
                let n: i64 = sqlx::query_scalar(&count).bind(id).fetch_one(pool).await?;
                let rows = sqlx::query(&rest)
                    .bind(id)
                    .bind((limit - page.len()) as i64)
                    .bind((offset as i64 - n).max(0))
                    .fetch_all(pool)
                    .await?;
                for r in &rows {
                    page.push(trial_row!(r)?);
                }
            }
            Ok((total, page))
        })
    }

    /// Up to `limit` trials numbered above `after` (from the first when
    /// `None`), in number order: a keyset page, as cheap at the end of a
    /// million trials as at the start.
    pub async fn trials_after(
        &self,
        id: i64,
        after: Option<i64>,
        limit: usize,
    ) -> Result<Vec<TrialRow>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query(
                "SELECT number, state, params, metrics, error, wall_ms FROM trials WHERE study_id = $1 AND number > $2
                 ORDER BY number LIMIT $3",
            )
            .bind(id)
            .bind(after.unwrap_or(-1))
            .bind(limit as i64)
            .fetch_all(pool)
            .await?;
            rows.iter().map(|r| trial_row!(r)).collect()
        })
    }

    /// The points of the trials numbered `numbers` (those that exist), in
    /// number order: the typed columns and the parameters, no metrics.
    pub async fn trial_points(
        &self,
        id: i64,
        numbers: &[i64],
    ) -> Result<Vec<TrialPoint>, StoreError> {
        Ok(numbered_rows!(
            self,
            id,
            numbers,
            "number, params, objective_0, objective_1",
            point_row
        ))
    }

    /// The trials of study `id` with these numbers, by number (those that
    /// do not exist are left out).
    pub async fn trials_numbered(
        &self,
        id: i64,
        numbers: &[i64],
    ) -> Result<Vec<TrialRow>, StoreError> {
        Ok(numbered_rows!(
            self,
            id,
            numbers,
            "number, state, params, metrics, error, wall_ms",
            trial_row
        ))
    }

    /// Trial `number`'s stored order amplitudes: `None` when it has none
    /// (not done, failed, or stored before they were kept).
    pub async fn order_amplitudes(
        &self,
        id: i64,
        number: i64,
    ) -> Result<Option<OrderAmplitudes>, StoreError> {
        let bytes: Option<Vec<u8>> = with_pool!(self, pool => {
            sqlx::query("SELECT order_amplitudes FROM trials WHERE study_id = $1 AND number = $2")
                .bind(id)
                .bind(number)
                .fetch_optional(pool)
                .await?
                .map(|r| r.try_get(0))
                .transpose()?
                .flatten()
        });
        bytes
            .map(|b| {
                OrderAmplitudes::decode(&b).map_err(|e| StoreError::Corrupt {
                    what: "order amplitudes",
                    value: e,
                })
            })
            .transpose()
    }

    /// The least and the greatest value of the study's objective number
    /// `k` (0 or 1) over its completed trials (`None` when none has one,
    /// or the study has no such objective): the extents of a density plot
    /// before its trials stream. Read at the two ends of the typed
    /// column's index.
    pub async fn objective_range(
        &self,
        id: i64,
        k: usize,
    ) -> Result<Option<(f64, f64)>, StoreError> {
        let Some(column) = OBJECTIVE_COLUMNS.get(k) else {
            return Ok(None);
        };
        // (Two subqueries: each of MIN and MAX alone reads one end.)
        let sql = format!(
            "SELECT (SELECT MIN({column}) FROM trials WHERE study_id = $1), (SELECT MAX({column}) FROM trials WHERE study_id = $1)"
        );
        with_pool!(self, pool => {
            let r = sqlx::query(&sql).bind(id).fetch_one(pool).await?;
            let (lo, hi): (Option<f64>, Option<f64>) = (r.try_get(0)?, r.try_get(1)?);
            Ok(lo.zip(hi))
        })
    }

    /// The metric names any trial of the study has, sorted (the database
    /// reads the keys; nothing but the names comes back).
    pub async fn metric_names(&self, id: i64) -> Result<Vec<String>, StoreError> {
        let sql = match self.backend {
            Backend::Sqlite(_) => {
                "SELECT DISTINCT j.key FROM trials t, json_each(t.metrics) j WHERE t.study_id = $1 AND t.metrics IS NOT NULL"
            }
            Backend::Postgres(_) => {
                "SELECT DISTINCT jsonb_object_keys(CAST(metrics AS jsonb)) FROM trials WHERE study_id = $1 AND metrics IS NOT NULL"
            }
        };
        let mut names: Vec<String> = with_pool!(self, pool => {
            let rows = sqlx::query(sql).bind(id).fetch_all(pool).await?;
            rows.iter().map(|r| r.try_get(0)).collect::<Result<Vec<String>, _>>()?
        });
        names.sort();
        Ok(names)
    }

    /// How many trials the study holds (created, in any state): its
    /// highest number plus one (numbers run 0, 1, 2, ... as trials are
    /// created), one index lookup where COUNT(*) reads every row.
    pub async fn trials_count(&self, id: i64) -> Result<i64, StoreError> {
        with_pool!(self, pool => {
            Ok(sqlx::query("SELECT COALESCE(MAX(number) + 1, 0) FROM trials WHERE study_id = $1")
                .bind(id)
                .fetch_one(pool)
                .await?
                .try_get(0)?)
        })
    }
}
