//! The execution layer: the worker loop shared by `feedopt work` (any
//! study, until stopped) and the local runner ([`runner`]) of `study run`
//! and `serve` (one study, until it ends), and the periodic reaper
//! ([`reaper`]). The loop:
//! claim a batch of WAITING trials in one statement, evaluate it on the
//! rayon pool (off the async runtime, through `spawn_blocking`), write the
//! batch in one transaction, repeat. A heartbeat task refreshes the claim
//! while trials run; the reaper runs every few seconds.
//!
//! The database going away (restart, failover, network) is not an error
//! here: every call that fails for a transient reason is retried with a
//! capped exponential back-off, and evaluated results are kept in memory
//! until they are written, so a restart of the database costs time, never
//! work. Only a permanent error (a bad query, corrupt data) ends the loop.

pub mod reaper;
pub mod runner;

pub use reaper::log_reaped;

use crate::store::{Claimed, ReapPolicy, ReapScope, Store, StoreError, StudyOutcomes, Suggested};
use crate::study::{evaluate_all, Outcome, StudySpec};
use std::collections::HashMap;
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Why the worker loop stopped with an error (a transient database
/// failure is retried, never returned).
#[derive(Debug, thiserror::Error)]
pub enum WorkError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("thread pool: {0}")]
    Pool(String),
}

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkOptions {
    /// Name in `trials.worker` and `workers.name`; unique per process.
    pub name: String,
    pub threads: usize,
    /// Trials per claim (the first claim's, when `batch_auto`).
    pub batch: usize,
    /// Size each claim by the cost of the trials last written
    /// ([`auto_batch`]), instead of `batch` always.
    pub batch_auto: bool,
    /// Only this study, until it is finished or cancelled; else any study,
    /// until stopped.
    pub only: Option<i64>,
    /// With `only == None`: stop when no study has a waiting trial.
    pub exit_when_idle: bool,
    /// Pause between claims when there is nothing to claim.
    pub poll: Duration,
    pub heartbeat: Duration,
    /// How often this worker runs the reaper.
    pub reap_every: Duration,
    pub reap: ReapPolicy,
    /// The rayon pool to evaluate on (`None`: one of `threads` threads is
    /// built for the loop).
    pub pool: Option<Arc<rayon::ThreadPool>>,
}

/// The work a claim sized by cost holds per thread: large beside a claim
/// and a write (a few ms), small beside a deadline, and what a killed
/// worker can cost at most.
pub const BATCH_WORK: Duration = Duration::from_millis(500);

/// Trials per claim for `threads` threads whose trials took `mean_trial_ms`
/// each: [`BATCH_WORK`] of them per thread, 8 to 64 per thread (8 when the
/// cost is unknown). With 10 ms trials a worker claims and writes 50 per
/// thread at a time, so that four workers' writes reach about 8000 trials/s
/// on one PostgreSQL server where 8 per thread reach 2500 (the workers
/// bench).
pub fn auto_batch(threads: usize, mean_trial_ms: f64) -> usize {
    let per_thread = BATCH_WORK.as_secs_f64() * 1e3 / mean_trial_ms;
    let per_thread = if per_thread.is_finite() && per_thread > 0.0 {
        per_thread.ceil().clamp(8.0, 64.0) as usize
    } else {
        8
    };
    threads.max(1) * per_thread
}

impl WorkOptions {
    pub fn new(threads: usize) -> Self {
        let threads = threads.max(1);
        Self {
            name: default_worker_name(),
            threads,
            batch: threads * 8,
            batch_auto: true,
            only: None,
            exit_when_idle: false,
            poll: Duration::from_millis(500),
            heartbeat: Duration::from_secs(5),
            reap_every: Duration::from_secs(5),
            reap: ReapPolicy::default(),
            pool: None,
        }
    }
}

/// `HOST-PID`: unique per live process on a network of machines.
pub fn default_worker_name() -> String {
    let key = crate::store::host_key();
    let host = key.split(' ').next().unwrap_or("localhost");
    format!("{host}-{}", std::process::id())
}

/// One written batch.
#[derive(Debug, Clone, Copy)]
pub struct BatchDone {
    /// Trials written in this batch (claims the reaper gave away are not).
    pub written: u64,
    pub studies: usize,
}

/// What a worker did until it stopped.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct WorkReport {
    pub worker: String,
    pub trials_written: u64,
    pub batches: u64,
    pub requeued: u64,
    pub reaped_failed: u64,
    /// Transient database errors that were retried.
    pub retries: u64,
    pub wall_s: f64,
    /// Time in database calls, s.
    pub db_s: f64,
    /// When a database call last failed transiently (the reaper judges
    /// nobody by heartbeats until a whole deadline has passed since).
    #[serde(skip)]
    pub trouble: Option<Instant>,
    #[serde(skip)]
    beat_trouble: Option<Arc<std::sync::Mutex<Option<Instant>>>>,
}

impl WorkReport {
    /// Whether this process has reached the database without a failure
    /// for at least `window`.
    fn healthy_for(&self, window: Duration) -> bool {
        let beat = self
            .beat_trouble
            .as_ref()
            .and_then(|t| *t.lock().expect("trouble lock"));
        [self.trouble, beat]
            .into_iter()
            .flatten()
            .all(|t| t.elapsed() >= window)
    }
}

/// Retry `op` while it fails transiently (or until `stop`), backing off
/// from 100 ms to 5 s. `Ok(None)` means stopped before it succeeded.
async fn retry<T, F, Fut>(
    what: &str,
    stop: &mut watch::Receiver<bool>,
    report: &mut WorkReport,
    mut op: F,
) -> Result<Option<T>, StoreError>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<T, StoreError>>,
{
    let mut wait = Duration::from_millis(100);
    let started = Instant::now();
    let retries_before = report.retries;
    loop {
        let t = Instant::now();
        let result = op().await;
        report.db_s += t.elapsed().as_secs_f64();
        match result {
            Ok(v) => {
                if report.retries > retries_before {
                    tracing::info!(
                        "{what}: the database answers again after {:.1} s",
                        started.elapsed().as_secs_f64()
                    );
                }
                return Ok(Some(v));
            }
            Err(e) if e.is_transient() => {
                report.retries += 1;
                report.trouble = Some(Instant::now());
                tracing::warn!("{what}: {e}; retrying in {} ms", wait.as_millis());
                if sleep_or_stop(stop, wait).await {
                    return Ok(None);
                }
                wait = (wait * 2).min(Duration::from_secs(5));
            }
            Err(e) => return Err(e),
        }
    }
}

/// Open a store, waiting (with the same back-off as every other call)
/// while the database cannot be reached; `Ok(None)` if stopped first.
pub async fn open_when_up(
    url: &str,
    mut stop: watch::Receiver<bool>,
) -> Result<Option<Store>, StoreError> {
    let mut report = WorkReport::default();
    retry("open the database", &mut stop, &mut report, || {
        Store::open(url)
    })
    .await
}

/// Sleep; true when `stop` was raised meanwhile.
async fn sleep_or_stop(stop: &mut watch::Receiver<bool>, d: Duration) -> bool {
    if *stop.borrow() {
        return true;
    }
    tokio::select! {
        _ = tokio::time::sleep(d) => *stop.borrow(),
        _ = stop.changed() => true,
    }
}

/// Suggest the next batch of every study (of `only`) that needs one;
/// returns the trials created.
async fn suggest_batches(
    store: &Store,
    only: Option<i64>,
    holder: &str,
) -> Result<usize, StoreError> {
    let mut made = 0;
    for id in store.studies_needing_batch(only).await? {
        match store.suggest_next(id, holder).await? {
            Suggested::Batch { batch, trials } => {
                tracing::debug!("study {id}: batch {batch}, {trials} trials suggested");
                made += trials;
            }
            Suggested::Stopped(reason) => {
                tracing::info!("study {id}: {reason}");
                store.finish_if_done(id).await?;
            }
            Suggested::Nothing => {}
        }
    }
    Ok(made)
}

/// Run the worker loop until it is stopped (or its study ends, with
/// `only`). `on_batch` is called after each written batch.
pub async fn work(
    store: &Store,
    opts: &WorkOptions,
    mut stop: watch::Receiver<bool>,
    mut on_batch: impl FnMut(BatchDone),
) -> Result<WorkReport, WorkError> {
    let started = Instant::now();
    let mut report = WorkReport {
        worker: opts.name.clone(),
        ..Default::default()
    };
    let pool = match &opts.pool {
        Some(pool) => pool.clone(),
        None => Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(opts.threads.max(1))
                .build()
                .map_err(|e| WorkError::Pool(e.to_string()))?,
        ),
    };
    if retry("register", &mut stop, &mut report, || {
        store.register_worker(&opts.name, opts.threads, opts.reap.stale_after)
    })
    .await?
    .is_none()
    {
        return Ok(report);
    }
    // Three heartbeats fit in the deadline, so one lost beat is no death.
    let every = opts.heartbeat.min(opts.reap.stale_after / 3);
    let beat_trouble = Arc::new(std::sync::Mutex::new(None::<Instant>));
    let beat = {
        let (store, name, trouble) = (store.clone(), opts.name.clone(), beat_trouble.clone());
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(every).await;
                if let Err(e) = store.heartbeat(&name).await {
                    tracing::warn!("heartbeat: {e}");
                    *trouble.lock().expect("trouble lock") = Some(Instant::now());
                }
            }
        })
    };
    report.beat_trouble = Some(beat_trouble);
    let result = work_loop(store, opts, &mut stop, &mut report, &pool, &mut on_batch).await;
    beat.abort();
    report.wall_s = started.elapsed().as_secs_f64();
    result.map(|()| report).map_err(WorkError::from)
}

async fn work_loop(
    store: &Store,
    opts: &WorkOptions,
    stop: &mut watch::Receiver<bool>,
    report: &mut WorkReport,
    pool: &Arc<rayon::ThreadPool>,
    on_batch: &mut impl FnMut(BatchDone),
) -> Result<(), StoreError> {
    let mut specs: HashMap<i64, Result<Arc<StudySpec>, String>> = HashMap::new();
    let mut last_reap: Option<Instant> = None;
    let mut claim_size = opts.batch;
    loop {
        if *stop.borrow() {
            return Ok(());
        }
        if last_reap.is_none_or(|t| t.elapsed() >= opts.reap_every) {
            last_reap = Some(Instant::now());
            let stale = report.healthy_for(opts.reap.stale_after);
            let Some(r) = retry("reap", stop, report, || {
                store.reap(opts.reap, ReapScope::All { stale })
            })
            .await?
            else {
                return Ok(());
            };
            log_reaped(r);
            report.requeued += r.requeued;
            report.reaped_failed += r.failed;
        }
        // Between batches this worker holds nothing: anything still
        // RUNNING under its name is a claim whose answer was lost (the
        // connection dropped after the commit) and would otherwise be
        // heartbeated forever. Give it back, within the retry limit.
        let Some(own) = retry("release", stop, report, || {
            store.reap(opts.reap, ReapScope::Mine(&opts.name))
        })
        .await?
        else {
            return Ok(());
        };
        report.requeued += own.requeued;
        report.reaped_failed += own.failed;
        let Some(claimed) = retry("claim", stop, report, || {
            store.claim(opts.only, claim_size, &opts.name)
        })
        .await?
        else {
            return Ok(());
        };
        if claimed.is_empty() {
            // An adaptive study whose batch has finished needs its next
            // one: suggest it (under the study's lease) and claim again.
            let Some(made) = retry("suggest", stop, report, || {
                suggest_batches(store, opts.only, &opts.name)
            })
            .await?
            else {
                return Ok(());
            };
            if made > 0 {
                continue;
            }
            match opts.only {
                Some(id) => {
                    // Nothing left to claim: done once no other worker
                    // still runs a trial of it (or when it is cancelled).
                    let Some(finished) =
                        retry("finish", stop, report, || store.finish_if_done(id)).await?
                    else {
                        return Ok(());
                    };
                    let Some(state) = retry("state", stop, report, || store.state(id)).await?
                    else {
                        return Ok(());
                    };
                    if finished || !state.is_open() {
                        return Ok(());
                    }
                }
                None if opts.exit_when_idle => return Ok(()),
                None => {}
            }
            if sleep_or_stop(stop, opts.poll).await {
                return Ok(());
            }
            continue;
        }
        // Group by study (a claim may span two) and evaluate each group
        // with its spec; a spec that cannot be read fails its trials.
        let mut groups: Vec<(i64, Vec<Claimed>)> = Vec::new();
        for c in claimed {
            match groups.last_mut() {
                Some((s, g)) if *s == c.study_id => g.push(c),
                _ => groups.push((c.study_id, vec![c])),
            }
        }
        let mut batch: Vec<StudyOutcomes> = Vec::with_capacity(groups.len());
        for (study, trials) in groups {
            let spec = match specs.get(&study) {
                Some(spec) => spec.clone(),
                None => {
                    let spec = match retry("study", stop, report, || store.study(study)).await {
                        Ok(None) => return Ok(()),
                        Ok(Some(row)) => row
                            .spec()
                            .map(Arc::new)
                            .map_err(|e| format!("study spec: {e}")),
                        Err(e @ StoreError::NotFound { .. }) => Err(e.to_string()),
                        Err(e) => return Err(e),
                    };
                    specs.insert(study, spec.clone());
                    spec
                }
            };
            let outcomes = match spec {
                Ok(spec) => {
                    let pool = pool.clone();
                    let input: Vec<_> = trials.into_iter().map(|c| (c.number, c.params)).collect();
                    tokio::task::spawn_blocking(move || evaluate_all(&pool, &spec, &input))
                        .await
                        .expect("trial evaluation catches panics")
                }
                Err(error) => trials
                    .iter()
                    .map(|c| {
                        (
                            c.number,
                            Outcome::Failed {
                                error: error.clone(),
                                wall_ms: 0.0,
                            },
                        )
                    })
                    .collect(),
            };
            batch.push(StudyOutcomes {
                study_id: study,
                outcomes,
            });
        }
        // Results are kept until written, whatever the database does; a
        // stop request does not drop them either.
        let (_keep, mut never) = watch::channel(false);
        let written = retry("write results", &mut never, report, || {
            store.complete(&opts.name, &batch)
        })
        .await?
        .unwrap_or(0);
        for b in &batch {
            retry("finish", &mut never, report, || {
                store.finish_if_done(b.study_id)
            })
            .await?;
        }
        if opts.batch_auto {
            let walls: Vec<f64> = batch
                .iter()
                .flat_map(|b| &b.outcomes)
                .map(|(_, o)| match o {
                    Outcome::Complete { wall_ms, .. } | Outcome::Failed { wall_ms, .. } => *wall_ms,
                })
                .collect();
            let mean = walls.iter().sum::<f64>() / walls.len() as f64;
            claim_size = auto_batch(opts.threads, mean);
        }
        report.trials_written += written;
        report.batches += 1;
        on_batch(BatchDone {
            written,
            studies: batch.len(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::auto_batch;

    #[test]
    fn claims_hold_half_a_second_of_work_a_thread_within_8_to_64() {
        // 500 ms / 10 ms = 50 a thread; 500 / 80 = 6.25, raised to 8;
        // 500 / 1 = 500, capped at 64; unknown costs claim 8 a thread.
        assert_eq!(auto_batch(1, 10.0), 50);
        assert_eq!(auto_batch(4, 10.0), 200);
        assert_eq!(auto_batch(2, 80.0), 16);
        assert_eq!(auto_batch(1, 1.0), 64);
        // (Trials failed before they ran take 0 ms: no cost known.)
        assert_eq!(auto_batch(1, 0.0), 8);
        assert_eq!(auto_batch(1, f64::NAN), 8);
        assert_eq!(auto_batch(0, 30.0), 17);
    }
}
