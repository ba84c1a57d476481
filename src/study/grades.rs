//! Grade comparison: one geometry, a list of ISO 1328 grades with their
//! cost per part, a tolerance on a metric -> per-grade metrics and spectral
//! peaks, and the cheapest grade that meets the tolerance. Or, with
//! `options` instead of `grades`, manufacturing options compared by yield
//! and cost per good axis ([`super::manufacturing`]).

use super::manufacturing::types::{
    validate_options, ManufacturingOption, OptionsResult, SampleMethod,
};
use super::run::{evaluate_within, Artifacts, Metrics, Outcome};
use super::sampler::Params;
use super::space::{
    Constraint, ControllerSpace, Direction, GearSpace, Objective, Param, SamplerSpec, ScenarioSpec,
    SpecError, StudySpec,
};
use crate::budget::{Budget, OutOfBudget};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GradeComparisonSpec {
    pub name: String,
    #[serde(default)]
    pub scenario: ScenarioSpec,
    /// Fixed values only (the grade is the variable).
    #[serde(default)]
    pub gear: GearSpace,
    #[serde(default)]
    pub controller: ControllerSpace,
    /// The grades to compare (or `options`).
    #[serde(default)]
    pub grades: Vec<u32>,
    #[serde(default)]
    pub grade_costs: BTreeMap<String, f64>,
    pub tolerance: Constraint,
    /// Manufacturing options to compare by Monte Carlo (instead of `grades`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub options: Vec<ManufacturingOption>,
    /// The yield an option must reach (options only; default 0.99).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_yield: Option<f64>,
    /// Samples per option (options only; default 200; with `sequential`, at most).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<u32>,
    /// Seed of the samples' deviations (options only).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub seed: u64,
    /// Stop an option once its yield interval lies on one side of the target.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sequential: bool,
    /// How samples are computed (options only; default `linear`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<SampleMethod>,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// One grade's result. The numbers are `null` when its run failed (then
/// `error` says why).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct GradeRow {
    pub grade: u32,
    pub cost: f64,
    pub te_rms_um: Option<f64>,
    pub te_pp_um: Option<f64>,
    pub fp_um: Option<f64>,
    pub fi_prime_um: Option<f64>,
    pub meets_tolerance: bool,
    /// Every metric of the grade's run, by name.
    #[schema(inline)]
    pub metrics: Metrics,
    /// Labelled lines of the transmission error (shaft, mesh, ...).
    pub te_peaks: Vec<crate::analysis::Peak>,
    pub error: Option<String>,
    #[serde(skip)]
    pub artifacts: Artifacts,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct GradeComparison {
    pub grades: Vec<GradeRow>,
    /// The cheapest grade that meets the tolerance (ties: the coarser grade).
    pub recommended_grade: Option<u32>,
    pub tolerance: Constraint,
    /// An options comparison's result (`options`, `recommended_option`, ...).
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub options: Option<OptionsResult>,
}

impl GradeComparisonSpec {
    /// The defaults of new work written into the spec before it is stored
    /// or run ([`ScenarioSpec::with_stored_defaults`]): a comparison stored
    /// before them keeps what it ran.
    pub fn with_stored_defaults(mut self) -> Self {
        self.scenario = self.scenario.with_stored_defaults();
        self
    }

    /// A spec read back from the store ([`ScenarioSpec::as_stored`]).
    pub fn as_stored(mut self) -> Self {
        self.scenario = self.scenario.as_stored();
        self
    }

    /// Check the request, whichever kind it is.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.is_options() {
            self.as_options_study().map(|_| ())
        } else {
            self.as_study().map(|_| ())
        }
    }

    /// Whether this is a comparison of manufacturing options.
    pub fn is_options(&self) -> bool {
        !self.options.is_empty()
    }

    /// The one-trial study of an options comparison's drive (its geometry
    /// and controller; the first option's pinion grade), validated.
    pub fn as_options_study(&self) -> Result<StudySpec, SpecError> {
        if !self.grades.is_empty() || !self.grade_costs.is_empty() {
            return Err(SpecError::new(
                "grades",
                "give either grades (with grade_costs) or options, not both",
            ));
        }
        validate_options(
            &self.options,
            &self.tolerance,
            self.target_yield,
            self.samples,
        )?;
        let first = self
            .options
            .first()
            .ok_or_else(|| SpecError::new("options", "needs at least one option"))?;
        let gear = self.fixed_gear(Param::Fixed(first.pinion_grade as f64))?;
        self.study(gear, &self.tolerance.metric, Vec::new(), 1)
    }

    /// The comparison as a grid study over `gear` minimising `metric`.
    fn study(
        &self,
        gear: GearSpace,
        metric: &str,
        constraints: Vec<Constraint>,
        trials: usize,
    ) -> Result<StudySpec, SpecError> {
        let spec = StudySpec {
            name: self.name.clone(),
            scenario: self.scenario.clone(),
            gear,
            controller: self.controller.clone(),
            objectives: vec![Objective {
                metric: metric.into(),
                direction: Direction::Min,
            }],
            constraints,
            sampler: SamplerSpec::grid(trials),
            grade_costs: self.grade_costs.clone(),
            plot_data: Default::default(),
        };
        spec.validate()?;
        Ok(spec)
    }

    /// The gear space with its grade set to `grade`, refused unless every
    /// geometric value is fixed.
    fn fixed_gear(&self, grade: Param) -> Result<GearSpace, SpecError> {
        let mut gear = self.gear.clone();
        for (name, p) in [
            ("module_mm", &gear.module_mm),
            ("helix_deg", &gear.helix_deg),
            ("teeth", &gear.teeth),
            ("face_width_mm", &gear.face_width_mm),
        ] {
            if !p.is_fixed() {
                return Err(SpecError::new(
                    format!("gear.{name}"),
                    "a grade comparison takes one geometry: fixed values only",
                ));
            }
        }
        gear.grade = grade;
        Ok(gear)
    }

    /// The equivalent study (a grid over the grades), validated.
    pub fn as_study(&self) -> Result<StudySpec, SpecError> {
        if self.is_options() {
            return Err(SpecError::new(
                "options",
                "an options comparison is no grid over grades (see as_options_study)",
            ));
        }
        if self.grades.is_empty() {
            return Err(SpecError::new(
                "grades",
                "needs at least one grade (or options)",
            ));
        }
        for g in &self.grades {
            if !self.grade_costs.contains_key(&g.to_string()) {
                return Err(SpecError::new(
                    format!("grade_costs.{g}"),
                    format!("grade {g} has no cost"),
                ));
            }
        }
        let gear = self.fixed_gear(Param::Choices {
            choices: self.grades.iter().map(|g| *g as f64).collect(),
        })?;
        self.study(
            gear,
            "cost",
            vec![self.tolerance.clone()],
            self.grades.len(),
        )
    }
}

/// Why a comparison has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// The budget ran out before every grade was evaluated: a partial table
    /// would recommend from the grades that happened to finish.
    #[error("grade comparison {0}")]
    OutOfBudget(#[from] OutOfBudget),
    /// The options' shared drive could not be built or tuned.
    #[error("grade comparison: {0}")]
    Run(String),
}

/// Run a grade-list comparison on `pool`, within `budget` (options:
/// [`super::manufacturing::run`], or the service's background run).
pub fn compare(
    pool: &rayon::ThreadPool,
    spec: &GradeComparisonSpec,
    budget: &Budget,
) -> Result<GradeComparison, CompareError> {
    let study = spec.as_study()?;
    let trials: Vec<(i64, Params)> = super::ask::sample(&study)
        .into_iter()
        .enumerate()
        .map(|(k, p)| (k as i64, p))
        .collect();
    let outcomes = pool.install(|| {
        use rayon::prelude::*;
        trials
            .par_iter()
            .map(|(_, p)| (p["grade"] as u32, evaluate_within(&study, p, budget)))
            .collect::<Vec<_>>()
    });
    // A grade that failed while the budget ran out may have failed because
    // of it; a table of finished grades stands even if the budget ends now.
    if outcomes
        .iter()
        .any(|(_, o)| matches!(o, Outcome::Failed { .. }))
    {
        budget.check()?;
    }
    let tol = &spec.tolerance;
    let mut rows: Vec<GradeRow> = outcomes
        .into_iter()
        .map(|(grade, outcome)| {
            let cost = spec.grade_costs[&grade.to_string()];
            match outcome {
                Outcome::Complete {
                    metrics, artifacts, ..
                } => {
                    let v = metrics.get(&tol.metric).copied().unwrap_or(f64::NAN);
                    let meets = tol.max.is_none_or(|m| v <= m) && tol.min.is_none_or(|m| v >= m);
                    GradeRow {
                        grade,
                        cost,
                        te_rms_um: metrics.get("te_rms_um").copied(),
                        te_pp_um: metrics.get("te_pp_um").copied(),
                        fp_um: metrics.get("fp_um").copied(),
                        fi_prime_um: metrics.get("fi_prime_um").copied(),
                        meets_tolerance: meets,
                        metrics,
                        te_peaks: artifacts.te_peaks.clone(),
                        error: None,
                        artifacts,
                    }
                }
                Outcome::Failed { error, .. } => GradeRow {
                    grade,
                    cost,
                    te_rms_um: None,
                    te_pp_um: None,
                    fp_um: None,
                    fi_prime_um: None,
                    meets_tolerance: false,
                    metrics: Metrics::new(),
                    te_peaks: Vec::new(),
                    error: Some(error),
                    artifacts: Artifacts::default(),
                },
            }
        })
        .collect();
    rows.sort_by_key(|r| r.grade);
    let recommended_grade = rows
        .iter()
        .filter(|r| r.meets_tolerance)
        .min_by(|a, b| a.cost.total_cmp(&b.cost).then(b.grade.cmp(&a.grade)))
        .map(|r| r.grade);
    Ok(GradeComparison {
        grades: rows,
        recommended_grade,
        tolerance: tol.clone(),
        options: None,
    })
}
