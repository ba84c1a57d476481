//! `feedopt serve` and `feedopt work`: the service and the workers that
//! share its database.

use crate::cli::args::{ServeArgs, WorkArgs};
use crate::cli::{init_logs, print_json, runtime, threads_or_default, CliError};
use feedopt::server::{Budgets, ServeOptions};
use feedopt::store::ReapPolicy;
use feedopt::worker::{self, WorkOptions, WorkReport};
use std::time::Duration;

pub fn serve(args: ServeArgs) -> Result<(), CliError> {
    let opts = ServeOptions {
        db_url: args.db,
        threads: threads_or_default(args.threads),
        token: args.token,
        local_workers: !args.no_local_workers,
        trial_nice: args.trial_nice,
        page_cache: !args.no_page_cache,
        budgets: args.request_budget_s.map_or_else(Budgets::default, |s| {
            Budgets::all(Duration::from_secs_f64(s))
        }),
    };
    init_logs();
    runtime(2)?.block_on(feedopt::server::serve(&opts, &args.bind))?;
    Ok(())
}

pub fn work(args: WorkArgs) -> Result<(), CliError> {
    let mut opts = WorkOptions::new(threads_or_default(args.threads));
    if let Some(name) = args.worker_id {
        opts.name = name;
    }
    if let Some(b) = args.batch {
        opts.batch = b as usize;
        opts.batch_auto = false;
    }
    opts.exit_when_idle = args.exit_when_idle;
    opts.poll = Duration::from_millis(args.poll_ms);
    opts.reap = ReapPolicy {
        stale_after: Duration::from_secs_f64(args.stale_after_s),
        max_attempts: args.max_attempts,
        ..ReapPolicy::default()
    };
    init_logs();
    let report = runtime(1)?.block_on(run_worker(&args.db, opts))?;
    if args.json {
        print_json(&report);
    }
    Ok(())
}

/// Connect (waiting while the database is unreachable), then run trials
/// until SIGTERM or Ctrl-C; the batch in hand is finished and written first.
async fn run_worker(db: &str, opts: WorkOptions) -> Result<WorkReport, CliError> {
    let shown = feedopt::server::redact_url(db);
    let (stop_tx, stop) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        feedopt::server::shutdown_signal().await;
        let _ = stop_tx.send(true);
    });
    let Some(store) = worker::open_when_up(db, stop.clone()).await? else {
        return Ok(WorkReport::default());
    };
    let batches = if opts.batch_auto {
        format!(
            "batches of {} at first, then 0.5 s of work a thread",
            opts.batch
        )
    } else {
        format!("batches of {}", opts.batch)
    };
    tracing::info!(
        "worker {} on {} threads, {batches}, database {shown} ({})",
        opts.name,
        opts.threads,
        store.backend()
    );
    let report = worker::work(&store, &opts, stop, |_| {}).await?;
    tracing::info!(
        "worker {} stopped: {} trials written in {} batches, {} re-queued from lost workers, {} database retries",
        report.worker,
        report.trials_written,
        report.batches,
        report.requeued,
        report.retries
    );
    store.close().await;
    Ok(report)
}
