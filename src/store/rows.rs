//! The rows the store hands out: studies and trials with typed states and
//! times, workers, claims. What the database keeps as text (Optuna's state
//! words, times as seconds with milliseconds) is read here once.

use super::{Backend, Store, StoreError};
use crate::study::{Metrics, Params, StudySpec, StudyState, TrialState};
use serde::Serialize;

/// A study as stored. Times are seconds since the Unix epoch.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    pub id: i64,
    pub name: String,
    pub state: StudyState,
    pub created_at: f64,
    pub started_at: Option<f64>,
    pub finished_at: Option<f64>,
    pub trials_total: i64,
    pub trials_done: i64,
    pub trials_failed: i64,
    #[serde(skip)]
    pub spec_json: String,
    /// Why an adaptive study stopped before its budget.
    pub stop_reason: Option<String>,
}

impl StudyRow {
    pub fn spec(&self) -> Result<StudySpec, StoreError> {
        Ok(serde_json::from_str::<StudySpec>(&self.spec_json)?.as_stored())
    }
}

/// A trial as stored.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRow {
    pub number: i64,
    pub state: TrialState,
    /// The parameter values by name (the stored distributions are not
    /// read back: a page of trials parsed them into JSON values for
    /// nothing, a quarter of its cost).
    pub params: Params,
    pub metrics: Option<Metrics>,
    pub error: Option<String>,
    pub wall_ms: Option<f64>,
}

/// The database's clock, never this machine's: every stored time, and
/// every judgement of a heartbeat or a lease, reads it, so that a worker
/// whose clock is minutes off is neither reaped while alive nor kept while
/// dead. As stored: seconds since the epoch with milliseconds, as text
/// (sortable, no time-zone library; earlier releases wrote the same from
/// the local clock). SQLite's database clock is the machine the file is on.
impl Store {
    /// SQL for the database's now, as stored time text.
    pub(super) fn now_text(&self) -> &'static str {
        match self.backend {
            Backend::Sqlite(_) => "printf('%.3f', (julianday('now') - 2440587.5) * 86400.0)",
            Backend::Postgres(_) => {
                "CAST(ROUND(CAST(EXTRACT(EPOCH FROM clock_timestamp()) AS NUMERIC), 3) AS TEXT)"
            }
        }
    }

    /// SQL for the database's now, seconds since the epoch (a double).
    pub(super) fn now_s(&self) -> &'static str {
        match self.backend {
            Backend::Sqlite(_) => "((julianday('now') - 2440587.5) * 86400.0)",
            Backend::Postgres(_) => {
                "CAST(EXTRACT(EPOCH FROM clock_timestamp()) AS DOUBLE PRECISION)"
            }
        }
    }
}

/// A stored time, read once: seconds since the epoch.
pub(super) fn time(text: &str) -> Result<f64, StoreError> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|t| t.is_finite())
        .ok_or_else(|| StoreError::Corrupt {
            what: "time",
            value: text.chars().take(40).collect(),
        })
}

pub(super) fn optional_time(text: Option<String>) -> Result<Option<f64>, StoreError> {
    text.as_deref().map(time).transpose()
}

/// The stored words are Optuna's; they never leave the store.
pub(super) fn study_state(stored: &str) -> Result<StudyState, StoreError> {
    Ok(match stored {
        "WAITING" => StudyState::Queued,
        "RUNNING" => StudyState::Running,
        "COMPLETE" => StudyState::Done,
        "FAIL" => StudyState::Failed,
        "CANCELLED" => StudyState::Cancelled,
        other => {
            return Err(StoreError::Corrupt {
                what: "study state",
                value: other.chars().take(40).collect(),
            })
        }
    })
}

pub(super) fn trial_state(stored: &str) -> Result<TrialState, StoreError> {
    Ok(match stored {
        "WAITING" => TrialState::Queued,
        "RUNNING" => TrialState::Running,
        "COMPLETE" => TrialState::Done,
        "FAIL" => TrialState::Failed,
        other => {
            return Err(StoreError::Corrupt {
                what: "trial state",
                value: other.chars().take(40).collect(),
            })
        }
    })
}

/// A trial handed to a worker.
#[derive(Debug, Clone)]
pub struct Claimed {
    pub study_id: i64,
    pub number: i64,
    pub params: Params,
}

/// A worker as registered, with its last heartbeat.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct WorkerRow {
    pub name: String,
    pub host: String,
    pub pid: i64,
    pub threads: i64,
    /// Seconds since the epoch.
    pub started_at: f64,
    pub heartbeat_at: f64,
    /// How long ago the last heartbeat was, by the database's clock, s.
    pub heartbeat_age_s: f64,
    pub trials_done: i64,
}

/// How many times a trial has been claimed (for audits: a trial run once
/// has 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct TrialAttempts {
    pub number: i64,
    pub attempts: i64,
}

/// The values of the trial parameters as stored: `{"name": v}`, or as
/// releases before issue 17 stored them, `{"name": {"value": v,
/// "distribution": ...}}`.
pub(super) fn stored_params(text: &str) -> Result<Params, StoreError> {
    let map: std::collections::BTreeMap<String, StoredValue> = serde_json::from_str(text)?;
    Ok(map.into_iter().map(|(k, v)| (k, v.0)).collect())
}

/// One stored parameter value, bare or in its older object (whose
/// distribution serde skips without building it).
struct StoredValue(f64);

impl<'de> serde::Deserialize<'de> for StoredValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = StoredValue;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number, or an object with a number \"value\"")
            }
            fn visit_f64<E>(self, v: f64) -> Result<StoredValue, E> {
                Ok(StoredValue(v))
            }
            fn visit_u64<E>(self, v: u64) -> Result<StoredValue, E> {
                Ok(StoredValue(v as f64))
            }
            fn visit_i64<E>(self, v: i64) -> Result<StoredValue, E> {
                Ok(StoredValue(v as f64))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<StoredValue, A::Error> {
                let mut value = None;
                while let Some(key) = map.next_key::<std::borrow::Cow<'de, str>>()? {
                    if key == "value" {
                        value = Some(map.next_value::<f64>()?);
                    } else {
                        map.next_value::<serde::de::IgnoredAny>()?;
                    }
                }
                value
                    .map(StoredValue)
                    .ok_or_else(|| serde::de::Error::missing_field("value"))
            }
        }
        d.deserialize_any(Visit)
    }
}

/// A trial from `SELECT number, state, params, metrics, error, wall_ms`.
macro_rules! trial_row {
    ($r:expr) => {{
        let r = $r;
        let metrics: Option<String> = r.try_get(3)?;
        let params: String = r.try_get(2)?;
        Ok::<_, StoreError>(TrialRow {
            number: r.try_get(0)?,
            state: trial_state(r.try_get(1)?)?,
            params: stored_params(&params)?,
            metrics: metrics.map(|m| serde_json::from_str(&m)).transpose()?,
            error: r.try_get(4)?,
            wall_ms: r.try_get(5)?,
        })
    }};
}

pub(super) const STUDY_COLUMNS: &str = "id, name, state, created_at, started_at, finished_at, trials_total, trials_done, trials_failed, spec, stop_reason";

macro_rules! study_row {
    ($r:expr) => {{
        let r = $r;
        Ok::<_, StoreError>(StudyRow {
            id: r.try_get(0)?,
            name: r.try_get(1)?,
            state: study_state(r.try_get(2)?)?,
            created_at: time(r.try_get(3)?)?,
            started_at: optional_time(r.try_get(4)?)?,
            finished_at: optional_time(r.try_get(5)?)?,
            trials_total: r.try_get(6)?,
            trials_done: r.try_get(7)?,
            trials_failed: r.try_get(8)?,
            spec_json: r.try_get(9)?,
            stop_reason: r.try_get(10)?,
        })
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_read_back_in_both_stored_forms() {
        let older = r#"{"grade":{"value":5.0,"distribution":{"range":[4.0,9.0],"log":false,"int":true}},"helix_deg":{"value":15.49219797252101,"distribution":15.49219797252101},"teeth":{"distribution":30.0,"value":30}}"#;
        let today = r#"{"grade":5.0,"helix_deg":15.49219797252101,"teeth":30}"#;
        let a = stored_params(older).unwrap();
        assert_eq!(a, stored_params(today).unwrap());
        assert_eq!(a["helix_deg"].to_bits(), 15.49219797252101f64.to_bits());
        assert_eq!(a["teeth"], 30.0);
        assert!(stored_params(r#"{"grade":{"distribution":5}}"#).is_err());
        assert!(stored_params(r#"{"grade":"five"}"#).is_err());
    }
}
