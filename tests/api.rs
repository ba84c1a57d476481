//! The JSON API in process: the router that `feedopt serve` runs, called
//! with `tower::ServiceExt::oneshot` (no socket). Statuses and error
//! bodies, the token, the body limit, budgets, and that every status an
//! operation answers is one its OpenAPI document lists.

mod common;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use axum::Router;
use common::fixture::{SpecBuilder, TempDir};
use feedopt::server::{Budgets, ServeOptions};
use serde_json::Value;
use std::time::{Duration, Instant};
use tower::ServiceExt;

struct Api {
    router: Router,
    _dir: TempDir,
}

async fn api(tag: &str, token: Option<&str>, threads: usize, budgets: Budgets) -> Api {
    let dir = TempDir::new(&format!("api-{tag}"));
    let opts = ServeOptions {
        db_url: dir.sqlite("api.db"),
        threads,
        token: token.map(str::to_string),
        local_workers: true,
        budgets,
        trial_nice: feedopt::server::TRIAL_NICE,
        page_cache: true,
    };
    let (router, _state) = feedopt::server::build(&opts).await.unwrap();
    Api { router, _dir: dir }
}

struct Answer {
    status: StatusCode,
    content_type: String,
    location: Option<String>,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }
    /// An error: JSON `{"error", "detail"}` and nothing else, with this code.
    fn assert_error(&self, status: u16, code: &str) -> String {
        assert_eq!(
            self.status.as_u16(),
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert!(
            self.content_type.starts_with("application/json"),
            "{}",
            self.content_type
        );
        let v = self.json();
        let obj = v.as_object().unwrap();
        assert_eq!(obj.len(), 2, "{v}");
        assert_eq!(v["error"], code, "{v}");
        v["detail"].as_str().unwrap().to_string()
    }
}

impl Api {
    async fn call(
        &self,
        method: &str,
        path: &str,
        body: Option<&str>,
        headers: &[(&str, &str)],
    ) -> Answer {
        let mut req = Request::builder().method(method).uri(path);
        if body.is_some() {
            req = req.header("content-type", "application/json");
        }
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        let req = req
            .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
            .unwrap();
        let res = self.router.clone().oneshot(req).await.unwrap();
        let status = res.status();
        let header = |name: &str| {
            res.headers()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string)
        };
        let (content_type, location) = (
            header("content-type").unwrap_or_default(),
            header("location"),
        );
        let body = axum::body::to_bytes(res.into_body(), 64 << 20)
            .await
            .unwrap()
            .to_vec();
        Answer {
            status,
            content_type,
            location,
            body,
        }
    }

    async fn wait_done(&self, id: i64) -> Value {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let v = self
                .call("GET", &format!("/v1/studies/{id}"), None, &[])
                .await
                .json();
            if v["state"] == "done" {
                return v;
            }
            assert!(Instant::now() < deadline, "study {id} never finished: {v}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// A trials page's total, offset and limit.
fn page_header(page: &Value) -> (Option<i64>, Option<i64>, Option<i64>) {
    (
        page["total"].as_i64(),
        page["offset"].as_i64(),
        page["limit"].as_i64(),
    )
}

/// A trials page's trials.
fn page_trials(page: &Value) -> impl Iterator<Item = &Value> {
    page["trials"].as_array().expect("a page has trials").iter()
}

/// The statuses the document lists for an operation.
fn documented(method: &str, path: &str) -> Vec<u16> {
    let doc = feedopt::server::api::openapi_document();
    let op = &doc["paths"][path][method.to_ascii_lowercase()];
    assert!(op.is_object(), "{method} {path} is not in the document");
    op["responses"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.parse().unwrap())
        .collect()
}

/// Assert that the answer's status is documented for the operation.
fn conforms(method: &str, template: &str, a: &Answer) {
    let listed = documented(method, template);
    assert!(
        listed.contains(&a.status.as_u16()),
        "{method} {template} answered {} which the document does not list ({listed:?})",
        a.status
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_is_json_with_its_code_and_a_documented_status() {
    let api = api("errors", None, 2, Budgets::default()).await;
    let post = |path: &'static str, body: &'static str| (path, body);
    let cases = [
        (
            post(
                "/v1/studies",
                r#"{"name":"b","gear":{"helix_deg":{"range":[50,60]}},"objectives":[{"metric":"te_rms_um","direction":"min"}],"sampler":{"kind":"grid","trials":2}}"#,
            ),
            422,
            "invalid",
            "space.gear.helix_deg.range",
        ),
        (
            post("/v1/studies", r#"{"name": 3}"#),
            422,
            "invalid",
            "name",
        ),
        (post("/v1/studies", "{not json"), 400, "bad_json", ""),
        (
            post("/v1/simulations", r#"{"duration_s": 1e9}"#),
            422,
            "invalid",
            "duration_s: 1e9 s exceeds 600 s",
        ),
        (
            post("/v1/simulations", r#"{"duration_s": 45}"#),
            422,
            "invalid",
            "exceeds 30 s here",
        ),
        (
            post("/v1/simulations", r#"{"feed_mm_s": 1e-300}"#),
            422,
            "invalid",
            "feed_mm_s: 1e-300 mm/s is below 0.1 mm/s",
        ),
        (
            post("/v1/simulations", r#"{"preset": "nope"}"#),
            422,
            "invalid",
            "preset",
        ),
        (
            post(
                "/v1/simulations",
                r#"{"gear": {"module_mm": 1e300, "helix_deg": 20, "teeth": 30, "face_width_mm": 20}}"#,
            ),
            422,
            "invalid",
            "gear.module_mm: 1e300 mm exceeds 70 mm",
        ),
        (
            post("/v1/simulations", r#"{"grade": 13}"#),
            422,
            "invalid",
            "grade: 13 exceeds 12",
        ),
        (
            post("/v1/tuning/pi", r#"{"ms": 1.0}"#),
            422,
            "invalid",
            "ms: 1 must exceed 1",
        ),
        (
            post("/v1/tuning/pi", r#"{"ms": 1e300}"#),
            422,
            "invalid",
            "ms: 1e300 exceeds 10",
        ),
        (
            post(
                "/v1/tuning/pi",
                r#"{"current_bandwidth_rad_s": 2.2250738585e-313}"#,
            ),
            422,
            "invalid",
            "current_bandwidth_rad_s: 2.22507e-313 rad/s is below 10 rad/s",
        ),
        (
            post("/v1/tuning/pi", r#"{"delay_us": 1e-300}"#),
            422,
            "invalid",
            "delay_us: 1e-300 us is below 1 us",
        ),
        (
            post("/v1/tuning/pi", r#"{"plant": "three-mass"}"#),
            422,
            "invalid",
            "plant",
        ),
        (
            post("/v1/frequency-responses", r#"{"feed_mm_s": 5000}"#),
            422,
            "invalid",
            "feed_mm_s: 5000 mm/s exceeds 1000 mm/s",
        ),
        (
            post("/v1/frequency-responses", r#"{"position_ms": 1.0}"#),
            422,
            "invalid",
            "position_ms: 1 must exceed 1",
        ),
        (
            post("/v1/frequency-responses", r#"{"feedback": "open"}"#),
            422,
            "invalid",
            "feedback",
        ),
        (
            post(
                "/v1/studies",
                r#"{"name":"short","scenario":{"duration_s":3},"objectives":[{"metric":"te_rms_um","direction":"min"}],"sampler":{"kind":"random","trials":2}}"#,
            ),
            422,
            "invalid",
            "objectives[0].metric: te_rms_um needs at least one whole pinion revolution",
        ),
        (
            post(
                "/v1/studies",
                r#"{"name":"no dead time","scenario":{"revolutions":1},"objectives":[{"metric":"motor_line_m_s2","direction":"min"}],"sampler":{"kind":"random","trials":2}}"#,
            ),
            422,
            "invalid",
            "no 6 f_e line without inverter dead time",
        ),
        (
            post(
                "/v1/grade-comparisons",
                r#"{"name":"g","grades":[],"grade_costs":{},"tolerance":{"metric":"te_rms_um","max":10}}"#,
            ),
            422,
            "invalid",
            "grades",
        ),
    ];
    for ((path, body), status, code, names) in cases {
        let a = api.call("POST", path, Some(body), &[]).await;
        let detail = a.assert_error(status, code);
        assert!(detail.contains(names), "{path} {body}: {detail}");
        assert!(detail.len() < 400, "{detail}");
        conforms("POST", path, &a);
    }
    for (path, template) in [
        ("/v1/studies/99", "/v1/studies/{id}"),
        ("/v1/studies/..%2F..%2Fetc%2Fpasswd", "/v1/studies/{id}"),
        ("/v1/studies/-1/trials", "/v1/studies/{id}/trials"),
        ("/v1/studies/7/pareto", "/v1/studies/{id}/pareto"),
        ("/v1/studies/7/trials.csv", "/v1/studies/{id}/trials.csv"),
        ("/v1/grade-comparisons/7", "/v1/grade-comparisons/{id}"),
    ] {
        let a = api.call("GET", path, None, &[]).await;
        a.assert_error(404, "not_found");
        conforms("GET", template, &a);
    }
    api.call("GET", "/nope", None, &[])
        .await
        .assert_error(404, "not_found");
    // A body without a JSON content type.
    let req = Request::builder()
        .method("POST")
        .uri("/v1/tuning/pi")
        .body(Body::from("{}"))
        .unwrap();
    let res = api.router.clone().oneshot(req).await.unwrap();
    assert_eq!(res.status(), StatusCode::UNSUPPORTED_MEDIA_TYPE);
    assert!(documented("POST", "/v1/tuning/pi").contains(&415));
    // A method a route does not take.
    api.call("DELETE", "/v1/studies", None, &[])
        .await
        .assert_error(405, "method_not_allowed");
    // A study, then what it refuses once done.
    let a = api
        .call(
            "POST",
            "/v1/studies",
            Some(&SpecBuilder::new(3).json()),
            &[],
        )
        .await;
    assert_eq!(a.status, StatusCode::ACCEPTED);
    api.wait_done(1).await;
    let a = api.call("POST", "/v1/studies/1/cancel", None, &[]).await;
    assert!(a.assert_error(409, "conflict").contains("already done"));
    conforms("POST", "/v1/studies/{id}/cancel", &a);
    for query in [
        "limit=0",
        "limit=1001",
        "sort=nope",
        "order=up",
        "offset=-1",
    ] {
        let a = api
            .call("GET", &format!("/v1/studies/1/trials?{query}"), None, &[])
            .await;
        a.assert_error(422, "invalid");
        conforms("GET", "/v1/studies/{id}/trials", &a);
    }
}

/// The frequency responses over REST: the CLI's report, for a tuned
/// full-closed loop, in the documented shape.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frequency_responses_answer_the_clis_report() {
    let api = api("frf", None, 1, Budgets::default()).await;
    let a = api
        .call(
            "POST",
            "/v1/frequency-responses",
            Some(r#"{"feedback": "full_closed", "position_ms": 1.4}"#),
            &[],
        )
        .await;
    assert_eq!(
        a.status.as_u16(),
        200,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    conforms("POST", "/v1/frequency-responses", &a);
    let v = a.json();
    assert_eq!(v["feedback"], "full_closed");
    assert_eq!(v["control"], "sampled");
    // The tuned gain meets its bound and is the one the responses use.
    let ms = v["position_tuning"]["ms"].as_f64().unwrap();
    assert!((ms - 1.4).abs() < 1e-3, "{ms}");
    assert_eq!(v["kv_per_s"], v["position_tuning"]["kv_per_s"]);
    assert_eq!(v["loops"].as_array().unwrap().len(), 3);
    assert_eq!(v["points"].as_array().unwrap().len(), 68);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_body_limit_answers_413() {
    let api = api("limit", None, 1, Budgets::default()).await;
    let big = format!(r#"{{"name":"{}"}}"#, "a".repeat(2 << 20));
    for path in [
        "/v1/studies",
        "/v1/simulations",
        "/v1/tuning/pi",
        "/v1/grade-comparisons",
        "/v1/frequency-responses",
    ] {
        let a = api.call("POST", path, Some(&big), &[]).await;
        a.assert_error(413, "too_large");
        conforms("POST", path, &a);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_guards_mutating_requests_only() {
    let api = api("token", Some("s3cret"), 1, Budgets::default()).await;
    let spec = SpecBuilder::new(2).json();
    for headers in [
        vec![],
        vec![("authorization", "Bearer wrong")],
        vec![("authorization", "s3cret")],
    ] {
        let a = api.call("POST", "/v1/studies", Some(&spec), &headers).await;
        a.assert_error(401, "unauthorized");
        conforms("POST", "/v1/studies", &a);
    }
    let a = api.call("POST", "/v1/studies/1/cancel", None, &[]).await;
    a.assert_error(401, "unauthorized");
    let a = api
        .call(
            "POST",
            "/v1/studies",
            Some(&spec),
            &[("authorization", "Bearer s3cret")],
        )
        .await;
    assert_eq!(a.status, StatusCode::ACCEPTED);
    assert_eq!(a.location.as_deref(), Some("/v1/studies/1"));
    let a = api.call("GET", "/v1/studies", None, &[]).await;
    assert_eq!(a.status, StatusCode::OK, "reads need no token");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_is_submitted_read_paged_and_exported_with_typed_answers() {
    let api = api("flow", None, 2, Budgets::default()).await;
    let a = api
        .call(
            "POST",
            "/v1/studies",
            Some(&SpecBuilder::new(12).seed(3).json()),
            &[],
        )
        .await;
    assert_eq!(a.status, StatusCode::ACCEPTED);
    let created = a.json();
    assert_eq!(
        (
            created["id"].as_i64(),
            created["state"].as_str(),
            created["trials"].as_i64()
        ),
        (Some(1), Some("queued"), Some(12))
    );
    let done = api.wait_done(1).await;
    assert_eq!(done["trials_done"], 12);
    assert_eq!(done["progress"], 1.0);
    assert!(
        done["created_at"].as_f64().unwrap() > 1.7e9,
        "times are seconds since the epoch"
    );
    assert!(done["best"]["metrics"]["te_rms_um"].is_number());
    assert!(done["best"]["params"]["helix_deg"].is_number());
    assert_eq!(done["spec"]["sampler"]["trials"], 12);
    let page = api
        .call(
            "GET",
            "/v1/studies/1/trials?limit=5&offset=2&sort=te_rms_um&order=desc",
            None,
            &[],
        )
        .await
        .json();
    assert_eq!(page_header(&page), (Some(12), Some(2), Some(5)));
    let rms: Vec<f64> = page_trials(&page)
        .map(|t| t["metrics"]["te_rms_um"].as_f64().unwrap())
        .collect();
    assert_eq!(rms.len(), 5);
    assert!(rms.windows(2).all(|w| w[0] >= w[1]), "{rms:?}");
    assert!(page_trials(&page).all(|t| t["state"] == "done"));
    // A full page of finished trials in number order is kept and sent
    // again as the same bytes (server::pages); the last, short page too
    // reads right.
    let by_number = "/v1/studies/1/trials?limit=5&offset=2";
    let (first, again) = (
        api.call("GET", by_number, None, &[]).await,
        api.call("GET", by_number, None, &[]).await,
    );
    assert_eq!(first.status, StatusCode::OK);
    assert!(again.content_type.starts_with("application/json"));
    assert_eq!(first.body, again.body);
    let kept = again.json();
    assert_eq!(page_header(&kept), (Some(12), Some(2), Some(5)));
    let numbers: Vec<i64> = page_trials(&kept)
        .map(|t| t["number"].as_i64().unwrap())
        .collect();
    assert_eq!(numbers, vec![2, 3, 4, 5, 6]);
    assert!(kept["trials"][0]["metrics"]["te_rms_um"].is_number());
    let last = api
        .call("GET", "/v1/studies/1/trials?limit=5&offset=10", None, &[])
        .await
        .json();
    assert_eq!(last["trials"].as_array().map(Vec::len), Some(2));
    let front = api
        .call("GET", "/v1/studies/1/pareto", None, &[])
        .await
        .json();
    assert!(!front["trials"].as_array().unwrap().is_empty());
    assert_eq!(front["objectives"][1]["metric"], "cost");
    let csv = api.call("GET", "/v1/studies/1/trials.csv", None, &[]).await;
    assert!(csv.content_type.starts_with("text/csv"));
    let text = String::from_utf8(csv.body).unwrap();
    assert_eq!(text.lines().count(), 13);
    assert_eq!(
        text.lines()
            .filter(|l| l.split(',').nth(1) == Some("done"))
            .count(),
        12
    );
    let list = api.call("GET", "/v1/studies", None, &[]).await.json();
    assert_eq!(list["studies"][0]["state"], "done");
    let metrics = String::from_utf8(api.call("GET", "/metrics", None, &[]).await.body).unwrap();
    assert!(
        metrics.contains("feedopt_studies{state=\"done\"} 1"),
        "{metrics}"
    );
    assert!(
        metrics.contains("feedopt_trials_total{outcome=\"done\"} 12"),
        "{metrics}"
    );
    let workers = api.call("GET", "/v1/workers", None, &[]).await.json();
    assert_eq!(workers["backend"], "sqlite");
    let health = api.call("GET", "/healthz", None, &[]).await.json();
    assert_eq!(health["status"], "ok");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grade_comparisons_are_stored_and_read_back_typed() {
    let api = api("grades", None, 2, Budgets::default()).await;
    let spec = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/api/examples/grade-comparison.json"
    ))
    .unwrap();
    let a = api
        .call("POST", "/v1/grade-comparisons", Some(&spec), &[])
        .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert_eq!(a.location.as_deref(), Some("/v1/grade-comparisons/1"));
    let posted = a.json();
    let stored = api
        .call("GET", "/v1/grade-comparisons/1", None, &[])
        .await
        .json();
    assert_eq!(
        stored, posted,
        "the stored comparison reads back as it was answered"
    );
    assert_eq!(stored["grades"].as_array().unwrap().len(), 6);
    assert!(stored["grades"]
        .as_array()
        .unwrap()
        .iter()
        .all(|g| g["te_rms_um"].is_number()));
    let page = api.call("GET", "/grade-comparisons/1", None, &[]).await;
    let html = String::from_utf8(page.body).unwrap();
    assert!(html.matches("<svg").count() >= 2 && html.contains("recommended"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn work_past_its_budget_stops_and_a_full_house_answers_busy() {
    // One compute slot. Twelve 30 s runs need about 1.8 s of one core, so
    // the comparison must stop at its 0.6 s budget; a simulation arriving
    // meanwhile waits its whole 0.2 s budget for the slot.
    let budgets = Budgets {
        simulation: Duration::from_millis(200),
        tuning: Duration::from_millis(200),
        grade_comparison: Duration::from_millis(600),
    };
    let api = api("budget", None, 1, budgets).await;
    let heavy = r#"{"name":"heavy","scenario":{"duration_s":30},"grades":[1,2,3,4,5,6,7,8,9,10,11,12],
        "grade_costs":{"1":1,"2":1,"3":1,"4":1,"5":1,"6":1,"7":1,"8":1,"9":1,"10":1,"11":1,"12":1},
        "tolerance":{"metric":"te_rms_um","max":100}}"#;
    let started = Instant::now();
    let (cut, waiting) = tokio::join!(
        api.call("POST", "/v1/grade-comparisons", Some(heavy), &[]),
        async {
            // Arrives while the comparison holds the only slot.
            tokio::time::sleep(Duration::from_millis(50)).await;
            api.call(
                "POST",
                "/v1/simulations",
                Some(r#"{"duration_s": 30}"#),
                &[],
            )
            .await
        }
    );
    let detail = cut.assert_error(422, "budget_exceeded");
    assert!(detail.contains("0.6 s"), "{detail}");
    conforms("POST", "/v1/grade-comparisons", &cut);
    waiting.assert_error(503, "busy");
    conforms("POST", "/v1/simulations", &waiting);
    // Both answered near the budget, not after the work would have ended.
    assert!(
        started.elapsed() < Duration::from_millis(1500),
        "{:?}",
        started.elapsed()
    );
    // Nothing half-done was stored.
    api.call("GET", "/v1/grade-comparisons/1", None, &[])
        .await
        .assert_error(404, "not_found");
}

/// The committed document is the generated one, the server serves it, and
/// it has a schema for every JSON answer.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn openapi_document_has_not_drifted_and_types_every_answer() {
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json")).unwrap();
    assert!(
        committed == feedopt::server::api::openapi_json(),
        "api/openapi.json differs from the code: run `cargo run --release -- openapi > api/openapi.json`"
    );
    let api = api("openapi", None, 1, Budgets::default()).await;
    let served = api.call("GET", "/openapi.json", None, &[]).await;
    assert_eq!(served.status, StatusCode::OK);
    assert_eq!(String::from_utf8(served.body).unwrap(), committed);
    let doc: Value = serde_json::from_str(&committed).unwrap();
    let mut operations = 0;
    for (path, ops) in doc["paths"].as_object().unwrap() {
        for (method, op) in ops.as_object().unwrap() {
            operations += 1;
            for (status, response) in op["responses"].as_object().unwrap() {
                let content = response["content"].as_object();
                let content =
                    content.unwrap_or_else(|| panic!("{method} {path} {status}: no content"));
                for (kind, media) in content {
                    assert!(
                        media["schema"].is_object(),
                        "{method} {path} {status} {kind}: no schema"
                    );
                }
            }
        }
    }
    assert_eq!(operations, 18);
    // Every `$ref` resolves.
    let text = committed.as_str();
    for r in text.split("\"#/components/schemas/").skip(1) {
        let name = &r[..r.find('"').unwrap()];
        assert!(
            doc["components"]["schemas"][name].is_object(),
            "dangling $ref {name}"
        );
    }
}

/// Every number a request can carry has its range in the document, from
/// the same constant that checks it.
#[test]
fn request_numbers_carry_their_ranges_in_the_document() {
    let doc = feedopt::server::api::openapi_document();
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    let bounded = |schema: &str, prop: &str| {
        let p = &schemas[schema]["properties"][prop];
        let p = if p["type"] == "array" { &p["items"] } else { p };
        (p.get("minimum").or(p.get("exclusiveMinimum")).is_some()) && p.get("maximum").is_some()
    };
    for (schema, prop, range) in feedopt::server::api::bounds::bounds() {
        assert!(bounded(schema, prop), "{schema}.{prop}");
        let p = &schemas[schema]["properties"][prop];
        let p = if p["type"] == "array" { &p["items"] } else { p };
        assert_eq!(p["maximum"].as_f64(), Some(range.max), "{schema}.{prop}");
    }
    // And no number in a request body is left without one, but for those
    // whose range depends on where they are used (documented there).
    let unbounded_by_design = [
        ("Param", ""),
        ("Constraint", "max"),
        ("Constraint", "min"),
        ("SamplerSpec", "seed"),
        ("GradeComparisonSpec", "seed"),
        ("Mate", "teeth"),
    ];
    for schema in [
        "SimulationRequest",
        "TuneRequest",
        "TuneSpec",
        "ScenarioSpec",
        "GearSpec",
        "SamplerSpec",
        "GradeComparisonSpec",
        "ManufacturingOption",
    ] {
        for (prop, p) in schemas[schema]["properties"].as_object().unwrap() {
            let numeric = |t: &Value| t == "number" || t == "integer";
            let ty = &p["type"];
            let is_number = numeric(ty) || ty.as_array().is_some_and(|a| a.iter().any(numeric));
            if is_number && !unbounded_by_design.contains(&(schema, prop.as_str())) {
                assert!(
                    bounded(schema, prop),
                    "{schema}.{prop} has no range in the document"
                );
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_that_varies_the_feed_reads_as_a_sweep() {
    let api = api("sweep", None, 2, Budgets::default()).await;
    let sweep = r#"{"name":"sweep","scenario":{"feed_mm_s":{"choices":[40,70,100]},"revolutions":1},
        "objectives":[{"metric":"te_rms_um","direction":"min"}],"sampler":{"kind":"grid","trials":3}}"#;
    let a = api.call("POST", "/v1/studies", Some(sweep), &[]).await;
    assert_eq!(
        a.status,
        StatusCode::ACCEPTED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    api.wait_done(1).await;
    let a = api.call("GET", "/v1/studies/1/sweep", None, &[]).await;
    assert_eq!(
        a.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    conforms("GET", "/v1/studies/{id}/sweep", &a);
    let v = a.json();
    let feeds: Vec<f64> = v["feeds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["feed_mm_s"].as_f64().unwrap())
        .collect();
    assert_eq!(feeds, vec![40.0, 70.0, 100.0]);
    // The mesh line (k = 1) meets the speed loop's mode where f_r = v / p_t,
    // p_t = pi m_n / cos(beta) of the paper pinion (m_n 2 mm, beta 19.5283
    // deg): at v = f_r p_t, inside the swept 40..100 mm/s.
    let p_t_mm = std::f64::consts::PI * 2.0 / 19.5283f64.to_radians().cos();
    assert!(v["crossings"].as_array().unwrap().iter().any(|c| {
        let (f_r, at) = (
            c["resonance_hz"].as_f64().unwrap(),
            c["feed_mm_s"].as_f64().unwrap(),
        );
        c["label"] == "mesh"
            && c["k"] == 1
            && (10.0..11.0).contains(&f_r)
            && ((at - f_r * p_t_mm) / at).abs() < 1e-6
    }));
    // A study that varies anything else is no sweep.
    let other = api
        .call(
            "POST",
            "/v1/studies",
            Some(&SpecBuilder::new(2).json()),
            &[],
        )
        .await;
    assert_eq!(other.status, StatusCode::ACCEPTED);
    api.wait_done(2).await;
    let a = api.call("GET", "/v1/studies/2/sweep", None, &[]).await;
    assert!(a.assert_error(422, "invalid").contains("no sweep"));
    conforms("GET", "/v1/studies/{id}/sweep", &a);
    // The study page draws the sweep's map.
    let page = String::from_utf8(api.call("GET", "/studies/1", None, &[]).await.body).unwrap();
    assert!(page.contains("Campbell map") && page.contains(r#"class="crossing""#));
    let trial =
        String::from_utf8(api.call("GET", "/studies/1/trials/0", None, &[]).await.body).unwrap();
    assert!(trial.contains("orders marked") && trial.contains("Orders of the transmission error"));
}
