//! The dashboard in a real browser: Debian's headless Chromium loads a
//! finished study's page from a real server and the drawn SVG is checked
//! (plots with data points); a screenshot is saved for people to look at
//! (target/dashboard-study.png). Skips with a message only when no Chromium
//! binary exists; `.ci/run` installs one.

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

fn chromium() -> Option<&'static str> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .find(|p| std::path::Path::new(p).exists())
}

const FLAGS: [&str; 8] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
];

/// The DOM Chromium builds from `url`, with a profile under `dir`.
fn dump_dom(browser: &str, dir: &common::fixture::TempDir, url: &str) -> String {
    let profile = dir.path().join("profile");
    let out = Command::new(browser)
        .args(FLAGS)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--dump-dom", url])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn http(addr: &str, method: &str, path: &str, body: Option<&str>) -> String {
    let (_, head, body) = common::http::request(addr, method, path, body, &[]);
    format!("{head}\r\n\r\n{body}")
}

#[test]
fn a_finished_study_page_draws_its_plots_in_chromium() {
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: no Chromium at /usr/bin/chromium (.ci/run installs Debian's chromium)");
        return;
    };
    let dir = common::fixture::TempDir::new("dashboard");
    let url = dir.sqlite("d.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    let spec = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/examples/grade-study.json"
    ))
    .unwrap();
    assert!(http(&addr, "POST", "/v1/studies", Some(&spec)).starts_with("HTTP/1.1 202"));
    let deadline = Instant::now() + Duration::from_secs(60);
    while !http(&addr, "GET", "/v1/studies/1", None).contains(r#""state":"done""#) {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(50));
    }
    let page = format!("http://{addr}/studies/1");
    let dom = dump_dom(browser, &dir, &page);
    let plots = dom.matches("<svg").count();
    assert!(plots >= 6, "{plots} plots in {} bytes of DOM", dom.len());
    for title in [
        "objective history",
        "Pareto front",
        "transmission error",
        "amplitude spectrum",
    ] {
        assert!(dom.contains(title), "missing plot {title}");
    }
    // Every series carries its point count: the plots have data.
    let counts: Vec<usize> = dom
        .split("data-points=\"")
        .skip(1)
        .filter_map(|s| s.split('"').next()?.parse().ok())
        .collect();
    assert!(
        counts.len() >= 6 && counts.iter().filter(|c| **c >= 6).count() >= 5,
        "{counts:?}"
    );
    let shot = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard-study.png");
    let profile = dir.path().join("profile");
    let _ = Command::new(browser)
        .args(FLAGS)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args([
            "--window-size=1400,2400",
            &format!("--screenshot={}", shot.display()),
            &page,
        ])
        .output()
        .unwrap();
    assert!(
        std::fs::metadata(&shot)
            .map(|m| m.len() > 10_000)
            .unwrap_or(false),
        "no screenshot at {}",
        shot.display()
    );
    let _ = server.kill();
    let _ = server.wait();
}

/// A study that varies the feed draws its waterfall: one row per feed, the
/// order lines and the closed-loop modes over it and the crossings marked;
/// a trial's page draws its spectra on a log axis with the orders marked.
#[test]
fn a_sweep_draws_its_campbell_map_and_a_trial_its_orders_in_chromium() {
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: no Chromium at /usr/bin/chromium (.ci/run installs Debian's chromium)");
        return;
    };
    let dir = common::fixture::TempDir::new("dashboard-sweep");
    let url = dir.sqlite("s.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    let spec = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/examples/feed-sweep.json"
    ))
    .unwrap();
    assert!(http(&addr, "POST", "/v1/studies", Some(&spec)).starts_with("HTTP/1.1 202"));
    let deadline = Instant::now() + Duration::from_secs(120);
    while !http(&addr, "GET", "/v1/studies/1", None).contains(r#""state":"done""#) {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(50));
    }
    let dom = dump_dom(browser, &dir, &format!("http://{addr}/studies/1"));
    assert!(
        dom.contains("Campbell map"),
        "no waterfall in {} bytes",
        dom.len()
    );
    // The map's rows: one per swept feed (12 in the example).
    let map = dom
        .split("class=\"plot waterfall\"")
        .nth(1)
        .expect("waterfall svg")
        .split("</svg>")
        .next()
        .unwrap();
    assert_eq!(map.matches("class=\"row\"").count(), 12, "rows of the map");
    assert!(map.matches("class=\"order\"").count() >= 2, "order lines");
    assert!(map.contains("class=\"resonance\""), "modes");
    // The mesh line meets the 10.5 Hz speed-loop mode at f_r p_t (p_t =
    // pi m_n / cos(beta) of the paper pinion), inside the sweep: that
    // crossing is marked and listed.
    assert!(map.contains("class=\"crossing\""), "crossings");
    let (_, _, sweep) = common::http::request(&addr, "GET", "/v1/studies/1/sweep", None, &[]);
    let sweep: serde_json::Value = serde_json::from_str(&sweep).unwrap();
    let p_t_mm = std::f64::consts::PI * 2.0 / 19.5283f64.to_radians().cos();
    let mesh = sweep["crossings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["label"] == "mesh" && c["k"] == 1)
        .expect("the mesh crossing");
    let at = mesh["feed_mm_s"].as_f64().unwrap();
    let f_r = mesh["resonance_hz"].as_f64().unwrap();
    assert!((10.0..11.0).contains(&f_r) && ((at - f_r * p_t_mm) / at).abs() < 1e-6);
    let shown = format!("<td>{at:.2}</td>");
    assert!(dom.contains(&shown), "the mesh crossing {shown} is listed");
    // A trial page: spectra on a log frequency axis, orders marked.
    let trial = dump_dom(browser, &dir, &format!("http://{addr}/studies/1/trials/0"));
    assert!(trial.matches("<svg").count() >= 2, "trial plots");
    assert!(trial.contains("frequency, Hz (log)"), "log frequency axis");
    assert!(
        trial.contains("class=\"marker"),
        "order markers on the spectra"
    );
    assert!(
        trial.contains("shaft") && trial.contains("mesh"),
        "order names"
    );
    let _ = server.kill();
    let _ = server.wait();
}

/// The study of the issue: helix and face width over ranges, the speed
/// gain on a log range, TE RMS minimised with a stability constraint.
const ADAPTIVE_SPEC: &str = r#"{"name":"p","scenario":{"feed_mm_s":200,"revolutions":1},"gear":{"helix_deg":{"range":[12,28]},"face_width_mm":{"range":[20,40]}},"controller":{"speed_kp":{"range":[0.005,0.05],"log":true},"speed_ki":5,"current_kp":200,"current_ki":10000},"objectives":[{"metric":"te_rms_um","direction":"min"}],"constraints":[{"metric":"ms","max":2.4}],"sampler":{"kind":"tpe","trials":24}}"#;

fn json(addr: &str, path: &str) -> serde_json::Value {
    let (status, _, body) = common::http::request(addr, "GET", path, None, &[]);
    assert_eq!(status, 200, "{path}: {body}");
    serde_json::from_str(&body).unwrap()
}

/// The SVG in `dom` whose class list starts with `class`.
fn svg_of<'a>(dom: &'a str, class: &str) -> &'a str {
    dom.split(&format!("class=\"{class}"))
        .nth(1)
        .unwrap_or_else(|| panic!("no svg of class {class}"))
        .split("</svg>")
        .next()
        .unwrap()
}

/// An adaptive study (TPE) and the same problem by LHS: the study page
/// shows the sampler, a parallel-coordinates plot with one polyline per
/// finished trial and a log axis for the log-distributed gain; the trial
/// table sorts by TE RMS in SQL; the comparison page draws both studies'
/// best-so-far curves.
#[test]
fn an_adaptive_study_draws_parallel_coordinates_a_sorted_table_and_a_comparison() {
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: no Chromium at /usr/bin/chromium (.ci/run installs Debian's chromium)");
        return;
    };
    let dir = common::fixture::TempDir::new("dashboard-adaptive");
    let url = dir.sqlite("a.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    let lhs = ADAPTIVE_SPEC.replace(r#""kind":"tpe""#, r#""kind":"lhs""#);
    for spec in [ADAPTIVE_SPEC, lhs.as_str()] {
        assert!(http(&addr, "POST", "/v1/studies", Some(spec)).starts_with("HTTP/1.1 202"));
    }
    let deadline = Instant::now() + Duration::from_secs(60);
    while !http(&addr, "GET", "/v1/studies/2", None).contains(r#""state":"done""#) {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(50));
    }
    let study = json(&addr, "/v1/studies/1");
    assert_eq!(study["state"], "done");
    let label = study["sampler"].as_str().unwrap().to_string();
    assert!(label.starts_with("tpe"), "{label}");
    let trials = json(&addr, "/v1/studies/1/trials?limit=1000");
    let trials = trials["trials"].as_array().unwrap();
    let done: Vec<&serde_json::Value> = trials.iter().filter(|t| t["state"] == "done").collect();
    assert!(done.len() >= 8, "{} done", done.len());

    // The study page.
    let dom = dump_dom(browser, &dir, &format!("http://{addr}/studies/1"));
    let sampler = dom
        .split("class=\"sampler\"")
        .nth(1)
        .expect("the sampler line")
        .split("</p>")
        .next()
        .unwrap();
    assert!(sampler.contains(&label), "{sampler}");
    let parallel = svg_of(&dom, "plot parallel");
    let feasible = parallel.matches("class=\"trial feasible\"").count();
    let infeasible = parallel.matches("class=\"trial infeasible\"").count();
    assert_eq!(
        feasible + infeasible,
        done.len(),
        "one polyline per finished trial"
    );
    let feasible_rest = done
        .iter()
        .filter(|t| t["metrics"]["ms"].as_f64().unwrap() <= 2.4)
        .count();
    assert_eq!(feasible, feasible_rest, "feasible lines: ms <= 2.4");
    if infeasible > 0 {
        let line = parallel
            .split("class=\"trial infeasible\"")
            .nth(1)
            .unwrap()
            .split("</polyline>")
            .next()
            .unwrap();
        assert!(line.contains("stroke-dasharray") && line.contains("<title>trial "));
    }
    // One axis per varying parameter, the objective and the constraint;
    // speed_kp's is logarithmic with its decades' 1-2-5 ticks labelled.
    assert_eq!(parallel.matches("class=\"axis").count(), 5);
    let kp = parallel
        .split("class=\"axis log\" data-name=\"speed_kp\"")
        .nth(1)
        .expect("a log axis for speed_kp")
        .split("</g>")
        .next()
        .unwrap();
    for tick in [">0.005<", ">0.01<", ">0.02<", ">0.05<"] {
        assert!(kp.contains(tick), "tick {tick} on the speed_kp axis");
    }
    assert_eq!(
        parallel.matches("class=\"axis log\"").count(),
        1,
        "only speed_kp is log"
    );
    assert!(
        dom.contains("speed_kp (log)"),
        "the speed_kp scatter on a log axis"
    );

    // The trial table sorted by TE RMS: the smallest first.
    let table = dump_dom(
        browser,
        &dir,
        &format!("http://{addr}/studies/1/trials?sort=te_rms_um&order=asc"),
    );
    let numbers: Vec<i64> = table
        .split("<tr class=\"trial-row")
        .skip(1)
        .filter_map(|r| {
            r.split("data-number=\"")
                .nth(1)?
                .split('"')
                .next()?
                .parse()
                .ok()
        })
        .collect();
    assert_eq!(numbers.len(), trials.len(), "every trial on one page");
    let rms = |t: &serde_json::Value| t["metrics"]["te_rms_um"].as_f64().unwrap();
    let smallest = done
        .iter()
        .min_by(|a, b| rms(a).total_cmp(&rms(b)))
        .unwrap();
    assert_eq!(numbers[0], smallest["number"].as_i64().unwrap());
    let by_number = |n: i64| done.iter().find(|t| t["number"] == n).copied();
    let sorted: Vec<f64> = numbers
        .iter()
        .filter_map(|n| by_number(*n))
        .map(rms)
        .collect();
    assert!(sorted.windows(2).all(|w| w[0] <= w[1]), "{sorted:?}");
    // The best trial is the first feasible row; every row links to its trial.
    let best = study["best"]["number"].as_i64().unwrap();
    let first_feasible = table
        .split("<tr class=\"trial-row feasible\" data-number=\"")
        .nth(1)
        .and_then(|r| r.split('"').next()?.parse::<i64>().ok());
    assert_eq!(first_feasible, Some(best));
    assert!(table.contains(&format!("href=\"/studies/1/trials/{best}\"")));
    assert!(table.contains("href=\"/studies/1/trials?sort=te_rms_um&amp;order=desc\""));
    let (status, _, body) =
        common::http::request(&addr, "GET", "/studies/1/trials?sort=nope", None, &[]);
    assert_eq!(status, 422, "{body}");
    assert!(body.contains("sort: unknown metric 'nope'"), "{body}");

    // The index links the two studies of one problem; the comparison page
    // draws a best-so-far series for each.
    assert!(http(&addr, "GET", "/", None).contains("href=\"/compare?studies=1,2\""));
    let compare = dump_dom(browser, &dir, &format!("http://{addr}/compare?studies=1,2"));
    let curves = svg_of(&compare, "plot");
    assert!(curves.contains("best so far against trial number"));
    assert_eq!(curves.matches("class=\"series\"").count(), 2, "two series");
    assert!(curves.contains(&format!("study 1: {label}")) && curves.contains("study 2: lhs"));
    let (status, _, body) = common::http::request(&addr, "GET", "/compare?studies=1,99", None, &[]);
    assert_eq!(status, 404, "{body}");
    let _ = server.kill();
    let _ = server.wait();
}

/// A comparison of manufacturing options, run in the background: the page
/// states the recommendation the JSON gives, draws yield against cost (all
/// options, then those near the target), and the metric's distribution as
/// one line per option with the tolerance marked.
#[test]
fn manufacturing_options_draw_yield_against_cost_and_the_distribution() {
    let Some(browser) = chromium() else {
        eprintln!("SKIPPED: no Chromium at /usr/bin/chromium (.ci/run installs Debian's chromium)");
        return;
    };
    let dir = common::fixture::TempDir::new("dashboard-options");
    let url = dir.sqlite("o.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    let mut spec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/api/examples/manufacturing-options.json"
        ))
        .unwrap(),
    )
    .unwrap();
    spec["samples"] = 200.into();
    let posted = http(
        &addr,
        "POST",
        "/v1/grade-comparisons",
        Some(&spec.to_string()),
    );
    assert!(posted.starts_with("HTTP/1.1 202"), "{posted}");
    let deadline = Instant::now() + Duration::from_secs(120);
    let done = loop {
        let v = json(&addr, "/v1/grade-comparisons/1");
        if v["status"] == "complete" {
            break v;
        }
        assert!(Instant::now() < deadline && v["status"] == "running", "{v}");
        std::thread::sleep(Duration::from_millis(50));
    };
    let dom = dump_dom(browser, &dir, &format!("http://{addr}/grade-comparisons/1"));
    let name = done["recommended_option"]
        .as_str()
        .expect("a recommendation");
    assert!(dom.contains("Recommended:") && dom.contains(name), "{name}");
    // The second yield plot shows the options whose interval reaches
    // within 5 points of the target, when they are some but not all.
    let target = done["target_yield"].as_f64().unwrap();
    let options = done["options"].as_array().unwrap();
    let near = options
        .iter()
        .filter(|o| o["yield_ci95"][1].as_f64().unwrap() >= target - 0.05)
        .count();
    let want = 2 + usize::from(near > 0 && near < options.len());
    let plots = dom.matches("class=\"plot").count();
    assert_eq!(
        plots, want,
        "yield, near the target ({near} options), distribution"
    );
    let dist = dom
        .split("<svg")
        .find(|svg| svg.contains("distribution of te_rms_um per option"))
        .expect("the distribution plot");
    assert_eq!(dist.matches("<polyline class=\"series\"").count(), 6);
    assert!(dist.contains("tolerance"));
    let _ = server.kill();
    let _ = server.wait();
}

/// The text of the summary cell `class` for `feedback` on the Bode page.
fn summary_cell<'a>(page: &'a str, class: &str, feedback: &str) -> &'a str {
    page.split(&format!(
        "<td class=\"{class}\" data-feedback=\"{feedback}\">"
    ))
    .nth(1)
    .unwrap_or_else(|| panic!("no {class} cell for {feedback}"))
    .split("</td>")
    .next()
    .unwrap()
}

/// The responses the page must show, from the library itself: the paper
/// drive as `POST /v1/frequency-responses` builds it, its default friction.
fn paper_frf(
    control: feedopt::drive::servo::Control,
    feedback: feedopt::drive::servo::Feedback,
    feed_mm_s: f64,
    kv_per_s: Option<f64>,
    per_decade: usize,
) -> feedopt::report::frf::FrfReport {
    let mut drive = feedopt::drive::FeedDrive::with_gear(feedopt::gear::GearDesign::preset(
        feedopt::gear::Preset::Paper,
    ));
    if let Some(kv) = kv_per_s {
        drive.position.kv_per_s = kv;
    }
    feedopt::report::frf::frf_report(
        "preset paper",
        &drive.model().unwrap(),
        feed_mm_s,
        313.6,
        control,
        feedback,
        None,
        per_decade,
    )
    .unwrap()
}

/// The Bode page of the paper drive (plain HTTP, no browser needed): four
/// log-frequency plots with both feedbacks, and the numbers the library
/// computes, at the defaults and at a chosen operating point.
#[test]
fn the_frequency_response_page_shows_the_librarys_numbers_for_both_feedbacks() {
    use feedopt::drive::servo::{Control, Feedback};
    let dir = common::fixture::TempDir::new("dashboard-frf");
    let url = dir.sqlite("f.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    assert!(http(&addr, "GET", "/", None).contains("href=\"/frequency-responses\""));
    let (status, _, page) = common::http::request(&addr, "GET", "/frequency-responses", None, &[]);
    assert_eq!(status, 200, "{page}");
    assert!(page.matches("<svg").count() >= 4, "four plots");
    assert!(page.contains("frequency, Hz (log)") && page.contains("compliance, um/N (log)"));
    assert!(page.contains("semi_closed") && page.contains("full_closed"));
    assert!(page.contains("<b>50 mm/s</b>") && page.contains("<b>sampled</b> control"));
    for feedback in [Feedback::SemiClosed, Feedback::FullClosed] {
        let want = paper_frf(Control::Sampled, feedback, 50.0, None, 20);
        let name = feedback.as_str();
        let f = want
            .frf
            .first_resonance_hz
            .expect("the paper drive resonates");
        assert_eq!(
            summary_cell(&page, "first-resonance", name),
            format!("{f:.1} Hz"),
            "{name}"
        );
        let bw = want.frf.bandwidth_hz.expect("a bandwidth below 2 kHz");
        assert_eq!(
            summary_cell(&page, "bandwidth", name),
            format!("{bw:.1} Hz")
        );
        assert_eq!(
            summary_cell(&page, "compliance-peak", name),
            format!(
                "{:.4} um/N at {:.1} Hz",
                want.frf.compliance_peak_um_per_n, want.frf.compliance_peak_hz
            )
        );
        assert_eq!(summary_cell(&page, "kv", name), "20 1/s");
        assert!(
            page.contains(&format!("first resonance {f:.1} Hz")),
            "marked"
        );
        assert!(page.contains(&format!("{name} -3 dB {bw:.1} Hz")), "marked");
        // The margins table: the position loop's phase margin.
        let pm = want
            .frf
            .loops
            .iter()
            .find(|l| l.name == "position")
            .and_then(|l| l.phase_margin_deg)
            .unwrap();
        let row = page
            .split(&format!("data-feedback=\"{name}\" data-loop=\"position\">"))
            .nth(1)
            .unwrap()
            .split("</tr>")
            .next()
            .unwrap();
        assert!(row.contains(&format!("<td>{pm:.1} deg</td>")), "{row}");
        // Every series draws every point, and each plot says how many.
        let n = want.frf.points.len();
        assert_eq!(n, 68, "20 a decade over 3.3 decades, both ends");
        assert!(page.contains(&format!("({n} points a feedback)")));
    }
    assert_eq!(page.matches("data-points=\"68\"").count(), 8);

    // A chosen operating point and control model.
    let (status, _, page) = common::http::request(
        &addr,
        "GET",
        "/frequency-responses?control=continuous&feed_mm_s=200&kv_per_s=35&per_decade=10",
        None,
        &[],
    );
    assert_eq!(status, 200, "{page}");
    assert!(page.contains("<b>200 mm/s</b>") && page.contains("<b>continuous</b> control"));
    let want = paper_frf(
        Control::Continuous,
        Feedback::FullClosed,
        200.0,
        Some(35.0),
        10,
    );
    assert_eq!(summary_cell(&page, "kv", "full_closed"), "35 1/s");
    let bw = want.frf.bandwidth_hz.unwrap();
    assert_eq!(
        summary_cell(&page, "bandwidth", "full_closed"),
        format!("{bw:.1} Hz")
    );
    assert_eq!(want.frf.points.len(), 35);
    assert_eq!(page.matches("data-points=\"35\"").count(), 8);
    let _ = server.kill();
    let _ = server.wait();
}

/// A bad parameter of the Bode page is the API's 422 with a JSON error
/// naming the field, checked by the REST request's ranges.
#[test]
fn the_frequency_response_page_rejects_bad_parameters_as_json() {
    let dir = common::fixture::TempDir::new("dashboard-frf-bad");
    let url = dir.sqlite("b.db");
    let (mut server, addr, _) = common::http::spawn_serve(&["--db", &url], None);
    for (query, field) in [
        ("control=bogus", "control"),
        ("per_decade=0", "per_decade"),
        ("per_decade=201", "per_decade"),
        ("feed_mm_s=5000", "feed_mm_s"),
        ("feed_mm_s=fast", "feed_mm_s"),
        ("kv_per_s=-1", "kv_per_s"),
        ("position_ms=1", "position_ms"),
        ("kv_per_s=20&position_ms=1.5", "position_ms"),
    ] {
        let (status, head, body) = common::http::request(
            &addr,
            "GET",
            &format!("/frequency-responses?{query}"),
            None,
            &[],
        );
        assert_eq!(status, 422, "{query}: {body}");
        assert!(
            head.to_ascii_lowercase().contains("application/json"),
            "{head}"
        );
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        assert_eq!(v["error"], "invalid", "{query}: {body}");
        let detail = v["detail"].as_str().unwrap();
        assert!(
            detail.starts_with(&format!("{field}: ")),
            "{query}: {detail}"
        );
    }
    let _ = server.kill();
    let _ = server.wait();
}
