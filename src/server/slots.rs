//! The service's compute slots: synchronous work (a simulation, a tuning,
//! a trial recomputed for its plot data) runs on a blocking thread while
//! it holds slots of the pool's, under a wall-time budget.

use crate::budget::Budget;
use crate::server::error::{ApiError, ApiResult};
use crate::server::AppState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Raises the cancel flag when dropped: a request whose client went away
/// is dropped by the server, and its work sees the flag and stops.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// Run `work` on a blocking thread under a budget of `limit` from now,
/// holding `slots` of the service's compute slots (waiting for them counts
/// against the budget).
pub async fn run_budgeted<T: Send + 'static>(
    state: &AppState,
    limit: Duration,
    slots: u32,
    what: &'static str,
    work: impl FnOnce(&Budget) -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    let cancel = Arc::new(AtomicBool::new(false));
    let budget = Budget::within(limit).with_cancel(cancel.clone());
    let _cancel_on_drop = CancelOnDrop(cancel);
    let slots = slots.min(state.threads as u32).max(1);
    let permit = tokio::time::timeout(limit, state.compute.clone().acquire_many_owned(slots))
        .await
        .map_err(|_| {
            ApiError::busy(format!(
                "every compute slot stayed busy for this request's {} s budget; try again",
                crate::range::num(limit.as_secs_f64())
            ))
        })?
        .map_err(|e| ApiError::internal(what, e))?;
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        work(&budget)
    })
    .await
    .map_err(|e| ApiError::internal(what, e))?
}
