//! The JSON API: `/v1` (simulations, studies, grade comparisons, tuning,
//! workers), `/healthz`, `/metrics` and `/openapi.json`. JSON in and out;
//! every error is `{"error": code, "detail": text}` with its status.
//! Handlers by resource: `studies`, `compute` (the synchronous
//! simulations, tuning and grade comparisons), `ops`.

pub mod bounds;
mod compute;
mod ops;
mod studies;

pub(crate) use compute::frequency_responses_of;
pub use compute::{FrfRequest, SimulationRequest, TuneRequest};

use super::error::{ApiError, ErrorBody};
use super::{AppState, BODY_LIMIT_BYTES};
use crate::study::grades::GradeComparisonSpec;
use crate::study::StudySpec;
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Request};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::de::DeserializeOwned;

/// `Json<T>` whose rejections are our JSON errors: 413 past the body limit,
/// 400 for malformed JSON, 422 for the wrong shape, 415 without a JSON type.
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(ApiJson(v)),
            Err(rejection) => Err(match &rejection {
                JsonRejection::JsonDataError(e) => ApiError::invalid(e.body_text()),
                JsonRejection::JsonSyntaxError(e) => {
                    ApiError::new(StatusCode::BAD_REQUEST, "bad_json", e.body_text())
                }
                JsonRejection::MissingJsonContentType(_) => ApiError::new(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "unsupported_media_type",
                    "send Content-Type: application/json",
                ),
                other if other.status() == StatusCode::PAYLOAD_TOO_LARGE => ApiError::new(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    "too_large",
                    format!("request bodies are limited to {BODY_LIMIT_BYTES} bytes"),
                ),
                other => ApiError::new(other.status(), "bad_request", other.body_text()),
            }),
        }
    }
}

/// The OpenAPI document, generated from the handlers and types above.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "feedopt",
        description = "Design and tuning of CNC feed drives with a helical rack and pinion: simulations, studies, grade comparisons, PI tuning. Quantities carry their unit in the field name."
    ),
    paths(
        ops::healthz,
        ops::metrics,
        compute::simulation,
        studies::submit_study,
        studies::list_studies,
        studies::get_study,
        studies::trials,
        studies::trials_csv,
        studies::trial,
        studies::pareto,
        studies::sweep,
        studies::cancel,
        compute::grade_comparison,
        compute::get_grade_comparison,
        compute::grade_comparison_samples,
        compute::tune_pi,
        compute::frequency_responses,
        ops::list_workers
    ),
    components(schemas(
        ErrorBody,
        StudySpec,
        GradeComparisonSpec,
        SimulationRequest,
        TuneRequest,
        studies::Order
    ))
)]
pub struct ApiDoc;

/// The document as pretty JSON (what `GET /openapi.json` serves and `api/openapi.json` holds).
pub fn openapi_json() -> String {
    serde_json::to_string_pretty(&openapi_document()).expect("the OpenAPI document serialises")
        + "\n"
}

/// The generated document with the documented ranges written in.
pub fn openapi_document() -> serde_json::Value {
    use utoipa::OpenApi;
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("the OpenAPI document serialises");
    bounds::apply(&mut doc);
    doc
}

async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/json")], openapi_json()).into_response()
}

/// The JSON routes (the state is given by [`super::app`]).
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/healthz", get(ops::healthz))
        .route("/openapi.json", get(openapi))
        .route("/metrics", get(ops::metrics))
        .route("/v1/simulations", post(compute::simulation))
        .route(
            "/v1/studies",
            post(studies::submit_study).get(studies::list_studies),
        )
        .route("/v1/studies/{id}", get(studies::get_study))
        .route("/v1/studies/{id}/trials", get(studies::trials))
        .route("/v1/studies/{id}/trials.csv", get(studies::trials_csv))
        .route("/v1/studies/{id}/trials/{number}", get(studies::trial))
        .route("/v1/studies/{id}/pareto", get(studies::pareto))
        .route("/v1/studies/{id}/sweep", get(studies::sweep))
        .route("/v1/studies/{id}/cancel", post(studies::cancel))
        .route("/v1/grade-comparisons", post(compute::grade_comparison))
        .route(
            "/v1/grade-comparisons/{id}",
            get(compute::get_grade_comparison),
        )
        .route(
            "/v1/grade-comparisons/{id}/samples",
            get(compute::grade_comparison_samples),
        )
        .route("/v1/workers", get(ops::list_workers))
        .route("/v1/tuning/pi", post(compute::tune_pi))
        .route(
            "/v1/frequency-responses",
            post(compute::frequency_responses),
        )
        .layer(DefaultBodyLimit::max(BODY_LIMIT_BYTES))
}
