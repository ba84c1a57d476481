//! The synchronous requests: one simulation, one PI tuning, one grade
//! comparison (stored, and read back by id). A comparison of
//! manufacturing options is the exception: it is stored and run in the
//! background ([`crate::server::comparisons`]) and answered 202.
//!
//! Each runs under a time budget counted from its arrival ([`run_budgeted`]):
//! it waits for a compute slot (one per core of the service's pool; a grade
//! comparison takes them all), runs on a blocking thread, and its work stops
//! where the budget runs out, or when the client goes away. So no request,
//! valid or hostile, holds a core beyond its budget, and a burst of them
//! queues instead of oversubscribing the cores.

use super::ApiJson;
use crate::drive::{score_coupled, simulate_coupled_within, FeedDrive};
use crate::gear::{accuracy, GearDesign, GearSpec, Preset};
use crate::report::frf::{frf_report, FrfReport};
use crate::report::simulate::{coupled_report, Series, SimulationReport};
use crate::report::tune::{tune_report, TuneReport};
use crate::server::error::{path_id, responses, ApiError, ApiResult};
use crate::server::slots::run_budgeted;
use crate::server::{AppState, MAX_GRADES, MAX_SYNC_SIMULATED_S};
use crate::study::grades::{compare, GradeComparison, GradeComparisonSpec};
use crate::study::{ScenarioSpec, TuneSpec};
use crate::tuning::{tune_within, PlantModel};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};

/// Points of the optional time series.
pub const SERIES_POINTS: usize = 2000;

/// `POST /v1/simulations` body: a design and a [`ScenarioSpec`] (its fields
/// at the top level).
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationRequest {
    /// A built-in design, unless `gear` is given (default `paper`).
    #[serde(default)]
    pub preset: Option<Preset>,
    #[serde(default)]
    pub gear: Option<GearSpec>,
    /// ISO 1328 accuracy grade of the pinion, 1..=12.
    #[serde(default = "six")]
    pub grade: u32,
    /// Carriage feed, 0.1..=1000 mm/s.
    #[serde(default = "fifty")]
    pub feed_mm_s: f64,
    /// Simulated time, 1.5..=30 s here (longer runs: submit a study);
    /// 10 s when neither this nor `revolutions` is given.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Instead of `duration_s`: the 1 s start-up and this many whole pinion
    /// revolutions, 1..=1000 (within the 30 s).
    #[serde(default)]
    pub revolutions: Option<u32>,
    /// Coulomb friction on the carriage, 0..=1e5 N.
    #[serde(default = "friction")]
    pub friction_n: f64,
    #[serde(default = "yes")]
    pub mesh_error: bool,
    /// Inverter dead-time voltage, 0..=50 V (absent or 0: off).
    #[serde(default)]
    pub dead_time_v: Option<f64>,
    /// The controller model, `continuous` (the paper's, the default here)
    /// or `sampled` (the drive's digital loops).
    #[serde(default)]
    pub control: Option<crate::drive::servo::Control>,
    /// Under sampled control, how the plant is stepped: `forcing` (the
    /// default, one forcing evaluation a step) or `dense` (the previous
    /// ETD2RK step, two evaluations and three dense products a step).
    #[serde(default)]
    pub plant_step: Option<crate::drive::PlantStep>,
    /// Include down-sampled time series (at most 2000 points).
    #[serde(default)]
    pub include_series: bool,
}

fn six() -> u32 {
    6
}
fn fifty() -> f64 {
    50.0
}
/// A single run's duration when the request gives none, s.
const DEFAULT_SIMULATION_S: f64 = 10.0;
fn friction() -> f64 {
    313.6
}
fn yes() -> bool {
    true
}

impl SimulationRequest {
    /// The scenario, checked as every edge checks one, and within the
    /// synchronous limit.
    fn scenario(&self) -> ApiResult<ScenarioSpec> {
        let spec = ScenarioSpec {
            feed_mm_s: crate::study::param::Param::Fixed(self.feed_mm_s),
            duration_s: match (self.duration_s, self.revolutions) {
                (None, None) => Some(DEFAULT_SIMULATION_S),
                (d, _) => d,
            },
            revolutions: self.revolutions,
            friction_n: self.friction_n,
            mesh_error: self.mesh_error,
            dead_time_v: self.dead_time_v,
            // The paper's scenario keeps the paper's continuous model
            // unless the request asks for the sampled one.
            control: Some(
                self.control
                    .unwrap_or(crate::drive::servo::Control::Continuous),
            ),
            position_loop: false,
            plant_step: self.plant_step,
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// A synchronous run is at most [`MAX_SYNC_SIMULATED_S`] simulated seconds.
fn sync_limit(prefix: &str, duration_s: f64) -> ApiResult<()> {
    if duration_s > MAX_SYNC_SIMULATED_S {
        return Err(ApiError::invalid(format!(
            "{prefix}duration_s: the run takes {} s, which exceeds {MAX_SYNC_SIMULATED_S} s here (a synchronous request); submit a study for longer runs",
            crate::range::num(duration_s)
        )));
    }
    Ok(())
}

/// The design of a request: its `gear`, else its preset (default `paper`).
fn gear_of(preset: Option<Preset>, gear: Option<&GearSpec>) -> ApiResult<(String, GearDesign)> {
    match (gear, preset) {
        (Some(spec), _) => Ok(("gear".into(), GearDesign::new(spec)?)),
        (None, preset) => {
            let preset = preset.unwrap_or(Preset::Paper);
            Ok((format!("preset {preset}"), GearDesign::preset(preset)))
        }
    }
}

#[utoipa::path(post, path = "/v1/simulations", request_body = SimulationRequest,
    responses((status = 200, description = "metrics, labelled peaks, optional series", body = SimulationReport), responses::Compute))]
pub(super) async fn simulation(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<SimulationRequest>,
) -> ApiResult<Json<SimulationReport>> {
    let (source, gear) = gear_of(req.preset, req.gear.as_ref())?;
    accuracy::GRADE
        .check(req.grade as f64)
        .map_err(|e| ApiError::invalid(format!("grade: {e}")))?;
    let spec = req.scenario()?;
    sync_limit(
        "",
        spec.duration_for(gear.geometry().pitch_circumference_m, req.feed_mm_s),
    )?;
    let report = run_budgeted(
        &state,
        state.budgets.simulation,
        1,
        "simulation",
        move |budget| {
            let started = std::time::Instant::now();
            let mut drive = FeedDrive::with_gear(gear);
            drive.grade = req.grade;
            let model = drive.model()?;
            let scenario = spec.to_coupled(&drive, req.feed_mm_s)?;
            let run = simulate_coupled_within(&model, &scenario, budget)?;
            let scores = score_coupled(&model, &scenario, &run);
            let report = coupled_report(
                &source,
                &model,
                &scenario,
                &run,
                &scores,
                started.elapsed().as_secs_f64() * 1e3,
            );
            Ok(SimulationReport {
                report,
                series: req
                    .include_series
                    .then(|| Series::of(&run.record, SERIES_POINTS)),
            })
        },
    )
    .await?;
    Ok(Json(report))
}

/// A stored grade comparison as the API answers it.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct GradeComparisonRecord {
    pub id: i64,
    pub name: String,
    /// Where it can be read again.
    pub location: String,
    /// `running`, `complete` or `failed` (an options comparison runs in
    /// the background; a grade list is complete when answered).
    pub status: String,
    /// Options comparisons: samples stored so far, and the most it takes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples_done: Option<i64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples_max: Option<u64>,
    /// Why a failed comparison failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The result, once complete (its fields at the top level).
    #[serde(flatten)]
    pub result: Option<GradeComparison>,
    /// The request, as submitted.
    pub spec: GradeComparisonSpec,
}

impl GradeComparisonRecord {
    fn of(stored: crate::store::StoredComparison) -> Self {
        let options = stored.spec.is_options();
        Self {
            id: stored.id,
            name: stored.name,
            location: format!("/v1/grade-comparisons/{}", stored.id),
            status: stored.status,
            samples_done: options.then_some(stored.samples_done),
            samples_max: options.then(|| crate::study::manufacturing::samples_cap(&stored.spec)),
            error: stored.error,
            result: stored.result,
            spec: stored.spec,
        }
    }
}

#[utoipa::path(post, path = "/v1/grade-comparisons", request_body = GradeComparisonSpec,
    responses((status = 201, description = "a grade list: per-grade table and recommended_grade, stored",
        body = GradeComparisonRecord,
        headers(("Location" = String, description = "/v1/grade-comparisons/{id}"))),
        (status = 202, description = "manufacturing options: stored and run in the background; read the Location for progress and, once complete, options, recommended_option and recommendation",
        body = GradeComparisonRecord,
        headers(("Location" = String, description = "/v1/grade-comparisons/{id}"))), responses::Compute))]
pub(super) async fn grade_comparison(
    State(state): State<AppState>,
    ApiJson(spec): ApiJson<GradeComparisonSpec>,
) -> ApiResult<Response> {
    let spec = spec.with_stored_defaults();
    if spec.is_options() {
        crate::study::manufacturing::check(&spec)?;
        let id = state.store.create_options_comparison(&spec).await?;
        crate::server::comparisons::spawn(state.clone(), id);
        let record = GradeComparisonRecord::of(state.store.grade_comparison(id).await?);
        return Ok((
            StatusCode::ACCEPTED,
            [(header::LOCATION, record.location.clone())],
            Json(record),
        )
            .into_response());
    }
    if spec.grades.len() > MAX_GRADES {
        return Err(ApiError::invalid(format!("grades: at most {MAX_GRADES}")));
    }
    let study = spec.as_study()?;
    sync_limit(
        "scenario.",
        study
            .scenario
            .longest_duration_s(study.gear.circumference_max_m()),
    )?;
    let pool = state.pool.clone();
    let slots = state.threads as u32;
    let (spec, result) = run_budgeted(
        &state,
        state.budgets.grade_comparison,
        slots,
        "grade comparison",
        move |budget| {
            let result = compare(&pool, &spec, budget)?;
            Ok((spec, result))
        },
    )
    .await?;
    let id = state.store.save_grade_comparison(&spec, &result).await?;
    let record = GradeComparisonRecord::of(state.store.grade_comparison(id).await?);
    let location = record.location.clone();
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(record),
    )
        .into_response())
}

#[utoipa::path(get, path = "/v1/grade-comparisons/{id}",
    params(("id" = i64, Path, description = "grade comparison id", minimum = 1)),
    responses((status = 200, description = "the stored per-grade table and recommendation", body = GradeComparisonRecord), responses::ById))]
pub(super) async fn get_grade_comparison(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<GradeComparisonRecord>> {
    let id = path_id(&raw, "grade comparison")?;
    Ok(Json(GradeComparisonRecord::of(
        state.store.grade_comparison(id).await?,
    )))
}

/// Every stored sample of an options comparison.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ComparisonSamples {
    pub comparison_id: i64,
    /// By option (its index in the request's `options`), then sample.
    pub samples: Vec<crate::study::manufacturing::SampleRow>,
}

#[utoipa::path(get, path = "/v1/grade-comparisons/{id}/samples",
    params(("id" = i64, Path, description = "grade comparison id", minimum = 1)),
    responses((status = 200, description = "every sample stored so far: its deviations, metric, TE RMS and peak-to-peak (a grade list has none)", body = ComparisonSamples), responses::ById))]
pub(super) async fn grade_comparison_samples(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> ApiResult<Json<ComparisonSamples>> {
    let id = path_id(&raw, "grade comparison")?;
    state.store.grade_comparison(id).await?;
    Ok(Json(ComparisonSamples {
        comparison_id: id,
        samples: state.store.comparison_samples(id).await?,
    }))
}

/// `POST /v1/frequency-responses` body: a drive and the operating point of
/// its linearisation.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FrfRequest {
    /// A built-in design, unless `gear` is given (default `paper`).
    #[serde(default)]
    pub preset: Option<Preset>,
    #[serde(default)]
    pub gear: Option<GearSpec>,
    /// The steady feed of the operating point, 0.1..=1000 mm/s.
    #[serde(default = "fifty")]
    pub feed_mm_s: f64,
    /// Coulomb friction on the carriage, 0..=1e5 N (it sets the steady q current).
    #[serde(default = "friction")]
    pub friction_n: f64,
    /// `sampled` (the default) or `continuous`.
    #[serde(default = "sampled")]
    pub control: crate::drive::servo::Control,
    /// `semi_closed` (the default) or `full_closed`.
    #[serde(default)]
    pub feedback: crate::drive::servo::Feedback,
    /// Position-loop gain, 0..=1000 1/s (default 20).
    #[serde(default)]
    pub kv_per_s: Option<f64>,
    /// Tune k_v first for this bound on the position loop's M_s, (1, 10].
    #[serde(default)]
    pub position_ms: Option<f64>,
    /// Points a decade from 1 Hz to 2 kHz, 1..=200.
    #[serde(default = "twenty")]
    pub per_decade: u32,
}

/// The request with every field at its default (the paper drive at
/// 50 mm/s, sampled control, semi-closed).
impl Default for FrfRequest {
    fn default() -> Self {
        Self {
            preset: None,
            gear: None,
            feed_mm_s: fifty(),
            friction_n: friction(),
            control: sampled(),
            feedback: Default::default(),
            kv_per_s: None,
            position_ms: None,
            per_decade: twenty(),
        }
    }
}

fn sampled() -> crate::drive::servo::Control {
    crate::drive::servo::Control::Sampled
}
fn twenty() -> u32 {
    20
}
/// Points a decade of `POST /v1/frequency-responses`.
pub const PER_DECADE: crate::range::Range = crate::range::Range::closed(1.0, 200.0, "");

#[utoipa::path(post, path = "/v1/frequency-responses", request_body = FrfRequest,
    responses((status = 200, description = "the linearised drive's responses (command to position, speed, compliance) from 1 Hz to 2 kHz and each loop's margins", body = FrfReport), responses::Compute))]
pub(super) async fn frequency_responses(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<FrfRequest>,
) -> ApiResult<Json<FrfReport>> {
    Ok(Json(frequency_responses_of(&state, req).await?))
}

/// The responses `req` asks for, checked and computed under the tuning
/// budget as `POST /v1/frequency-responses` answers them (the dashboard's
/// Bode page calls it too).
pub(crate) async fn frequency_responses_of(
    state: &AppState,
    req: FrfRequest,
) -> ApiResult<FrfReport> {
    let (source, gear) = gear_of(req.preset, req.gear.as_ref())?;
    let check = |field: &str, range: crate::range::Range, v: f64| {
        range
            .check(v)
            .map(|_| ())
            .map_err(|e| ApiError::invalid(format!("{field}: {e}")))
    };
    check(
        "feed_mm_s",
        crate::study::scenario::FEED_MM_S,
        req.feed_mm_s,
    )?;
    check(
        "friction_n",
        crate::study::scenario::FRICTION_N,
        req.friction_n,
    )?;
    check("per_decade", PER_DECADE, req.per_decade as f64)?;
    if let Some(kv) = req.kv_per_s {
        check("kv_per_s", crate::drive::servo::limits::KV_PER_S, kv)?;
    }
    if let Some(ms) = req.position_ms {
        check("position_ms", crate::tuning::limits::MS, ms)?;
    }
    let mut drive = FeedDrive::with_gear(gear);
    if let Some(kv) = req.kv_per_s {
        drive.position.kv_per_s = kv;
    }
    let model = drive
        .model()
        .map_err(|e| ApiError::invalid(format!("gear: {e}")))?;
    run_budgeted(
        state,
        state.budgets.tuning,
        1,
        "frequency responses",
        move |_| {
            Ok(frf_report(
                &source,
                &model,
                req.feed_mm_s,
                req.friction_n,
                req.control,
                req.feedback,
                req.position_ms,
                req.per_decade as usize,
            )?)
        },
    )
    .await
}

/// `POST /v1/tuning/pi` body: a [`TuneSpec`] (with M_s defaulting to 1.4)
/// and the drive's gear.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TuneRequest {
    /// The plant the tuner sees: `rigid` or `two-mass`.
    #[serde(default)]
    pub plant: PlantModel,
    /// Maximum sensitivity M_s, (1, 10].
    #[serde(default = "ms14")]
    pub ms: f64,
    /// Loop delay, 0 or 1..=100000 us.
    #[serde(default)]
    pub delay_us: f64,
    /// Set-point weight b, 0..=1, for the step prediction.
    #[serde(default = "one")]
    pub setpoint_weight: f64,
    /// Design the current PIs by cancellation at this bandwidth first,
    /// 10..=1e6 rad/s.
    #[serde(default)]
    pub current_bandwidth_rad_s: Option<f64>,
    #[serde(default)]
    pub preset: Option<Preset>,
    #[serde(default)]
    pub gear: Option<GearSpec>,
}

fn ms14() -> f64 {
    1.4
}
fn one() -> f64 {
    1.0
}

impl TuneRequest {
    fn spec(&self) -> TuneSpec {
        TuneSpec {
            ms: self.ms,
            delay_us: self.delay_us,
            plant: self.plant,
            setpoint_weight: self.setpoint_weight,
            current_bandwidth_rad_s: self.current_bandwidth_rad_s,
            position_ms: None,
        }
    }
}

#[utoipa::path(post, path = "/v1/tuning/pi", request_body = TuneRequest,
    responses((status = 200, description = "tuned gains with margins and why the tuner stopped", body = TuneReport), responses::Compute))]
pub(super) async fn tune_pi(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<TuneRequest>,
) -> ApiResult<Json<TuneReport>> {
    let (source, gear) = gear_of(req.preset, req.gear.as_ref())?;
    let target = req.spec().target()?;
    let report = run_budgeted(&state, state.budgets.tuning, 1, "tuning", move |budget| {
        let started = std::time::Instant::now();
        let tuned = tune_within(&FeedDrive::with_gear(gear), &target, budget)?;
        Ok(tune_report(
            &source,
            &target,
            &tuned,
            started.elapsed().as_secs_f64() * 1e3,
        ))
    })
    .await?;
    Ok(Json(report))
}
