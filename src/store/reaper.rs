//! The reaper: trials whose worker died go back to the queue, up to a
//! retry limit, then fail with the reason; studies left with nothing open
//! are finished.

use super::rows::time;
use super::workers::{host_key, pid_alive};
use super::{Backend, Store, StoreError};
use serde::Serialize;
use sqlx::Row;
use std::time::Duration;

/// What one reaper pass did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Reaped {
    /// RUNNING trials of dead workers put back to WAITING.
    pub requeued: u64,
    /// Trials that reached the retry limit and were marked FAIL.
    pub failed: u64,
    /// Worker rows removed: silent for longer than the retention and
    /// holding no trial.
    pub pruned: u64,
}

/// When the reaper considers a claim abandoned.
#[derive(Debug, Clone, Copy)]
pub struct ReapPolicy {
    /// A heartbeat older than this is a dead worker.
    pub stale_after: Duration,
    /// Claims per trial before it is failed instead of re-queued.
    pub max_attempts: i64,
    /// A worker's row is kept this long after its last heartbeat (for the
    /// workers list and audits of who ran what), then removed by the next
    /// reaper pass over every worker. A row that still holds a RUNNING
    /// trial is kept until the trial is given back.
    pub retain_workers: Duration,
}

/// How long a silent worker's row is kept: a week.
pub const WORKER_RETENTION: Duration = Duration::from_secs(7 * 24 * 3600);

impl Default for ReapPolicy {
    fn default() -> Self {
        Self {
            stale_after: Duration::from_secs(30),
            max_attempts: 3,
            retain_workers: WORKER_RETENTION,
        }
    }
}

/// Which RUNNING trials a reaper pass looks at.
#[derive(Debug, Clone, Copy)]
pub enum ReapScope<'a> {
    /// Every worker's: those of dead local processes, and with `stale`
    /// those whose heartbeat is past its deadline. Callers pass
    /// `stale: false` until their own connection has been healthy for a
    /// whole deadline, so that after a database outage live workers get
    /// the chance to heartbeat before anyone is judged by it.
    All { stale: bool },
    /// This worker's own leftovers (a claim whose answer it lost).
    Mine(&'a str),
}

/// Only if the row is still exactly the claim that was read.
const SAME: &str = "state = 'RUNNING' AND worker IS NOT DISTINCT FROM $2 AND attempts = $3 AND heartbeat_at IS NOT DISTINCT FROM $4";

impl Store {
    /// One reaper pass: RUNNING trials whose worker is dead go back to
    /// WAITING, or to FAIL once they have been claimed `max_attempts`
    /// times; a study left with nothing waiting or running is finished.
    ///
    /// With [`ReapScope::All`], a worker is dead when it was a process of
    /// this host that no longer exists, or (with `stale`) when its trial's
    /// heartbeat is older than the worker's own declared deadline (else
    /// the policy's). [`ReapScope::Mine`] releases what `worker` itself
    /// still holds, which it calls before each claim: a worker holds nothing
    /// between batches, so anything left is a claim whose answer it lost.
    ///
    /// Safe from any number of processes at once: each update re-checks
    /// the row is as it was read (state, worker, attempts, heartbeat), and
    /// rows are locked in id order.
    pub async fn reap(
        &self,
        policy: ReapPolicy,
        scope: ReapScope<'_>,
    ) -> Result<Reaped, StoreError> {
        let here = host_key();
        let (filter, mine) = match scope {
            ReapScope::All { .. } => ("", None),
            ReapScope::Mine(name) => ("AND t.worker = $1", Some(name)),
        };
        let sql = format!(
            "SELECT t.id, t.study_id, t.worker, t.attempts, t.heartbeat_at, w.host, w.pid, w.stale_after_s, {now} AS now_s
             FROM trials t LEFT JOIN workers w ON w.name = t.worker WHERE t.state = 'RUNNING' {filter} ORDER BY t.id",
            now = self.now_s()
        );
        let fail = format!(
            "UPDATE trials SET state = 'FAIL', error = $5, finished_at = {} WHERE id = $1 AND {SAME}",
            self.now_text()
        );
        let reaped = with_pool!(self, pool => 'reap: {
            let mut q = sqlx::query(&sql);
            if let Some(name) = mine {
                q = q.bind(name);
            }
            let rows = q.fetch_all(pool).await?;
            let mut dead = Vec::new();
            for r in &rows {
                let heartbeat: Option<String> = r.try_get(4)?;
                let host: Option<String> = r.try_get(5)?;
                let pid: Option<i64> = r.try_get(6)?;
                let deadline: Option<f64> = r.try_get(7)?;
                // Judged by the database's clock, as every heartbeat is stamped.
                let stamp_s: f64 = r.try_get(8)?;
                let is_dead = match scope {
                    ReapScope::Mine(_) => true,
                    ReapScope::All { stale } => {
                        let window = deadline.unwrap_or(policy.stale_after.as_secs_f64());
                        // An unreadable heartbeat counts as none.
                        let is_stale = stale
                            && heartbeat
                                .as_deref()
                                .and_then(|h| time(h).ok())
                                .is_none_or(|h| h < stamp_s - window);
                        let gone = host.as_deref() == Some(here.as_str())
                            && pid.is_some_and(|p| p != std::process::id() as i64 && pid_alive(p) == Some(false));
                        is_stale || gone
                    }
                };
                if is_dead {
                    let worker: Option<String> = r.try_get(2)?;
                    dead.push((r.try_get::<i64, _>(0)?, r.try_get::<i64, _>(1)?, worker, r.try_get::<i64, _>(3)?, heartbeat));
                }
            }
            let mut reaped = Reaped::default();
            if dead.is_empty() {
                break 'reap Ok::<_, StoreError>(reaped);
            }
            let mut tx = pool.begin().await?;
            let mut failed_in: std::collections::BTreeMap<i64, i64> = Default::default();
            for (trial, study, worker, attempts, heartbeat) in &dead {
                let who = worker.as_deref().unwrap_or("?");
                if *attempts >= policy.max_attempts {
                    let n = sqlx::query(&fail)
                    .bind(trial)
                    .bind(worker)
                    .bind(attempts)
                    .bind(heartbeat)
                    .bind(format!(
                        "abandoned: its worker was lost {attempts} times (last {who}); retry limit {}",
                        policy.max_attempts
                    ))
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                    if n == 1 {
                        *failed_in.entry(*study).or_default() += 1;
                        reaped.failed += 1;
                    }
                } else {
                    let n = sqlx::query(&format!(
                        "UPDATE trials SET state = 'WAITING', worker = NULL WHERE id = $1 AND {SAME}"
                    ))
                    .bind(trial)
                    .bind(worker)
                    .bind(attempts)
                    .bind(heartbeat)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                    reaped.requeued += n;
                }
            }
            for (study, n) in &failed_in {
                // Failed here: done and failed alike.
                sqlx::query(super::trials::ADD_PROGRESS)
                    .bind(n)
                    .bind(n)
                    .bind(study)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            Ok::<_, StoreError>(reaped)
        })?;
        // A study can be left with nothing open and nobody to notice: its
        // last trial failed here, or the worker that wrote it died before
        // finishing it. After the commit, so concurrent commits are seen.
        if reaped.failed > 0 || matches!(scope, ReapScope::All { .. }) {
            self.finish_studies().await?;
        }
        let mut reaped = reaped;
        if matches!(scope, ReapScope::All { .. }) {
            reaped.pruned = self.prune_workers(policy.retain_workers).await?;
        }
        Ok(reaped)
    }

    /// Remove the rows of workers silent for longer than `retain` (by the
    /// database's clock) that hold no RUNNING trial; returns how many.
    pub async fn prune_workers(&self, retain: Duration) -> Result<u64, StoreError> {
        let sql = format!(
            "DELETE FROM workers WHERE CAST(heartbeat_at AS DOUBLE PRECISION) < {} - $1
             AND NOT EXISTS (SELECT 1 FROM trials t WHERE t.state = 'RUNNING' AND t.worker = workers.name)",
            self.now_s()
        );
        with_pool!(self, pool => {
            Ok(sqlx::query(&sql)
                .bind(retain.as_secs_f64())
                .execute(pool)
                .await?
                .rows_affected())
        })
    }
}
