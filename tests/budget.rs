//! No request holds a core beyond its budget: a burst of the heaviest
//! synchronous requests sent at once to a real `feedopt serve` (its own test
//! binary, so nothing else loads the machine meanwhile). Every one is
//! answered near its budget, `/healthz` keeps answering within 100 ms, and
//! the process is idle again once the budget has passed.

mod common;

use common::http;
use std::time::{Duration, Instant};

/// Seconds of CPU (user + system) the process has used, from /proc.
fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses).
    let fields: Vec<&str> = stat[stat.rfind(')')? + 2..].split(' ').collect();
    let ticks: f64 = fields[11].parse::<f64>().ok()? + fields[12].parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ is 100 on Linux
}

#[test]
fn a_burst_of_the_heaviest_requests_stops_at_its_budget() {
    let dir = common::fixture::TempDir::new("budget-burst");
    // A fifth of a second, so that the twelve-grade comparison below must
    // be cut: it needs about 1.1 s on the 2-core Intel Xeon and, since the
    // continuous loop's turned sines and inlined products, 0.52 s on the
    // 2-core AMD EPYC, where half a second let it finish (201 at 521 ms, no
    // request cut: the test's premise gone). The service's floor is 0.1 s.
    let budget = Duration::from_millis(200);
    let (mut child, addr, _) = http::spawn_serve(
        &[
            "--db",
            &dir.sqlite("b.db"),
            "--threads",
            "2",
            "--request-budget-s",
            &format!("{}", budget.as_secs_f64()),
        ],
        None,
    );
    let pid = child.id();
    if cpu_s(pid).is_none() {
        eprintln!("SKIPPED: no /proc to read the server's CPU time");
        let _ = child.kill();
        return;
    }
    // The heaviest inputs the ranges allow: 30 s runs at the slowest and
    // fastest feeds, twelve of them per grade comparison, the tuner at its
    // widest bandwidth and M_s, and hostile numbers that must be refused.
    // The comparison's tune must succeed: the grades share one tune (a
    // thread keeps it, failures too), so a failing one ended every grade
    // at once (0.06 s) and only the twelve 30 s runs make it heavy (0.7 s).
    let grades = r#"{"name":"all","scenario":{"duration_s":30,"feed_mm_s":600},"grades":[1,2,3,4,5,6,7,8,9,10,11,12],
        "grade_costs":{"1":1,"2":1,"3":1,"4":1,"5":1,"6":1,"7":1,"8":1,"9":1,"10":1,"11":1,"12":1},
        "controller":{"tune":{"ms":1.4}},
        "tolerance":{"metric":"te_rms_um","max":100}}"#;
    let mut requests: Vec<(&str, String)> = Vec::new();
    for _ in 0..4 {
        requests.push(("/v1/grade-comparisons", grades.to_string()));
    }
    for feed in [0.1, 600.0, 50.0] {
        for _ in 0..4 {
            requests.push((
                "/v1/simulations",
                format!(r#"{{"duration_s":30,"feed_mm_s":{feed},"include_series":true}}"#),
            ));
        }
    }
    for body in [
        r#"{"ms":10,"current_bandwidth_rad_s":1000000,"plant":"two-mass"}"#,
        r#"{"ms":10,"delay_us":100000,"plant":"two-mass","current_bandwidth_rad_s":10}"#,
        r#"{"current_bandwidth_rad_s":2.2250738585e-313}"#,
        r#"{"delay_us":1e-300}"#,
        r#"{"ms":1e300}"#,
    ] {
        for _ in 0..3 {
            requests.push(("/v1/tuning/pi", body.to_string()));
        }
    }
    let started = Instant::now();
    let workers: Vec<_> = requests
        .into_iter()
        .map(|(path, body)| {
            let addr = addr.clone();
            std::thread::spawn(move || {
                let t = Instant::now();
                let (status, _, answer) = http::request(&addr, "POST", path, Some(&body), &[]);
                (path, status, answer, t.elapsed())
            })
        })
        .collect();
    // Health while the burst runs.
    let mut worst_health = Duration::ZERO;
    while started.elapsed() < budget + Duration::from_millis(500) {
        let t = Instant::now();
        let (status, _, _) = http::request(&addr, "GET", "/healthz", None, &[]);
        assert_eq!(status, 200);
        worst_health = worst_health.max(t.elapsed());
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut codes = std::collections::BTreeMap::<String, usize>::new();
    let mut slowest = Duration::ZERO;
    let mut slowest_what = String::new();
    for w in workers {
        let (path, status, answer, took) = w.join().unwrap();
        let v: serde_json::Value = serde_json::from_str(&answer).unwrap_or_default();
        let code = v["error"].as_str().unwrap_or("ok").to_string();
        assert!(
            matches!(status, 200 | 201 | 422 | 503),
            "{path}: {status} {answer}"
        );
        assert!(
            took < budget + Duration::from_millis(300),
            "{path} answered after {took:?} ({status} {code})"
        );
        if std::env::var("BUDGET_TRACE").is_ok() {
            eprintln!("{:>8.3} s {path} {status} {code}", took.as_secs_f64());
        }
        if took > slowest {
            slowest = took;
            slowest_what = format!("{path} {status} {code}");
        }
        *codes.entry(format!("{status} {code}")).or_default() += 1;
    }
    eprintln!("answers: {codes:?}; slowest answer {slowest:?} ({slowest_what}); worst /healthz {worst_health:?}");
    assert!(
        worst_health < Duration::from_millis(100),
        "/healthz took {worst_health:?}"
    );
    // The work stopped: some at its budget, some never started.
    assert!(
        codes.keys().any(|k| k.ends_with("budget_exceeded")),
        "{codes:?}"
    );
    assert!(codes.keys().any(|k| k.ends_with("busy")), "{codes:?}");
    assert_eq!(codes.get("422 invalid"), Some(&9), "{codes:?}");
    // And the process is idle again: under 5 % of a core over one second.
    let before = cpu_s(pid).unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let used = cpu_s(pid).unwrap() - before;
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        used < 0.05,
        "the server used {used} s of CPU in the second after the burst"
    );
}
