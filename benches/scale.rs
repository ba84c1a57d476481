//! Reads against the size of a study (issue 17): fills a SQLite store with
//! synthetic trials (written through the store as workers write them, with
//! realistic metrics on two objectives and realistic plot data for the
//! trials that lead; nothing simulated), then starts `feedopt serve` on it
//! and times every read, the dashboard page and the export, with the file
//! size per trial and the server's memory after each.
//!
//! Run: cargo bench --bench scale   (SCALE_SIZES="10000 100000 1000000",
//! SCALE_BACKENDS="sqlite postgres"; PostgreSQL as for the tests: the
//! server of FEEDOPT_TEST_PG_URL, or a throwaway one with fsync on;
//! SCALE_DIR=dir keeps the SQLite files there and reads them again on the
//! next run instead of filling them)

#[path = "../tests/common/pg.rs"]
mod pg;

use feedopt::store::{Store, StudyOutcomes};
use feedopt::study::{sample, Artifacts, Metrics, Outcome, StudySpec};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

fn spec(n: usize) -> StudySpec {
    serde_json::from_str(&format!(
        r#"{{"name":"scale {n}","scenario":{{"feed_mm_s":100,"revolutions":1}},
            "gear":{{"helix_deg":{{"range":[12,28]}},"grade":{{"range":[4,9],"int":true}}}},
            "objectives":[{{"metric":"te_rms_um","direction":"min"}},{{"metric":"mesh_line_um","direction":"min"}}],
            "sampler":{{"kind":"random","trials":{n},"seed":3}}}}"#
    ))
    .expect("the scale spec")
}

/// Plot data of the size a real trial stores (500-point trace and
/// spectrum, 6 + 16 peaks, no orders).
fn artifacts(seed: f64) -> Artifacts {
    let peak = |k: usize| feedopt::analysis::Peak {
        hz: 15.3 * k as f64 + seed,
        amplitude: 1.0 / k as f64,
        label: feedopt::analysis::PeakLabel::Unlabelled,
        order: 0,
    };
    Artifacts {
        te_peaks: (1..=6).map(peak).collect(),
        accel_peaks: (1..=16).map(peak).collect(),
        te_trace: (0..500)
            .map(|k| {
                (
                    k as f64 * 0.0062,
                    (k as f64 * 0.37 + seed).sin() * 8.0 + 150.0,
                )
            })
            .collect(),
        te_spectrum: (0..500)
            .map(|k| (0.4 * 1.01f64.powi(k), (k as f64 + seed).cos().abs()))
            .collect(),
        orders: None,
    }
}

/// The metrics of a trial of the scale spec: TE RMS and the mesh line
/// grow with the grade as ISO 1328's tolerances do, with the helix's
/// contact ratio; the rest as a real trial reports them.
fn metrics(number: i64, p: &feedopt::study::Params) -> Metrics {
    let (h, g) = (p["helix_deg"], p["grade"]);
    let scale = 2f64.powf((g - 4.0) / 2.0);
    // The mesh line follows the TE RMS as in real studies (most of the TE
    // is the mesh line), with a scatter of its own of +-10 %.
    let te = 4.4 * scale * (1.0 + 0.3 * (h * 0.4).sin());
    let u =
        ((number as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
    let mut m = Metrics::new();
    for (k, v) in [
        ("te_rms_um", te),
        ("mesh_line_um", 0.45 * te * (0.9 + 0.2 * u)),
        ("te_pp_um", 16.0 * scale),
        ("te_mean_um", 159.4),
        ("shaft_line_um", 6.0 * scale),
        ("overshoot_pct", 38.5),
        ("settling_ms", 154.1),
        ("pem_mean_n_per_m", 4.46e8 + h * 1e6),
        ("fp_um", 13.0 * scale),
        ("fi_prime_um", 4.7 * scale),
        ("speed_kp", 0.013),
        ("speed_ki", 1.3),
        ("ms", 1.599),
        ("phase_margin_deg", 36.8),
        ("window_revolutions", 1.0),
    ] {
        m.insert(k.into(), v);
    }
    m
}

async fn fill(url: &str, n: usize) -> (i64, f64) {
    let store = Store::open(url).await.expect("open the store");
    let spec = spec(n);
    let started = Instant::now();
    let id = store
        .create_study(&spec, &sample(&spec))
        .await
        .expect("create");
    loop {
        let claimed = store.claim(Some(id), 1000, "fill").await.expect("claim");
        if claimed.is_empty() {
            break;
        }
        let outcomes = claimed
            .iter()
            .map(|c| {
                let o = Outcome::Complete {
                    metrics: metrics(c.number, &c.params),
                    artifacts: artifacts(c.number as f64),
                    wall_ms: 12.0,
                };
                (c.number, o)
            })
            .collect();
        store
            .complete(
                "fill",
                &[StudyOutcomes {
                    study_id: id,
                    outcomes,
                }],
            )
            .await
            .expect("write");
    }
    store.finish_if_done(id).await.expect("finish");
    store.close().await;
    (id, started.elapsed().as_secs_f64())
}

fn rss_mib(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// GET `path`: (status, seconds, bytes of body).
fn get(addr: &str, path: &str) -> (u16, f64, usize) {
    let started = Instant::now();
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(120))).ok();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .expect("send");
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    let secs = started.elapsed().as_secs_f64();
    let text = String::from_utf8_lossy(&raw);
    let code = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map_or(0, |(_, b)| b.len());
    (code, secs, body)
}

fn main() {
    let sizes: Vec<usize> = std::env::var("SCALE_SIZES")
        .unwrap_or_else(|_| "10000 100000".into())
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect();
    let backends = std::env::var("SCALE_BACKENDS").unwrap_or_else(|_| "sqlite".into());
    let rt = tokio::runtime::Runtime::new().expect("a runtime");
    // SCALE_DIR keeps the SQLite files there, and reads a file already
    // there instead of filling it again (to time the reads alone).
    let kept = std::env::var_os("SCALE_DIR").map(std::path::PathBuf::from);
    let dir = kept.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("feedopt-scale-{}", std::process::id()))
    });
    if kept.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    std::fs::create_dir_all(&dir).expect("a temp dir");
    for backend in backends.split_whitespace() {
        let pg = match backend {
            "sqlite" => None,
            "postgres" => match pg::Pg::get_with("scale", "") {
                Some(pg) => Some(pg),
                None => {
                    println!("\nno PostgreSQL server: its half not measured");
                    continue;
                }
            },
            other => {
                println!("\nunknown backend '{other}' in SCALE_BACKENDS (sqlite, postgres)");
                continue;
            }
        };
        match &pg {
            None => println!("\nSQLite, synthetic trials of a two-objective study (random sampler), feedopt serve on the file:"),
            Some(_) => println!("\nPostgreSQL on loopback (fsync on unless FEEDOPT_TEST_PG_URL's server says otherwise), the same trials, feedopt serve on it:"),
        }
        for &n in &sizes {
            let (url, file) = match &pg {
                None => {
                    let file = dir.join(format!("scale-{n}.db"));
                    (format!("sqlite://{}", file.display()), Some(file))
                }
                Some(pg) => (pg.database(&format!("feedopt_scale_{n}")), None),
            };
            if kept.is_some() && file.as_ref().is_some_and(|f| f.exists()) {
                println!("\n{n} trials: the file of an earlier run, read again");
                serve_and_read(&url, 1, n);
                continue;
            }
            let (id, fill_s) = rt.block_on(fill(&url, n));
            let bytes: u64 = match &file {
                Some(file) => ["", "-wal"]
                    .iter()
                    .filter_map(|x| std::fs::metadata(format!("{}{x}", file.display())).ok())
                    .map(|m| m.len())
                    .sum(),
                None => rt.block_on(async {
                    let pool = sqlx::PgPool::connect(&url).await.expect("connect");
                    let size: i64 =
                        sqlx::query_scalar("SELECT pg_database_size(current_database())")
                            .fetch_one(&pool)
                            .await
                            .expect("database size");
                    pool.close().await;
                    size as u64
                }),
            };
            // A SQLite file holds free pages too (rows grow as results
            // are written into them): the pages in use, apart.
            let used = file.as_ref().map(|_| {
                rt.block_on(async {
                    let pool = sqlx::SqlitePool::connect(&url).await.expect("connect");
                    let mut pages = [0i64; 3];
                    for (k, pragma) in ["page_size", "page_count", "freelist_count"]
                        .iter()
                        .enumerate()
                    {
                        pages[k] = sqlx::query_scalar(&format!("PRAGMA {pragma}"))
                            .fetch_one(&pool)
                            .await
                            .expect("a pragma");
                    }
                    pool.close().await;
                    (pages[0] * (pages[1] - pages[2])) as f64
                })
            });
            println!(
                "\n{n} trials: filled in {fill_s:.1} s ({:.0} trials/s); {} {:.1} MB, {:.2} kB a trial{}",
                n as f64 / fill_s,
                if file.is_some() { "file" } else { "database" },
                bytes as f64 / 1e6,
                bytes as f64 / n as f64 / 1e3,
                used.map_or(String::new(), |u| format!(
                    " ({:.2} kB a trial in pages in use)",
                    u / n as f64 / 1e3
                ))
            );
            serve_and_read(&url, id, n);
        }
    }
    if kept.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Start `feedopt serve` on `url` and time every read of study `id`.
fn serve_and_read(url: &str, id: i64, n: usize) {
    let mut server = std::process::Command::new(env!("CARGO_BIN_EXE_feedopt"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--db",
            &url,
            "--no-local-workers",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start feedopt serve");
    let mut line = String::new();
    {
        use std::io::BufRead;
        let out = server.stdout.take().expect("stdout");
        std::io::BufReader::new(out).read_line(&mut line).ok();
    }
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or("127.0.0.1:8080")
        .to_string();
    println!("  serve RSS when up: {:.0} MiB", rss_mib(server.id()));
    println!(
        "  {:<44} {:>6} {:>10} {:>10} {:>9}",
        "read", "status", "ms", "kB", "RSS MiB"
    );
    let last = n.saturating_sub(100);
    for path in [
        format!("/v1/studies/{id}"),
        format!("/v1/studies/{id}"),
        format!("/v1/studies/{id}/pareto"),
        format!("/v1/studies/{id}/trials?limit=100"),
        format!("/v1/studies/{id}/trials?offset={last}&limit=100"),
        format!("/v1/studies/{id}/trials?sort=te_rms_um&limit=100"),
        format!("/studies/{id}"),
        format!("/studies/{id}"),
        format!("/v1/studies/{id}/trials.csv"),
    ] {
        let (code, secs, size) = get(&addr, &path);
        println!(
            "  {:<44} {code:>6} {:>10.1} {:>10.1} {:>9.0}",
            path,
            secs * 1e3,
            size as f64 / 1e3,
            rss_mib(server.id())
        );
    }
    let _ = server.kill();
    let _ = server.wait();
}
