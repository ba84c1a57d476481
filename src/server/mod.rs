//! The HTTP service (axum): the REST job API of SERVICE.md, a background
//! job runner, health and Prometheus metrics.
//!
//! Studies queue and run one at a time in the background on the rayon pool
//! (each study already uses every core); request handlers never block on
//! them. On start the service re-queues what a previous process left
//! WAITING or RUNNING, so a study survives `kill -9` and finishes after a
//! restart with every trial exactly once (the store's guarantee).
//!
//! Limits (all documented in the README): request bodies 1 MiB
//! ([`BODY_LIMIT_BYTES`]), trials per study and simulated seconds per trial
//! (the study spec's own limits), synchronous simulations 30 simulated
//! seconds, grade comparisons 12 grades; every synchronous request a time
//! budget ([`Budgets`]) after which its work stops, and at most one
//! synchronous computation per core of the service's pool at a time.

pub mod api;
pub mod artifacts;
pub mod comparisons;
pub mod dashboard;
pub mod error;
pub mod pages;
pub mod slots;

pub use error::{path_id, ApiError};

use crate::store::{Store, StoreError};
use crate::study::StudyState;
use crate::worker::runner;
use axum::extract::{Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

pub const BODY_LIMIT_BYTES: usize = 1 << 20;
pub const MAX_SYNC_SIMULATED_S: f64 = 30.0;
pub const MAX_GRADES: usize = 12;

/// Wall-time budgets of the synchronous requests, from arrival (waiting
/// for a compute slot included). A 30 s simulation takes about 0.1 s and a
/// tuning tens of milliseconds on one core of the development machine, so
/// only a request far outside the model's use reaches them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budgets {
    pub simulation: Duration,
    pub tuning: Duration,
    pub grade_comparison: Duration,
}

impl Default for Budgets {
    fn default() -> Self {
        Self {
            simulation: Duration::from_secs(10),
            tuning: Duration::from_secs(10),
            grade_comparison: Duration::from_secs(20),
        }
    }
}

impl Budgets {
    /// One budget for every kind of request (`serve --request-budget-s`).
    pub fn all(limit: Duration) -> Self {
        Self {
            simulation: limit,
            tuning: limit,
            grade_comparison: limit,
        }
    }
}

/// How the service runs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// `sqlite://FILE` or `postgres://...`.
    pub db_url: String,
    /// Threads of the trial pool, and compute slots for synchronous requests.
    pub threads: usize,
    /// Bearer token for mutating requests (`None` or empty: none).
    pub token: Option<String>,
    /// Run studies in this process (false: `feedopt work` processes do).
    pub local_workers: bool,
    pub budgets: Budgets,
    /// Niceness of the trial threads, 0..=19 (Linux; elsewhere ignored):
    /// the runtime's threads, which answer requests, keep theirs (0), so
    /// the scheduler gives them a core as soon as a request arrives while
    /// the trial threads still take every core the requests leave idle.
    pub trial_nice: i32,
    /// Keep full pages of finished trials as sent ([`pages`]; true but
    /// for `serve --no-page-cache`, which the service bench compares).
    pub page_cache: bool,
}

/// The default [`ServeOptions::trial_nice`]: at 10 a trial thread weighs
/// about a tenth of a request thread in Linux's scheduler.
pub const TRIAL_NICE: i32 = 10;

/// Lowers the calling thread's priority to `nice` (Linux: setpriority on
/// the thread's id applies to that thread alone). A failure is logged and
/// otherwise ignored: the threads then run at the process's priority.
fn set_thread_nice(nice: i32) {
    if nice <= 0 {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        // SAFETY: gettid and setpriority take and return plain integers.
        let done = unsafe {
            let tid = libc::gettid();
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice)
        };
        if done != 0 {
            tracing::warn!(
                "trial thread: nice {nice} refused ({})",
                std::io::Error::last_os_error()
            );
        }
    }
}

/// Counters for `/metrics`.
#[derive(Debug, Default)]
pub struct Counters {
    pub trials_completed: AtomicU64,
    pub trials_failed: AtomicU64,
    pub studies_run: AtomicU64,
    /// Trial-duration histogram buckets (ms): <=5, <=10, <=25, <=50, <=100, <=250, <=1000, +inf.
    pub trial_ms_buckets: [AtomicU64; 8],
    pub trial_ms_sum_micro: AtomicU64,
    pub queue_depth: AtomicU64,
}

pub const TRIAL_MS_BOUNDS: [f64; 7] = [5.0, 10.0, 25.0, 50.0, 100.0, 250.0, 1000.0];

/// Shared state of the service.
#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub token: Option<String>,
    pub queue: mpsc::UnboundedSender<i64>,
    pub counters: Arc<Counters>,
    pub threads: usize,
    /// False with `serve --no-local-workers`: `feedopt work` processes run
    /// the studies and this process only serves.
    pub local_workers: bool,
    /// Best trial per study, re-ranked only when the study moves on.
    pub summaries: Arc<std::sync::Mutex<std::collections::HashMap<i64, CachedBest>>>,
    /// The density plots of large studies' pages as last drawn, by study,
    /// with the (trials done, state) they were drawn at: a finished study's
    /// are drawn once.
    pub large_plots: Arc<std::sync::Mutex<std::collections::HashMap<i64, DrawnPlots>>>,
    /// Full pages of finished trials as sent (see [`pages`]).
    pub pages: Arc<pages::PageCache>,
    /// The rayon pool of this process: local trials and grade comparisons.
    pub pool: Arc<rayon::ThreadPool>,
    /// Compute slots for synchronous requests, one per thread of `pool`.
    pub compute: Arc<tokio::sync::Semaphore>,
    pub budgets: Budgets,
}

/// A large study page's plots as drawn, with the (trials done, state) of
/// the study then.
pub type DrawnPlots = ((i64, StudyState), Arc<str>);

/// A study's best trial as last ranked, and when: (trials done, state),
/// the instant, and whether a re-ranking is under way.
#[derive(Debug, Clone)]
pub struct CachedBest {
    pub key: (i64, StudyState),
    pub best: Option<crate::report::study::BestTrial>,
    pub ranked_at: std::time::Instant,
    pub refreshing: bool,
}

/// How often a running study's best trial is re-ranked for its readers
/// at most: a ranking reads and parses every trial (about 10 ms of a
/// runtime thread at 600 trials), and while a study runs its key changes
/// with every trial, so re-ranking on each read took the threads that
/// answer requests (benches/service.sh: GET /v1/studies/1 p99 14.9 ms).
pub const RERANK_INTERVAL: std::time::Duration = std::time::Duration::from_millis(250);

/// Bearer-token check on mutating requests when a token is configured.
pub async fn require_token(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    if let Some(token) = &state.token {
        let mutating = !matches!(
            *request.method(),
            Method::GET | Method::HEAD | Method::OPTIONS
        );
        if mutating {
            let ok = request
                .headers()
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .is_some_and(|t| constant_time_eq(t.as_bytes(), token.as_bytes()));
            if !ok {
                return ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "unauthorized",
                    "this request needs Authorization: Bearer <token>",
                )
                .into_response();
            }
        }
    }
    next.run(request).await
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The job runner: one study at a time, in submission order.
pub async fn run_jobs(state: AppState, mut jobs: mpsc::UnboundedReceiver<i64>) {
    while let Some(id) = jobs.recv().await {
        state.counters.queue_depth.fetch_sub(1, Ordering::Relaxed);
        let before = match state.store.study(id).await {
            Ok(row) => (row.trials_done, row.trials_failed),
            Err(e) => {
                tracing::error!("study {id}: {e}");
                continue;
            }
        };
        let counters = state.counters.clone();
        let last = std::sync::Mutex::new(before);
        let result = runner::run_study_in(&state.store, id, state.pool.clone(), |p| {
            let mut last = last.lock().expect("progress lock");
            let new_done = (p.done - last.0).max(0) as u64;
            let new_failed = (p.failed - last.1).max(0) as u64;
            counters
                .trials_completed
                .fetch_add(new_done - new_failed.min(new_done), Ordering::Relaxed);
            counters
                .trials_failed
                .fetch_add(new_failed, Ordering::Relaxed);
            *last = (p.done, p.failed);
        })
        .await;
        state.counters.studies_run.fetch_add(1, Ordering::Relaxed);
        match result {
            Ok(s) => {
                tracing::info!(
                    "study {id}: {} ({} completed, {} failed, {:.2} s)",
                    s.state,
                    s.completed,
                    s.failed,
                    s.wall_s
                );
                if let Ok(trials) = state.store.trials(id).await {
                    for t in trials.iter().filter_map(|t| t.wall_ms) {
                        let k = TRIAL_MS_BOUNDS
                            .iter()
                            .position(|b| t <= *b)
                            .unwrap_or(TRIAL_MS_BOUNDS.len());
                        state.counters.trial_ms_buckets[k].fetch_add(1, Ordering::Relaxed);
                        state
                            .counters
                            .trial_ms_sum_micro
                            .fetch_add((t * 1e3) as u64, Ordering::Relaxed);
                    }
                }
            }
            Err(e) => tracing::error!("study {id}: {e}"),
        }
    }
}

/// Build the application: state, router, the reaper and (with local
/// workers) the job runner, spawned.
pub async fn build(opts: &ServeOptions) -> Result<(axum::Router, AppState), ServeError> {
    let store = Store::open(&opts.db_url).await?;
    let (tx, rx) = mpsc::unbounded_channel();
    let threads = opts.threads.max(1);
    let local_workers = opts.local_workers;
    let nice = opts.trial_nice.clamp(0, 19);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|k| format!("feedopt-trial-{k}"))
        .start_handler(move |_| set_thread_nice(nice))
        .build()
        .map_err(|e| ServeError::Pool(e.to_string()))?;
    let state = AppState {
        store: store.clone(),
        token: opts.token.clone().filter(|t| !t.is_empty()),
        queue: tx,
        counters: Arc::new(Counters::default()),
        threads,
        local_workers,
        summaries: Arc::new(std::sync::Mutex::new(std::collections::HashMap::new())),
        large_plots: Arc::new(std::sync::Mutex::new(std::collections::HashMap::new())),
        pages: Arc::new(pages::PageCache::new(opts.page_cache)),
        pool: Arc::new(pool),
        compute: Arc::new(tokio::sync::Semaphore::new(threads)),
        budgets: opts.budgets,
    };
    if local_workers {
        // Restart safety: what a previous process left behind runs first.
        for id in store.pending_studies().await? {
            tracing::info!("re-queueing study {id} left by a previous process");
            state.counters.queue_depth.fetch_add(1, Ordering::Relaxed);
            let _ = state.queue.send(id);
        }
        tokio::spawn(run_jobs(state.clone(), rx));
    }
    // Options comparisons run in this process, whoever runs the studies.
    for id in store.running_comparisons().await? {
        tracing::info!("resuming grade comparison {id} left by a previous process");
        comparisons::spawn(state.clone(), id);
    }
    // Workers on other machines may die; their trials come back here too.
    tokio::spawn(crate::worker::reaper::reap_forever(
        store.clone(),
        crate::store::ReapPolicy::default(),
    ));
    Ok((app(state.clone()), state))
}

/// Workers seen within this long are listed as live.
pub const WORKER_LIVE: std::time::Duration = std::time::Duration::from_secs(60);

/// The whole service: the JSON API and the dashboard, one fallback, the
/// token check on mutating requests, bound to its state.
pub fn app(state: AppState) -> axum::Router {
    axum::Router::new()
        .merge(api::router())
        .merge(dashboard::router())
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                StatusCode::METHOD_NOT_ALLOWED,
                "method_not_allowed",
                "this route does not take that method",
            )
        })
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            require_token,
        ))
        .with_state(state)
}

/// Why the service could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("bind {addr}: {source}")]
    Bind {
        addr: String,
        source: std::io::Error,
    },
    #[error("serving: {0}")]
    Io(#[from] std::io::Error),
    #[error("thread pool: {0}")]
    Pool(String),
}

/// Serve until Ctrl-C or SIGTERM. Prints the bound address on stdout.
pub async fn serve(opts: &ServeOptions, bind: &str) -> Result<(), ServeError> {
    let (db_url, local_workers) = (opts.db_url.as_str(), opts.local_workers);
    let (app, _state) = build(opts).await?;
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .map_err(|source| ServeError::Bind {
            addr: bind.to_string(),
            source,
        })?;
    let addr = listener.local_addr()?;
    let workers = if local_workers {
        "local workers"
    } else {
        "no local workers: `feedopt work` runs the studies"
    };
    println!(
        "feedopt serving on http://{addr}/ (database {}, {workers})",
        redact_url(db_url)
    );
    use std::io::Write;
    let _ = std::io::stdout().flush();
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown_signal())
        .await?;
    Ok(())
}

pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down");
}

/// A database URL without its password, for logs.
pub fn redact_url(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let userinfo = &url[scheme + 3..at];
            match userinfo.find(':') {
                Some(colon) => format!(
                    "{}{}:***{}",
                    &url[..scheme + 3],
                    &userinfo[..colon],
                    &url[at..]
                ),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_never_reach_the_logs() {
        assert_eq!(
            redact_url("postgres://feedopt:s3cret@db:5432/feedopt"),
            "postgres://feedopt:***@db:5432/feedopt"
        );
        // An @ inside the password: everything up to the last @ is hidden.
        assert_eq!(
            redact_url("postgres://u:p@ss@db/x"),
            "postgres://u:***@db/x"
        );
        for unchanged in [
            "postgres://feedopt@db/feedopt",
            "sqlite://feedopt.db",
            "sqlite://data/a@b.db",
            "not a url",
        ] {
            assert_eq!(redact_url(unchanged), unchanged);
        }
    }

    #[test]
    fn token_comparison_needs_every_byte() {
        assert!(constant_time_eq(b"s3cret", b"s3cret"));
        assert!(!constant_time_eq(b"s3cret", b"s3creT"));
        assert!(!constant_time_eq(b"s3cret", b"s3cre"));
        assert!(!constant_time_eq(b"", b"x"));
        assert!(constant_time_eq(b"", b""));
    }
}
