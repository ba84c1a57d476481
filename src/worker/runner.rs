//! Running one study from this process (the worker loop on that study
//! alone), waiting for a study that other processes run, and the summary
//! of a stored study. Resumable at any point.

use super::{WorkError, WorkOptions};
use crate::report::study::{Progress, Summary};
use crate::store::{Store, StoreError};
use std::sync::Arc;
use std::time::Instant;

/// Run (or resume) a study to completion on `threads` threads of this
/// process, beside any workers that share the database. Returns when no
/// trial is left waiting or running (or the study is cancelled).
pub async fn run_study(
    store: &Store,
    id: i64,
    threads: usize,
    on_progress: impl FnMut(Progress),
) -> Result<Summary, WorkError> {
    run_with(store, id, WorkOptions::new(threads), on_progress).await
}

/// [`run_study`] on a pool the caller already has (the service's).
pub async fn run_study_in(
    store: &Store,
    id: i64,
    pool: Arc<rayon::ThreadPool>,
    on_progress: impl FnMut(Progress),
) -> Result<Summary, WorkError> {
    let mut opts = WorkOptions::new(pool.current_num_threads());
    opts.pool = Some(pool);
    run_with(store, id, opts, on_progress).await
}

async fn run_with(
    store: &Store,
    id: i64,
    mut opts: WorkOptions,
    mut on_progress: impl FnMut(Progress),
) -> Result<Summary, WorkError> {
    let started = Instant::now();
    store.study(id).await?;
    store.start(id).await?;
    opts.only = Some(id);
    let (_stop, stop) = tokio::sync::watch::channel(false);
    // Progress is read from the study row after each batch, so it counts
    // the trials of every worker on this study, not only ours.
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<()>();
    let run = async {
        let r = super::work(store, &opts, stop, |_| {
            let _ = tx.send(());
        })
        .await;
        drop(tx);
        r
    };
    let reporter = async {
        while rx.recv().await.is_some() {
            if let Ok(r) = store.study(id).await {
                on_progress(Progress {
                    total: r.trials_total,
                    done: r.trials_done,
                    failed: r.trials_failed,
                    elapsed_s: started.elapsed().as_secs_f64(),
                });
            }
        }
    };
    let (report, ()) = tokio::join!(run, reporter);
    let report = report?;
    let mut summary = summarise(store, id).await?;
    summary.wall_s = started.elapsed().as_secs_f64();
    summary.db_s = report.db_s;
    Ok(summary)
}

/// Wait while other processes (`feedopt work`) run a submitted study;
/// `on_progress` after each change. Returns its summary once it is
/// finished or cancelled.
pub async fn wait_for_study(
    store: &Store,
    id: i64,
    mut on_progress: impl FnMut(Progress, usize),
) -> Result<Summary, StoreError> {
    let started = Instant::now();
    let mut seen = (-1, -1);
    loop {
        let row = match store.study(id).await {
            Ok(row) => row,
            Err(e) if e.is_transient() => {
                tracing::warn!("study {id}: {e}; retrying");
                tokio::time::sleep(std::time::Duration::from_secs(1)).await;
                continue;
            }
            Err(e) => return Err(e),
        };
        if (row.trials_done, row.trials_failed) != seen {
            seen = (row.trials_done, row.trials_failed);
            let workers = store
                .workers(std::time::Duration::from_secs(30))
                .await
                .map_or(0, |w| w.len());
            on_progress(
                Progress {
                    total: row.trials_total,
                    done: row.trials_done,
                    failed: row.trials_failed,
                    elapsed_s: started.elapsed().as_secs_f64(),
                },
                workers,
            );
        }
        if !row.state.is_open() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(250)).await;
    }
    let mut summary = summarise(store, id).await?;
    summary.wall_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// The summary of a stored study: best trial and Pareto front of the
/// completed ones. A study ranked as it was written is read in the size of
/// its ranking (its best, front and top k); an older one from all its
/// trials.
pub async fn summarise(store: &Store, id: i64) -> Result<Summary, StoreError> {
    let row = store.study(id).await?;
    let spec = row.spec()?;
    match store.ranking(id, &spec).await? {
        Some(ranking) => {
            let mut numbers = ranking.front();
            numbers.extend(ranking.best());
            let trials = store.trials_numbered(id, &numbers).await?;
            Ok(Summary::of_ranking(&row, &spec, &ranking, &trials))
        }
        None => {
            let trials = store.trials(id).await?;
            Ok(Summary::of(&row, &spec, &trials))
        }
    }
}
