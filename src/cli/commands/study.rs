//! `feedopt study run|list|show|resume|export` and `feedopt grades compare`.

use crate::cli::args::StudyAction;
use crate::cli::progress::ProgressPrinter;
use crate::cli::{emit, load, print_json, render, runtime, show, threads_or_default, CliError};
use feedopt::report::study::{CsvLayout, TrialView};
use feedopt::store::Store;
use feedopt::worker::runner;
use std::path::Path;

pub fn run(action: StudyAction) -> Result<(), CliError> {
    runtime(1)?.block_on(async {
        match action {
            StudyAction::Run {
                file,
                db,
                threads,
                no_local_workers,
                json,
            } => {
                let spec = load::study(&file)?;
                let threads = threads_or_default(threads);
                let store = Store::open(&db.db).await?;
                let trials = feedopt::study::sample(&spec);
                let id = store.create_study(&spec, &trials).await?;
                if no_local_workers {
                    eprintln!(
                        "study {id}: {} trials submitted to {}; waiting for workers",
                        feedopt::study::ask::planned(&spec, &trials),
                        feedopt::server::redact_url(&db.db)
                    );
                    let mut progress = ProgressPrinter::new();
                    let mut warned = false;
                    let summary = runner::wait_for_study(&store, id, |p, workers| {
                        if workers == 0 && !warned {
                            eprintln!("no worker has a heartbeat yet: start `feedopt work --db URL` on any machine");
                            warned = true;
                        }
                        progress.update(p)
                    })
                    .await?;
                    show(json, &summary, || render::summary(&summary));
                } else {
                    eprintln!(
                        "study {id}: {} trials ({}) on {threads} threads",
                        feedopt::study::ask::planned(&spec, &trials),
                        feedopt::report::study::sampler_label(&spec)
                    );
                    run_to_end(&store, id, threads, json).await?;
                }
            }
            StudyAction::Resume {
                id,
                db,
                threads,
                json,
            } => {
                let store = Store::open(&db.db).await?;
                run_to_end(&store, id, threads_or_default(threads), json).await?;
            }
            StudyAction::List { db, json } => {
                let store = Store::open(&db.db).await?;
                let rows = store.studies().await?;
                if json {
                    print_json(&rows);
                } else {
                    emit(&render::study_list(&rows));
                }
            }
            StudyAction::Show { id, db, json } => {
                let store = Store::open(&db.db).await?;
                let summary = runner::summarise(&store, id).await?;
                show(json, &summary, || render::summary(&summary));
            }
            StudyAction::Export { id, db, csv, json } => {
                let store = Store::open(&db.db).await?;
                store.study(id).await?;
                export(&store, id, csv || !json).await?;
            }
        }
        Ok(())
    })
}

/// Trials read per page by `study export`.
const EXPORT_PAGE_ROWS: usize = 1000;

/// Print every trial of a study as CSV or as a pretty JSON array, page by
/// page (keyset pages by number): memory stays one page's whatever the
/// study's size, and the output is what [`trials_csv`] and a pretty
/// array of [`TrialView`]s give for the whole study at once.
async fn export(store: &Store, id: i64, csv: bool) -> Result<(), CliError> {
    let layout = if csv {
        let params = store
            .trials_after(id, None, 1)
            .await?
            .first()
            .map(|t| t.params.keys().cloned().collect())
            .unwrap_or_default();
        let metrics = store.metric_names(id).await?;
        let layout = CsvLayout { params, metrics };
        emit(&layout.header());
        Some(layout)
    } else {
        None
    };
    let mut after = None;
    let mut first = true;
    loop {
        let rows = store.trials_after(id, after, EXPORT_PAGE_ROWS).await?;
        let mut chunk = String::new();
        for r in &rows {
            let view = TrialView::from(r);
            match &layout {
                Some(layout) => layout.row(&view, &mut chunk),
                None => {
                    chunk.push_str(if first { "[\n" } else { ",\n" });
                    first = false;
                    let pretty = serde_json::to_string_pretty(&view).expect("trials serialise");
                    for (k, line) in pretty.lines().enumerate() {
                        if k > 0 {
                            chunk.push('\n');
                        }
                        chunk.push_str("  ");
                        chunk.push_str(line);
                    }
                }
            }
        }
        emit(&chunk);
        after = rows.last().map(|r| r.number);
        if rows.len() < EXPORT_PAGE_ROWS {
            break;
        }
    }
    if layout.is_none() {
        emit(if first { "[]\n" } else { "\n]\n" });
    }
    Ok(())
}

/// Run (or resume) a stored study to the end with progress on stderr, then
/// print its summary.
async fn run_to_end(store: &Store, id: i64, threads: usize, json: bool) -> Result<(), CliError> {
    let mut progress = ProgressPrinter::new();
    let summary = runner::run_study(store, id, threads, |p| progress.update(p)).await?;
    show(json, &summary, || render::summary(&summary));
    Ok(())
}

pub fn compare_grades(
    file: &Path,
    threads: Option<usize>,
    samples: Option<u32>,
    json: bool,
) -> Result<(), CliError> {
    let mut spec = load::grade_comparison(file)?;
    if let Some(n) = samples {
        if !spec.is_options() {
            return Err(CliError::Usage(format!(
                "--samples: {} compares grades, not manufacturing options; only an options file takes samples",
                file.display()
            )));
        }
        spec.samples = Some(n);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads_or_default(threads))
        .build()
        .map_err(|e| CliError::Io {
            what: "thread pool".into(),
            source: std::io::Error::other(e),
        })?;
    let budget = feedopt::budget::Budget::unlimited();
    let started = std::time::Instant::now();
    let printer = std::cell::RefCell::new(ProgressPrinter::counting("samples"));
    let report = |done: u64, failed: u64, total: u64| {
        printer
            .borrow_mut()
            .update(feedopt::report::study::Progress {
                total: total as i64,
                done: done as i64,
                failed: failed as i64,
                elapsed_s: started.elapsed().as_secs_f64(),
            })
    };
    let compared = if spec.is_options() {
        feedopt::study::manufacturing::run(&pool, &spec, &budget, &report).map(|(result, rows)| {
            // Sequential sampling may stop below the most it could take:
            // the last line says what it took.
            let failed = rows.iter().filter(|r| r.metric.is_none()).count() as u64;
            report(rows.len() as u64, failed, rows.len() as u64);
            feedopt::study::manufacturing::comparison(&spec, result)
        })
    } else {
        feedopt::study::grades::compare(&pool, &spec, &budget)
    };
    let result = compared.map_err(|e| match e {
        feedopt::study::grades::CompareError::Spec(source) => CliError::Spec {
            path: format!("grade comparison file {}", file.display()),
            source,
        },
        other => CliError::Usage(other.to_string()),
    })?;
    show(json, &result, || render::grades(&result));
    Ok(())
}
