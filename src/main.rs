//! The `feedopt` command line. Parsing and printing only; the work is done
//! by the library.

use clap::{Args, Parser, Subcommand};
use feedopt::cli::{self, CliError};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "feedopt",
    version,
    about = "Design CNC feed drives: servo motor, reducer, helical rack and pinion"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the REST API and the dashboard (SQLite file or PostgreSQL)
    Serve {
        /// Database URL: sqlite://FILE (default feedopt.db here) or postgres://USER@HOST:PORT/DB
        #[arg(long, default_value = feedopt::store::DEFAULT_DB)]
        db: String,
        /// Address to listen on (loopback by default; port 0 picks a free one)
        #[arg(long, default_value = "127.0.0.1:8080")]
        bind: String,
        /// Worker threads for trials (default: all cores)
        #[arg(long)]
        threads: Option<usize>,
        /// Serve the API and dashboard only; `feedopt work` processes run the studies
        #[arg(long = "no-local-workers")]
        no_local_workers: bool,
    },
    /// Run trials of any stored study from a shared database, until stopped (SIGTERM/Ctrl-C)
    Work {
        /// Database URL shared by every worker, e.g. postgres://feedopt@db:5432/feedopt
        #[arg(long)]
        db: String,
        /// Threads for trials (default: all cores)
        #[arg(long)]
        threads: Option<usize>,
        /// Name in the trials and workers tables (default HOST-PID); unique per process
        #[arg(long = "worker-id")]
        worker_id: Option<String>,
        /// Trials per claim (default 8 per thread)
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        batch: Option<u32>,
        /// A trial whose heartbeat is older than this is re-queued, s
        #[arg(long = "stale-after-s", default_value_t = 30.0)]
        stale_after_s: f64,
        /// Claims per trial before a lost trial is failed instead of re-queued
        #[arg(long = "max-attempts", default_value_t = 3, value_parser = clap::value_parser!(i64).range(1..=100))]
        max_attempts: i64,
        /// Pause between claims when no trial is waiting, ms
        #[arg(long = "poll-ms", default_value_t = 500, value_parser = clap::value_parser!(u64).range(10..=60_000))]
        poll_ms: u64,
        /// Exit once no study has a waiting trial
        #[arg(long = "exit-when-idle")]
        exit_when_idle: bool,
        /// Print what the worker did as JSON when it stops
        #[arg(long)]
        json: bool,
    },
    /// Print the OpenAPI document of the service
    Openapi,
    /// The paper's stiffness and tolerance results next to feedopt's
    Report {
        #[arg(long)]
        json: bool,
    },
    /// Time-varying mesh stiffness (potential-energy method) and the ISO 6336 cross-check
    Stiffness {
        #[command(flatten)]
        design: DesignArgs,
        /// Slices across the face width
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        slices: u32,
        /// Samples per mesh period
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(2..=65_536))]
        positions: u32,
        /// Carriage feed for the shaft and mesh frequencies, mm/s
        #[arg(long = "feed-mm-s", default_value_t = 50.0)]
        feed_mm_s: f64,
        #[arg(long)]
        json: bool,
    },
    /// Simulate the motor-alone step test or the coupled drive
    Simulate {
        /// motor-step (motor alone) or paper-coupled (the whole drive)
        #[arg(long, value_parser = ["motor-step", "paper-coupled"], default_value = "paper-coupled")]
        scenario: String,
        /// Gear of the coupled drive: paper (the paper's mesh) or paper-rack
        #[arg(long, default_value = "paper")]
        preset: String,
        /// Carriage feed, mm/s
        #[arg(long = "speed-mm-s", conflicts_with = "motor_rpm")]
        speed_mm_s: Option<f64>,
        /// Motor speed command, r/min (default 750.73)
        #[arg(long = "motor-rpm")]
        motor_rpm: Option<f64>,
        /// Simulated time, s (default 10 coupled, 0.8 motor-step)
        #[arg(long = "duration-s")]
        duration_s: Option<f64>,
        /// Switch the meshing error off
        #[arg(long = "no-mesh-error")]
        no_mesh_error: bool,
        /// Inverter dead-time voltage U_dt, V (e.g. 6.2); off by default
        #[arg(long = "dead-time-v")]
        dead_time_v: Option<f64>,
        /// ISO 1328 accuracy grade of the pinion
        #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(1..=12))]
        grade: u32,
        /// Integration step, us (ETD2; default 100)
        #[arg(long = "step-us")]
        step_us: Option<f64>,
        /// Write the recorded time series as CSV
        #[arg(long)]
        csv: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Tune the speed PI for a sensitivity bound M_s (sequence of QPs)
    Tune {
        /// rigid (total inertia) or two-mass (through the reducer)
        #[arg(long, value_parser = ["rigid", "two-mass"], default_value = "rigid")]
        plant: String,
        /// Maximum sensitivity M_s (> 1)
        #[arg(long, default_value_t = 1.4)]
        ms: f64,
        /// Loop delay, us
        #[arg(long = "delay-us", default_value_t = 0.0)]
        delay_us: f64,
        /// Set-point weight b of the proportional term (0..1), for the step prediction
        #[arg(long = "setpoint-weight", default_value_t = 1.0)]
        setpoint_weight: f64,
        /// Design the current PIs by pole-zero cancellation at this bandwidth first
        #[arg(long = "current-bandwidth-rad-s")]
        current_bandwidth_rad_s: Option<f64>,
        /// A gear design as JSON (default: the paper's drive)
        #[arg(long)]
        design: Option<PathBuf>,
        /// Analyse these speed gains instead of tuning (needs --ki too)
        #[arg(long, requires = "ki")]
        kp: Option<f64>,
        /// Analyse these speed gains instead of tuning (needs --kp too)
        #[arg(long, requires = "kp")]
        ki: Option<f64>,
        #[arg(long)]
        json: bool,
    },
    /// Design studies stored in SQLite: run, list, show, resume, export
    Study {
        #[command(subcommand)]
        action: StudyAction,
    },
    /// Compare accuracy grades for one geometry against a tolerance
    Grades {
        #[command(subcommand)]
        action: GradesAction,
    },
    /// ISO 1328-1 tolerances by accuracy grade
    Tolerances {
        #[command(flatten)]
        design: DesignArgs,
        /// One grade (1..12)
        #[arg(long, conflicts_with = "grades", value_parser = clap::value_parser!(u32).range(1..=12))]
        grade: Option<u32>,
        /// A range of grades, A-B (default 1-12)
        #[arg(long)]
        grades: Option<String>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum StudyAction {
    /// Submit a study and run it to completion
    Run {
        file: PathBuf,
        #[command(flatten)]
        db: DbArgs,
        /// Worker threads (default: all cores)
        #[arg(long, conflicts_with = "no_local_workers")]
        threads: Option<usize>,
        /// Only submit and wait: `feedopt work` processes on the shared database run it
        #[arg(long = "no-local-workers")]
        no_local_workers: bool,
        #[arg(long)]
        json: bool,
    },
    /// List stored studies
    List {
        #[command(flatten)]
        db: DbArgs,
        #[arg(long)]
        json: bool,
    },
    /// A study's state, best trial and Pareto front
    Show {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long)]
        json: bool,
    },
    /// Continue an interrupted study
    Resume {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// Every trial of a study
    Export {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long, conflicts_with = "json")]
        csv: bool,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum GradesAction {
    /// Evaluate each grade and recommend the cheapest that meets the tolerance
    Compare {
        file: PathBuf,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct DbArgs {
    /// Database URL (default: feedopt.db in the working directory)
    #[arg(long, default_value = feedopt::store::DEFAULT_DB)]
    db: String,
}

#[derive(Args)]
struct DesignArgs {
    /// A built-in design: paper (mate read as a 30-tooth gear) or paper-rack
    #[arg(long, conflicts_with = "design")]
    preset: Option<String>,
    /// A gear design as JSON (module_mm, helix_deg, teeth, face_width_mm, ...)
    #[arg(long)]
    design: Option<PathBuf>,
}

impl DesignArgs {
    fn load(&self) -> Result<cli::NamedDesign, CliError> {
        cli::load_design(self.preset.as_deref(), self.design.as_deref())
    }
}

/// Write to stdout; a reader that went away (`| head`) is not an error.
fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(err) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        if err.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: writing output: {err}");
            std::process::exit(1);
        }
    }
}

/// JSON with `--json`, else the human-readable table.
fn show<T: serde::Serialize>(json: bool, value: &T, text: impl FnOnce() -> String) {
    if json {
        print_json(value);
    } else {
        emit(&text());
    }
}

fn print_json<T: serde::Serialize>(value: &T) {
    emit(&(serde_json::to_string_pretty(value).expect("reports serialise") + "\n"));
}

fn run(command: Command) -> Result<(), CliError> {
    match command {
        Command::Serve {
            db,
            bind,
            threads,
            no_local_workers,
        } => {
            let threads = threads_or_default(threads)?;
            let token = std::env::var("FEEDOPT_TOKEN")
                .ok()
                .filter(|t| !t.is_empty());
            init_logs();
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .map_err(|e| CliError::Usage(format!("async runtime: {e}")))?;
            runtime
                .block_on(feedopt::server::serve(
                    &db,
                    &bind,
                    threads,
                    token,
                    !no_local_workers,
                ))
                .map_err(CliError::Usage)?;
        }
        Command::Work {
            db,
            threads,
            worker_id,
            batch,
            stale_after_s,
            max_attempts,
            poll_ms,
            exit_when_idle,
            json,
        } => {
            if !(stale_after_s.is_finite() && stale_after_s >= 1.0) {
                return Err(CliError::Usage(format!(
                    "--stale-after-s must be at least 1 s (got {stale_after_s})"
                )));
            }
            if worker_id
                .as_deref()
                .is_some_and(|w| w.trim().is_empty() || w.len() > 200)
            {
                return Err(CliError::Usage(
                    "--worker-id must be 1 to 200 characters".into(),
                ));
            }
            let threads = threads_or_default(threads)?;
            let mut opts = feedopt::store::worker::WorkOptions::new(threads);
            if let Some(name) = worker_id {
                opts.name = name;
            }
            if let Some(b) = batch {
                opts.batch = b as usize;
            }
            opts.exit_when_idle = exit_when_idle;
            opts.poll = std::time::Duration::from_millis(poll_ms);
            opts.reap = feedopt::store::ReapPolicy {
                stale_after: std::time::Duration::from_secs_f64(stale_after_s),
                max_attempts,
            };
            init_logs();
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .map_err(|e| CliError::Usage(format!("async runtime: {e}")))?;
            let report = runtime.block_on(work(&db, opts))?;
            if json {
                print_json(&report);
            }
        }
        Command::Openapi => emit(&feedopt::server::api::openapi_json()),
        Command::Report { json } => {
            let report = cli::paper_report(50, 256)?;
            show(json, &report, || cli::render_paper_report(&report));
        }
        Command::Stiffness {
            design,
            slices,
            positions,
            feed_mm_s,
            json,
        } => {
            if !feed_mm_s.is_finite() || feed_mm_s < 0.0 {
                return Err(CliError::Usage(format!(
                    "--feed-mm-s {feed_mm_s}: must be a non-negative number"
                )));
            }
            let named = design.load()?;
            let report =
                cli::stiffness_report(&named, slices as usize, positions as usize, feed_mm_s);
            show(json, &report, || cli::render_stiffness(&report));
        }
        Command::Simulate {
            scenario,
            preset,
            speed_mm_s,
            motor_rpm,
            duration_s,
            no_mesh_error,
            dead_time_v,
            grade,
            step_us,
            csv,
            json,
        } => {
            let args = cli::SimulateArgs {
                scenario,
                preset,
                speed_mm_s,
                motor_rpm,
                duration_s,
                mesh_error: !no_mesh_error,
                dead_time_v,
                grade,
                step_us,
            };
            let out = cli::simulate(&args)?;
            if let Some(path) = csv {
                std::fs::write(&path, out.record.to_csv())
                    .map_err(|e| CliError::Usage(format!("--csv {}: {e}", path.display())))?;
            }
            if json {
                print_json(&out.json);
            } else {
                emit(&out.text);
            }
        }
        Command::Tune {
            plant,
            ms,
            delay_us,
            setpoint_weight,
            current_bandwidth_rad_s,
            design,
            kp,
            ki,
            json,
        } => {
            let named = match &design {
                Some(path) => cli::load_design(None, Some(path))?,
                None => cli::load_design(Some("paper"), None)?,
            };
            let plant = if plant == "two-mass" {
                feedopt::tuning::PlantModel::TwoMass
            } else {
                feedopt::tuning::PlantModel::Rigid
            };
            if !delay_us.is_finite() {
                return Err(CliError::Usage(format!(
                    "--delay-us {delay_us}: must be a number"
                )));
            }
            let target = feedopt::tuning::TuneTarget {
                ms,
                plant,
                delay_s: delay_us * 1e-6,
                setpoint_weight,
                current_bandwidth_rad_s,
            };
            let started = std::time::Instant::now();
            let drive = feedopt::drive::FeedDrive::with_gear(named.design.clone());
            let tuned = match (kp, ki) {
                (Some(kp), Some(ki)) => feedopt::tuning::pi::analyse_gains(&drive, &target, kp, ki),
                _ => feedopt::tuning::tune(&drive, &target),
            }
            .map_err(|e| CliError::Usage(e.to_string()))?;
            let report = cli::tune_report(
                &named.source,
                &target,
                &tuned,
                started.elapsed().as_secs_f64() * 1e3,
            );
            show(json, &report, || cli::render_tune(&report));
        }
        Command::Study { action } => study(action)?,
        Command::Grades {
            action:
                GradesAction::Compare {
                    file,
                    threads,
                    json,
                },
        } => {
            let spec = cli::load_grade_comparison(&file)?;
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads_or_default(threads)?)
                .build()
                .map_err(|e| CliError::Usage(e.to_string()))?;
            let result = feedopt::study::grades::compare(&pool, &spec)
                .map_err(|e| CliError::Usage(e.to_string()))?;
            show(json, &result, || cli::render_grades(&result));
        }
        Command::Tolerances {
            design,
            grade,
            grades,
            json,
        } => {
            let named = design.load()?;
            let list = match (grade, grades) {
                (Some(q), _) => vec![q],
                (None, Some(text)) => cli::parse_grades(&text)?,
                (None, None) => (1..=12).collect(),
            };
            let rows = cli::tolerance_rows(&named.design, &list)?;
            show(json, &rows, || cli::render_tolerances(&named, &rows));
        }
    }
    Ok(())
}

fn threads_or_default(threads: Option<usize>) -> Result<usize, CliError> {
    match threads {
        Some(0) => Err(CliError::Usage("--threads must be at least 1".into())),
        Some(n) if n > 1024 => Err(CliError::Usage(format!("--threads {n}: at most 1024"))),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

fn init_logs() {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// `feedopt work`: connect (waiting while the database is unreachable),
/// then run trials until SIGTERM or Ctrl-C; the batch in hand is finished
/// and written first.
async fn work(
    db: &str,
    opts: feedopt::store::worker::WorkOptions,
) -> Result<feedopt::store::worker::WorkReport, CliError> {
    let shown = feedopt::server::redact_url(db);
    let (stop_tx, stop) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        feedopt::server::shutdown_signal().await;
        let _ = stop_tx.send(true);
    });
    let Some(store) = feedopt::store::worker::open_when_up(db, stop.clone())
        .await
        .map_err(|e| CliError::Usage(format!("database {shown}: {e}")))?
    else {
        return Ok(feedopt::store::worker::WorkReport::default());
    };
    tracing::info!(
        "worker {} on {} threads, batches of {}, database {shown} ({})",
        opts.name,
        opts.threads,
        opts.batch,
        store.backend()
    );
    let report = feedopt::store::worker::work(&store, &opts, stop, |_| {})
        .await
        .map_err(|e| CliError::Usage(e.to_string()))?;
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

/// Run (or resume) a stored study to the end with progress on stderr, then
/// print its summary.
async fn run_to_end(
    store: &feedopt::store::Store,
    id: i64,
    threads: usize,
    json: bool,
) -> Result<(), CliError> {
    let mut progress = cli::ProgressPrinter::new();
    let summary = feedopt::store::runner::run_study(store, id, threads, |p| progress.update(p))
        .await
        .map_err(|e| CliError::Usage(e.to_string()))?;
    show(json, &summary, || cli::render_summary(&summary));
    Ok(())
}

fn study(action: StudyAction) -> Result<(), CliError> {
    use feedopt::store::{runner, Store};
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| CliError::Usage(format!("async runtime: {e}")))?;
    let db_err = |e: feedopt::store::StoreError| CliError::Usage(e.to_string());
    runtime.block_on(async {
        match action {
            StudyAction::Run {
                file,
                db,
                threads,
                no_local_workers,
                json,
            } => {
                let spec = cli::load_study(&file)?;
                let threads = threads_or_default(threads)?;
                let store = Store::open(&db.db).await.map_err(db_err)?;
                let trials = feedopt::study::sample(&spec);
                let id = store.create_study(&spec, &trials).await.map_err(db_err)?;
                if no_local_workers {
                    eprintln!(
                        "study {id}: {} trials submitted to {}; waiting for workers",
                        trials.len(),
                        feedopt::server::redact_url(&db.db)
                    );
                    let mut progress = cli::ProgressPrinter::new();
                    let mut warned = false;
                    let summary = runner::wait_for_study(&store, id, |p, workers| {
                        if workers == 0 && !warned {
                            eprintln!("no worker has a heartbeat yet: start `feedopt work --db URL` on any machine");
                            warned = true;
                        }
                        progress.update(p)
                    })
                    .await
                    .map_err(db_err)?;
                    show(json, &summary, || cli::render_summary(&summary));
                } else {
                    eprintln!("study {id}: {} trials on {threads} threads", trials.len());
                    run_to_end(&store, id, threads, json).await?;
                }
            }
            StudyAction::Resume {
                id,
                db,
                threads,
                json,
            } => {
                let threads = threads_or_default(threads)?;
                let store = Store::open(&db.db).await.map_err(db_err)?;
                run_to_end(&store, id, threads, json).await?;
            }
            StudyAction::List { db, json } => {
                let store = Store::open(&db.db).await.map_err(db_err)?;
                let rows = store.studies().await.map_err(db_err)?;
                if json {
                    print_json(&rows);
                } else {
                    let mut s = format!(
                        "{:>4}  {:<10} {:>8} {:>8} {:>8}  name\n",
                        "id", "state", "trials", "done", "failed"
                    );
                    for r in &rows {
                        s.push_str(&format!(
                            "{:>4}  {:<10} {:>8} {:>8} {:>8}  {}\n",
                            r.id, r.state, r.trials_total, r.trials_done, r.trials_failed, r.name
                        ));
                    }
                    emit(&s);
                }
            }
            StudyAction::Show { id, db, json } => {
                let store = Store::open(&db.db).await.map_err(db_err)?;
                let summary = runner::summarise(&store, id).await.map_err(db_err)?;
                if json {
                    print_json(&summary)
                } else {
                    emit(&cli::render_summary(&summary))
                }
            }
            StudyAction::Export { id, db, csv, json } => {
                let store = Store::open(&db.db).await.map_err(db_err)?;
                store.study(id).await.map_err(db_err)?;
                let rows = cli::export_rows(&store.trials(id).await.map_err(db_err)?);
                if csv || !json {
                    emit(&cli::export_csv(&rows));
                } else {
                    print_json(&rows);
                }
            }
        }
        Ok(())
    })
}

fn main() -> ExitCode {
    let parsed = match Cli::try_parse() {
        Ok(parsed) => parsed,
        Err(err) => {
            use clap::error::ErrorKind;
            match err.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = err.print();
                    return ExitCode::SUCCESS;
                }
                ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
                | ErrorKind::MissingSubcommand => {
                    eprintln!("error: a command is required: serve, report, stiffness, tolerances, simulate, tune, study or grades (see feedopt --help)");
                    return ExitCode::from(2);
                }
                _ => {}
            }
            // One readable line: clap's message up to its usage block, joined.
            let text = err.render().to_string();
            let line = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect::<Vec<_>>()
                .join(" ");
            let line = line.trim_start_matches("error: ");
            eprintln!("error: {line}");
            return ExitCode::from(2);
        }
    };
    match run(parsed.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(2)
        }
    }
}
