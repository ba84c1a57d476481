//! The ask/tell core of a study: which trials it starts with, and, for an
//! adaptive sampler, the next batch from the results of all earlier ones.
//!
//! Determinism in parallel: an adaptive study is a sequence of batches of
//! a fixed size (`sampler.batch`, default 8; the first holds only the
//! sampler's start-up trials when they are fewer, see [`batch_len`]).
//! Batch b is drawn from the
//! seed, b and the finished trials of batches 0..b in trial-number order,
//! and it is created only when every earlier trial has finished. Threads,
//! workers and restarts change when a batch is drawn, never what it holds:
//! the same spec and seed give the same trials on 1 or 2 threads, on local
//! or PostgreSQL workers, and after a kill and resume.
//!
//! `auto` chooses (see [`describe`]): for one objective over float,
//! log-float and integer parameters, a Gaussian process with expected
//! improvement and the probability of feasibility (`gp.rs`), after d + 2
//! space-filling trials (5 to 8), while the history holds fewer than
//! [`GP_HISTORY`] trials, then TPE; for several objectives or any
//! categorical parameter, TPE (multivariate, constant liar) after 10. The
//! rule and its measurements are in the README ("Samplers").

use super::pareto::{margins, objectives, violation};
use super::run::Metrics;
use super::sampler::adaptive::{constrained_dominates, Dim, Observed, Sampler, Space};
use super::sampler::{cmaes::Cmaes, draw, gp::Gp, nsga2::Nsga2, tpe::Tpe, Params, Rng};
use super::space::{SamplerKind, StudySpec};

/// The varying parameters of a spec as a sampler's space, and the fixed
/// ones.
#[derive(Debug, Clone)]
pub struct Varying {
    pub names: Vec<&'static str>,
    pub space: Space,
    pub fixed: Params,
}

impl Varying {
    pub fn of(spec: &StudySpec) -> Self {
        let mut names = Vec::new();
        let mut dims = Vec::new();
        let mut fixed = Params::new();
        for (name, p) in spec.parameters() {
            match Dim::of(p) {
                Some(d) => {
                    names.push(name);
                    dims.push(d);
                }
                None => {
                    fixed.insert(name.to_string(), p.at(0.5));
                }
            }
        }
        Varying {
            names,
            space: Space { dims },
            fixed,
        }
    }

    /// A sampler's point as a trial's parameters (fixed ones included).
    pub fn params(&self, x: &[f64]) -> Params {
        let mut p = self.fixed.clone();
        for (name, v) in self.names.iter().zip(x) {
            p.insert(name.to_string(), *v);
        }
        p
    }

    /// A finished trial as the samplers see it: its point, its objectives
    /// to be minimised (`None` when it failed or lacks one) and its
    /// constraint violation.
    pub fn observe(
        &self,
        spec: &StudySpec,
        params: &Params,
        metrics: Option<&Metrics>,
    ) -> Observed {
        let x = self
            .names
            .iter()
            .zip(&self.space.dims)
            .map(|(n, d)| d.legal(params.get(*n).copied().unwrap_or(f64::NAN)))
            .collect();
        let values = metrics
            .map(|m| objectives(spec, m))
            .filter(|v| v.iter().all(|x| x.is_finite()));
        Observed {
            x,
            violation: metrics.map_or(0.0, |m| violation(spec, m)),
            margins: match (&values, metrics) {
                (Some(_), Some(m)) => margins(spec, m),
                _ => Vec::new(),
            },
            values,
        }
    }
}

/// What an adaptive search looks like to the `auto` rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    pub objectives: usize,
    /// Whether a parameter is categorical (`choices`).
    pub categorical: bool,
    pub budget: usize,
    /// The number of varying parameters.
    pub dims: usize,
}

impl Shape {
    pub fn of(spec: &StudySpec, space: &Space) -> Self {
        Shape {
            objectives: spec.objectives.len(),
            categorical: space.dims.iter().any(Dim::is_categorical),
            budget: spec.sampler.trials,
            dims: space.dims.len(),
        }
    }
}

/// The sampler a kind runs on a search of this shape: `auto` is TPE, or
/// the GP (then TPE) on one objective without categorical parameters.
pub fn resolve(kind: SamplerKind, _shape: Shape) -> SamplerKind {
    match kind {
        SamplerKind::Auto => SamplerKind::Tpe,
        k => k,
    }
}

/// Whether `auto` runs the GP on a search of this shape.
pub fn auto_runs_gp(shape: Shape) -> bool {
    (1..=2).contains(&shape.objectives) && !shape.categorical && shape.dims >= 1
}

/// What `auto` runs on a search of this shape, as users read it.
pub fn describe(shape: Shape) -> String {
    if auto_runs_gp(shape) {
        if shape.budget > GP_HISTORY {
            format!("gp, tpe from trial {GP_HISTORY}")
        } else {
            "gp".into()
        }
    } else {
        "tpe".into()
    }
}

/// Space-filling start-up trials of `auto` (and of `tpe`) when it runs
/// TPE.
pub const STARTUP_TRIALS: usize = 10;

/// The history past which `auto` hands a GP search over to TPE: an exact
/// GP costs O(n^3) per fit, and by then the search has found its basin.
pub const GP_HISTORY: usize = 256;

/// `auto` on a one-objective numeric search: the GP while the history is
/// small, TPE after.
struct Auto {
    gp: Gp,
    tpe: Tpe,
}

impl Sampler for Auto {
    fn startup(&self) -> usize {
        self.gp.startup
    }

    fn suggest(
        &self,
        space: &Space,
        history: &[Observed],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        if history.len() < GP_HISTORY {
            self.gp.suggest(space, history, n, rng)
        } else {
            self.tpe.suggest(space, history, n, rng)
        }
    }
}

/// The adaptive sampler of a kind (grid, random and LHS are not: they
/// draw up front, see [`draw`]).
pub fn sampler(kind: SamplerKind, shape: Shape, seed: u64) -> Box<dyn Sampler + Send + Sync> {
    let tpe = Tpe {
        startup: STARTUP_TRIALS,
        ..Tpe::default()
    };
    if kind == SamplerKind::Auto && auto_runs_gp(shape) {
        return Box::new(Auto {
            gp: Gp {
                startup: super::sampler::gp::startup_for(shape.dims),
                ..Gp::default()
            },
            tpe,
        });
    }
    match resolve(kind, shape) {
        SamplerKind::Nsga2 => Box::new(Nsga2::default()),
        SamplerKind::Cmaes => Box::new(Cmaes {
            seed,
            ..Cmaes::default()
        }),
        _ => Box::new(tpe),
    }
}

/// The number of trials in batch b of a study in batches of `batch`
/// whose sampler draws `startup` space-filling trials first: the first
/// batch holds only the start-up when it is smaller than a batch, every
/// later one `batch`. A start-up trial never reads a result, so more of
/// them in the first batch only delay the first look (README, "Batch
/// trade-off": `auto-full`). A function of the spec alone, so the
/// determinism in parallel is kept.
pub fn batch_len(batch: usize, startup: usize, b: u64) -> usize {
    if b == 0 && startup > 0 {
        startup.min(batch)
    } else {
        batch
    }
}

/// The size of an adaptive study's first batch (its budget permitting),
/// for the search's shape.
pub fn first_batch_len(spec: &StudySpec, shape: Shape) -> usize {
    let s = sampler(spec.sampler.kind, shape, spec.sampler.seed);
    batch_len(spec.sampler.batch_size(), s.startup(), 0)
}

/// The seed of batch b: the study's seed and b through splitmix64, so
/// batches draw independent streams.
pub fn batch_seed(seed: u64, batch: u64) -> u64 {
    let mut z = seed ^ batch.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The trials a study is created with: every trial for grid, random and
/// LHS; the first batch for an adaptive sampler.
pub fn sample(spec: &StudySpec) -> Vec<Params> {
    if !spec.sampler.kind.is_adaptive() {
        return draw(spec);
    }
    match next_batch(spec, &[], 0) {
        Next::Batch(b) => b,
        Next::Stop(_) | Next::Full => Vec::new(),
    }
}

/// The trials a study will have: all those drawn up front, or an adaptive
/// study's budget.
pub fn planned(spec: &StudySpec, initial: &[Params]) -> usize {
    if spec.sampler.kind.is_adaptive() {
        spec.sampler.trials
    } else {
        initial.len()
    }
}

/// What an adaptive study does next.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Create these trials (the next batch).
    Batch(Vec<Params>),
    /// Stop early, for this reason.
    Stop(String),
    /// The budget is spent.
    Full,
}

/// Batch `batch` of an adaptive study, from the finished trials of all
/// earlier batches (`history`, in trial-number order).
pub fn next_batch(spec: &StudySpec, history: &[Observed], batch: u64) -> Next {
    let budget = spec.sampler.trials;
    if history.len() >= budget {
        return Next::Full;
    }
    if let Some(reason) = early_stop(spec, history) {
        return Next::Stop(reason);
    }
    let v = Varying::of(spec);
    let s = sampler(
        spec.sampler.kind,
        Shape::of(spec, &v.space),
        spec.sampler.seed,
    );
    let n = batch_len(spec.sampler.batch_size(), s.startup(), batch).min(budget - history.len());
    let mut rng = Rng::new(batch_seed(spec.sampler.seed, batch));
    let points = if v.space.dims.is_empty() {
        vec![Vec::new(); n]
    } else {
        s.suggest(&v.space, history, n, &mut rng)
    };
    Next::Batch(
        points
            .iter()
            .take(n)
            .map(|x| v.params(&v.space.legal(x)))
            .collect(),
    )
}

/// The trial (index into the history) that last improved the best (one
/// objective) or the front (several): one that no earlier trial dominates
/// or equals, under constrained domination. `None` when none finished.
pub fn last_improvement(history: &[Observed]) -> Option<usize> {
    let mut front: Vec<usize> = Vec::new();
    let mut last = None;
    for (i, o) in history.iter().enumerate() {
        if o.values.is_none() {
            continue;
        }
        let covered = front.iter().any(|&j| {
            let f = &history[j];
            constrained_dominates(f, o) || (f.values == o.values && f.violation <= o.violation)
        });
        if !covered {
            front.retain(|&j| !constrained_dominates(o, &history[j]));
            front.push(i);
            last = Some(i);
        }
    }
    last
}

fn early_stop(spec: &StudySpec, history: &[Observed]) -> Option<String> {
    let k = spec.sampler.stop_after_no_improvement?;
    let last = last_improvement(history)?;
    let since = history.len() - 1 - last;
    (since >= k).then(|| {
        let what = if spec.objectives.len() > 1 {
            "the Pareto front"
        } else {
            "the best"
        };
        format!(
            "stopped after {} trials: {since} in a row did not improve {what} (last improved by trial {last}; stop_after_no_improvement {k})",
            history.len()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(v: f64, violation: f64) -> Observed {
        Observed {
            x: vec![],
            values: Some(vec![v]),
            violation,
            margins: Vec::new(),
        }
    }

    #[test]
    fn the_last_improvement_is_the_last_new_best() {
        let h = [
            obs(3.0, 0.0),
            obs(2.0, 0.0),
            obs(2.0, 0.0),
            obs(5.0, 0.0),
            obs(1.0, 1.0),
        ];
        assert_eq!(last_improvement(&h), Some(1));
        let two = |a: f64, b: f64| Observed {
            x: vec![],
            values: Some(vec![a, b]),
            violation: 0.0,
            margins: Vec::new(),
        };
        // (1, 3) then (3, 1) both join the front; (2, 2) too; (3, 3) does not.
        let h = [two(1.0, 3.0), two(3.0, 1.0), two(2.0, 2.0), two(3.0, 3.0)];
        assert_eq!(last_improvement(&h), Some(2));
    }

    #[test]
    fn batch_seeds_differ_and_repeat() {
        assert_eq!(batch_seed(7, 3), batch_seed(7, 3));
        assert_ne!(batch_seed(7, 3), batch_seed(7, 4));
        assert_ne!(batch_seed(7, 0), batch_seed(8, 0));
    }
}
