//! Errors as clients see them: `{"error": code, "detail": text}` with a
//! status. Each domain error converts once, here; internals are logged and
//! never echoed.
//!
//! | status | codes |
//! |---|---|
//! | 400 | `bad_json`, `bad_request` |
//! | 401 | `unauthorized` |
//! | 404 | `not_found` |
//! | 405 | `method_not_allowed` |
//! | 409 | `conflict` |
//! | 413 | `too_large` |
//! | 415 | `unsupported_media_type` |
//! | 422 | `invalid` (names the field), `infeasible`, `diverged`, `budget_exceeded` |
//! | 500 | `internal`, `not_reproduced` (a trial's recomputation does not give its stored result: says where) |
//! | 503 | `busy` (no compute slot freed within the request's budget) |

use crate::drive::SimError;
use crate::gear::{AccuracyError, DesignError};
use crate::store::StoreError;
use crate::study::SpecError;
use crate::tuning::TuneError;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

/// The error body every 4xx and 5xx carries.
#[derive(Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// A stable code: invalid, infeasible, diverged, budget_exceeded,
    /// bad_json, too_large, unsupported_media_type, not_found, conflict,
    /// unauthorized, method_not_allowed, busy, internal, not_reproduced.
    pub error: String,
    /// What is wrong, for people (for `invalid`: the field, a colon, why).
    pub detail: String,
}

/// An error as clients see it: `{"error": code, "detail": text}`.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub detail: String,
}

pub type ApiResult<T> = Result<T, ApiError>;

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, detail: impl Into<String>) -> Self {
        Self {
            status,
            code,
            detail: detail.into(),
        }
    }
    pub fn not_found(what: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", what)
    }
    /// A 422 naming the field: `detail` is "field: why".
    pub fn invalid(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid", detail)
    }
    pub fn budget_exceeded(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "budget_exceeded", detail)
    }
    pub fn busy(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::SERVICE_UNAVAILABLE, "busy", detail)
    }
    /// A trial recomputed on this build or machine does not give the
    /// result it stored: what differs, for people (and the log).
    pub fn not_reproduced(detail: impl Into<String>) -> Self {
        let detail = detail.into();
        tracing::error!("trial recomputation: {detail}");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "not_reproduced", detail)
    }
    /// The one path for what went wrong inside: logged with its cause,
    /// answered without it.
    pub fn internal(context: &str, cause: impl std::fmt::Display) -> Self {
        tracing::error!("{context}: {cause}");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "internal error; see the server log",
        )
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let retry = self.status == StatusCode::SERVICE_UNAVAILABLE;
        let mut response = (
            self.status,
            Json(ErrorBody {
                error: self.code.to_string(),
                detail: self.detail,
            }),
        )
            .into_response();
        if retry {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
        }
        response
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            not_found @ StoreError::NotFound { .. } => ApiError::not_found(not_found.to_string()),
            other => ApiError::internal("store", other),
        }
    }
}

impl From<SpecError> for ApiError {
    fn from(e: SpecError) -> Self {
        ApiError::invalid(e.to_string())
    }
}

impl From<DesignError> for ApiError {
    fn from(e: DesignError) -> Self {
        ApiError::invalid(format!("gear.{e}"))
    }
}

impl From<AccuracyError> for ApiError {
    fn from(e: AccuracyError) -> Self {
        ApiError::invalid(e.to_string())
    }
}

impl From<TuneError> for ApiError {
    fn from(e: TuneError) -> Self {
        let detail = e.to_string();
        match e {
            TuneError::Invalid { .. } => ApiError::invalid(detail),
            TuneError::OutOfBudget(_) => ApiError::budget_exceeded(detail),
            TuneError::Infeasible { .. } | TuneError::Solver(_) | TuneError::Unstable(_) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "infeasible", detail)
            }
        }
    }
}

impl From<SimError> for ApiError {
    fn from(e: SimError) -> Self {
        let detail = e.to_string();
        match e {
            SimError::Invalid(_) => ApiError::invalid(detail),
            SimError::OutOfBudget(_) => ApiError::budget_exceeded(detail),
            SimError::Diverged { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "diverged", detail)
            }
        }
    }
}

impl From<crate::study::grades::CompareError> for ApiError {
    fn from(e: crate::study::grades::CompareError) -> Self {
        use crate::study::grades::CompareError;
        match e {
            CompareError::Spec(e) => e.into(),
            CompareError::OutOfBudget(_) => {
                ApiError::budget_exceeded(format!("{e}; submit a study over the grades instead"))
            }
            CompareError::Run(_) => ApiError::invalid(e.to_string()),
        }
    }
}

/// A record id from the path. Anything but a positive integer is a 404
/// (never a parse error, and at most 40 characters of it are echoed).
pub fn path_id(raw: &str, what: &str) -> Result<i64, ApiError> {
    raw.parse::<i64>().ok().filter(|v| *v > 0).ok_or_else(|| {
        ApiError::not_found(format!(
            "no {what} '{}'",
            raw.chars().take(40).collect::<String>()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_ids_are_positive_integers_and_echo_at_most_40_characters() {
        assert_eq!(path_id("7", "study").unwrap(), 7);
        for bad in ["0", "-1", "x", "1.5", "", "99999999999999999999"] {
            let e = path_id(bad, "study").unwrap_err();
            assert_eq!((e.status, e.code), (StatusCode::NOT_FOUND, "not_found"));
        }
        let long = "a".repeat(500);
        let e = path_id(&long, "study").unwrap_err();
        assert_eq!(e.detail, format!("no study '{}'", "a".repeat(40)));
    }

    #[test]
    fn domain_errors_map_to_their_status_and_code() {
        let spec: ApiError =
            SpecError::new("scenario.feed_mm_s", "0 mm/s is below 0.1 mm/s").into();
        assert_eq!((spec.status.as_u16(), spec.code), (422, "invalid"));
        assert!(spec.detail.starts_with("scenario.feed_mm_s: "));
        let tune: ApiError = TuneError::Infeasible {
            ms: 1.1,
            detail: "x".into(),
        }
        .into();
        assert_eq!((tune.status.as_u16(), tune.code), (422, "infeasible"));
        let late: ApiError =
            SimError::OutOfBudget(crate::budget::OutOfBudget { limit: None }).into();
        assert_eq!(late.code, "budget_exceeded");
        let internal: ApiError = StoreError::Url("x".into()).into();
        assert_eq!((internal.status.as_u16(), internal.code), (500, "internal"));
        assert!(!internal.detail.contains('x'));
        let missing: ApiError = StoreError::NotFound {
            what: "study",
            id: 3,
        }
        .into();
        assert_eq!(
            (missing.status.as_u16(), missing.detail.as_str()),
            (404, "study 3 not found")
        );
    }
}

/// The error responses of each kind of operation, for the OpenAPI document
/// (every status an operation can return is listed for it).
pub mod responses {
    use super::ErrorBody;

    /// A request with a JSON body that is stored (a study).
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum Submit {
        /// Malformed JSON.
        #[response(status = 400)]
        BadJson(ErrorBody),
        /// A token is configured and the request lacks it.
        #[response(status = 401)]
        Unauthorized(ErrorBody),
        /// The body exceeds the limit.
        #[response(status = 413)]
        TooLarge(ErrorBody),
        /// The body is not `application/json`.
        #[response(status = 415)]
        UnsupportedMediaType(ErrorBody),
        /// A field is missing, unknown or out of its range (`detail` names it).
        #[response(status = 422)]
        Invalid(ErrorBody),
        #[response(status = 500)]
        Internal(ErrorBody),
    }

    /// A synchronous computation (simulation, tuning, grade comparison).
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum Compute {
        /// Malformed JSON.
        #[response(status = 400)]
        BadJson(ErrorBody),
        /// A token is configured and the request lacks it.
        #[response(status = 401)]
        Unauthorized(ErrorBody),
        /// The body exceeds the limit.
        #[response(status = 413)]
        TooLarge(ErrorBody),
        /// The body is not `application/json`.
        #[response(status = 415)]
        UnsupportedMediaType(ErrorBody),
        /// `invalid` (a field out of range, named), `infeasible`, `diverged`
        /// or `budget_exceeded` (the work stopped at its time budget).
        #[response(status = 422)]
        Unprocessable(ErrorBody),
        #[response(status = 500)]
        Internal(ErrorBody),
        /// Every compute slot stayed busy for the request's whole budget.
        #[response(status = 503)]
        Busy(ErrorBody),
    }

    /// A record read by id.
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum ById {
        /// No such record (or an id that is not a positive integer).
        #[response(status = 404)]
        NotFound(ErrorBody),
        #[response(status = 500)]
        Internal(ErrorBody),
    }

    /// A page of records read by id with query parameters.
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum Page {
        /// No such study.
        #[response(status = 404)]
        NotFound(ErrorBody),
        /// A query parameter out of its range or unknown.
        #[response(status = 422)]
        Invalid(ErrorBody),
        #[response(status = 500)]
        Internal(ErrorBody),
    }

    /// A list read from the database.
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum List {
        #[response(status = 500)]
        Internal(ErrorBody),
    }

    /// A state change of a record by id.
    #[derive(utoipa::IntoResponses)]
    #[allow(dead_code)]
    pub enum Change {
        /// A token is configured and the request lacks it.
        #[response(status = 401)]
        Unauthorized(ErrorBody),
        #[response(status = 404)]
        NotFound(ErrorBody),
        /// The record is already in a final state.
        #[response(status = 409)]
        Conflict(ErrorBody),
        #[response(status = 500)]
        Internal(ErrorBody),
    }
}
