//! Speed-PI tuning: maximise the integral gain k_i subject to the
//! sensitivity bound |S| = 1 / |1 + L(j w)| <= M_s (MIGO, Astrom, Panagopoulos
//! and Hagglund 1998), by the convex-concave procedure (Hast, Astrom,
//! Bernhardsson and Boyd 2013), each step a QP solved with clarabel.
//!
//! L(j w) = G(j w) (k_p + k_i / (j w)) is affine in (k_p, k_i). The bound
//! |1 + L| >= 1 / M_s is reverse-convex; at the current gains, with
//! z0 = 1 + L0, |z| >= Re(conj(z0) z) / |z0| (Cauchy-Schwarz), so the linear
//! rows Re(conj(z0) (1 + L(k))) / |z0| >= 1 / M_s imply the true constraint:
//! every iterate stays feasible and k_i never decreases. Each QP maximises
//! k_i with a proximal term rho/2 |k - k0|^2 (variables scaled to order 1).
//! After convergence the frequencies where |S| peaks between grid points
//! are found (golden section) and added, and the procedure re-solved.
//! Finally the closed loop is checked: eigenvalues (delay by a Pade
//! approximant) and |S| on a grid 100 times denser.
//!
//! For a load-torque step dT the integrated speed error is exactly
//! dT / (K_t k_i) (the speed integrator must supply dT / K_t of current),
//! which is why k_i is the figure of merit.

use super::margins::{analyse_loop, golden_max, sensitivity, Margins, Point, SpeedLoop};
use super::response::PlantModel;
use crate::budget::Budget;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::Complex;
use serde::Serialize;

/// What to tune for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TuneTarget {
    /// Maximum sensitivity M_s (> 1; 1.4 robust, 2.0 aggressive).
    pub ms: f64,
    pub plant: PlantModel,
    /// Loop delay (sampling and computation), s.
    pub delay_s: f64,
    /// Set-point weight b of the proportional term, for the step prediction.
    pub setpoint_weight: f64,
    /// Design the current PIs by cancellation at this bandwidth first
    /// (`None`: keep the drive's current gains).
    pub current_bandwidth_rad_s: Option<f64>,
}

impl TuneTarget {
    /// Check every field against its range ([`super::limits`]); the
    /// tuner's entry points call it, so no input reaches the numerics
    /// unchecked.
    pub fn validate(&self) -> Result<(), TuneError> {
        use super::limits::*;
        let invalid = |field: &'static str, detail: String| TuneError::Invalid { field, detail };
        MS.check(self.ms)
            .map_err(|e| invalid("ms", e.to_string()))?;
        let delay_us = self.delay_s * 1e6;
        DELAY_US
            .check(delay_us)
            .map_err(|e| invalid("delay_us", e.to_string()))?;
        if delay_us > 0.0 && delay_us < DELAY_MIN_NONZERO_US {
            return Err(invalid(
                "delay_us",
                format!(
                    "{} us is below {DELAY_MIN_NONZERO_US} us; use 0 for no delay",
                    crate::range::num(delay_us)
                ),
            ));
        }
        SETPOINT_WEIGHT
            .check(self.setpoint_weight)
            .map_err(|e| invalid("setpoint_weight", e.to_string()))?;
        if let Some(bw) = self.current_bandwidth_rad_s {
            CURRENT_BANDWIDTH_RAD_S
                .check(bw)
                .map_err(|e| invalid("current_bandwidth_rad_s", e.to_string()))?;
        }
        Ok(())
    }
}

impl Default for TuneTarget {
    fn default() -> Self {
        Self {
            ms: 1.4,
            plant: PlantModel::Rigid,
            delay_s: 0.0,
            setpoint_weight: 1.0,
            current_bandwidth_rad_s: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TuneError {
    #[error("{field}: {detail}")]
    Invalid { field: &'static str, detail: String },
    #[error("no PI gains stabilise this plant within M_s = {ms}: {detail}")]
    Infeasible { ms: f64, detail: String },
    #[error("the QP solver failed: {0}")]
    Solver(String),
    #[error("the tuned loop is not stable: {0}")]
    Unstable(String),
    #[error("tuning {0}")]
    OutOfBudget(#[from] crate::budget::OutOfBudget),
}

/// Why the tuner stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TuneStop {
    /// The last pass met the step tolerance and refining the grid added no
    /// frequency: the gains are the optimum on the refined grid.
    Converged,
    /// A pass ended at the iteration limit before the step tolerance: the
    /// gains are feasible (every iterate is) but may not be optimal.
    IterationLimit,
    /// The grid was still being refined after the last pass allowed: the
    /// gains meet the bound on the final grid and on the dense check.
    RefinementLimit,
    /// Nothing was tuned: the margins of given gains.
    GivenGains,
}

impl TuneStop {
    pub fn as_str(self) -> &'static str {
        match self {
            TuneStop::Converged => "converged",
            TuneStop::IterationLimit => "iteration_limit",
            TuneStop::RefinementLimit => "refinement_limit",
            TuneStop::GivenGains => "given_gains",
        }
    }
}

/// The tuner's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TunedGains {
    /// Speed PI: A per rad/s and A per rad.
    pub kp: f64,
    pub ki: f64,
    pub margins: Margins,
    pub current_kp: f64,
    pub current_ki: f64,
    /// Convex-concave iterations (all passes) and QP solves.
    pub iterations: usize,
    pub qp_solves: usize,
    /// k_i after every iteration, per pass (the first pass on the base grid,
    /// later passes after grid refinement).
    pub ki_history: Vec<Vec<f64>>,
    pub grid_points: usize,
    pub stopped: TuneStop,
}

const MAX_ITERATIONS: usize = 300;
const STEP_TOLERANCE: f64 = 1e-9;
/// Refinement passes at most, and how far above M_s a peak between grid
/// points may lie before its frequency joins the grid.
const MAX_PASSES: usize = 20;
const PEAK_TOLERANCE: f64 = 1e-6;
const PROXIMAL: f64 = 1e-3;
/// Rows enter the QP where |S| is at least this fraction of the way from 1
/// to M_s at the current gains (|S| ~ 1 wherever the loop gain is small).
const ACTIVE_FRACTION: f64 = 0.5;
/// How far back toward the current gains a rejected QP point is searched
/// for more violated rows: 2^-30 of the step at most (each halving one
/// pass over the grid; the search stops at the first point that adds no
/// row).
const BACK_OFF_HALVINGS: usize = 30;

/// Tune the speed PI of a plant (a closed-form one or the drive's own loop).
pub fn tune_plant(plant: &impl SpeedLoop, target: &TuneTarget) -> Result<TunedGains, TuneError> {
    tune_plant_within(plant, target, &Budget::unlimited())
}

pub(super) fn tune_plant_within(
    plant: &impl SpeedLoop,
    target: &TuneTarget,
    budget: &Budget,
) -> Result<TunedGains, TuneError> {
    target.validate()?;
    let mut grid = plant.grid();
    // Scales: unit kp gives |L| = 1 near 100 rad/s on the rigid plant.
    let kp_scale = 1.0 / plant.point(100.0).g.norm();
    let ki_scale = 100.0 * kp_scale;

    // A low, stable start: pure P small enough that |S| <= M_s everywhere.
    let mut kp0 = 0.05 * kp_scale;
    let dense_check = plant.scan();
    let mut found = false;
    for _ in 0..60 {
        if dense_check
            .iter()
            .all(|p| p.sensitivity(kp0, 0.0) <= target.ms)
            && plant.proportional_stable(kp0)
        {
            found = true;
            break;
        }
        kp0 *= 0.5;
    }
    if !found {
        return Err(TuneError::Infeasible {
            ms: target.ms,
            detail: "no small proportional gain meets the bound".into(),
        });
    }

    let mut y = [kp0 / kp_scale, 0.0];
    let mut history = Vec::new();
    let (mut iterations, mut qp_solves) = (0usize, 0usize);
    let mut stopped = TuneStop::RefinementLimit;
    for _ in 0..MAX_PASSES {
        let mut pass_history = Vec::new();
        let mut converged = false;
        for _ in 0..MAX_ITERATIONS {
            // Active set: rows where |S| is within reach of the bound at the
            // current gains; after each solve the true bound is checked on
            // the whole grid and any violated row added before re-solving, so
            // every iterate is feasible on the full grid.
            let (kp0, ki0) = (y[0] * kp_scale, y[1] * ki_scale);
            let threshold = 1.0 + ACTIVE_FRACTION * (target.ms - 1.0);
            // Which grid points are rows (the grid's frequencies are
            // distinct), beside the rows in the order they entered.
            let mut is_row: Vec<bool> = grid
                .iter()
                .map(|p| p.sensitivity(kp0, ki0) >= threshold)
                .collect();
            let mut active: Vec<Point> = grid
                .iter()
                .zip(&is_row)
                .filter_map(|(p, &row)| row.then_some(*p))
                .collect();
            let next = loop {
                budget.check()?;
                let next = qp_step(&active, y, kp_scale, ki_scale, target.ms)?;
                qp_solves += 1;
                // The rows the true bound rejects at the QP's point, and
                // at the points halfway, a quarter, ... of the way back to
                // the current gains, until one adds none: a long step (the
                // first from the small start ends at k_i = 1000, where
                // only the proximal term stops it) lands far past the
                // rows that bound it, and the rows violated out there
                // alone bring the next solve only part of the way back
                // (seven solves, 2 to 284 rows, for the paper drive's
                // first step; two with the rows on the way).
                // Measured on the sampled drive at helix 12-28 deg (60
                // tunes): 16.3 QPs and 10.88 ms a tune before, 13.4 and
                // 10.16 ms with them; the tuned gains the same to 2e-13.
                // Rows join `is_row` as they are found; `violated` keeps
                // the order they were found in.
                let mut violated = Vec::new();
                let mut tau = 1.0;
                for halving in 0..=BACK_OFF_HALVINGS {
                    let z = if halving == 0 {
                        next
                    } else {
                        [y[0] + tau * (next[0] - y[0]), y[1] + tau * (next[1] - y[1])]
                    };
                    let (kp1, ki1) = (z[0] * kp_scale, z[1] * ki_scale);
                    let found = violated.len();
                    for (i, p) in grid.iter().enumerate() {
                        if !is_row[i] && p.sensitivity(kp1, ki1) > target.ms {
                            is_row[i] = true;
                            violated.push(i);
                        }
                    }
                    if violated.len() == found {
                        break;
                    }
                    tau *= 0.5;
                }
                if violated.is_empty() {
                    let (kp1, ki1) = (next[0] * kp_scale, next[1] * ki_scale);
                    // The subset's feasible set is not the convex inner
                    // approximation of the full one: a long step could land in
                    // another, unstable, component of {|S| <= M_s}. Keep it only
                    // if the loop is still stable, else take the full step.
                    if plant.stable(kp1, ki1) || active.len() == grid.len() {
                        break next;
                    }
                    active = grid.clone();
                    is_row.fill(true);
                    continue;
                }
                active.extend(violated.iter().map(|&i| grid[i]));
            };
            iterations += 1;
            let step = ((next[0] - y[0]).powi(2) + (next[1] - y[1]).powi(2)).sqrt();
            y = next;
            pass_history.push(y[1] * ki_scale);
            if step < STEP_TOLERANCE * (1.0 + y[1].abs()) {
                converged = true;
                break;
            }
        }
        history.push(pass_history);
        // Not converging within MAX_ITERATIONS is not fatal: every iterate is
        // feasible, so what was reached is a valid (if not optimal) answer,
        // and the result says so.
        // Refine: the true peaks of |S| between grid points.
        let (kp, ki) = (y[0] * kp_scale, y[1] * ki_scale);
        let added = peak_frequencies(plant, kp, ki, &grid, target.ms);
        if added.is_empty() {
            stopped = if converged {
                TuneStop::Converged
            } else {
                TuneStop::IterationLimit
            };
            break;
        }
        grid.extend(added.into_iter().map(|w| plant.point(w)));
        grid.sort_by(|a, b| a.w.total_cmp(&b.w));
        grid.dedup_by(|a, b| a.w == b.w);
    }
    let (kp, ki) = (y[0] * kp_scale, y[1] * ki_scale);
    if ki <= 0.0 {
        return Err(TuneError::Infeasible {
            ms: target.ms,
            detail: "the integral gain stayed at zero".into(),
        });
    }
    let margins = analyse_loop(plant, kp, ki, target.setpoint_weight);
    if !margins.stable {
        return Err(TuneError::Unstable(format!("kp {kp:.6e}, ki {ki:.6e}")));
    }
    Ok(TunedGains {
        kp,
        ki,
        margins,
        current_kp: plant.current_gains().0,
        current_ki: plant.current_gains().1,
        iterations,
        qp_solves,
        ki_history: history,
        grid_points: grid.len(),
        stopped,
    })
}

/// One convex-concave step: the QP linearised at the scaled gains `y`.
fn qp_step(
    grid: &[Point],
    y: [f64; 2],
    kp_scale: f64,
    ki_scale: f64,
    ms: f64,
) -> Result<[f64; 2], TuneError> {
    let (kp0, ki0) = (y[0] * kp_scale, y[1] * ki_scale);
    let m = grid.len() + 2;
    // Rows of A x <= b, column-major for the CSC matrix: column 0 (y_kp), column 1 (y_ki).
    let mut col0 = Vec::with_capacity(m);
    let mut col1 = Vec::with_capacity(m);
    let mut b = Vec::with_capacity(m);
    for p in grid {
        let g = p.g;
        let a_kp = g * kp_scale;
        let a_ki = g * p.integral() * ki_scale;
        let z0 = Complex::new(1.0, 0.0) + p.loop_gain(kp0, ki0);
        let n0 = z0.norm();
        // Re(conj(z0) (1 + a_kp y0 + a_ki y1)) / |z0| >= 1/ms
        let c0 = (z0.conj() * a_kp).re / n0;
        let c1 = (z0.conj() * a_ki).re / n0;
        let c = z0.re / n0;
        col0.push(-c0);
        col1.push(-c1);
        b.push(c - 1.0 / ms);
    }
    // y >= 0
    col0.push(-1.0);
    col1.push(0.0);
    b.push(0.0);
    col0.push(0.0);
    col1.push(-1.0);
    b.push(0.0);
    let mut rowval = Vec::with_capacity(2 * m);
    let mut nzval = Vec::with_capacity(2 * m);
    let mut colptr = vec![0];
    for col in [&col0, &col1] {
        for (i, &v) in col.iter().enumerate() {
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, 2, colptr, rowval, nzval);
    let p = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![PROXIMAL, PROXIMAL]);
    let q = vec![-PROXIMAL * y[0], -1.0 - PROXIMAL * y[1]];
    let cones = [NonnegativeConeT(m)];
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| TuneError::Solver(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Ok([solver.solution.x[0], solver.solution.x[1]])
        }
        other => Err(TuneError::Solver(format!(
            "status {other:?} at kp {kp0:.4e}, ki {ki0:.4e}"
        ))),
    }
}

/// Frequencies of the local maxima of |S| between grid points that exceed
/// the bound by more than PEAK_TOLERANCE, by golden-section search.
fn peak_frequencies(plant: &impl SpeedLoop, kp: f64, ki: f64, grid: &[Point], ms: f64) -> Vec<f64> {
    let s: Vec<f64> = grid.iter().map(|p| p.sensitivity(kp, ki)).collect();
    let mut out = Vec::new();
    for i in 1..grid.len() - 1 {
        if s[i] >= s[i - 1] && s[i] >= s[i + 1] {
            let (w, peak) = golden_max(
                |w| sensitivity(plant, kp, ki, w),
                grid[i - 1].w,
                grid[i + 1].w,
            );
            if peak > ms * (1.0 + PEAK_TOLERANCE) && !grid.iter().any(|p| p.w == w) {
                out.push(w);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::FeedDrive;
    use crate::tuning::entry::tune;
    use crate::tuning::margins::{analyse, frequency_range, log_grid};
    use crate::tuning::response::SpeedPlant;

    /// A trial stores the tuner's own margins when the tuning plant is the
    /// rigid one with b = 1 instead of scanning again: they are the scan of
    /// the tuned gains on the drive with its tuned current gains, to the bit.
    #[test]
    fn tuned_margins_are_the_margins_of_the_tuned_drive() {
        for bandwidth in [None, Some(3000.0)] {
            let target = TuneTarget {
                ms: 1.4,
                plant: PlantModel::Rigid,
                delay_s: 250e-6,
                setpoint_weight: 1.0,
                current_bandwidth_rad_s: bandwidth,
            };
            let mut drive = FeedDrive::paper();
            let tuned = tune(&drive, &target).unwrap();
            drive.gains.current_kp = tuned.current_kp;
            drive.gains.current_ki = tuned.current_ki;
            let plant = SpeedPlant::from_drive(&drive, PlantModel::Rigid, 250e-6);
            assert_eq!(tuned.margins, analyse(&plant, tuned.kp, tuned.ki, 1.0));
        }
    }

    #[test]
    fn tuned_gains_meet_the_bound_on_a_dense_grid_and_ki_never_decreases() {
        for plant_model in [PlantModel::Rigid, PlantModel::TwoMass] {
            for (ms, delay) in [(1.4, 0.0), (2.0, 0.0), (1.4, 250e-6)] {
                let plant = SpeedPlant::from_drive(&FeedDrive::paper(), plant_model, delay);
                let target = TuneTarget {
                    ms,
                    plant: plant_model,
                    delay_s: delay,
                    ..TuneTarget::default()
                };
                let t = tune_plant(&plant, &target).unwrap();
                assert!(
                    t.margins.ms <= ms * (1.0 + 1e-3),
                    "{plant_model:?} {ms} {delay}: dense M_s {}",
                    t.margins.ms
                );
                assert!(
                    t.margins.ms >= ms * (1.0 - 1e-2),
                    "the bound should be active: {}",
                    t.margins.ms
                );
                assert!(t.margins.stable);
                for pass in &t.ki_history {
                    assert!(
                        pass.windows(2).all(|w| w[1] >= w[0] * (1.0 - 1e-9)),
                        "{pass:?}"
                    );
                }
            }
        }
    }

    /// Brute force: for each k_p on a fine scan, bisect the largest k_i with
    /// dense-grid M_s within the bound; the best agrees with the CCP.
    #[test]
    fn brute_force_agrees_on_ki_within_1_percent() {
        let plant = SpeedPlant::from_drive(&FeedDrive::paper(), PlantModel::Rigid, 0.0);
        let ms = 1.4;
        let t = tune_plant(&plant, &TuneTarget::default()).unwrap();
        let (lo, hi) = frequency_range(&plant);
        let grid = log_grid(lo, hi, 600);
        let feasible =
            |kp: f64, ki: f64| grid.iter().all(|&w| sensitivity(&plant, kp, ki, w) <= ms);
        let mut best: f64 = 0.0;
        for k in 1..=200 {
            let kp = t.kp * 2.0 * k as f64 / 200.0;
            if !feasible(kp, 0.0) {
                continue;
            }
            let (mut a, mut b) = (0.0, t.ki * 3.0);
            for _ in 0..50 {
                let m = 0.5 * (a + b);
                if feasible(kp, m) {
                    a = m
                } else {
                    b = m
                }
            }
            best = best.max(a);
        }
        assert!(
            (best - t.ki).abs() < 0.01 * t.ki,
            "brute force {best} vs CCP {}",
            t.ki
        );
    }

    #[test]
    fn infeasible_requests_are_errors() {
        assert!(matches!(
            tune(
                &FeedDrive::paper(),
                &TuneTarget {
                    ms: 1.0,
                    ..TuneTarget::default()
                }
            ),
            Err(TuneError::Invalid { field: "ms", .. })
        ));
        assert!(tune(
            &FeedDrive::paper(),
            &TuneTarget {
                delay_s: -1.0,
                ..TuneTarget::default()
            }
        )
        .is_err());
    }
}
