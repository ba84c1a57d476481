//! Gaussian-process Bayesian optimisation (Jones, Schonlau and Welch 1998;
//! Snoek, Larochelle and Adams 2012) for one objective over float, log-float
//! and integer parameters, with constraints by the probability of
//! feasibility (Gardner et al. 2014; Gelbart, Snoek and Adams 2014). It is
//! what `auto` runs on such searches while the history is small enough for
//! an exact GP (see [`crate::study::ask`]).
//!
//! Model. Points live in the unit cube (log-floats on their log scale,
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
use super::Rng;
use nalgebra::{DMatrix, DVector};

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

const SQRT5: f64 = 2.236_067_977_499_79;
const JITTER: f64 = 1e-8;
/// Log-normal priors (mean, standard deviation of the log).
const SIGNAL_PRIOR: (f64, f64) = (0.0, 1.5);
const NOISE_PRIOR: (f64, f64) = (-9.21, 2.0); // ln 1e-4
const LENGTH_SD: f64 = 1.2;
/// Bounds of the log hyperparameters.
const LOG_LENGTH: (f64, f64) = (-5.3, 3.0); // 0.005 .. 20
const LOG_SIGNAL: (f64, f64) = (-4.6, 4.6); // 0.01 .. 100
const LOG_NOISE: (f64, f64) = (-18.4, -2.3); // 1e-8 .. 0.1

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

/// Buffers for predictions (kernel column and triangular solve).
#[derive(Default)]
struct Scratch {
    k: Vec<f64>,
    v: Vec<f64>,
}

/// An exact GP on standardised targets, its Cholesky factor kept by rows
/// so that fantasies can extend it.
struct Model {
    d: usize,
    /// Points, row-major n x d, in the unit cube.
    x: Vec<f64>,
    /// Standardised targets.
    z: Vec<f64>,
    mean: f64,
    scale: f64,
    inv_length2: Vec<f64>,
    signal: f64,
    noise: f64,
    /// Lower Cholesky factor of K + (noise + jitter) I: row i has i + 1
    /// entries.
    l: Vec<Vec<f64>>,
    /// K^-1 z.
    alpha: Vec<f64>,
}

impl Model {
    fn fit(d: usize, x: Vec<f64>, y: &[f64]) -> Model {
        let n = y.len();
        let mean = y.iter().sum::<f64>() / n as f64;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        let scale = if var > 1e-300 { var.sqrt() } else { 1.0 };
        let z: Vec<f64> = y.iter().map(|v| (v - mean) / scale).collect();
        let length_mean = (0.3 * (d as f64).sqrt()).ln();
        let mut theta0 = vec![length_mean; d];
        theta0.extend([0.0, NOISE_PRIOR.0]);
        let (lo, hi) = bounds(d);
        let (fx, fz) = fitting_subset(d, &x, &z);
        let objective = |t: &[f64]| neg_log_posterior(d, &fx, &fz, t, length_mean);
        let theta = lbfgs(objective, theta0.clone(), &lo, &hi, 50);
        // A fit that cannot factor (it should not: the noise is bounded
        // below) falls back to the start.
        let theta = if neg_log_posterior(d, &fx, &fz, &theta, length_mean).is_some() {
            theta
        } else {
            theta0
        };
        let mut model = Model {
            d,
            x,
            z,
            mean,
            scale,
            inv_length2: theta[..d].iter().map(|t| (-2.0 * t).exp()).collect(),
            signal: theta[d].exp(),
            noise: theta[d + 1].exp(),
            l: Vec::with_capacity(n + 16),
            alpha: Vec::new(),
        };
        model.factor();
        model
    }

    fn n(&self) -> usize {
        self.z.len()
    }

    fn standard(&self, y: f64) -> f64 {
        (y - self.mean) / self.scale
    }

    fn worst(&self) -> f64 {
        self.z.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    fn unstandard(&self, z: f64) -> f64 {
        z * self.scale + self.mean
    }

    fn kernel(&self, a: &[f64], b: &[f64]) -> f64 {
        let r2: f64 = a
            .iter()
            .zip(b)
            .zip(&self.inv_length2)
            .map(|((p, q), w)| (p - q) * (p - q) * w)
            .sum();
        let r = r2.sqrt();
        self.signal * (1.0 + SQRT5 * r + 5.0 / 3.0 * r2) * (-SQRT5 * r).exp()
    }

    /// The Cholesky factor, row by row (with a growing jitter if rounding
    /// makes a pivot non-positive), and alpha.
    fn factor(&mut self) {
        let n = self.n();
        self.l.clear();
        for i in 0..n {
            let xi = &self.x[i * self.d..(i + 1) * self.d];
            let col: Vec<f64> = (0..i)
                .map(|j| self.kernel(xi, &self.x[j * self.d..(j + 1) * self.d]))
                .collect();
            let row = self.row_for(&col, self.signal + self.noise + JITTER);
            self.l.push(row);
        }
        self.solve_alpha();
    }

    /// The new factor row of a point whose kernel against the current
    /// points is `col` and whose own variance is `diag`.
    fn row_for(&self, col: &[f64], diag: f64) -> Vec<f64> {
        let mut row = Vec::with_capacity(col.len() + 1);
        for (j, kj) in col.iter().enumerate() {
            let lj = &self.l[j];
            let s: f64 = row.iter().zip(&lj[..j]).map(|(a, b)| a * b).sum();
            row.push((kj - s) / lj[j]);
        }
        let rest = diag - row.iter().map(|v| v * v).sum::<f64>();
        row.push(rest.max(1e-10 * diag.max(1e-300)).sqrt());
        row
    }

    fn solve_alpha(&mut self) {
        let n = self.n();
        let mut w = vec![0.0; n];
        for i in 0..n {
            let s: f64 = self.l[i][..i].iter().zip(&w).map(|(a, b)| a * b).sum();
            w[i] = (self.z[i] - s) / self.l[i][i];
        }
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| self.l[j][i] * w[j]).sum();
            w[i] = (w[i] - s) / self.l[i][i];
        }
        self.alpha = w;
    }

    /// The posterior mean and variance (standardised units) at u.
    fn predict(&self, u: &[f64], s: &mut Scratch) -> (f64, f64) {
        let n = self.n();
        s.k.clear();
        s.k.extend((0..n).map(|i| self.kernel(u, &self.x[i * self.d..(i + 1) * self.d])));
        let mean: f64 = s.k.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        s.v.clear();
        for i in 0..n {
            let li = &self.l[i];
            let acc: f64 = li[..i].iter().zip(&s.v).map(|(a, b)| a * b).sum();
            s.v.push((s.k[i] - acc) / li[i]);
        }
        let explained: f64 = s.v.iter().map(|v| v * v).sum();
        let var = (self.signal - explained).max(1e-12 * self.signal);
        (mean, var)
    }

    /// ln P(value at u <= t) in the data's units.
    fn log_below(&self, u: &[f64], t: f64, s: &mut Scratch) -> f64 {
        let (mean, var) = self.predict(u, s);
        log_cdf((self.standard(t) - mean) / var.sqrt())
    }

    /// Adds u with the standardised value z (a fantasy), keeping the
    /// hyperparameters.
    fn believe(&mut self, u: &[f64], z: f64, s: &mut Scratch) {
        let n = self.n();
        s.k.clear();
        s.k.extend((0..n).map(|i| self.kernel(u, &self.x[i * self.d..(i + 1) * self.d])));
        let row = self.row_for(&s.k, self.signal + self.noise + JITTER);
        self.l.push(row);
        self.x.extend_from_slice(u);
        self.z.push(z);
        self.solve_alpha();
    }
}

/// The most points the hyperparameters are fitted on (each likelihood
/// evaluation is O(n^3)); the model itself conditions on every point.
const FIT_POINTS: usize = 96;

/// The points the hyperparameters are fitted on: all of them up to
/// [`FIT_POINTS`]; past that the best half by target (where the search
/// now works, so the lengthscales fit there) and an even stride through
/// the rest in trial order (the whole space).
fn fitting_subset(d: usize, x: &[f64], z: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = z.len();
    if n <= FIT_POINTS {
        return (x.to_vec(), z.to_vec());
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|a, b| z[*a].total_cmp(&z[*b]).then(a.cmp(b)));
    let best = FIT_POINTS / 2;
    let mut keep = vec![false; n];
    order[..best].iter().for_each(|&i| keep[i] = true);
    let rest: Vec<usize> = (0..n).filter(|&i| !keep[i]).collect();
    let want = FIT_POINTS - best;
    for k in 0..want {
        keep[rest[k * rest.len() / want]] = true;
    }
    let chosen: Vec<usize> = (0..n).filter(|&i| keep[i]).collect();
    let fx = chosen
        .iter()
        .flat_map(|&i| x[i * d..(i + 1) * d].iter().copied())
        .collect();
    let fz = chosen.iter().map(|&i| z[i]).collect();
    (fx, fz)
}

fn bounds(d: usize) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![LOG_LENGTH.0; d];
    let mut hi = vec![LOG_LENGTH.1; d];
    lo.extend([LOG_SIGNAL.0, LOG_NOISE.0]);
    hi.extend([LOG_SIGNAL.1, LOG_NOISE.1]);
    (lo, hi)
}

/// The negative log marginal likelihood minus the log priors, and its
/// gradient, at theta = (ln l_1 .. ln l_d, ln signal, ln noise); `None`
/// when K does not factor.
fn neg_log_posterior(
    d: usize,
    x: &[f64],
    z: &[f64],
    theta: &[f64],
    length_mean: f64,
) -> Option<(f64, Vec<f64>)> {
    let n = z.len();
    let inv2: Vec<f64> = theta[..d].iter().map(|t| (-2.0 * t).exp()).collect();
    let (signal, noise) = (theta[d].exp(), theta[d + 1].exp());
    let mut k = DMatrix::<f64>::zeros(n, n);
    // dk/d ln l_m = c_ij (x_im - x_jm)^2 / l_m^2, c_ij kept here.
    let mut c = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        k[(i, i)] = signal + noise + JITTER;
        for j in 0..i {
            let r2: f64 = (0..d)
                .map(|m| (x[i * d + m] - x[j * d + m]).powi(2) * inv2[m])
                .sum();
            let r = r2.sqrt();
            let e = (-SQRT5 * r).exp();
            let kij = signal * (1.0 + SQRT5 * r + 5.0 / 3.0 * r2) * e;
            let cij = signal * 5.0 / 3.0 * (1.0 + SQRT5 * r) * e;
            k[(i, j)] = kij;
            k[(j, i)] = kij;
            c[(i, j)] = cij;
        }
    }
    let chol = k.clone().cholesky()?;
    let zv = DVector::from_column_slice(z);
    let alpha = chol.solve(&zv);
    let log_det: f64 = chol
        .l_dirty()
        .diagonal()
        .iter()
        .map(|v| v.ln())
        .sum::<f64>();
    let mut value = 0.5 * zv.dot(&alpha) + log_det + 0.5 * n as f64 * (std::f64::consts::TAU).ln();
    // W = K^-1 - alpha alpha^T; the gradient is 0.5 tr(W dK).
    let kinv = chol.inverse();
    let mut grad = vec![0.0; d + 2];
    for i in 0..n {
        let wii = kinv[(i, i)] - alpha[i] * alpha[i];
        grad[d + 1] += 0.5 * wii * noise;
        grad[d] += 0.5 * wii * signal;
        for j in 0..i {
            let wij = kinv[(i, j)] - alpha[i] * alpha[j];
            // Both (i, j) and (j, i): the halves make one.
            grad[d] += wij * k[(i, j)];
            let cij = c[(i, j)];
            for m in 0..d {
                grad[m] += wij * cij * (x[i * d + m] - x[j * d + m]).powi(2) * inv2[m];
            }
        }
    }
    let mut prior = |idx: usize, (mu, sd): (f64, f64)| {
        let t = (theta[idx] - mu) / sd;
        value += 0.5 * t * t;
        grad[idx] += t / sd;
    };
    for m in 0..d {
        prior(m, (length_mean, LENGTH_SD));
    }
    prior(d, SIGNAL_PRIOR);
    prior(d + 1, NOISE_PRIOR);
    Some((value, grad))
}

/// Minimises f within the box [lo, hi] by L-BFGS (memory 6) with
/// projection onto the box and Armijo backtracking; stops when a step no
/// longer lowers f by a relative 1e-9 or after `iterations`.
fn lbfgs(
    f: impl Fn(&[f64]) -> Option<(f64, Vec<f64>)>,
    x0: Vec<f64>,
    lo: &[f64],
    hi: &[f64],
    iterations: usize,
) -> Vec<f64> {
    let project = |x: &mut [f64]| {
        for ((v, a), b) in x.iter_mut().zip(lo).zip(hi) {
            *v = v.clamp(*a, *b);
        }
    };
    let mut x = x0;
    project(&mut x);
    let Some((mut fx, mut g)) = f(&x) else {
        return x;
    };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
    let mut memory: Vec<(Vec<f64>, Vec<f64>, f64)> = Vec::new();
    for _ in 0..iterations {
        // Two-loop recursion: p = -H g.
        let mut q = g.clone();
        let mut coeffs = Vec::with_capacity(memory.len());
        for (s, y, rho) in memory.iter().rev() {
            let a = rho * dot(s, &q);
            q.iter_mut().zip(y).for_each(|(qi, yi)| *qi -= a * yi);
            coeffs.push(a);
        }
        let gamma = memory.last().map_or_else(
            || 1.0 / dot(&g, &g).sqrt().max(1e-12),
            |(s, y, _)| dot(s, y) / dot(y, y),
        );
        q.iter_mut().for_each(|v| *v *= gamma);
        for ((s, y, rho), a) in memory.iter().zip(coeffs.into_iter().rev()) {
            let b = rho * dot(y, &q);
            q.iter_mut().zip(s).for_each(|(qi, si)| *qi += (a - b) * si);
        }
        let mut p: Vec<f64> = q.iter().map(|v| -v).collect();
        // Not pushing through an active bound.
        for i in 0..p.len() {
            if (x[i] <= lo[i] && p[i] < 0.0) || (x[i] >= hi[i] && p[i] > 0.0) {
                p[i] = 0.0;
            }
        }
        if dot(&p, &g) >= 0.0 {
            // Not a descent direction: steepest descent instead.
            memory.clear();
            p = g
                .iter()
                .map(|v| -v / dot(&g, &g).sqrt().max(1e-12))
                .collect();
        }
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..20 {
            let mut xn: Vec<f64> = x.iter().zip(&p).map(|(a, b)| a + t * b).collect();
            project(&mut xn);
            if let Some((fn_, gn)) = f(&xn) {
                let step: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
                if fn_ <= fx + 1e-4 * dot(&g, &step) {
                    accepted = Some((xn, fn_, gn, step));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((xn, fn_, gn, s)) = accepted else {
            break;
        };
        let y: Vec<f64> = gn.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if sy > 1e-12 {
            memory.push((s, y, 1.0 / sy));
            if memory.len() > 6 {
                memory.remove(0);
            }
        }
        let done = (fx - fn_).abs() <= 1e-9 * (1.0 + fx.abs());
        (x, fx, g) = (xn, fn_, gn);
        if done {
            break;
        }
    }
    x
}

/// ln of E[max(0, -Z + z)] for a standard normal, i.e. ln(z Phi(z) +
/// phi(z)), finite for every z: below -6 by the asymptotic series of
/// the Mills ratio (1/z^2 - 3/z^4 + 15/z^6, relative error under 1e-3
/// there).
pub fn log_ei(z: f64) -> f64 {
    if z > -6.0 {
        let h = z * cdf(z) + pdf(z);
        h.max(1e-300).ln()
    } else {
        let z2 = z * z;
        log_pdf(z) + (1.0 / z2 - 3.0 / (z2 * z2) + 15.0 / (z2 * z2 * z2)).ln()
    }
}

/// ln Phi(z), finite for every z.
pub fn log_cdf(z: f64) -> f64 {
    if z > -6.0 {
        cdf(z).max(1e-300).ln()
    } else {
        // Phi(z) = phi(z) / |z| (1 - 1/z^2 + 3/z^4 - ...).
        let z2 = z * z;
        log_pdf(z) - (-z).ln() + (1.0 - 1.0 / z2 + 3.0 / (z2 * z2)).ln()
    }
}

fn log_pdf(z: f64) -> f64 {
    -0.5 * z * z - 0.918_938_533_204_672_8
}

fn pdf(z: f64) -> f64 {
    log_pdf(z).exp()
}

/// Phi(z) through erfc (Chebyshev fit, relative error under 1.2e-7
/// everywhere, Press et al., Numerical Recipes 6.2).
pub fn cdf(z: f64) -> f64 {
    0.5 * erfc(-z * std::f64::consts::FRAC_1_SQRT_2)
}

fn erfc(x: f64) -> f64 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.5 * a);
    let poly = -a * a - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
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
    fn the_normal_tails_are_finite_and_match_the_direct_forms() {
        // Phi(1.96) = 0.9750021; Phi(-1.96) = 0.0249979.
        assert!((cdf(1.96) - 0.975_002_1).abs() < 2e-7);
        assert!((cdf(-1.96) - 0.024_997_9).abs() < 2e-7);
        // Either side of the switch to the series, the forms agree.
        for z in [-6.0 + 1e-9, -6.0 - 1e-9] {
            assert!((log_cdf(z) - (cdf(z)).ln()).abs() < 1e-3, "{z}");
            let direct = (z * cdf(z) + pdf(z)).ln();
            assert!(
                (log_ei(z) - direct).abs() < 2e-2,
                "{z}: {} {direct}",
                log_ei(z)
            );
        }
        assert!(log_ei(-40.0).is_finite() && log_cdf(-40.0).is_finite());
        // EI of z = 0 is phi(0).
        assert!((log_ei(0.0) - pdf(0.0).ln()).abs() < 1e-7);
    }

    #[test]
    fn the_likelihood_gradient_matches_finite_differences() {
        let mut rng = Rng::new(7);
        let (d, n) = (3, 12);
        let x: Vec<f64> = (0..n * d).map(|_| rng.uniform()).collect();
        let z: Vec<f64> = (0..n)
            .map(|i| (5.0 * x[i * d]).sin() + x[i * d + 1] * x[i * d + 2])
            .collect();
        let theta = vec![-0.9, -0.3, 0.2, 0.1, -6.0];
        let (_, g) = neg_log_posterior(d, &x, &z, &theta, -1.0).unwrap();
        for i in 0..theta.len() {
            let h = 1e-5;
            let (mut a, mut b) = (theta.clone(), theta.clone());
            a[i] += h;
            b[i] -= h;
            let fd = (neg_log_posterior(d, &x, &z, &a, -1.0).unwrap().0
                - neg_log_posterior(d, &x, &z, &b, -1.0).unwrap().0)
                / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{i}: {fd} vs {}",
                g[i]
            );
        }
    }

    #[test]
    fn the_posterior_interpolates_and_a_fantasy_extends_the_same_factor() {
        let mut rng = Rng::new(3);
        let d = 2;
        let x: Vec<f64> = (0..20 * d).map(|_| rng.uniform()).collect();
        let y: Vec<f64> = (0..20)
            .map(|i| (3.0 * x[i * d]).cos() + x[i * d + 1])
            .collect();
        let mut m = Model::fit(d, x.clone(), &y);
        let mut s = Scratch::default();
        for i in 0..20 {
            let (mean, var) = m.predict(&x[i * d..(i + 1) * d], &mut s);
            let back = mean * m.scale + m.mean;
            assert!((back - y[i]).abs() < 1e-2, "{i}: {back} vs {}", y[i]);
            assert!(var < 1e-2);
        }
        // The factor extended row by row equals the factor built afresh.
        let u = [0.31, 0.77];
        let (before, _) = m.predict(&u, &mut s);
        m.believe(&u, before, &mut s);
        let grown = m.l.clone();
        m.factor();
        for (a, b) in grown.iter().flatten().zip(m.l.iter().flatten()) {
            assert!((a - b).abs() < 1e-9);
        }
        let (mean, var) = m.predict(&u, &mut s);
        // Believing the mean leaves it, and removes the variance there.
        assert!(
            (mean - before).abs() < 1e-6 && var < 1e-3,
            "{mean} {before} {var}"
        );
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
