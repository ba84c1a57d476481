//! The reaper as a background task: every few seconds, trials of lost
//! workers go back to the queue (or fail at the retry limit). The service
//! runs it whether or not it runs trials; every worker loop runs a pass of
//! its own between batches.

use crate::store::{ReapPolicy, ReapScope, Reaped, Store};
use std::time::{Duration, Instant};

/// How often the service's reaper runs.
pub const REAP_EVERY: Duration = Duration::from_secs(5);

/// Say what a reaper pass did, when it did anything.
pub fn log_reaped(r: Reaped) {
    if r.requeued + r.failed > 0 {
        tracing::info!(
            "reaper: {} trials of lost workers re-queued, {} failed at the retry limit",
            r.requeued,
            r.failed
        );
    }
    if r.pruned > 0 {
        tracing::info!(
            "reaper: {} worker rows silent for longer than the retention removed",
            r.pruned
        );
    }
}

/// Reap every `REAP_EVERY` until the task is dropped.
pub async fn reap_forever(store: Store, policy: ReapPolicy) {
    // Judge nobody by heartbeats until the database has answered us for a
    // whole deadline: after an outage, live workers first need the chance
    // to heartbeat.
    let mut trouble: Option<Instant> = None;
    loop {
        tokio::time::sleep(REAP_EVERY).await;
        let stale = trouble.is_none_or(|t| t.elapsed() >= policy.stale_after);
        match store.reap(policy, ReapScope::All { stale }).await {
            Ok(r) => log_reaped(r),
            Err(e) => {
                trouble = Some(Instant::now());
                tracing::warn!("reaper: {e}");
            }
        }
    }
}
