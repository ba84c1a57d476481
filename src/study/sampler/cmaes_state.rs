//! The CMA-ES of [`super::cmaes`] in the unit cube: the strategy
//! parameters for a dimension and population, the coordinates it models
//! (floors on integer coordinates), one generation's update of the mean,
//! the evolution paths, the step size and C (rank-one and rank-mu, Hansen
//! 2016), the lazy eigendecomposition, the stopping tests and the IPOP
//! restart. The choices and their reasons are in `cmaes.rs`'s opening
//! comment; this file is what a replay steps through.

use super::adaptive::{Dim, Observed, Space};
use super::Rng;
use crate::numeric::symmetric_eigen;
use nalgebra::DMatrix;

/// Draws of a sample outside the unit cube before it is clipped.
pub(super) const RESAMPLE_TRIES: usize = 10;
/// Floor on an integer coordinate's standard deviation, in cells.
pub(super) const INT_MARGIN: f64 = 0.2;
/// Stop when sigma * max sqrt eigenvalue of C falls below this.
pub(super) const TOL_X: f64 = 1e-12;
/// Stop when the condition number of C exceeds this.
pub(super) const MAX_CONDITION: f64 = 1e14;
/// Stop when the recent best values span less than this (relative).
pub(super) const TOL_FUN: f64 = 1e-12;
/// The largest population the restarts grow to.
pub(super) const MAX_LAMBDA: usize = 1 << 16;

/// A trial's rank: (0, objective) when feasible, (1, violation) when
/// infeasible, (2, 0) when failed; lower is better (all finite).
pub(super) type Rank = (u8, f64);

pub(super) fn rank(o: &Observed) -> Rank {
    match o.values.as_deref().and_then(|v| v.first()) {
        Some(f) if f.is_finite() && o.violation.is_finite() => {
            if o.violation > 0.0 {
                (1, o.violation)
            } else {
                (0, *f)
            }
        }
        _ => (2, 0.0),
    }
}

/// A key whose integer order is the order of (rank, index): the class,
/// then the value's bits in IEEE total order, then the index (< 2^32).
pub(super) fn sort_key(r: &Rank, index: usize) -> u128 {
    let bits = r.1.to_bits();
    let ordered = if bits >> 63 == 1 {
        !bits
    } else {
        bits | 1 << 63
    };
    (r.0 as u128) << 96 | (ordered as u128) << 32 | index as u128
}

/// The strategy parameters for dimension d and population lambda.
#[derive(Clone)]
pub(super) struct Params {
    pub(super) lambda: usize,
    pub(super) mu: usize,
    pub(super) w: Vec<f64>,
    pub(super) c_sigma: f64,
    pub(super) d_sigma: f64,
    pub(super) c_c: f64,
    pub(super) c_1: f64,
    pub(super) c_mu: f64,
    pub(super) chi_n: f64,
}

impl Params {
    pub(super) fn new(d: usize, lambda: usize) -> Self {
        let n = d as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let w: Vec<f64> = raw.iter().map(|v| v / total).collect();
        let mu_eff = 1.0 / w.iter().map(|v| v * v).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (n + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (n + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / n) / (n + 4.0 + 2.0 * mu_eff / n);
        let c_1 = 2.0 / ((n + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((n + 2.0).powi(2) + mu_eff));
        let chi_n = n.sqrt() * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));
        Params {
            lambda,
            mu,
            w,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
        }
    }
}

/// Whether CMA-ES models a dimension: not a categorical one, nor one with
/// a single value (its variance would only decay).
pub(super) fn modelled(d: &Dim) -> bool {
    match d {
        Dim::Float { lo, hi, .. } => hi > lo,
        Dim::Int { lo, hi } => hi > lo,
        Dim::Choice(_) => false,
    }
}

/// The modelled coordinates: the space's index, the dimension, and the
/// floor on the standard deviation (0 for floats).
pub(super) struct Model<'a> {
    pub(super) dims: Vec<(usize, &'a Dim, f64)>,
}

impl<'a> Model<'a> {
    pub(super) fn of(space: &'a Space) -> Self {
        let dims = space
            .dims
            .iter()
            .enumerate()
            .filter(|(_, d)| modelled(d))
            .map(|(i, d)| {
                let floor = match d.levels() {
                    Some(cells) => INT_MARGIN / cells.max(1) as f64,
                    None => 0.0,
                };
                (i, d, floor)
            })
            .collect();
        Model { dims }
    }

    /// The unit coordinates of a stored point (`None` if it has none).
    pub(super) fn unit(&self, x: &[f64], out: &mut [f64]) -> bool {
        for (o, (i, dim, _)) in out.iter_mut().zip(&self.dims) {
            let u = match (x.get(*i), *dim) {
                // Dim::to_unit written out for the common case, as every
                // selected member's every coordinate comes here.
                (Some(&v), &Dim::Float { lo, hi, log: false }) if hi > lo => {
                    ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
                }
                (Some(v), _) => dim.to_unit(*v),
                (None, _) => f64::NAN,
            };
            if !u.is_finite() {
                return false;
            }
            *o = u;
        }
        true
    }
}

/// Buffers reused across the generations of a replay.
#[derive(Default)]
pub(super) struct Work {
    pub(super) ys: Vec<f64>,
    pub(super) ranks: Vec<Rank>,
    pub(super) keys: Vec<u128>,
    pub(super) order: Vec<usize>,
    pub(super) y_w: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) inv_scale: Vec<f64>,
}

/// The distribution and the bookkeeping of the current run.
#[derive(Clone)]
pub(super) struct State {
    pub(super) p: Params,
    pub(super) m: Vec<f64>,
    pub(super) sigma: f64,
    pub(super) c: DMatrix<f64>,
    /// Eigenvectors of C (columns) and the square roots of its eigenvalues.
    pub(super) b: DMatrix<f64>,
    pub(super) diag_d: Vec<f64>,
    pub(super) inv_sqrt_c: DMatrix<f64>,
    /// C^(1/2) = B D B^T, which samples are drawn through (set by
    /// [`State::refresh`]).
    pub(super) sqrt_c: DMatrix<f64>,
    pub(super) p_c: Vec<f64>,
    pub(super) p_sigma: Vec<f64>,
    /// The integer margin factors a_i (1 for floats).
    pub(super) a: Vec<f64>,
    /// A buffer for [`symmetric_eigen`] (`crate::numeric`).
    pub(super) work: Vec<f64>,
    /// Generations since B, D and C^(-1/2) were last computed, and how
    /// many may pass before they are again (see [`lazy_gap`]).
    pub(super) stale: usize,
    pub(super) gap: f64,
    /// Generations since the last restart, the restarts so far.
    pub(super) generation: usize,
    pub(super) restarts: usize,
    /// Generations replayed over all runs.
    pub(super) replayed: usize,
    pub(super) best: Rank,
    pub(super) best_generation: usize,
    pub(super) bests: Vec<Rank>,
    pub(super) stop: bool,
}

impl State {
    pub(super) fn new(model: &Model, lambda: usize, m: Vec<f64>, sigma: f64) -> Self {
        let d = m.len();
        let mut s = State {
            p: Params::new(d, lambda),
            m,
            sigma,
            c: DMatrix::identity(d, d),
            b: DMatrix::identity(d, d),
            diag_d: vec![1.0; d],
            inv_sqrt_c: DMatrix::identity(d, d),
            sqrt_c: DMatrix::identity(d, d),
            p_c: vec![0.0; d],
            p_sigma: vec![0.0; d],
            a: vec![1.0; d],
            work: Vec::new(),
            stale: 0,
            gap: lazy_gap(d, lambda),
            generation: 0,
            restarts: 0,
            replayed: 0,
            best: (3, 0.0),
            best_generation: 0,
            bests: Vec::new(),
            stop: false,
        };
        s.margins(model);
        s
    }

    pub(super) fn margins(&mut self, model: &Model) {
        for (i, (_, _, floor)) in model.dims.iter().enumerate() {
            let sd = self.sigma * self.c[(i, i)].sqrt();
            self.a[i] = if sd > 0.0 { (floor / sd).max(1.0) } else { 1.0 };
        }
    }

    /// One complete generation: rank, recombine, adapt, check for a stop.
    pub(super) fn generation(&mut self, model: &Model, members: &[Observed], ws: &mut Work) {
        let d = self.m.len();
        let lambda = members.len();
        ws.ranks.clear();
        ws.ranks.extend(members.iter().map(rank));
        ws.keys.clear();
        ws.keys
            .extend(ws.ranks.iter().enumerate().map(|(k, r)| sort_key(r, k)));
        let mu = self.p.mu;
        let flat_at = ((0.7 * lambda as f64).ceil() as usize).clamp(mu, lambda) - 1;
        // Only the mu best in order and the flat_at-th are needed: two
        // selections and a sort of the mu best (the keys are distinct, so
        // these are the entries a full sort would put there).
        ws.keys.select_nth_unstable(flat_at);
        if mu > 0 && mu - 1 < flat_at {
            ws.keys[..flat_at].select_nth_unstable(mu - 1);
        }
        ws.keys[..mu].sort_unstable();
        ws.order.clear();
        ws.order
            .extend(ws.keys[..mu].iter().map(|key| *key as u32 as usize));
        let ranks = &ws.ranks;
        let flat = ranks[ws.keys[flat_at] as u32 as usize];

        let gen_best = ranks[ws.order[0]];
        if gen_best < self.best {
            self.best = gen_best;
            self.best_generation = self.generation;
        }
        self.bests.push(gen_best);

        // Selection: the mu best, never a failed trial; their y in rank
        // order, each clipped to the Mahalanobis length `clip`.
        let selected = ws.order.iter().take_while(|k| ranks[**k].0 < 2).count();
        ws.ys.resize(selected * d, 0.0);
        ws.z.resize(d, 0.0);
        ws.y_w.resize(d, 0.0);
        let clip = (d as f64).sqrt() + 2.0 * d as f64 / (d as f64 + 2.0);
        ws.inv_scale.clear();
        ws.inv_scale
            .extend(self.a.iter().map(|a| 1.0 / (self.sigma * a)));
        for (y, k) in ws.ys.chunks_exact_mut(d.max(1)).zip(&ws.order) {
            if !model.unit(&members[*k].x, y) {
                y.copy_from_slice(&self.m);
            }
            for ((yi, mi), scale) in y.iter_mut().zip(&self.m).zip(&ws.inv_scale) {
                *yi = (*yi - mi) * scale;
            }
            let norm = mahalanobis(&self.inv_sqrt_c, y, &mut ws.z);
            if norm > clip {
                y.iter_mut().for_each(|v| *v *= clip / norm);
            }
        }
        if selected > 0 {
            self.update(&ws.ys, &mut ws.y_w, &mut ws.z);
            self.margins(model);
        }
        self.generation += 1;
        self.replayed += 1;
        self.stop |= self.should_stop(ranks, gen_best == flat);
    }

    /// The tutorial's updates from the selected members' y, best first,
    /// with weights w_i (renormalised when failures left fewer than mu):
    ///   y_w     = sum w_i y_i,   m <- m + sigma y_w   (c_m = 1)
    ///   p_sigma <- (1 - c_sigma) p_sigma
    ///              + sqrt(c_sigma (2 - c_sigma) mu_eff) C^(-1/2) y_w
    ///   p_c     <- (1 - c_c) p_c + h_sigma sqrt(c_c (2 - c_c) mu_eff) y_w
    ///   C       <- (1 + c_1 delta(h_sigma) - c_1 - c_mu) C
    ///              + c_1 p_c p_c^T + c_mu sum w_i y_i y_i^T
    ///   sigma   <- sigma exp((c_sigma / d_sigma) (|p_sigma| / E|N(0, I)| - 1))
    /// (the mean step goes through the integer margin factors a_i).
    pub(super) fn update(&mut self, ys: &[f64], y_w: &mut [f64], z: &mut [f64]) {
        let d = self.m.len();
        let n = d as f64;
        let p = &self.p;
        let selected = ys.len() / d;
        let scale = 1.0 / p.w[..selected].iter().sum::<f64>();
        let w = |j: usize| p.w[j] * scale;
        let mu_eff = 1.0 / (0..selected).map(|j| w(j) * w(j)).sum::<f64>();
        y_w.fill(0.0);
        for (j, y) in ys.chunks_exact(d).enumerate() {
            y_w.iter_mut().zip(y).for_each(|(v, yi)| *v += w(j) * yi);
        }
        // Mean (c_m = 1), through the margin factors the samples used.
        for ((mi, ai), yi) in self.m.iter_mut().zip(&self.a).zip(y_w.iter()) {
            *mi += self.sigma * ai * yi;
        }
        // Step-size path and the stall indicator h_sigma.
        mahalanobis(&self.inv_sqrt_c, y_w, z);
        let cs = p.c_sigma;
        let ks = (cs * (2.0 - cs) * mu_eff).sqrt();
        for (ps, zi) in self.p_sigma.iter_mut().zip(z.iter()) {
            *ps = (1.0 - cs) * *ps + ks * zi;
        }
        let ps_norm = self.p_sigma.iter().map(|v| v * v).sum::<f64>().sqrt();
        let exponent = (2 * (self.generation + 1)).min(i32::MAX as usize) as i32;
        let h_sigma =
            ps_norm / (1.0 - (1.0 - cs).powi(exponent)).sqrt() < (1.4 + 2.0 / (n + 1.0)) * p.chi_n;
        // Covariance path and the rank-one plus rank-mu update of C.
        let cc = p.c_c;
        let kc = if h_sigma {
            (cc * (2.0 - cc) * mu_eff).sqrt()
        } else {
            0.0
        };
        for (pc, yi) in self.p_c.iter_mut().zip(y_w.iter()) {
            *pc = (1.0 - cc) * *pc + kc * yi;
        }
        let delta = if h_sigma { 0.0 } else { cc * (2.0 - cc) };
        let keep = 1.0 - p.c_1 - p.c_mu + p.c_1 * delta;
        // On the lower triangle (column l, rows l..d), then mirrored.
        let c = self.c.as_mut_slice();
        for (l, col) in c.chunks_exact_mut(d).enumerate() {
            let s = p.c_1 * self.p_c[l];
            for (v, pi) in col[l..].iter_mut().zip(&self.p_c[l..]) {
                *v = keep * *v + s * pi;
            }
        }
        for (j, y) in ys.chunks_exact(d).enumerate() {
            let wj = p.c_mu * w(j);
            for (l, col) in c.chunks_exact_mut(d).enumerate() {
                let s = wj * y[l];
                col[l..]
                    .iter_mut()
                    .zip(&y[l..])
                    .for_each(|(v, yi)| *v += s * yi);
            }
        }
        for i in 0..d {
            for l in 0..i {
                self.c[(l, i)] = self.c[(i, l)];
            }
        }
        // Step size (a change of more than e per generation is capped).
        self.sigma *= ((cs / p.d_sigma) * (ps_norm / p.chi_n - 1.0))
            .min(1.0)
            .exp();
        if !self.c.iter().all(|v| v.is_finite()) {
            self.stop = true;
            return;
        }
        self.stale += 1;
        if self.stale as f64 > self.gap {
            self.decompose();
        }
    }

    /// B, D and C^(-1/2) of the current C if they are older (sampling
    /// draws from C itself).
    pub(super) fn refresh(&mut self) {
        if self.stale > 0 {
            self.decompose();
        }
        let d = self.m.len();
        let root = self.sqrt_c.as_mut_slice();
        root.fill(0.0);
        for (col, dk) in self.b.as_slice().chunks_exact(d).zip(&self.diag_d) {
            for (row, ci) in root.chunks_exact_mut(d).zip(col) {
                let s = ci * dk;
                row.iter_mut().zip(col).for_each(|(r, cl)| *r += s * cl);
            }
        }
    }

    /// B, D and C^(-1/2) from C ([`symmetric_eigen`]); a stop when C is
    /// degenerate.
    pub(super) fn decompose(&mut self) {
        let d = self.m.len();
        self.stale = 0;
        if !self.c.iter().all(|v| v.is_finite()) {
            self.stop = true;
            return;
        }
        let mut eigenvalues = std::mem::take(&mut self.diag_d);
        let mut work = std::mem::take(&mut self.work);
        work.resize(d * (d + 3), 0.0);
        let settled = symmetric_eigen(
            self.c.as_slice(),
            self.b.as_mut_slice(),
            &mut eigenvalues,
            &mut work,
        );
        self.work = work;
        if !settled {
            self.diag_d = eigenvalues;
            self.stop = true;
            return;
        }
        let lo = eigenvalues.iter().fold(f64::INFINITY, |a, &e| a.min(e));
        let hi = eigenvalues.iter().fold(f64::NEG_INFINITY, |a, &e| a.max(e));
        self.diag_d = eigenvalues;
        if lo.is_nan() || lo <= 0.0 || hi / lo > MAX_CONDITION {
            self.stop = true;
            return;
        }
        for dk in self.diag_d.iter_mut() {
            *dk = dk.sqrt();
        }
        // C^(-1/2) = B D^(-1) B^T, a sum over the eigenvectors (columns).
        let inv = self.inv_sqrt_c.as_mut_slice();
        inv.fill(0.0);
        for (col, dk) in self.b.as_slice().chunks_exact(d).zip(&self.diag_d) {
            for (row, ci) in inv.chunks_exact_mut(d).zip(col) {
                let s = ci / dk;
                row.iter_mut().zip(col).for_each(|(r, cl)| *r += s * cl);
            }
        }
    }

    pub(super) fn should_stop(&self, ranks: &[Rank], flat: bool) -> bool {
        let d = self.m.len() as f64;
        let lambda = self.p.lambda;
        let max_d = self.diag_d.iter().fold(0.0f64, |a, b| a.max(*b));
        let tol_x = self.sigma * max_d < TOL_X;
        let finite = self.sigma.is_finite() && self.m.iter().all(|v| v.is_finite());
        let window = 10 + (30.0 * d / lambda as f64).ceil() as usize;
        let stagnant = self.generation - 1 - self.best_generation >= window;
        let tol_fun = self.generation >= window && {
            let recent = &self.bests[self.bests.len() - window..];
            let values = recent.iter().chain(ranks.iter());
            let (mut lo, mut hi, mut feasible) = (f64::INFINITY, f64::NEG_INFINITY, true);
            for r in values {
                feasible &= r.0 == 0;
                lo = lo.min(r.1);
                hi = hi.max(r.1);
            }
            feasible && hi - lo < TOL_FUN * lo.abs().max(1.0)
        };
        !finite || tol_x || flat || stagnant || tol_fun
    }

    /// IPOP: a larger population, a new mean, sigma0 and a fresh C.
    /// (`ipop_factor`, `seed` and `sigma0` are the sampler's settings.)
    pub(super) fn restart(&mut self, model: &Model, ipop_factor: usize, seed: u64, sigma0: f64) {
        let lambda = self.p.lambda;
        let grown = lambda.saturating_mul(ipop_factor.max(1)).min(MAX_LAMBDA);
        let mut rng = Rng::new(seed ^ restart_salt(self.restarts + 1));
        let m = self.m.iter().map(|_| rng.uniform()).collect();
        let (restarts, replayed) = (self.restarts + 1, self.replayed);
        *self = State::new(model, grown, m, sigma0);
        self.restarts = restarts;
        self.replayed = replayed;
    }

    /// One sample of N(m, sigma^2 a C a) in the cube, into `u`.
    pub(super) fn draw(&self, rng: &mut Rng, z: &mut [f64], u: &mut [f64]) {
        let d = self.m.len();
        for _ in 0..=RESAMPLE_TRIES {
            for zk in z.iter_mut() {
                *zk = rng.normal();
            }
            u.fill(0.0);
            for (col, zk) in self.sqrt_c.as_slice().chunks_exact(d).zip(z.iter()) {
                u.iter_mut().zip(col).for_each(|(ui, ci)| *ui += ci * zk);
            }
            for ((ui, mi), ai) in u.iter_mut().zip(&self.m).zip(&self.a) {
                *ui = mi + self.sigma * ai * *ui;
            }
            if u.iter().all(|v| (0.0..=1.0).contains(v)) {
                return;
            }
        }
        u.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    }
}

/// ||C^(-1/2) y||, leaving C^(-1/2) y in z.
pub(super) fn mahalanobis(inv_sqrt_c: &DMatrix<f64>, y: &[f64], z: &mut [f64]) -> f64 {
    let d = y.len();
    let mut sq = 0.0;
    for (zi, row) in z.iter_mut().zip(inv_sqrt_c.as_slice().chunks_exact(d)) {
        *zi = row.iter().zip(y).map(|(a, b)| a * b).sum();
        sq += *zi * *zi;
    }
    sq.sqrt()
}

/// How many generations B, D and C^(-1/2) may lag behind C: more than
/// 0.5 / (d (c_1 + c_mu)) generations pass between two decompositions, the
/// gap of Hansen's purecma (`lazy_gap_evals` = 0.5 d lambda / ((c_1 +
/// c_mu) d^2) evaluations), chosen there so that the decomposition costs
/// no more than the rest of an update; as C moves by at most c_1 + c_mu a
/// generation, it stays close to the C the decomposition is of.
pub(super) fn lazy_gap(d: usize, lambda: usize) -> f64 {
    let p = Params::new(d, lambda);
    0.5 / (d.max(1) as f64 * (p.c_1 + p.c_mu))
}

/// What the seed is xor-ed with for restart r (> 0), so that each draws
/// its own stream (the startup design has `cmaes::STARTUP_SALT`).
pub(super) fn restart_salt(r: usize) -> u64 {
    (r as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ 0x1656_67B1_9E37_79F9
}
