//! Studies: submit, list, read (with the best trial), trials (paged,
//! sorted, CSV), Pareto front, the sweep of a study that varies the feed,
//! cancel.

use super::ApiJson;
use crate::report::study::{self, trial_views, BestTrial, StudyView, TrialView};
use crate::report::sweep::SweepReport;
use crate::server::error::{path_id, responses, ApiError, ApiResult};
use crate::server::pages::{page_body, PageKey};
use crate::server::{AppState, CachedBest};
use crate::study::space::{Objective, METRICS};
use crate::study::{sample, StudySpec, StudyState};
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// A study id from the path; anything else is a 404, not a parse error.
fn study_id(raw: &str) -> ApiResult<i64> {
    path_id(raw, "study")
}

/// The answer to a submitted study.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct StudyCreated {
    pub id: i64,
    pub state: StudyState,
    /// Trials planned: every trial of a grid, random or LHS study; the
    /// budget of an adaptive one (its batches are created as they go).
    pub trials: usize,
    pub location: String,
}

#[utoipa::path(post, path = "/v1/studies", request_body = StudySpec,
    responses((status = 202, description = "queued", body = StudyCreated,
        headers(("Location" = String, description = "/v1/studies/{id}"))), responses::Submit))]
pub(super) async fn submit_study(
    State(state): State<AppState>,
    ApiJson(spec): ApiJson<StudySpec>,
) -> ApiResult<Response> {
    let spec = spec.with_stored_defaults();
    spec.validate()?;
    let trials = sample(&spec);
    let planned = crate::study::ask::planned(&spec, &trials);
    let id = state.store.create_study(&spec, &trials).await?;
    if state.local_workers {
        state.counters.queue_depth.fetch_add(1, Ordering::Relaxed);
        let _ = state.queue.send(id);
    }
    let location = format!("/v1/studies/{id}");
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location.clone())],
        Json(StudyCreated {
            id,
            state: StudyState::Queued,
            trials: planned,
            location,
        }),
    )
        .into_response())
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct StudyList {
    pub studies: Vec<StudyView>,
}

#[utoipa::path(get, path = "/v1/studies",
    responses((status = 200, description = "studies with state and progress", body = StudyList), responses::List))]
pub(super) async fn list_studies(State(state): State<AppState>) -> ApiResult<Json<StudyList>> {
    let rows = state.store.studies().await?;
    Ok(Json(StudyList {
        studies: rows.iter().map(StudyView::from).collect(),
    }))
}

/// A study: its state and progress, its best trial so far, its spec.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct StudyDetail {
    #[serde(flatten)]
    pub study: StudyView,
    /// The best feasible trial on the first objective (`null` before any).
    pub best: Option<BestTrial>,
    pub spec: StudySpec,
}

#[utoipa::path(get, path = "/v1/studies/{id}",
    params(("id" = i64, Path, description = "study id", minimum = 1)),
    responses((status = 200, description = "state, progress, best trial, spec", body = StudyDetail), responses::ById))]
pub(super) async fn get_study(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<StudyDetail>> {
    let id = study_id(&raw)?;
    let row = state.store.study(id).await?;
    let spec = row.spec()?;
    // The best trial is re-ranked only when the study has moved on. While it
    // runs, that happens in the background, one ranking at a time and at
    // most every RERANK_INTERVAL, and readers get the last ranking (at most
    // a quarter of a second and one ranking old); a study's first read,
    // and any read of a finished study, ranks inline so a final answer is
    // never stale.
    let key = (row.trials_done, row.state);
    let cached = {
        let mut cache = state.summaries.lock().expect("summary cache");
        match cache.get_mut(&id) {
            Some(c) if c.key != key && row.state.is_open() => {
                let due = !c.refreshing && c.ranked_at.elapsed() >= crate::server::RERANK_INTERVAL;
                c.refreshing |= due;
                Some((c.clone(), due))
            }
            Some(c) => Some((c.clone(), false)),
            None => None,
        }
    };
    let best = match cached {
        Some((c, _)) if c.key == key => c.best,
        Some((stale, due)) if row.state.is_open() => {
            if due {
                let (store, cache) = (state.store.clone(), state.summaries.clone());
                tokio::spawn(async move {
                    let ranked = crate::worker::runner::summarise(&store, id).await;
                    let mut cache = cache.lock().expect("summary cache");
                    match ranked {
                        Ok(summary) => {
                            let entry = CachedBest {
                                key,
                                best: summary.best,
                                ranked_at: std::time::Instant::now(),
                                refreshing: false,
                            };
                            cache.insert(id, entry);
                        }
                        // The next read tries again.
                        Err(_) => {
                            if let Some(c) = cache.get_mut(&id) {
                                c.refreshing = false;
                            }
                        }
                    }
                });
            }
            stale.best
        }
        _ => {
            let best = crate::worker::runner::summarise(&state.store, id)
                .await?
                .best;
            let entry = CachedBest {
                key,
                best: best.clone(),
                ranked_at: std::time::Instant::now(),
                refreshing: false,
            };
            state
                .summaries
                .lock()
                .expect("summary cache")
                .insert(id, entry);
            best
        }
    };
    Ok(Json(StudyDetail {
        study: StudyView::from(&row),
        best,
        spec,
    }))
}

/// Sort direction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    #[default]
    Asc,
    Desc,
}

/// Rows a page may hold.
pub const PAGE_LIMIT_MAX: usize = 1000;

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct TrialQuery {
    /// First row, from 0.
    #[serde(default)]
    #[param(minimum = 0, maximum = 1000000000)]
    offset: u32,
    /// Rows, 1..=1000.
    #[serde(default = "hundred")]
    #[param(minimum = 1, maximum = 1000, default = 100)]
    limit: u32,
    /// `number` (default) or a metric name.
    #[serde(default)]
    sort: Option<String>,
    /// `asc` (default) or `desc`.
    #[serde(default)]
    order: Order,
}

fn hundred() -> u32 {
    100
}

/// A page of a study's trials.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TrialPage {
    /// Trials in the study.
    pub total: i64,
    pub offset: u32,
    pub limit: u32,
    pub trials: Vec<TrialView>,
}

#[utoipa::path(get, path = "/v1/studies/{id}/trials",
    params(("id" = i64, Path, description = "study id", minimum = 1), TrialQuery),
    responses((status = 200, description = "a page of trials", body = TrialPage), responses::Page))]
pub(super) async fn trials(
    State(state): State<AppState>,
    Path(raw): Path<String>,
    query: Result<Query<TrialQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let id = study_id(&raw)?;
    let Query(q) = query.map_err(|e| ApiError::invalid(e.body_text()))?;
    if q.limit == 0 || q.limit as usize > PAGE_LIMIT_MAX || q.offset > 1_000_000_000 {
        return Err(ApiError::invalid(format!(
            "limit: must be 1..={PAGE_LIMIT_MAX}, offset 0..=1e9"
        )));
    }
    let metric = q.sort.as_deref().filter(|m| *m != "number");
    if let Some(m) = metric {
        if !METRICS.contains(&m) {
            return Err(ApiError::invalid(format!(
                "sort: unknown metric '{}' (number or one of: {})",
                m.chars().take(40).collect::<String>(),
                METRICS.join(", ")
            )));
        }
    }
    state.store.study(id).await?;
    // Full pages of finished trials in trial-number order are kept as sent
    // (server::pages): a finished trial never changes.
    let key = (metric.is_none() && q.order == Order::Asc).then_some(PageKey {
        study: id,
        offset: q.offset,
        limit: q.limit,
    });
    let kept = key.and_then(|k| state.pages.get(&k));
    let (total, trials_json) = match kept {
        Some(json) => (state.store.trials_count(id).await?, json),
        None => {
            let (total, rows) = state
                .store
                .trials_page(
                    id,
                    q.offset as usize,
                    q.limit as usize,
                    metric,
                    q.order == Order::Desc,
                )
                .await?;
            let json: Arc<str> = serde_json::to_string(&trial_views(&rows))
                .map_err(|e| ApiError::internal("a page of trials", e))?
                .into();
            let finished =
                rows.len() == q.limit as usize && rows.iter().all(|r| r.state.is_finished());
            if let (Some(k), true) = (key, finished) {
                state.pages.put(k, json.clone());
            }
            (total, json)
        }
    };
    Ok((
        [(header::CONTENT_TYPE, "application/json")],
        page_body(total, q.offset, q.limit, &trials_json),
    )
        .into_response())
}

#[utoipa::path(get, path = "/v1/studies/{id}/trials.csv",
    params(("id" = i64, Path, description = "study id", minimum = 1)),
    responses((status = 200, description = "every trial as CSV: number, state, parameters, metrics, wall_ms, error", body = String, content_type = "text/csv"), responses::ById))]
pub(super) async fn trials_csv(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Response> {
    let id = study_id(&raw)?;
    state.store.study(id).await?;
    // Streamed in keyset pages: memory stays that of one page whatever the
    // study's size. The columns come first: the first trial's parameters
    // and every metric name any trial has (read by the database).
    let params = state
        .store
        .trials_after(id, None, 1)
        .await?
        .first()
        .map(|t| t.params.keys().cloned().collect())
        .unwrap_or_default();
    let metrics = state.store.metric_names(id).await?;
    let layout = Arc::new(study::CsvLayout { params, metrics });
    let header = layout.header();
    let store = state.store.clone();
    // (the last number sent, whether the header is out, whether done)
    let pages = futures_util::stream::unfold(
        (None::<i64>, false, false),
        move |(after, started, done)| {
            let (store, layout) = (store.clone(), layout.clone());
            let header = header.clone();
            async move {
                if done {
                    return None;
                }
                if !started {
                    return Some((Ok::<_, std::io::Error>(header), (after, true, false)));
                }
                match store.trials_after(id, after, CSV_PAGE_ROWS).await {
                    Ok(rows) if rows.is_empty() => None,
                    Ok(rows) => {
                        let mut chunk = String::with_capacity(rows.len() * 256);
                        for r in &rows {
                            layout.row(&TrialView::from(r), &mut chunk);
                        }
                        let last = rows.last().map(|r| r.number);
                        Some((Ok(chunk), (last, true, rows.len() < CSV_PAGE_ROWS)))
                    }
                    // A failure mid-stream ends the body early (the client
                    // sees a truncated transfer, not a complete file).
                    Err(e) => Some((
                        Err(std::io::Error::other(e.to_string())),
                        (after, true, true),
                    )),
                }
            }
        },
    );
    Ok((
        [(header::CONTENT_TYPE, "text/csv; charset=utf-8")],
        axum::body::Body::from_stream(pages),
    )
        .into_response())
}

/// Trials per page of a streamed CSV export.
const CSV_PAGE_ROWS: usize = 1000;

/// One trial with its plot data.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TrialDetail {
    #[serde(flatten)]
    pub trial: TrialView,
    /// The trial's TE trace and spectrum, labelled peaks and orders;
    /// `null` unless the trial is done. A trial that did not lead when it
    /// completed is recomputed on its first read (bit for bit what it
    /// would have stored) and kept from then on.
    pub artifacts: Option<crate::study::Artifacts>,
    /// `stored` or `recomputed` (`null` without artifacts).
    pub artifacts_source: Option<crate::server::artifacts::ArtifactsSource>,
    /// Each order's amplitude (to f32 precision) for the three signals, as
    /// stored with every done trial whether or not it keeps its plot data;
    /// `null` unless the trial is done, and for trials stored before they
    /// were kept.
    pub order_amplitudes: Option<crate::study::order_amplitudes::OrderAmplitudes>,
}

#[utoipa::path(get, path = "/v1/studies/{id}/trials/{number}",
    params(("id" = i64, Path, description = "study id", minimum = 1),
           ("number" = i64, Path, description = "trial number", minimum = 0)),
    responses((status = 200, description = "the trial with its plot data", body = TrialDetail), responses::ById))]
pub(super) async fn trial(
    State(state): State<AppState>,
    Path((raw, raw_number)): Path<(String, String)>,
) -> ApiResult<Json<TrialDetail>> {
    let id = study_id(&raw)?;
    let missing = || {
        ApiError::not_found(format!(
            "study {id} has no trial '{}'",
            raw_number.chars().take(40).collect::<String>()
        ))
    };
    let number = raw_number
        .parse::<i64>()
        .ok()
        .filter(|n| *n >= 0)
        .ok_or_else(missing)?;
    state.store.study(id).await?;
    let row = state
        .store
        .trials_numbered(id, &[number])
        .await?
        .into_iter()
        .next()
        .ok_or_else(missing)?;
    let found = crate::server::artifacts::trial_artifacts(&state, id, number).await?;
    let (artifacts, artifacts_source) = match found {
        Some((a, s)) => (Some(a), Some(s)),
        None => (None, None),
    };
    let order_amplitudes = state.store.order_amplitudes(id, number).await?;
    Ok(Json(TrialDetail {
        trial: TrialView::from(&row),
        artifacts,
        artifacts_source,
        order_amplitudes,
    }))
}

/// The non-dominated trials for the study's objectives.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ParetoFront {
    pub objectives: Vec<Objective>,
    pub trials: Vec<TrialView>,
}

#[utoipa::path(get, path = "/v1/studies/{id}/pareto",
    params(("id" = i64, Path, description = "study id", minimum = 1)),
    responses((status = 200, description = "the non-dominated trials", body = ParetoFront), responses::ById))]
pub(super) async fn pareto(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<ParetoFront>> {
    let id = study_id(&raw)?;
    let row = state.store.study(id).await?;
    let spec = row.spec()?;
    // A ranked study reads its front alone; an older one ranks its trials.
    let front = crate::worker::runner::summarise(&state.store, id)
        .await?
        .pareto;
    let trials = state.store.trials_numbered(id, &front).await?;
    Ok(Json(ParetoFront {
        objectives: spec.objectives,
        trials: trials.iter().map(TrialView::from).collect(),
    }))
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Cancelled {
    pub id: i64,
    pub state: StudyState,
}

#[utoipa::path(post, path = "/v1/studies/{id}/cancel",
    params(("id" = i64, Path, description = "study id", minimum = 1)),
    responses((status = 200, description = "cancelled", body = Cancelled), responses::Change))]
pub(super) async fn cancel(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<Cancelled>> {
    let id = study_id(&raw)?;
    if state.store.cancel(id).await? {
        Ok(Json(Cancelled {
            id,
            state: StudyState::Cancelled,
        }))
    } else {
        let st = state.store.state(id).await?;
        Err(ApiError::new(
            StatusCode::CONFLICT,
            "conflict",
            format!("study {id} is already {st}"),
        ))
    }
}

#[utoipa::path(get, path = "/v1/studies/{id}/sweep",
    params(("id" = i64, Path, description = "study id", minimum = 1)),
    responses((status = 200, description = "a speed sweep: per feed the TE RMS and orders, and the crossings of orders with the drive's resonances", body = SweepReport), responses::Page))]
pub(super) async fn sweep(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<SweepReport>> {
    let id = study_id(&raw)?;
    let row = state.store.study(id).await?;
    let spec = row.spec()?;
    crate::study::sweep::is_sweep(&spec)
        .map_err(|e| ApiError::invalid(format!("id: study {id}: {e}")))?;
    let trials = state.store.trials(id).await?;
    let orders = state.store.trial_orders(id).await?;
    SweepReport::of(&row, &spec, &trials, &orders)
        .map(Json)
        .map_err(ApiError::invalid)
}
