//! A trial's plot data on demand: as stored, or recomputed. A study keeps
//! the plot data of its leading trials ([`crate::study::ranking`]); any
//! other completed trial is run again from its spec and stored parameters
//! (a trial is a pure function of both) when someone opens it, checked
//! against its stored metrics and order amplitudes, and kept from then on.

use super::{ApiError, AppState};
use crate::server::error::ApiResult;
use crate::study::{evaluate_within, Artifacts, Outcome, TrialState};
use serde::Serialize;
use std::time::Duration;

/// Where a trial's plot data came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ArtifactsSource {
    /// Stored when the trial completed (it led then) or when first opened.
    Stored,
    /// Recomputed for this request (and stored for the next).
    Recomputed,
}

/// The wall-time budget of one trial's recomputation (the longest study
/// trial, 60 s simulated, takes well under a second on one core).
const RECOMPUTE_BUDGET: Duration = Duration::from_secs(60);

/// Relative agreement the recomputed metrics must show with the stored
/// ones. A trial is deterministic, so they agree to the bit on the machine
/// and build that stored it; the stored text reads back within a unit in
/// the last place, hence not 0.
const METRICS_AGREE: f64 = 1e-12;

/// Study `id`'s trial `number`'s plot data: `None` unless the trial is
/// done.
pub async fn trial_artifacts(
    state: &AppState,
    id: i64,
    number: i64,
) -> ApiResult<Option<(Artifacts, ArtifactsSource)>> {
    if let Some(a) = state.store.artifacts(id, number).await? {
        return Ok(Some((a, ArtifactsSource::Stored)));
    }
    let Some(trial) = state
        .store
        .trials_numbered(id, &[number])
        .await?
        .into_iter()
        .next()
    else {
        return Ok(None);
    };
    let Some(stored) = trial
        .metrics
        .clone()
        .filter(|_| trial.state == TrialState::Done)
    else {
        return Ok(None);
    };
    let spec = state.store.study(id).await?.spec()?;
    let params = trial.params.clone();
    let outcome = crate::server::slots::run_budgeted(
        state,
        RECOMPUTE_BUDGET,
        1,
        "trial recomputation",
        move |budget| Ok(evaluate_within(&spec, &params, budget)),
    )
    .await?;
    let (metrics, artifacts) = match outcome {
        Outcome::Complete {
            metrics, artifacts, ..
        } => (metrics, artifacts),
        Outcome::Failed { error, .. } => {
            return Err(ApiError::internal(
                "trial recomputation",
                format!("study {id} trial {number} completed when it ran, but its recomputation failed: {error}"),
            ))
        }
    };
    if let Some(why) = disagreement(&stored, &metrics) {
        return Err(ApiError::not_reproduced(format!(
            "study {id} trial {number} recomputed differs from its stored result ({why}): \
                 this build or machine does not reproduce it, so its plot data is not shown"
        )));
    }
    // And the order amplitudes stored with the result, to f32.
    let amplitudes = state.store.order_amplitudes(id, number).await?;
    if let (Some(stored), Some(orders)) = (amplitudes, artifacts.orders.as_ref()) {
        if let Err(why) = stored.check(orders) {
            return Err(ApiError::not_reproduced(format!(
                    "study {id} trial {number} recomputed differs from its stored order amplitudes ({why}): \
                     this build or machine does not reproduce it, so its plot data is not shown"
            )));
        }
    }
    state.store.put_artifacts(id, number, &artifacts).await?;
    Ok(Some((artifacts, ArtifactsSource::Recomputed)))
}

/// The first metric that differs between the stored and the recomputed
/// result, if any.
fn disagreement(stored: &crate::study::Metrics, fresh: &crate::study::Metrics) -> Option<String> {
    if stored.len() != fresh.len() || stored.keys().ne(fresh.keys()) {
        return Some("not the same metrics".into());
    }
    stored
        .iter()
        .zip(fresh.values())
        .find_map(|((name, a), b)| {
            let scale = a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
            ((a - b).abs() / scale > METRICS_AGREE).then(|| format!("{name} {a} stored, {b} now"))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_agree_to_the_last_place_only() {
        let m = |v: f64| -> crate::study::Metrics { [("te_rms_um".to_string(), v)].into() };
        assert_eq!(disagreement(&m(4.416), &m(4.416)), None);
        // One unit in the last place (the stored text read back) agrees.
        assert_eq!(
            disagreement(&m(4.416), &m(f64::from_bits(4.416f64.to_bits() + 1))),
            None
        );
        assert!(disagreement(&m(4.416), &m(4.416 * (1.0 + 1e-9))).is_some());
        assert!(disagreement(&m(0.0), &m(1e-300)).is_some());
        let mut two = m(1.0);
        two.insert("ms".into(), 1.4);
        assert!(disagreement(&m(1.0), &two).is_some());
    }
}
