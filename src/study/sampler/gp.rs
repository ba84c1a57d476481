//! Gaussian-process Bayesian optimisation (Jones, Schonlau and Welch 1998;
//! Snoek, Larochelle and Adams 2012) for one objective over float, log-float
//! and integer parameters, with constraints by the probability of
//! feasibility (Gardner et al. 2014; Gelbart, Snoek and Adams 2014). It is
//! what `auto` runs on such searches while the history is small enough for
//! an exact GP (see [`crate::study::ask`]).
//!
//! Model (`gp_model.rs`). Points live in the unit cube (log-floats on their log scale,
//! integers at their cells' centres). The objective values of every
//! completed trial, feasible or not, are standardised and modelled by a
//! zero-mean GP with an ARD Matern-5/2 kernel, signal variance and a small
//! noise term. Its d + 2 hyperparameters maximise the log marginal
//! likelihood plus weak log-normal priors (lengthscales around
//! 0.3 sqrt(d), so that a few points do not make the model believe in
//! wiggles they cannot show; signal variance around 1; noise around 1e-4),
//! by L-BFGS on analytic gradients, from a fixed start: no random numbers,
//! so the fit is a function of the history alone.
//!
//! Constraints. In a study every completed trial carries each
//! constraint's signed margin ([`Observed::margins`]: the log ratio of
//! the value to its bound when both are positive, as for M_s, else their
//! difference; <= 0 where it holds), and one GP per constraint models it,
//! so a feasible trial tells how far inside the boundary it lies. Where
//! only the total violation is known, one GP models that instead (0 for
//! every feasible trial), and only once any trial is infeasible or
//! failed. A failed trial counts as the largest margin seen, or, when
//! none is positive, as the margins' spread (or 1) outside. A candidate's
//! score is its log expected improvement over the best feasible value
//! plus the log probability that every margin is at most 0 (the models
//! taken as independent; with no feasible trial yet, that probability
//! alone). Both are computed in log space with tails that stay finite far
//! from the data, so the search keeps a direction where EI underflows.
//! Measured (10 seeds, batches of 8; README, "Samplers"): on the gear + PI
//! problem (M_s <= 1.6) the best design within 1 % in a median of 9.5
//! trials, against 10 with the total violation and 12.5 with plain
//! differences for M_s's margin (its tail, M_s up to 13, then dominates
//! the model's scale); Gramacy's optimum within 0.1 % in 40.5 trials
//! against 94.5.
//!
//! Acquisition. Candidates: half uniform in the cube, half Gaussian steps
//! (three scales) around the five best trials; the three best candidates
//! are then refined by a (1+1) local search with the one-fifth rule.
//! Integers are snapped to their cells before scoring.
//!
//! Batches: the Kriging believer (Ginsbourger, Le Riche and Carraro 2010).
//! After each point of a batch is chosen, it joins both GPs with its
//! predicted mean as a fantasy value (the hyperparameters kept, the
//! Cholesky factor extended by one row), so the next point's variance
//! there is near zero and it goes elsewhere, and the incumbent drops to
//! the fantasy when that is predicted feasible and better. The constant
//! liar (the worst value seen as the fantasy, the incumbent kept) is the
//! option the bench sets beside it (`gp-liar`).
//!
//! Cost. A likelihood evaluation is O(m^3) on the m <= 96 points the
//! hyperparameters are fitted on (past 96 trials the best half and a
//! stride through the rest), the factor O(n^3) once per batch and a
//! candidate O(n^2); `auto` hands over to TPE once the history is larger than
//! [`crate::study::ask::GP_HISTORY`], so the cost stays bounded on long
//! studies.

use super::adaptive::{Dim, Observed, Sampler, Space};
use super::gp_model::{log_ei, Model, Scratch};
use super::Rng;

/// The GP sampler's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Gp {
    /// Space-filling (Latin hypercube) trials before the model.
    pub startup: usize,
    /// Candidates scored per suggested point.
    pub candidates: usize,
    /// Best candidates refined by local search, and the steps of each.
    pub refined: usize,
    pub steps: usize,
    /// The value a chosen point of a batch is given before the next.
    pub fantasy: Fantasy,
}

/// How the points of one batch are kept apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fantasy {
    /// The Kriging believer: the model's own mean there.
    Believer,
    /// The constant liar (max): the worst value observed.
    Liar,
}

impl Default for Gp {
    fn default() -> Self {
        Gp {
            startup: 8,
            candidates: 512,
            refined: 3,
            steps: 30,
            fantasy: Fantasy::Believer,
        }
    }
}

/// The default start-up for d parameters: d + 2, within 5 and 8 (one
/// default batch: on Hartmann-6 a second space-filling batch cost more
/// at 40 trials than the model gained from it).
pub fn startup_for(d: usize) -> usize {
    (d + 2).clamp(5, 8)
}

impl Sampler for Gp {
    fn startup(&self) -> usize {
        self.startup
    }

    fn suggest(
        &self,
        space: &Space,
        history: &[Observed],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        let d = space.dims.len();
        let usable: Vec<&Observed> = history
            .iter()
            .filter(|t| t.x.len() == d && t.x.iter().all(|v| v.is_finite()))
            .collect();
        let with_values = usable.iter().filter(|t| t.values.is_some()).count();
        if n == 0 || d == 0 || usable.len() < self.startup || with_values < 2 {
            return super::tpe::latin_hypercube(space, history, n, self.startup, rng);
        }
        let unit = |t: &Observed| -> Vec<f64> {
            space
                .dims
                .iter()
                .zip(&t.x)
                .map(|(dim, v)| dim.to_unit(dim.legal(*v)))
                .collect()
        };

        // The objectives' data: every trial with values.
        let m = usable
            .iter()
            .find_map(|t| t.values.as_ref().map(Vec::len))
            .unwrap_or(1)
            .clamp(1, 2);
        let (mut ox, mut oy) = (Vec::new(), vec![Vec::new(); m]);
        for t in &usable {
            if let Some(v) = t.values.as_ref().filter(|v| v.len() >= m) {
                ox.extend(unit(t));
                for (j, y) in oy.iter_mut().enumerate() {
                    y.push(v[j]);
                }
            }
        }
        let mut objectives: Vec<Model> = oy.iter().map(|y| Model::fit(d, ox.clone(), y)).collect();

        let mut constraints = constraint_models(d, &usable, &unit);

        // What a candidate must beat: the best feasible value (one
        // objective, standardised), or the feasible front (two, scaled to
        // the observed ranges).
        let mut target = Target::new(&usable, &objectives);
        let mut ranked: Vec<&&Observed> = usable.iter().filter(|t| t.values.is_some()).collect();
        ranked.sort_by(|a, b| {
            let key = |t: &Observed| (!t.feasible(), t.violation, t.values.as_ref().unwrap()[0]);
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0)
                .then(ka.1.total_cmp(&kb.1))
                .then(ka.2.total_cmp(&kb.2))
        });
        let mut anchors: Vec<Vec<f64>> = if m == 1 {
            ranked.iter().take(5).map(|t| unit(t)).collect()
        } else {
            // Around front members spread along it.
            let front = &target.front_trials;
            let step = (front.len() / 5).max(1);
            front
                .iter()
                .step_by(step)
                .take(5)
                .map(|&i| unit(usable[i]))
                .collect()
        };

        let snap = |u: &mut [f64]| {
            for (dim, v) in space.dims.iter().zip(u.iter_mut()) {
                *v = v.clamp(0.0, 1.0);
                if !matches!(dim, Dim::Float { .. }) {
                    *v = dim.to_unit(dim.from_unit(*v));
                }
            }
        };
        let mut out = Vec::with_capacity(n);
        let mut scratch = Scratch::default();
        for _ in 0..n {
            let score = |u: &[f64], s: &mut Scratch| target.score(&objectives, &constraints, u, s);
            // Candidates.
            let mut pool: Vec<(f64, Vec<f64>)> = Vec::with_capacity(self.candidates);
            for c in 0..self.candidates.max(1) {
                let mut u: Vec<f64> = if c % 2 == 0 || anchors.is_empty() {
                    (0..d).map(|_| rng.uniform()).collect()
                } else {
                    let k = c / 2;
                    let base = &anchors[k % anchors.len()];
                    let sigma = [0.02, 0.08, 0.25][(k / anchors.len()) % 3];
                    base.iter().map(|b| b + sigma * rng.normal()).collect()
                };
                snap(&mut u);
                let s = score(&u, &mut scratch);
                pool.push((s, u));
            }
            pool.sort_by(|a, b| b.0.total_cmp(&a.0));
            pool.truncate(self.refined.max(1));
            // Local refinement of the best few.
            let mut best = pool[0].clone();
            for (mut s, mut u) in pool {
                let mut step = 0.05;
                for _ in 0..self.steps {
                    let mut v: Vec<f64> = u.iter().map(|x| x + step * rng.normal()).collect();
                    snap(&mut v);
                    let sv = score(&v, &mut scratch);
                    if sv > s {
                        (s, u) = (sv, v);
                        step = (step * 1.5).min(0.3);
                    } else {
                        step = (step * 0.87).max(1e-4);
                    }
                }
                if s > best.0 {
                    best = (s, u);
                }
            }
            let u = best.1;
            // The Kriging believer: the point joins every model at its mean.
            let means: Vec<f64> = objectives
                .iter()
                .map(|o| o.predict(&u, &mut scratch).0)
                .collect();
            let feasible_fantasy = log_feasible(&constraints, &u, &mut scratch) > (0.5f64).ln();
            for c in constraints.iter_mut() {
                let (cm, _) = c.predict(&u, &mut scratch);
                c.believe(&u, cm, &mut scratch);
            }
            let liar = self.fantasy == Fantasy::Liar;
            for (o, mean) in objectives.iter_mut().zip(&means) {
                let z = if liar { o.worst() } else { *mean };
                o.believe(&u, z, &mut scratch);
            }
            if feasible_fantasy && !liar {
                target.add(&objectives, &means);
            }
            anchors.insert(0, u.clone());
            anchors.truncate(5);
            let x: Vec<f64> = space
                .dims
                .iter()
                .zip(&u)
                .map(|(dim, v)| dim.from_unit(*v))
                .collect();
            out.push(space.legal(&x));
        }
        out
    }
}

/// What the next point is scored against.
struct Target {
    /// One objective: the best feasible standardised value (infinite when
    /// none is feasible).
    incumbent: f64,
    /// Two objectives: the feasible non-dominated values scaled by the
    /// observed ranges (each in [0, 1] over the data), the reference point
    /// 10 % beyond the worst, and the front's hypervolume.
    front: Vec<[f64; 2]>,
    front_trials: Vec<usize>,
    low: [f64; 2],
    range: [f64; 2],
    volume: f64,
}

/// The reference point of the scaled front, and the confidence multiple
/// of the optimistic (lower-bound) point scored against it.
const REFERENCE: [f64; 2] = [1.1, 1.1];
const OPTIMISM: f64 = 1.0;

impl Target {
    fn new(usable: &[&Observed], objectives: &[Model]) -> Target {
        let mut t = Target {
            incumbent: f64::INFINITY,
            front: Vec::new(),
            front_trials: Vec::new(),
            low: [0.0; 2],
            range: [1.0; 2],
            volume: 0.0,
        };
        if objectives.len() == 1 {
            t.incumbent = usable
                .iter()
                .filter(|o| o.feasible())
                .map(|o| objectives[0].standard(o.values.as_ref().unwrap()[0]))
                .fold(f64::INFINITY, f64::min);
            return t;
        }
        let values: Vec<(usize, &Vec<f64>)> = usable
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.values.as_ref().map(|v| (i, v)))
            .collect();
        for j in 0..2 {
            let lo = values
                .iter()
                .map(|(_, v)| v[j])
                .fold(f64::INFINITY, f64::min);
            let hi = values
                .iter()
                .map(|(_, v)| v[j])
                .fold(f64::NEG_INFINITY, f64::max);
            t.low[j] = lo;
            t.range[j] = (hi - lo).max(1e-12 * lo.abs().max(1.0));
        }
        for (i, v) in values.iter().filter(|(i, _)| usable[*i].feasible()) {
            let p = t.scaled([v[0], v[1]]);
            if !t.front.iter().any(|q| weakly_dominates(q, &p)) {
                let keep: Vec<bool> = t.front.iter().map(|q| !weakly_dominates(&p, q)).collect();
                let mut k = keep.iter();
                t.front.retain(|_| *k.next().unwrap());
                let mut k = keep.iter();
                t.front_trials.retain(|_| *k.next().unwrap());
                t.front.push(p);
                t.front_trials.push(*i);
            }
        }
        t.volume = super::problems::hypervolume_2d(&t.front, REFERENCE);
        t
    }

    fn scaled(&self, v: [f64; 2]) -> [f64; 2] {
        [
            (v[0] - self.low[0]) / self.range[0],
            (v[1] - self.low[1]) / self.range[1],
        ]
    }

    fn feasible_known(&self) -> bool {
        self.incumbent.is_finite() || !self.front.is_empty()
    }

    /// A fantasy (standardised means) joins the incumbent or the front.
    fn add(&mut self, objectives: &[Model], means: &[f64]) {
        if objectives.len() == 1 {
            self.incumbent = self.incumbent.min(means[0]);
            return;
        }
        let v = [
            objectives[0].unstandard(means[0]),
            objectives[1].unstandard(means[1]),
        ];
        let p = self.scaled(v);
        if !self.front.iter().any(|q| weakly_dominates(q, &p)) {
            self.front.retain(|q| !weakly_dominates(&p, q));
            self.front.push(p);
            self.volume = super::problems::hypervolume_2d(&self.front, REFERENCE);
        }
    }

    /// A candidate's score, larger is better. One objective: log EI plus
    /// the log probability of feasibility. Two (SMS-EGO, Ponweiser et al.
    /// 2008): the hypervolume the optimistic point (mean - sigma in each
    /// objective) would add, times the probability of feasibility; an
    /// optimistic point the front already dominates scores minus its
    /// additive distance to non-domination and its probability of
    /// infeasibility. With no feasible trial yet,
    /// the log probability of feasibility alone.
    fn score(
        &self,
        objectives: &[Model],
        constraints: &[Model],
        u: &[f64],
        s: &mut Scratch,
    ) -> f64 {
        let feasibility = log_feasible(constraints, u, s);
        if !self.feasible_known() {
            return feasibility;
        }
        if objectives.len() == 1 {
            let (mean, var) = objectives[0].predict(u, s);
            let sd = var.sqrt();
            return log_ei((self.incumbent - mean) / sd) + sd.ln() + feasibility;
        }
        let mut q = [0.0; 2];
        for (j, o) in objectives.iter().enumerate() {
            let (mean, var) = o.predict(u, s);
            q[j] = o.unstandard(mean - OPTIMISM * var.sqrt());
        }
        let q = self.scaled(q);
        let distance = self
            .front
            .iter()
            .map(|p| (q[0] - p[0]).min(q[1] - p[1]))
            .fold(f64::NEG_INFINITY, f64::max);
        if distance >= 0.0 {
            return -distance - (1.0 - feasibility.exp()) - 1e-9;
        }
        let mut with = self.front.clone();
        with.push(q);
        let gain = super::problems::hypervolume_2d(&with, REFERENCE) - self.volume;
        gain.max(0.0) * feasibility.exp()
    }
}

/// The constraint models: one per constraint on its signed margin when
/// every completed trial carries margins (the usual case in a study), so
/// that feasible trials tell how far inside they lie; else, when
/// anything was infeasible or failed, one on the total violation (0 for
/// every feasible trial). A failed trial, or a non-finite margin, counts
/// as the largest margin seen when that is positive, else as the margins'
/// spread (or 1) outside. None when there is nothing to model.
fn constraint_models(
    d: usize,
    usable: &[&Observed],
    unit: &dyn Fn(&Observed) -> Vec<f64>,
) -> Vec<Model> {
    let completed = || usable.iter().filter(|t| t.values.is_some());
    let k = completed().next().map_or(0, |t| t.margins.len());
    let by_margin = k > 0 && completed().all(|t| t.margins.len() == k);
    let series: Vec<Vec<Option<f64>>> = if by_margin {
        (0..k)
            .map(|j| {
                usable
                    .iter()
                    .map(|t| t.margins.get(j).copied().filter(|m| m.is_finite()))
                    .collect()
            })
            .collect()
    } else if usable.iter().any(|t| !t.feasible()) {
        vec![usable
            .iter()
            .map(|t| {
                t.values
                    .as_ref()
                    .map(|_| t.violation.max(0.0))
                    .filter(|v| v.is_finite())
            })
            .collect()]
    } else {
        Vec::new()
    };
    let x: Vec<f64> = usable.iter().flat_map(|t| unit(t)).collect();
    series
        .into_iter()
        .map(|ys| {
            let (lo, hi) = ys
                .iter()
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            let failed = if hi > 0.0 {
                hi
            } else if hi > lo {
                hi - lo
            } else {
                1.0
            };
            let y: Vec<f64> = ys.iter().map(|v| v.unwrap_or(failed)).collect();
            Model::fit(d, x.clone(), &y)
        })
        .collect()
}

/// ln P(every constraint holds at u), the models taken as independent.
fn log_feasible(constraints: &[Model], u: &[f64], s: &mut Scratch) -> f64 {
    constraints.iter().map(|c| c.log_below(u, 0.0, s)).sum()
}

fn weakly_dominates(a: &[f64; 2], b: &[f64; 2]) -> bool {
    a[0] <= b[0] && a[1] <= b[1]
}

#[cfg(test)]
mod tests {
    use super::super::problems::Problem;
    use super::*;

    fn drive(p: Problem, sampler: &Gp, trials: usize, batch: usize, seed: u64) -> Vec<Observed> {
        let space = p.space();
        let mut history: Vec<Observed> = Vec::new();
        let mut b = 0u64;
        while history.len() < trials {
            let mut rng = Rng::new(seed.wrapping_mul(1000) + b);
            let n = batch.min(trials - history.len());
            for x in sampler.suggest(&space, &history, n, &mut rng) {
                assert!(space.contains(&x), "{x:?}");
                history.push(p.evaluate(&x));
            }
            b += 1;
        }
        history
    }

    fn best(h: &[Observed]) -> f64 {
        h.iter()
            .filter(|t| t.feasible())
            .map(|t| t.values.as_ref().unwrap()[0])
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn suggestions_are_legal_and_deterministic_over_integers_and_choices() {
        // `auto` gives the GP no choices, but a GP asked for one treats it
        // as ordinal and still answers listed values.
        let space = Space {
            dims: vec![
                Dim::Int { lo: 3, hi: 9 },
                Dim::Float {
                    lo: 1e-3,
                    hi: 1.0,
                    log: true,
                },
                Dim::Choice(vec![24.0, 30.0, 36.0]),
            ],
        };
        let f = |x: &[f64]| Observed {
            x: x.to_vec(),
            values: Some(vec![
                (x[0] - 6.0).powi(2) + (x[1].ln() + 3.0).powi(2) + (x[2] - 30.0).abs() / 6.0,
            ]),
            violation: 0.0,
            margins: Vec::new(),
        };
        let gp = Gp::default();
        let mut history = Vec::new();
        for b in 0..8 {
            let a = gp.suggest(&space, &history, 4, &mut Rng::new(b));
            let again = gp.suggest(&space, &history, 4, &mut Rng::new(b));
            assert_eq!(a, again);
            for x in a {
                assert!(space.contains(&x), "{x:?}");
                history.push(f(&x));
            }
        }
        // 32 trials find the optimum's cell and choice, and its log float
        // to within exp(+-0.22).
        assert!(best(&history) < 0.05, "{}", best(&history));
    }

    #[test]
    fn gp_finds_branin_and_gramacy_optima_in_few_trials() {
        // Median over 5 seeds, batches of 8.
        let median = |p: Problem, trials: usize| {
            let mut v: Vec<f64> = (0..5)
                .map(|s| best(&drive(p, &Gp::default(), trials, 8, s)))
                .collect();
            v.sort_by(f64::total_cmp);
            v[2]
        };
        let branin = median(Problem::Branin, 40);
        assert!(branin < 0.40, "Branin median best {branin}");
        let gramacy = median(Problem::Gramacy, 40);
        assert!(gramacy < 0.62, "Gramacy median best {gramacy}");
    }

    #[test]
    fn two_objectives_reach_into_the_zdt1_box_where_random_does_not() {
        // ZDT1 (30-D): 160 random trials have no point inside the (1.1,
        // 1.1) box (g = 1 + 9 mean(x_2..30) is about 5.5 at random); the
        // GP's optimistic hypervolume gain drives x_2..30 to 0. Measured
        // over 10 seeds in batches of 8: median 0.710, quartiles 0.699 and
        // 0.715, against 0.8767 for the true front.
        let p = Problem::Zdt1;
        let hv = |h: &[Observed]| {
            let pts: Vec<[f64; 2]> = h
                .iter()
                .filter_map(|t| t.values.as_ref().map(|v| [v[0], v[1]]))
                .collect();
            super::super::problems::hypervolume_2d(&pts, super::super::problems::ZDT_REFERENCE)
        };
        let mut v: Vec<f64> = (0..3)
            .map(|s| hv(&drive(p, &Gp::default(), 160, 8, s)))
            .collect();
        v.sort_by(f64::total_cmp);
        assert!(v[1] > 0.6, "median hypervolume {v:?}");
    }

    /// The cost of one suggestion at the largest history `auto` gives the
    /// GP (255 trials), per point in a batch of 8 and for one point alone.
    #[test]
    #[ignore]
    fn measure_suggestion_cost_at_255_trials() {
        for p in [
            Problem::Branin,
            Problem::Hartmann6,
            Problem::Gramacy,
            Problem::Zdt1,
        ] {
            let space = p.space();
            let mut rng = Rng::new(1);
            let history: Vec<Observed> = (0..255)
                .map(|_| p.evaluate(&space.random(&mut rng)))
                .collect();
            let gp = Gp {
                startup: startup_for(space.dims.len()),
                ..Gp::default()
            };
            for n in [8usize, 1] {
                let t = std::time::Instant::now();
                let reps = 3;
                for r in 0..reps {
                    std::hint::black_box(gp.suggest(&space, &history, n, &mut Rng::new(r)));
                }
                let ms = t.elapsed().as_secs_f64() * 1e3 / (reps as usize * n) as f64;
                println!(
                    "{} ({}-D): {ms:.1} ms per point, batch of {n}, 255 trials",
                    p.name(),
                    space.dims.len()
                );
            }
        }
    }
}
