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
    });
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
