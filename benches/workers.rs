//! Bench: the shared PostgreSQL store with `feedopt work` processes.
//!
//! 1. Trials/s of a 160-trial study (paper-coupled, 5 s simulated each)
//!    run by 1, 2 and 4 worker processes of one thread each on this
//!    machine, against one PostgreSQL server on loopback (durable: fsync
//!    on, the default settings).
//! 2. The database's own cost per trial: claim latency (batches of 1 and
//!    8) and the write of a batch of results with their artifacts, with 1
//!    and 4 concurrent clients and no evaluation at all, which bounds the
//!    trials/s one PostgreSQL server can hand out.
//!
//! Prints figures; asserts nothing. Needs a PostgreSQL server (see
//! .ci/pg-cluster). Run: cargo bench --bench workers

#[path = "../tests/common/pg.rs"]
mod pg;

use feedopt::store::{Claimed, Store, StudyOutcomes};
use feedopt::study::{evaluate, sample, Outcome, StudySpec};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn spec(trials: usize) -> StudySpec {
    serde_json::from_str(&format!(
        r#"{{"name":"bench","scenario":{{"revolutions":1}},
            "gear":{{"helix_deg":{{"range":[12,28]}},"grade":{{"range":[4,9],"int":true}}}},
            "objectives":[{{"metric":"te_rms_um","direction":"min"}}],
            "sampler":{{"kind":"lhs","trials":{trials},"seed":5}}}}"#
    ))
    .unwrap()
}

/// Trials of the database-only part, per configuration.
const DB_TRIALS: usize = 6400;

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let Some(pg) = pg::Pg::get_with("bench", "") else {
        println!("no PostgreSQL server: nothing measured");
        return;
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {cores} cores; PostgreSQL on loopback, fsync on");

    // 1. Worker processes (WORKERS_DB_ONLY=1 skips them).
    if std::env::var_os("WORKERS_DB_ONLY").is_none() {
        processes(&pg, &rt, cores);
    }
    database_only(&pg, &rt);
    std::thread::sleep(Duration::from_millis(10));
}

fn processes(pg: &pg::Pg, rt: &tokio::runtime::Runtime, cores: usize) {
    let n_trials = 160;
    let mut base = 0.0;
    for workers in [1usize, 2, 4] {
        let url = pg.database(&format!("bench_w{workers}"));
        let s = spec(n_trials);
        let (store, id) = rt.block_on(async {
            let store = Store::open(&url).await.unwrap();
            let id = store.create_study(&s, &sample(&s)).await.unwrap();
            (store, id)
        });
        let started = Instant::now();
        let mut children: Vec<_> = (0..workers)
            .map(|k| {
                Command::new(env!("CARGO_BIN_EXE_feedopt"))
                    .args(["work", "--db", &url, "--threads", "1", "--exit-when-idle"])
                    .args(["--worker-id", &format!("bench-{k}"), "--poll-ms", "20"])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in &mut children {
            c.wait().unwrap();
        }
        let wall = started.elapsed().as_secs_f64();
        let (done, trial_ms) = rt.block_on(async {
            let row = store.study(id).await.unwrap();
            let trials = store.trials(id).await.unwrap();
            let ms: f64 =
                trials.iter().filter_map(|t| t.wall_ms).sum::<f64>() / trials.len() as f64;
            store.close().await;
            (row.trials_done, ms)
        });
        let rate = done as f64 / wall;
        if workers == 1 {
            base = rate;
        }
        println!(
            "{workers} worker process(es) x 1 thread: {done}/{n_trials} trials in {wall:.2} s = {rate:.1} trials/s \
             ({:.2}x one worker; mean trial {trial_ms:.1} ms)",
            rate / base
        );
    }

    // For comparison: the same study in one process on SQLite.
    let dir = std::env::temp_dir().join(format!("feedopt-bench-workers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sqlite = format!("sqlite://{}", dir.join("bench.db").display());
    let summary = rt.block_on(async {
        let store = Store::open(&sqlite).await.unwrap();
        let s = spec(n_trials);
        let id = store.create_study(&s, &sample(&s)).await.unwrap();
        feedopt::worker::runner::run_study(&store, id, cores, |_| {})
            .await
            .unwrap()
    });
    println!(
        "for comparison, study run on SQLite with {cores} threads in one process: {:.1} trials/s",
        summary.completed as f64 / summary.wall_s
    );
    std::fs::remove_dir_all(dir).ok();
}

/// 2. The database's cost per trial, without evaluation.
fn database_only(pg: &pg::Pg, rt: &tokio::runtime::Runtime) {
    let s = spec(1);
    let one = sample(&s).remove(0);
    let Outcome::Complete {
        metrics, artifacts, ..
    } = evaluate(&s, &one)
    else {
        panic!("the bench trial fails")
    };
    let plot_kb = (serde_json::to_string(&artifacts).unwrap().len() as f64) / 1e3;
    let full = Outcome::Complete {
        metrics: metrics.clone(),
        artifacts,
        wall_ms: 1.0,
    };
    let bare = Outcome::Complete {
        metrics,
        artifacts: Default::default(),
        wall_ms: 1.0,
    };
    println!("plot data per trial: {plot_kb:.1} kB of JSON");
    for (clients, batch, plots) in [
        (1usize, 1usize, true),
        (1, 8, true),
        (4, 8, true),
        (1, 8, false),
        (4, 8, false),
        (4, 32, true),
        (4, 64, true),
    ] {
        let outcome = if plots { full.clone() } else { bare.clone() };
        let url = pg.database(&format!("bench_db_{clients}_{batch}_{plots}"));
        let per_client = DB_TRIALS / clients;
        let results = rt.block_on(async {
            let store = Store::open(&url).await.unwrap();
            let big = spec(DB_TRIALS);
            let id = store.create_study(&big, &sample(&big)).await.unwrap();
            let started = Instant::now();
            let tasks: Vec<_> = (0..clients)
                .map(|c| {
                    let (store, outcome) = (store.clone(), outcome.clone());
                    tokio::spawn(async move {
                        let name = format!("db-{c}");
                        store
                            .register_worker(&name, 1, Duration::from_secs(30))
                            .await
                            .unwrap();
                        let (mut claims, mut writes) = (Vec::new(), Vec::new());
                        let mut n = 0;
                        while n < per_client {
                            let t = Instant::now();
                            let got: Vec<Claimed> =
                                store.claim(Some(id), batch, &name).await.unwrap();
                            claims.push(t.elapsed().as_secs_f64() * 1e3);
                            if got.is_empty() {
                                break;
                            }
                            n += got.len();
                            let done: Vec<(i64, Outcome)> =
                                got.iter().map(|c| (c.number, outcome.clone())).collect();
                            let t = Instant::now();
                            store
                                .complete(
                                    &name,
                                    &[StudyOutcomes {
                                        study_id: id,
                                        outcomes: done,
                                    }],
                                )
                                .await
                                .unwrap();
                            writes.push(t.elapsed().as_secs_f64() * 1e3);
                        }
                        (claims, writes, n)
                    })
                })
                .collect();
            let mut all = (Vec::new(), Vec::new(), 0);
            for t in tasks {
                let (c, w, n) = t.await.unwrap();
                all.0.extend(c);
                all.1.extend(w);
                all.2 += n;
            }
            let wall = started.elapsed().as_secs_f64();
            store.close().await;
            (all, wall)
        });
        let ((mut claims, mut writes, n), wall) = results;
        claims.sort_by(f64::total_cmp);
        writes.sort_by(f64::total_cmp);
        println!(
            "database only, {clients} client(s), batches of {batch}, {}: claim p50 {:.2} ms p99 {:.2} ms; \
             write p50 {:.2} ms p99 {:.2} ms; {:.3} ms of database latency per trial; {:.0} trials/s handed out and written",
            if plots { "plot data of the leaders" } else { "no plot data" },
            quantile(&claims, 0.5),
            quantile(&claims, 0.99),
            quantile(&writes, 0.5),
            quantile(&writes, 0.99),
            (claims.iter().sum::<f64>() + writes.iter().sum::<f64>()) / n as f64,
            n as f64 / wall
        );
    }
}
