//! Heartbeats, claims and leases are judged by the database's clock, not
//! each machine's: a `feedopt work` process whose clock is ten minutes
//! behind is not reaped while it works, and one ten minutes ahead that
//! hangs is reaped within its deadline (both run under libfaketime, the
//! reaper in this process on the true clock). Worker rows silent for longer
//! than the retention are pruned, unless they hold a trial.
//!
//! The skewed workers need `faketime` (Debian's package, which `.ci/run`
//! installs and then requires with `FEEDOPT_REQUIRE_FAKETIME`).

mod common;

use common::fixture::{runtime, SpecBuilder, TempDir};
use common::pg::Pg;
use feedopt::store::{ReapPolicy, ReapScope, Store};
use feedopt::study::{sample, StudySpec, TrialState};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

/// Ten minutes, the skew of both workers, s.
const SKEW_S: i64 = 600;

/// libfaketime's thread-safe library (Debian's `libfaketime`), preloaded
/// into the worker itself, so that signals reach it and not a wrapper.
fn faketime() -> Option<std::path::PathBuf> {
    let found = std::fs::read_dir("/usr/lib").ok().and_then(|dirs| {
        dirs.flatten()
            .map(|d| d.path().join("faketime/libfaketimeMT.so.1"))
            .chain([std::path::PathBuf::from(
                "/usr/lib/faketime/libfaketimeMT.so.1",
            )])
            .find(|p| p.exists())
    });
    if found.is_none() {
        if std::env::var_os("FEEDOPT_REQUIRE_FAKETIME").is_some() {
            panic!("FEEDOPT_REQUIRE_FAKETIME is set but libfaketimeMT.so.1 is not installed");
        }
        eprintln!("SKIPPED: no libfaketime (Debian's faketime package); .ci/run installs it");
    }
    found
}

/// `feedopt work` on one thread, batches of one, a 2 s deadline, with its
/// wall clock shifted by `offset` (the monotonic clock, which paces its
/// heartbeats, left true).
struct SkewedWorker(Child);

impl SkewedWorker {
    fn start(
        lib: &std::path::Path,
        offset: &str,
        url: &str,
        name: &str,
        log: &std::path::Path,
    ) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_feedopt"))
            .args(["work", "--db", url, "--threads", "1"])
            .args(["--worker-id", name, "--batch", "1", "--poll-ms", "50"])
            .args(["--stale-after-s", "2", "--exit-when-idle"])
            .env("LD_PRELOAD", lib)
            .env("FAKETIME", offset)
            .env("FAKETIME_DONT_FAKE_MONOTONIC", "1")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap();
        Self(child)
    }

    fn signal(&self, sig: &str) {
        let st = Command::new("kill")
            .args([sig, &self.0.id().to_string()])
            .status()
            .unwrap();
        assert!(st.success());
    }
}

impl Drop for SkewedWorker {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-CONT", &self.0.id().to_string()])
            .status();
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The reaper of a service on the true clock, deadline 2 s.
fn policy() -> ReapPolicy {
    ReapPolicy {
        stale_after: Duration::from_secs(2),
        ..ReapPolicy::default()
    }
}

/// Slow trials (10 mm/s, three revolutions: about a minute simulated, a
/// second or so of computing each), so that a claim is held for a while.
fn slow_study(trials: usize) -> StudySpec {
    SpecBuilder::new(trials)
        .name("clock")
        .feed_mm_s(10.0)
        .revolutions(3)
        .spec()
}

/// A study of `trials` slow trials at `url`, and worker `name` running it
/// with its wall clock `offset_s` off.
async fn skewed_study(
    lib: &std::path::Path,
    url: &str,
    dir: &TempDir,
    trials: usize,
    offset_s: i64,
    name: &str,
) -> (Store, i64, SkewedWorker) {
    let store = Store::open(url).await.unwrap();
    let spec = slow_study(trials);
    let id = store.create_study(&spec, &sample(&spec)).await.unwrap();
    let offset = format!("{offset_s:+}");
    let log = dir.path().join(format!("{name}.log"));
    let worker = SkewedWorker::start(lib, &offset, url, name, &log);
    (store, id, worker)
}

async fn running(store: &Store, id: i64) -> usize {
    store
        .trials(id)
        .await
        .unwrap()
        .iter()
        .filter(|t| t.state == TrialState::Running)
        .count()
}

#[test]
fn a_worker_ten_minutes_behind_is_not_reaped_while_it_works() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (Some(lib), Some(pg)) = (faketime(), Pg::get("clock-behind")) else {
        return;
    };
    let url = pg.database("feedopt_clock_behind");
    let dir = TempDir::new("clock-behind");
    runtime().block_on(async {
        let (store, id, _worker) = skewed_study(&lib, &url, &dir, 6, -SKEW_S, "behind").await;
        let started = Instant::now();
        let mut passes = 0;
        loop {
            let held = running(&store, id).await;
            let r = store
                .reap(policy(), ReapScope::All { stale: true })
                .await
                .unwrap();
            assert_eq!(
                r.requeued + r.failed,
                0,
                "a live worker was reaped after {passes} passes"
            );
            passes += usize::from(held == 1);
            // Listed as alive, its last heartbeat seconds old by the
            // database's clock (600 s by its own).
            let live = store.workers(Duration::from_secs(60)).await.unwrap();
            if !live.is_empty() {
                assert_eq!(live[0].name, "behind");
                assert!(
                    live[0].heartbeat_age_s < 5.0,
                    "age {}",
                    live[0].heartbeat_age_s
                );
            }
            if store.study(id).await.unwrap().trials_done == 6 {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "study not done"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        // The reaper judged its held claims many times, and every trial
        // ran once.
        assert!(passes >= 3, "only {passes} passes saw a claim");
        let attempts = store.attempts(id).await.unwrap();
        assert!(attempts.iter().all(|a| a.attempts == 1));
        store.close().await;
    });
}

#[test]
fn a_hung_worker_ten_minutes_ahead_is_reaped_within_its_deadline() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (Some(lib), Some(pg)) = (faketime(), Pg::get("clock-ahead")) else {
        return;
    };
    let url = pg.database("feedopt_clock_ahead");
    let dir = TempDir::new("clock-ahead");
    runtime().block_on(async {
        let (store, id, worker) = skewed_study(&lib, &url, &dir, 2, SKEW_S, "ahead").await;
        // Stop it (alive, but silent) while it holds a claim.
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            assert!(Instant::now() < deadline, "the worker never claimed");
            if running(&store, id).await == 1 {
                worker.signal("-STOP");
                if running(&store, id).await == 1 {
                    break;
                }
                worker.signal("-CONT");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let stopped = Instant::now();
        loop {
            let r = store
                .reap(policy(), ReapScope::All { stale: true })
                .await
                .unwrap();
            if r.requeued == 1 {
                break;
            }
            // Its last heartbeat is at most a third of the deadline old
            // when it stops; allow the deadline twice over.
            assert!(
                stopped.elapsed() < Duration::from_secs(4),
                "a hung worker was kept"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let waited = stopped.elapsed();
        assert!(
            waited > Duration::from_millis(600),
            "reaped after {waited:?}"
        );
        assert_eq!(running(&store, id).await, 0);
        store.close().await;
    });
}

#[test]
fn silent_workers_are_pruned_after_the_retention_unless_they_hold_a_trial() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("prune");
    let (urls, _pg) = Pg::both(dir.sqlite("prune.db"), "prune", "feedopt_prune");
    for url in urls {
        runtime().block_on(async {
            let store = Store::open(&url).await.unwrap();
            let spec = SpecBuilder::new(2).spec();
            let id = store.create_study(&spec, &sample(&spec)).await.unwrap();
            let deadline = Duration::from_secs(3600);
            store.register_worker("idle", 1, deadline).await.unwrap();
            store.register_worker("busy", 1, deadline).await.unwrap();
            assert_eq!(store.claim(Some(id), 1, "busy").await.unwrap().len(), 1);
            tokio::time::sleep(Duration::from_millis(300)).await;
            let all = ReapScope::All { stale: true };
            let week = ReapPolicy {
                stale_after: deadline,
                ..ReapPolicy::default()
            };
            assert_eq!(store.reap(week, all).await.unwrap().pruned, 0, "{url}");
            let short = ReapPolicy {
                retain_workers: Duration::from_millis(100),
                ..week
            };
            let r = store.reap(short, all).await.unwrap();
            assert_eq!((r.pruned, r.requeued), (1, 0), "{url}");
            let names: Vec<String> = store
                .workers(deadline)
                .await
                .unwrap()
                .into_iter()
                .map(|w| w.name)
                .collect();
            assert_eq!(names, ["busy"], "{url}: the worker holding a trial stays");
            store.close().await;
        });
    }
}
