//! The `grade_comparisons` table: comparisons kept as JSON (a grade list
//! stored finished; manufacturing options stored `running` and finished in
//! the background), and `comparison_samples`, every evaluated sample of an
//! options comparison.

use super::{Backend, Store, StoreError};
use crate::study::grades::{GradeComparison, GradeComparisonSpec};
use crate::study::manufacturing::{SampleRow, Summary};
use sqlx::Row;

/// A grade comparison as stored: its request and its result (None while
/// it runs, or when it failed: then `error` says why).
#[derive(Debug, Clone)]
pub struct StoredComparison {
    pub id: i64,
    pub name: String,
    pub spec: GradeComparisonSpec,
    pub result: Option<GradeComparison>,
    /// `running`, `complete` or `failed`.
    pub status: String,
    pub error: Option<String>,
    /// Samples stored so far (options comparisons).
    pub samples_done: i64,
}

/// A comparison as the index lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonListed {
    pub id: i64,
    pub name: String,
    pub status: String,
    pub options: bool,
}

impl Store {
    /// Store a finished grade comparison; returns its id.
    pub async fn save_grade_comparison(
        &self,
        spec: &GradeComparisonSpec,
        result: &GradeComparison,
    ) -> Result<i64, StoreError> {
        let spec = &spec.clone().with_stored_defaults();
        let (spec_json, result_json) =
            (serde_json::to_string(spec)?, serde_json::to_string(result)?);
        let sql = format!(
            "INSERT INTO grade_comparisons (name, spec, result, created_at) VALUES ($1, $2, $3, {}) RETURNING id",
            self.now_text()
        );
        with_pool!(self, pool => {
            Ok(sqlx::query(&sql)
                .bind(&spec.name)
                .bind(&spec_json)
                .bind(&result_json)
                .fetch_one(pool)
                .await?
                .try_get(0)?)
        })
    }

    /// Store an options comparison to be run in the background; returns its id.
    pub async fn create_options_comparison(
        &self,
        spec: &GradeComparisonSpec,
    ) -> Result<i64, StoreError> {
        let spec = &spec.clone().with_stored_defaults();
        let spec_json = serde_json::to_string(spec)?;
        let sql = format!(
            "INSERT INTO grade_comparisons (name, spec, result, created_at, status) VALUES ($1, $2, 'null', {}, 'running') RETURNING id",
            self.now_text()
        );
        with_pool!(self, pool => {
            Ok(sqlx::query(&sql)
                .bind(&spec.name)
                .bind(&spec_json)
                .fetch_one(pool)
                .await?
                .try_get(0)?)
        })
    }

    /// A stored grade comparison.
    pub async fn grade_comparison(&self, id: i64) -> Result<StoredComparison, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query("SELECT name, spec, result, status, error, (SELECT COUNT(*) FROM comparison_samples WHERE comparison_id = $1) FROM grade_comparisons WHERE id = $1")
                .bind(id)
                .fetch_optional(pool)
                .await?
                .ok_or(StoreError::NotFound {
                    what: "grade comparison",
                    id,
                })?;
            let (spec, result): (String, String) = (row.try_get(1)?, row.try_get(2)?);
            Ok(StoredComparison {
                id,
                name: row.try_get(0)?,
                spec: serde_json::from_str::<GradeComparisonSpec>(&spec)?.as_stored(),
                result: serde_json::from_str(&result)?,
                status: row.try_get(3)?,
                error: row.try_get(4)?,
                samples_done: row.try_get(5)?,
            })
        })
    }

    /// Every stored comparison, newest first: (id, name, status, whether
    /// it compares manufacturing options), for the dashboard's index.
    pub async fn comparisons_list(&self) -> Result<Vec<ComparisonListed>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT id, name, status, spec FROM grade_comparisons ORDER BY id DESC")
                .fetch_all(pool)
                .await?;
            rows.iter()
                .map(|r| {
                    let spec: String = r.try_get(3)?;
                    let spec: GradeComparisonSpec = serde_json::from_str(&spec)?;
                    Ok(ComparisonListed {
                        id: r.try_get(0)?,
                        name: r.try_get(1)?,
                        status: r.try_get(2)?,
                        options: spec.is_options(),
                    })
                })
                .collect()
        })
    }

    /// Options comparisons a previous process left running.
    pub async fn running_comparisons(&self) -> Result<Vec<i64>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT id FROM grade_comparisons WHERE status = 'running' ORDER BY id")
                .fetch_all(pool)
                .await?;
            rows.iter().map(|r| Ok(r.try_get(0)?)).collect()
        })
    }

    /// Keep what a comparison's result needs besides its samples.
    pub async fn set_comparison_summary(
        &self,
        id: i64,
        summary: &Summary,
    ) -> Result<(), StoreError> {
        let json = serde_json::to_string(summary)?;
        with_pool!(self, pool => {
            sqlx::query("UPDATE grade_comparisons SET summary = $1 WHERE id = $2")
                .bind(&json)
                .bind(id)
                .execute(pool)
                .await?;
            Ok(())
        })
    }

    /// A comparison's stored summary inputs, if any.
    pub async fn comparison_summary(&self, id: i64) -> Result<Option<Summary>, StoreError> {
        with_pool!(self, pool => {
            let row = sqlx::query("SELECT summary FROM grade_comparisons WHERE id = $1")
                .bind(id)
                .fetch_one(pool)
                .await?;
            let json: Option<String> = row.try_get(0)?;
            Ok(json.map(|j| serde_json::from_str(&j)).transpose()?)
        })
    }

    /// Store evaluated samples (each once: a sample stored twice, by a
    /// process that resumed, keeps its first row, which is the same).
    pub async fn add_comparison_samples(
        &self,
        id: i64,
        rows: &[SampleRow],
    ) -> Result<(), StoreError> {
        let bodies: Vec<String> = rows
            .iter()
            .map(serde_json::to_string)
            .collect::<Result<_, _>>()?;
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            for (r, body) in rows.iter().zip(&bodies) {
                sqlx::query("INSERT INTO comparison_samples (comparison_id, option_index, sample, metric, body) VALUES ($1, $2, $3, $4, $5) ON CONFLICT DO NOTHING")
                    .bind(id)
                    .bind(r.option as i64)
                    .bind(r.sample as i64)
                    .bind(r.metric)
                    .bind(body)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            Ok(())
        })
    }

    /// Every stored sample of a comparison, by option then sample.
    pub async fn comparison_samples(&self, id: i64) -> Result<Vec<SampleRow>, StoreError> {
        with_pool!(self, pool => {
            let rows = sqlx::query("SELECT body FROM comparison_samples WHERE comparison_id = $1 ORDER BY option_index, sample")
                .bind(id)
                .fetch_all(pool)
                .await?;
            rows.iter()
                .map(|r| {
                    let body: String = r.try_get(0)?;
                    Ok(serde_json::from_str(&body)?)
                })
                .collect()
        })
    }

    /// Finish a comparison with its result.
    pub async fn finish_comparison(
        &self,
        id: i64,
        result: &GradeComparison,
    ) -> Result<(), StoreError> {
        let json = serde_json::to_string(result)?;
        with_pool!(self, pool => {
            sqlx::query("UPDATE grade_comparisons SET result = $1, status = 'complete' WHERE id = $2")
                .bind(&json)
                .bind(id)
                .execute(pool)
                .await?;
            Ok(())
        })
    }

    /// Mark a comparison failed, with why (its samples stay).
    pub async fn fail_comparison(&self, id: i64, error: &str) -> Result<(), StoreError> {
        with_pool!(self, pool => {
            sqlx::query("UPDATE grade_comparisons SET status = 'failed', error = $1 WHERE id = $2")
                .bind(error)
                .bind(id)
                .execute(pool)
                .await?;
            Ok(())
        })
    }
}
