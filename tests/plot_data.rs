//! Plot data on demand (issue 17): a study keeps the plot data of its
//! leading trials only, ranks itself as it is written (the same best and
//! front as ranking every trial), and recomputes any other trial's plot
//! data when it is opened, the same to the byte as a study that kept
//! everything stored.

mod common;

use common::fixture::{runtime, SpecBuilder, TempDir};
use common::http::{request, spawn_serve};
use feedopt::report::study::Summary;
use feedopt::store::Store;
use feedopt::study::{sample, StudySpec};
use feedopt::worker::runner;
use serde_json::{json, Value};

fn with_plot_data(plot_data: Value) -> StudySpec {
    let mut spec: Value = serde_json::from_str(&SpecBuilder::new(24).json()).unwrap();
    spec["plot_data"] = plot_data;
    serde_json::from_value(spec).unwrap()
}

#[test]
fn leading_trials_keep_plot_data_and_the_rest_recompute_to_the_byte() {
    let dir = TempDir::new("plot-data");
    let url = dir.sqlite("plot.db");
    let rt = runtime();
    let (all, lead) = rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let keep_all = with_plot_data(json!({"keep": "all"}));
        let leading = with_plot_data(json!({"top_k": 2}));
        let all = store
            .create_study(&keep_all, &sample(&keep_all))
            .await
            .unwrap();
        let lead = store
            .create_study(&leading, &sample(&leading))
            .await
            .unwrap();
        runner::run_study(&store, all, 2, |_| {}).await.unwrap();
        let ranked = runner::run_study(&store, lead, 2, |_| {}).await.unwrap();
        assert_eq!(ranked.completed, 24);

        // The same designs, the same results.
        let (ta, tb) = (
            store.trials(all).await.unwrap(),
            store.trials(lead).await.unwrap(),
        );
        for (a, b) in ta.iter().zip(&tb) {
            assert_eq!(
                (a.number, &a.params, &a.metrics),
                (b.number, &b.params, &b.metrics)
            );
        }
        // Ranked as written: what ranking every trial gives.
        let row = store.study(lead).await.unwrap();
        let whole = Summary::of(&row, &row.spec().unwrap(), &tb);
        assert_eq!(ranked.best, whole.best);
        assert_eq!(ranked.pareto, whole.pareto);
        assert!(!whole.pareto.is_empty());

        // Plot data: every trial of the first study; of the second, the
        // leaders alone (the best, the front, the top 2 of each objective).
        let ranking = store.ranking(lead, &leading).await.unwrap().unwrap();
        let mut leaders = ranking.front();
        for j in 0..2 {
            leaders.extend(ranking.top(j));
        }
        leaders.sort_unstable();
        leaders.dedup();
        let mut kept = Vec::new();
        for t in &tb {
            assert!(store.artifacts(all, t.number).await.unwrap().is_some());
            if store.artifacts(lead, t.number).await.unwrap().is_some() {
                kept.push(t.number);
            }
        }
        assert!(
            leaders.iter().all(|n| kept.contains(n)),
            "{leaders:?} not all in {kept:?}"
        );
        assert!(
            kept.len() < 24 && kept.len() >= leaders.len(),
            "kept {kept:?}"
        );
        (all, lead)
    });

    // Opened through the service: recomputed once, then stored.
    let (mut server, addr, _) = spawn_serve(&["--db", &url, "--no-local-workers"], None);
    let missing: Vec<i64> = rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let mut missing = Vec::new();
        for n in 0..24 {
            if store.artifacts(lead, n).await.unwrap().is_none() {
                missing.push(n);
            }
        }
        missing
    });
    assert!(missing.len() >= 2, "{missing:?}");
    let n = missing[0];
    let path = format!("/v1/studies/{lead}/trials/{n}");
    let (code, _, body) = request(&addr, "GET", &path, None, &[]);
    assert_eq!(code, 200, "{body}");
    let first: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(first["artifacts_source"], "recomputed");
    assert_eq!(first["number"], n);
    let (code, _, body) = request(&addr, "GET", &path, None, &[]);
    assert_eq!(code, 200);
    let second: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(second["artifacts_source"], "stored");
    assert_eq!(first["artifacts"], second["artifacts"]);
    // The dashboard's trial page recomputes another.
    let (code, _, page) = request(
        &addr,
        "GET",
        &format!("/studies/{lead}/trials/{}", missing[1]),
        None,
        &[],
    );
    assert_eq!(code, 200);
    assert!(page.contains("recomputed for this view") && page.contains("<svg"));
    // Unknown trials are a JSON 404.
    let (code, _, body) = request(
        &addr,
        "GET",
        &format!("/v1/studies/{lead}/trials/99"),
        None,
        &[],
    );
    assert_eq!(code, 404);
    assert_eq!(
        serde_json::from_str::<Value>(&body).unwrap()["error"],
        "not_found"
    );
    let (code, _, _) = request(
        &addr,
        "GET",
        &format!("/v1/studies/{lead}/trials/x"),
        None,
        &[],
    );
    assert_eq!(code, 404);
    let _ = server.kill();
    let _ = server.wait();

    // Recomputed and stored: the same text, byte for byte, as the trial of
    // the study that stored everything.
    rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        for n in [missing[0], missing[1]] {
            let kept = store.artifacts(all, n).await.unwrap().unwrap();
            let again = store.artifacts(lead, n).await.unwrap().unwrap();
            assert_eq!(
                serde_json::to_string(&kept).unwrap(),
                serde_json::to_string(&again).unwrap(),
                "trial {n}"
            );
            assert_eq!(kept, again);
        }
        let served: feedopt::study::Artifacts =
            serde_json::from_value(first["artifacts"].clone()).unwrap();
        assert_eq!(served, store.artifacts(all, n).await.unwrap().unwrap());
        // Every done trial keeps its order amplitudes, plot data or not:
        // those of the recomputed orders, to f32, and as the API gives them.
        use feedopt::study::order_amplitudes::OrderAmplitudes;
        for m in [missing[0], missing[1]] {
            let stored = store
                .order_amplitudes(lead, m)
                .await
                .unwrap()
                .expect("stored amplitudes");
            let orders = store
                .artifacts(lead, m)
                .await
                .unwrap()
                .unwrap()
                .orders
                .unwrap();
            assert!(!orders.te.is_empty() && !orders.accel.is_empty());
            stored.check(&orders).unwrap();
            assert_eq!(stored, OrderAmplitudes::of(&orders));
            // The layout: a version byte, a 2-byte count per signal, 7 bytes
            // an order.
            let lines = orders.te.len() + orders.accel.len() + orders.speed.len();
            assert_eq!(stored.encode().len(), 1 + 3 * 2 + 7 * lines);
        }
        let api: OrderAmplitudes =
            serde_json::from_value(first["order_amplitudes"].clone()).unwrap();
        assert_eq!(Some(api), store.order_amplitudes(lead, n).await.unwrap());
        assert!(store.order_amplitudes(lead, 99).await.unwrap().is_none());
        store.close().await;

        // A trial whose stored amplitudes its recomputation does not give
        // (another build's, say) is not shown: its plot data dropped, one
        // amplitude changed.
        let m = missing[0];
        let mut wrong = OrderAmplitudes::of(&served.orders.clone().unwrap());
        wrong.te[0].amplitude = wrong.te[0].amplitude.map(|a| a * 1.01);
        let pool = sqlx::SqlitePool::connect(&url).await.unwrap();
        sqlx::query("DELETE FROM artifacts WHERE trial_id = (SELECT id FROM trials WHERE study_id = $1 AND number = $2)")
            .bind(lead)
            .bind(m)
            .execute(&pool)
            .await
            .unwrap();
        sqlx::query("UPDATE trials SET order_amplitudes = $1 WHERE study_id = $2 AND number = $3")
            .bind(wrong.encode())
            .bind(lead)
            .bind(m)
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
    });
    let (mut server, addr, _) = spawn_serve(&["--db", &url, "--no-local-workers"], None);
    let (code, _, body) = request(
        &addr,
        "GET",
        &format!("/v1/studies/{lead}/trials/{}", missing[0]),
        None,
        &[],
    );
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(code, 500, "{body}");
    let v: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["error"], "not_reproduced");
    let detail = v["detail"].as_str().unwrap_or_default();
    assert!(
        detail.contains("differs from its stored order amplitudes (te shaft k=1"),
        "{body}"
    );
}

#[test]
fn plot_data_options_are_checked() {
    let mut spec: Value = serde_json::from_str(&SpecBuilder::new(4).json()).unwrap();
    for (bad, field) in [
        (json!({"top_k": 0}), "plot_data.top_k"),
        (json!({"top_k": 1001}), "plot_data.top_k"),
    ] {
        spec["plot_data"] = bad;
        let s: StudySpec = serde_json::from_value(spec.clone()).unwrap();
        assert_eq!(s.validate().unwrap_err().field, field);
    }
    spec["plot_data"] = json!({"keep": "some"});
    assert!(serde_json::from_value::<StudySpec>(spec.clone()).is_err());
    spec["plot_data"] = json!({"keep": "all", "top_k": 3});
    let s: StudySpec = serde_json::from_value(spec.clone()).unwrap();
    assert!(s.validate().is_ok());
    // The default is not written into a stored spec.
    spec.as_object_mut().unwrap().remove("plot_data");
    let s: StudySpec = serde_json::from_value(spec).unwrap();
    assert!(!serde_json::to_string(&s).unwrap().contains("plot_data"));
}

/// A study of 2 500 synthetic results (written through the store as a
/// worker writes them, without simulating): its streamed exports, read in
/// pages of 1 000, are what the whole study gives at once; pages read by
/// number are the same at any offset; its ranking is the whole study's.
#[test]
fn exports_stream_in_pages_and_equal_the_whole_study() {
    use feedopt::report::study::{trial_views, trials_csv};
    let dir = TempDir::new("plot-data-export");
    let url = dir.sqlite("export.db");
    let rt = runtime();
    let n = 2500usize;
    let id = rt.block_on(async {
        let store = Store::open(&url).await.unwrap();
        let (id, spec) = common::synthetic::study(&store, n).await;
        let trials = store.trials(id).await.unwrap();
        assert_eq!(trials.len(), n);
        let row = store.study(id).await.unwrap();
        let whole = Summary::of(&row, &spec, &trials);
        let ranked = runner::summarise(&store, id).await.unwrap();
        assert_eq!((ranked.best, ranked.pareto), (whole.best, whole.pareto));
        assert_eq!(
            (ranked.completed, ranked.failed),
            (whole.completed, whole.failed)
        );
        // Number-order pages at any offset, both directions.
        for (offset, desc) in [
            (0, false),
            (999, false),
            (2490, false),
            (0, true),
            (1234, true),
            (2499, true),
        ] {
            let (total, page) = store.trials_page(id, offset, 20, None, desc).await.unwrap();
            assert_eq!(total, n as i64);
            let want: Vec<i64> = if desc {
                (0..n as i64).rev().skip(offset).take(20).collect()
            } else {
                (0..n as i64).skip(offset).take(20).collect()
            };
            assert_eq!(page.iter().map(|t| t.number).collect::<Vec<_>>(), want);
        }
        let csv = trials_csv(&trial_views(&trials));
        std::fs::write(dir.path().join("whole.csv"), csv).unwrap();
        let json = serde_json::to_string_pretty(&trial_views(&trials)).unwrap() + "\n";
        std::fs::write(dir.path().join("whole.json"), json).unwrap();
        id
    });
    let whole_csv = std::fs::read_to_string(dir.path().join("whole.csv")).unwrap();
    assert!(whole_csv.lines().next().unwrap().contains(",kv_per_s,"));
    let export = |format: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_feedopt"))
            .args(["study", "export", &id.to_string(), "--db", &url, format])
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    assert_eq!(export("--csv"), whole_csv);
    assert_eq!(
        export("--json"),
        std::fs::read_to_string(dir.path().join("whole.json")).unwrap()
    );
    let (mut server, addr, _) = spawn_serve(&["--db", &url, "--no-local-workers"], None);
    let (code, _, body) = request(
        &addr,
        "GET",
        &format!("/v1/studies/{id}/trials.csv"),
        None,
        &[],
    );
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(code, 200);
    // Streamed: the body arrives chunked (HTTP/1.1 chunked transfer).
    let body = dechunk(&body);
    assert!(
        body == whole_csv,
        "the streamed CSV differs ({} against {} bytes)",
        body.len(),
        whole_csv.len()
    );
}

/// The payload of an HTTP/1.1 chunked body.
fn dechunk(body: &str) -> String {
    let mut out = String::new();
    let mut rest = body;
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).expect("a chunk size");
        if n == 0 {
            break;
        }
        out.push_str(&tail[..n]);
        rest = &tail[n + 2..];
    }
    out
}

/// The dashboard page of a synthetic study of `n` trials of which the
/// first `done` are written, as `feedopt serve` sends it (dechunked).
fn synthetic_study_page(tag: &str, n: usize, done: usize) -> String {
    let dir = TempDir::new(tag);
    let url = dir.sqlite("study.db");
    let id = runtime().block_on(async {
        let store = Store::open(&url).await.unwrap();
        common::synthetic::study_done(&store, n, done).await.0
    });
    let (mut server, addr, _) = spawn_serve(&["--db", &url, "--no-local-workers"], None);
    let (code, head, page) = request(&addr, "GET", &format!("/studies/{id}"), None, &[]);
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(code, 200);
    if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        dechunk(&page)
    } else {
        page
    }
}

/// A study past the point-by-point limit is drawn as densities: the page
/// stays small, says how many trials each plot holds, and draws the front.
#[test]
fn a_large_study_page_draws_densities_of_every_trial() {
    let n = 6000;
    let page = synthetic_study_page("plot-data-large", n, n);
    let failed = (0..n).filter(|k| k % 97 == 5).count();
    assert!(page.len() < 1_000_000, "{} bytes", page.len());
    // Every finished trial is counted into the history and the pair plot.
    let binned = format!("({} trials, binned)", n - failed);
    assert!(
        page.contains(&format!("objective history: te_rms_um {binned}")),
        "no history"
    );
    assert!(
        page.contains(&format!("Pareto front {binned}")),
        "no front plot"
    );
    assert!(page.contains(&format!("helix_deg against te_rms_um {binned}")));
    assert!(page.contains("trials a bin") && page.contains("Pareto front trials:"));
    assert!(page.contains(&format!("of {n} finished) and the best and the front")));
}

/// A study past DENSITY_TRIALS is counted one trial in s by number (and
/// says so on every plot), its page as small; its best-so-far line and its
/// front still come from every trial.
#[test]
fn a_study_past_the_density_limit_counts_a_sample_and_says_so() {
    use feedopt::server::dashboard::large::DENSITY_TRIALS;
    let n = 2 * DENSITY_TRIALS as usize + 500;
    let page = synthetic_study_page("plot-data-sampled", n, n);
    assert!(page.len() < 1_000_000, "{} bytes", page.len());
    // Every 3rd trial (the least stride that keeps the count at or below
    // DENSITY_TRIALS), less the failed ones among them.
    let counted = (0..n).step_by(3).filter(|k| k % 97 != 5).count();
    let binned = format!("({counted} of {n} finished trials, every 3rd by number, binned)");
    assert!(
        page.contains(&format!("objective history: te_rms_um {binned}")),
        "no sampled history: {binned}"
    );
    assert!(page.contains(&format!("Pareto front {binned}")));
    assert!(page.contains(&format!("helix_deg against te_rms_um {binned}")));
    assert!(page.contains(&format!(
        "{n} finished trials: the plots below count every 3rd trial by number (the {counted} of them done) into bins"
    )));
    assert!(page.contains("Pareto front trials:"));
}

/// A running study of many trials, few of them finished: the grids count
/// every finished trial (the stride comes from the finished, not from the
/// trials created), and the plots span the numbers that have finished.
#[test]
fn a_running_study_counts_its_finished_trials_not_its_created_ones() {
    let (n, done) = (60_000, 6_000);
    let page = synthetic_study_page("plot-data-running", n, done);
    let counted = (0..done).filter(|k| k % 97 != 5).count();
    let binned = format!("({counted} trials, binned)");
    assert!(
        page.contains(&format!("objective history: te_rms_um {binned}")),
        "not every finished trial counted: {binned}"
    );
    assert!(page.contains(&format!(
        "{done} finished trials: the plots below count them into bins"
    )));
    assert!(page.contains(&format!("of {done} finished) and the best and the front")));
}
