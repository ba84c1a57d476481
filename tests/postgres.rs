//! The shared store on a real PostgreSQL server, with `feedopt work`
//! processes as the workers: a worker killed with SIGKILL mid-study, claim
//! races between 8 workers, the database restarted mid-study, the reaper's
//! retry limit, and the same results as on SQLite.
//!
//! The server is the one `.ci/run` starts, or one started here (see
//! `common/pg.rs`); the tests take turns, since one of them restarts it.

mod common;

use common::fixture::{runtime, SpecBuilder, TempDir};
use common::http;
use common::pg::Pg;
use feedopt::store::{ReapPolicy, ReapScope, Reaped, Store, StudyOutcomes};
use feedopt::study::{sample, StudySpec, StudyState, TrialState};
use serde_json::Value;
use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

fn feedopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feedopt"))
}

fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("work-{name}"))
}

/// A light study (one revolution at 200 mm/s, about 2.1 s simulated per
/// trial) over gear and grade.
fn spec_json(trials: usize, seed: u64) -> String {
    SpecBuilder::new(trials).name("shared").seed(seed).json()
}

fn rt() -> tokio::runtime::Runtime {
    runtime()
}

struct Worker(Child);

impl Worker {
    fn start(url: &str, name: &str, extra: &[&str], log: &std::path::Path) -> Worker {
        let log = std::fs::File::create(log).unwrap();
        let child = feedopt()
            .args([
                "work",
                "--db",
                url,
                "--threads",
                "1",
                "--worker-id",
                name,
                "--poll-ms",
                "50",
            ])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        Worker(child)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

type Metrics = Option<BTreeMap<String, f64>>;

/// Per trial: (state, attempts, metrics) from the store, and the study row.
fn audit(url: &str, id: i64) -> (Vec<(TrialState, i64, Metrics)>, Value) {
    rt().block_on(async {
        let store = Store::open(url).await.unwrap();
        let trials = store.trials(id).await.unwrap();
        let attempts = store.attempts(id).await.unwrap();
        let row = store.study(id).await.unwrap();
        store.close().await;
        assert_eq!(trials.len(), attempts.len());
        let rows = trials
            .into_iter()
            .zip(attempts)
            .map(|(t, a)| {
                assert_eq!(t.number, a.number);
                (t.state, a.attempts, t.metrics)
            })
            .collect();
        (rows, serde_json::to_value(&row).unwrap())
    })
}

/// The same study on a fresh SQLite file with the local runner.
fn sqlite_metrics(dir: &std::path::Path, spec: &str) -> Vec<Metrics> {
    let url = format!("sqlite://{}", dir.join("reference.db").display());
    rt().block_on(async {
        let store = Store::open(&url).await.unwrap();
        let s: StudySpec = serde_json::from_str(spec).unwrap();
        let id = store.create_study(&s, &sample(&s)).await.unwrap();
        feedopt::worker::runner::run_study(&store, id, 2, |_| {})
            .await
            .unwrap();
        store
            .trials(id)
            .await
            .unwrap()
            .into_iter()
            .map(|t| t.metrics)
            .collect()
    })
}

fn wait_until(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn trials_done(url: &str, id: i64) -> i64 {
    rt().block_on(async {
        match Store::open(url).await {
            Ok(store) => {
                let n = store.study(id).await.map_or(-1, |r| r.trials_done);
                store.close().await;
                n
            }
            Err(_) => -1,
        }
    })
}

/// Trials written per worker name.
fn per_worker(url: &str) -> BTreeMap<String, i64> {
    rt().block_on(async {
        let store = Store::open(url).await.unwrap();
        let w = store.workers(Duration::from_secs(600)).await.unwrap();
        store.close().await;
        w.into_iter().map(|w| (w.name, w.trials_done)).collect()
    })
}

/// `feedopt serve --no-local-workers` on port 0.
struct Service {
    child: Child,
    addr: String,
}

impl Service {
    fn start(url: &str) -> Service {
        let (child, addr, line) = http::spawn_serve(&["--no-local-workers", "--db", url], None);
        assert!(line.contains("no local workers"), "{line}");
        Service { child, addr }
    }

    fn request(&self, method: &str, path: &str, body: Option<&str>) -> (u16, Value) {
        let (status, _, body) = http::request(&self.addr, method, path, body, &[]);
        (status, serde_json::from_str(&body).unwrap_or(Value::Null))
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Every trial done, claimed once except `rerun_at_most` of them
/// (those a killed worker held), with the metrics of the SQLite run.
fn assert_exactly_once(
    url: &str,
    id: i64,
    dir: &std::path::Path,
    spec: &str,
    rerun_at_most: usize,
) -> usize {
    let (rows, study) = audit(url, id);
    let total = rows.len() as i64;
    assert_eq!(study["state"], "done", "{study}");
    assert_eq!(study["trials_done"], total, "{study}");
    assert_eq!(study["trials_failed"], 0, "{study}");
    assert!(rows
        .iter()
        .all(|(s, a, m)| *s == TrialState::Done && *a >= 1 && m.is_some()));
    let rerun = rows.iter().filter(|(_, a, _)| *a > 1).count();
    assert!(
        rerun <= rerun_at_most,
        "{rerun} trials were claimed more than once"
    );
    let reference = sqlite_metrics(dir, spec);
    let got: Vec<_> = rows.into_iter().map(|(_, _, m)| m).collect();
    assert_eq!(got, reference, "PostgreSQL and SQLite runs differ");
    rerun
}

/// The service without local workers, a study of `spec` submitted to it,
/// and three workers (`{prefix}0..2`, batches of 4) running it; returns
/// once 30 trials are done.
fn shared_study(
    url: &str,
    dir: &std::path::Path,
    spec: &str,
    prefix: &str,
) -> (Service, i64, Vec<Worker>) {
    let service = Service::start(url);
    let (status, created) = service.request("POST", "/v1/studies", Some(spec));
    assert_eq!(status, 202, "{created}");
    let id = created["id"].as_i64().unwrap();
    let workers: Vec<Worker> = (0..3)
        .map(|k| {
            Worker::start(
                url,
                &format!("{prefix}{k}"),
                &["--batch", "4"],
                &dir.join(format!("{prefix}{k}.log")),
            )
        })
        .collect();
    wait_until("30 trials", Duration::from_secs(120), || {
        trials_done(url, id) >= 30
    });
    (service, id, workers)
}

#[test]
fn three_workers_one_killed_with_sigkill_every_trial_completed_once() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("kill") else { return };
    let url = pg.database("feedopt_kill");
    let dir = temp_dir("kill");
    let spec = spec_json(150, 3);
    let (service, id, workers) = shared_study(&url, dir.path(), &spec, "w");
    let mut workers: Vec<Option<Worker>> = workers.into_iter().map(Some).collect();
    let mut victim = workers[1].take().unwrap();
    victim.0.kill().unwrap(); // SIGKILL, mid-batch
    victim.0.wait().unwrap();
    let at_kill = trials_done(&url, id);
    assert!(at_kill < 150, "the study ended before the kill ({at_kill})");
    wait_until("the study to finish", Duration::from_secs(180), || {
        service.request("GET", &format!("/v1/studies/{id}"), None).1["state"] == "done"
    });
    let (_, live) = service.request("GET", "/v1/workers", None);
    assert_eq!(live["backend"], "postgres", "{live}");
    // Sorting by a metric happens in PostgreSQL's SQL: check the order.
    let (status, page) = service.request(
        "GET",
        &format!("/v1/studies/{id}/trials?sort=te_rms_um&limit=150"),
        None,
    );
    assert_eq!(status, 200, "{page}");
    let rms: Vec<f64> = page["trials"]
        .as_array()
        .unwrap_or_else(|| panic!("{page}"))
        .iter()
        .map(|t| t["metrics"]["te_rms_um"].as_f64().unwrap())
        .collect();
    assert_eq!(rms.len(), 150);
    assert!(
        rms.windows(2).all(|w| w[0] <= w[1]),
        "not sorted by te_rms_um"
    );
    let rerun = assert_exactly_once(&url, id, dir.path(), &spec, 4);
    eprintln!(
        "killed w1 at {at_kill}/150 trials; {rerun} of its claimed trials re-run by the others"
    );
    drop(workers);
}

/// An adaptive (TPE) study on the shared store: three workers, one killed
/// with SIGKILL mid-study; the trials the others suggest and run are those
/// of the same study on SQLite with the local runner, trial by trial.
#[test]
fn an_adaptive_study_on_workers_one_killed_equals_the_local_run() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("adaptive") else {
        return;
    };
    let url = pg.database("feedopt_adaptive");
    let dir = temp_dir("adaptive");
    let spec = SpecBuilder::new(96)
        .name("adaptive")
        .seed(4)
        .sampler("tpe")
        .json();
    let (service, id, workers) = shared_study(&url, dir.path(), &spec, "a");
    let mut workers: Vec<Option<Worker>> = workers.into_iter().map(Some).collect();
    let mut victim = workers[1].take().unwrap();
    victim.0.kill().unwrap();
    victim.0.wait().unwrap();
    let at_kill = trials_done(&url, id);
    assert!(at_kill < 96, "the study ended before the kill ({at_kill})");
    wait_until("the study to finish", Duration::from_secs(180), || {
        service.request("GET", &format!("/v1/studies/{id}"), None).1["state"] == "done"
    });
    let (_, detail) = service.request("GET", &format!("/v1/studies/{id}"), None);
    assert_eq!(detail["sampler"], "tpe, batches of 8", "{detail}");
    let rerun = assert_exactly_once(&url, id, dir.path(), &spec, 4);
    eprintln!("adaptive: killed a1 at {at_kill}/96 trials; {rerun} trials re-run");
    drop(workers);
}

#[test]
fn claim_races_8_workers_200_trials_no_trial_run_twice() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("race") else { return };
    let url = pg.database("feedopt_race");
    let dir = temp_dir("race");
    let spec = spec_json(200, 5);
    let id = rt().block_on(async {
        let store = Store::open(&url).await.unwrap();
        let s: StudySpec = serde_json::from_str(&spec).unwrap();
        store.create_study(&s, &sample(&s)).await.unwrap()
    });
    // One trial per claim maximises the contention on the claim statement.
    let mut workers: Vec<Worker> = (0..8)
        .map(|k| {
            Worker::start(
                &url,
                &format!("r{k}"),
                &["--batch", "1", "--exit-when-idle"],
                &dir.path().join(format!("r{k}.log")),
            )
        })
        .collect();
    for w in &mut workers {
        let status = w.0.wait().unwrap();
        assert!(status.success(), "a worker failed: {status}");
    }
    let rerun = assert_exactly_once(&url, id, dir.path(), &spec, 0);
    assert_eq!(rerun, 0);
    let per_worker = rt().block_on(async {
        let store = Store::open(&url).await.unwrap();
        store.workers(Duration::from_secs(600)).await.unwrap()
    });
    let counts: Vec<i64> = per_worker.iter().map(|w| w.trials_done).collect();
    assert_eq!(counts.iter().sum::<i64>(), 200, "{counts:?}");
    assert!(
        counts.iter().filter(|c| **c > 0).count() >= 2,
        "one worker took everything: {counts:?}"
    );
    eprintln!("trials per worker: {counts:?}");
}

#[test]
fn database_restarted_mid_study_workers_recover() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("restart") else { return };
    let url = pg.database("feedopt_restart");
    let dir = temp_dir("restart");
    let spec = spec_json(150, 9);
    let (service, id, workers) = shared_study(&url, dir.path(), &spec, "d");
    pg.restart();
    let at_restart = per_worker(&url);
    let after = trials_done(&url, id);
    assert!(after < 150, "the study ended before the restart ({after})");
    wait_until("the study to finish", Duration::from_secs(180), || {
        service.request("GET", &format!("/v1/studies/{id}"), None).1["state"] == "done"
    });
    // The workers lived through it: none was reaped, no trial ran twice.
    assert_exactly_once(&url, id, dir.path(), &spec, 0);
    // Every worker went on writing trials after the restart.
    let after_counts = per_worker(&url);
    for (name, n) in &after_counts {
        let before = at_restart.get(name).copied().unwrap_or(0);
        assert!(
            *n > before,
            "{name} wrote nothing after the restart ({before} -> {n})"
        );
    }
    eprintln!("restart at {after}/150 trials; trials per worker at the restart {at_restart:?}, at the end {after_counts:?}");
    drop(workers);
}

/// The reaper on both backends: a worker on another machine stops
/// heartbeating; its trials come back, and fail at the retry limit.
#[test]
fn stale_claims_are_requeued_then_failed_at_the_retry_limit_on_both_backends() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("reap");
    let sqlite = format!("sqlite://{}", dir.path().join("reap.db").display());
    let (urls, pg) = Pg::both(sqlite, "reap", "feedopt_reap");
    for url in urls {
        rt().block_on(async {
            let store = Store::open(&url).await.unwrap();
            let s: StudySpec = serde_json::from_str(&spec_json(3, 1)).unwrap();
            let id = store.create_study(&s, &sample(&s)).await.unwrap();
            let policy = ReapPolicy {
                stale_after: Duration::from_millis(300),
                max_attempts: 2,
                ..ReapPolicy::default()
            };
            // "ghost" never registered: only its heartbeat can tell.
            let first = store.claim(Some(id), 2, "ghost").await.unwrap();
            assert_eq!(first.iter().map(|c| c.number).collect::<Vec<_>>(), [0, 1]);
            let all = ReapScope::All { stale: true };
            assert_eq!(
                store.reap(policy, all).await.unwrap().requeued,
                0,
                "{url}: fresh claims are not stale"
            );
            tokio::time::sleep(Duration::from_millis(400)).await;
            // Right after an outage of its own, a reaper judges nobody by
            // heartbeats.
            let grace = ReapScope::All { stale: false };
            assert_eq!(
                store.reap(policy, grace).await.unwrap(),
                Reaped::default(),
                "{url}"
            );
            let r = store.reap(policy, all).await.unwrap();
            assert_eq!((r.requeued, r.failed), (2, 0), "{url}");
            // A late result of the lost claim is not written.
            let late = vec![StudyOutcomes {
                study_id: id,
                outcomes: vec![(
                    0,
                    feedopt::study::Outcome::Failed {
                        error: "late".into(),
                        wall_ms: 1.0,
                    },
                )],
            }];
            assert_eq!(store.complete("ghost", &late).await.unwrap(), 0, "{url}");
            let second = store.claim(Some(id), 3, "ghost").await.unwrap();
            assert_eq!(second.len(), 3, "{url}");
            tokio::time::sleep(Duration::from_millis(400)).await;
            let r = store.reap(policy, all).await.unwrap();
            // Trials 0 and 1 were claimed twice: failed; trial 2 once: re-queued.
            assert_eq!((r.requeued, r.failed), (1, 2), "{url}");
            let trials = store.trials(id).await.unwrap();
            let states: Vec<&str> = trials.iter().map(|t| t.state.as_str()).collect();
            assert_eq!(states, ["failed", "failed", "queued"], "{url}");
            assert!(
                trials[0]
                    .error
                    .as_deref()
                    .unwrap()
                    .contains("retry limit 2"),
                "{url}"
            );
            let row = store.study(id).await.unwrap();
            assert_eq!((row.trials_done, row.trials_failed), (2, 2), "{url}");
            assert_eq!(
                store
                    .attempts(id)
                    .await
                    .unwrap()
                    .iter()
                    .map(|t| (t.number, t.attempts))
                    .collect::<Vec<_>>(),
                [(0, 2), (1, 2), (2, 1)],
                "{url}"
            );
            // A worker restarted under the same name (a live process with
            // a fresh heartbeat to everyone else) gives back its
            // predecessor's claims before its first claim.
            assert_eq!(store.claim(Some(id), 1, "phoenix").await.unwrap().len(), 1);
            store
                .register_worker("phoenix", 1, Duration::from_secs(3600))
                .await
                .unwrap();
            let live: Vec<String> = store
                .workers(Duration::from_secs(60))
                .await
                .unwrap()
                .into_iter()
                .map(|w| w.name)
                .collect();
            assert_eq!(
                live,
                ["phoenix"],
                "{url}: only registered, live workers are listed"
            );
            let patient = ReapPolicy {
                stale_after: Duration::from_secs(3600),
                max_attempts: 3,
                ..ReapPolicy::default()
            };
            assert_eq!(
                store.reap(patient, all).await.unwrap(),
                Reaped::default(),
                "{url}"
            );
            let r = store
                .reap(patient, ReapScope::Mine("phoenix"))
                .await
                .unwrap();
            assert_eq!((r.requeued, r.failed), (1, 0), "{url}");
            // A worker releases what it still holds before it claims (here
            // a third claim: the limit); the study's last trial failing
            // finishes the study.
            assert_eq!(store.claim(Some(id), 1, "phoenix").await.unwrap().len(), 1);
            let r = store
                .reap(patient, ReapScope::Mine("phoenix"))
                .await
                .unwrap();
            assert_eq!((r.requeued, r.failed), (0, 1), "{url}");
            let row = store.study(id).await.unwrap();
            assert_eq!(
                (row.state.as_str(), row.trials_done, row.trials_failed),
                ("done", 3, 3),
                "{url}"
            );
            // A study whose last result was written by a worker that died
            // before finishing it is finished by the next reaper pass.
            let one: StudySpec = serde_json::from_str(&spec_json(1, 2)).unwrap();
            let orphan = store.create_study(&one, &sample(&one)).await.unwrap();
            assert_eq!(
                store.claim(Some(orphan), 1, "mayfly").await.unwrap().len(),
                1
            );
            let result = vec![StudyOutcomes {
                study_id: orphan,
                outcomes: vec![(
                    0,
                    feedopt::study::Outcome::Failed {
                        error: "x".into(),
                        wall_ms: 1.0,
                    },
                )],
            }];
            assert_eq!(store.complete("mayfly", &result).await.unwrap(), 1, "{url}");
            assert_eq!(
                store.state(orphan).await.unwrap(),
                StudyState::Running,
                "{url}"
            );
            store.reap(patient, all).await.unwrap();
            assert_eq!(
                store.state(orphan).await.unwrap(),
                StudyState::Done,
                "{url}"
            );
            // Sorting by a metric in SQL behaves alike: trials without it last.
            let (total, page) = store
                .trials_page(id, 0, 10, Some("te_rms_um"), false)
                .await
                .unwrap();
            assert_eq!((total, page.len()), (3, 3), "{url}");
            store.close().await;
        });
    }
    drop(pg);
}

#[test]
fn a_missing_database_is_created_and_migrated_once_by_concurrent_openers() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("create") else { return };
    let url = pg.database("feedopt_create");
    let fresh = format!("{}_new", url);
    rt().block_on(async {
        // Four processes' worth of openers race to create and migrate it.
        let opens: Vec<_> = (0..4)
            .map(|_| {
                let fresh = fresh.clone();
                tokio::spawn(async move { Store::open(&fresh).await })
            })
            .collect();
        for o in opens {
            let store = o.await.unwrap().unwrap();
            let (applied, known) = store.migrations().await.unwrap();
            assert_eq!(applied as usize, known);
            assert_eq!(known, feedopt::store::POSTGRES_MIGRATOR.iter().count());
            assert_eq!(store.backend(), "postgres");
            store.close().await;
        }
    });
}

/// An options comparison's rows on PostgreSQL: created running, samples
/// stored once each (a round stored twice keeps its first rows), read back
/// in order, its summary kept, finished, and listed as running only until
/// then; the same calls as on SQLite (tests/manufacturing.rs).
#[test]
fn options_comparison_rows_round_trip_on_postgres() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(pg) = Pg::get("options") else { return };
    let url = pg.database("feedopt_options");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/examples/manufacturing-options.json"
    ))
    .unwrap();
    let mut spec: feedopt::study::grades::GradeComparisonSpec =
        serde_json::from_str(&text).unwrap();
    spec.samples = Some(10);
    use feedopt::study::manufacturing as m;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let budget = feedopt::budget::Budget::unlimited();
    let (result, rows) = m::run(&pool, &spec, &budget, &|_, _, _| {}).unwrap();
    rt().block_on(async {
        let store = Store::open(&url).await.unwrap();
        let id = store.create_options_comparison(&spec).await.unwrap();
        assert_eq!(store.running_comparisons().await.unwrap(), vec![id]);
        store.add_comparison_samples(id, &rows[..30]).await.unwrap();
        store.add_comparison_samples(id, &rows).await.unwrap();
        let back = store.comparison_samples(id).await.unwrap();
        let mut want = rows.clone();
        want.sort_by_key(|r| (r.option, r.sample));
        assert_eq!(back, want);
        let summary = m::Summary {
            tolerances: result.options.iter().map(|o| o.tolerances).collect(),
            deterministic: result
                .options
                .iter()
                .map(|o| o.deterministic_metric)
                .collect(),
            methods: result
                .options
                .iter()
                .map(|o| (o.method, o.linear_check_max_error_pct))
                .collect(),
        };
        store.set_comparison_summary(id, &summary).await.unwrap();
        assert_eq!(
            store.comparison_summary(id).await.unwrap(),
            Some(summary.clone())
        );
        let whole = m::comparison(&spec, m::summarise(&spec, &summary, &back));
        assert_eq!(whole.options.as_ref(), Some(&result));
        store.finish_comparison(id, &whole).await.unwrap();
        let stored = store.grade_comparison(id).await.unwrap();
        assert_eq!(stored.status, "complete");
        assert_eq!(stored.samples_done, 60);
        assert_eq!(stored.result, Some(whole));
        assert!(store.running_comparisons().await.unwrap().is_empty());
    });
}
