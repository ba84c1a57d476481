//! A multivariate tree-structured Parzen estimator (TPE): Bergstra,
//! Bardenet, Bengio and Kégl 2011, "Algorithms for Hyper-Parameter
//! Optimization" (NeurIPS 24), in the multivariate form and with the
//! components that Watanabe 2023, "Tree-structured Parzen Estimator:
//! Understanding Its Algorithm Components and Why They Matter"
//! (arXiv:2304.11127), takes apart and Optuna ships. Section numbers are
//! Watanabe's.
//!
//! TPE never models the objective y(x). It splits the finished trials
//! into a small good group and the rest, fits one density to each, l(x)
//! to the good and g(x) to the bad, and suggests where l(x) / g(x) is
//! largest: Bergstra et al. show that this ratio ranks points as the
//! expected improvement over the split's threshold does (sec. 2).
//!
//! Split (sec. 3.1). Of N completed trials (failed ones, and those with a
//! non-finite objective or violation, do not count), the good group holds
//! gamma(N) = min(ceil(N / 10), 25), Optuna's default: feasible trials by
//! objective first, then infeasible ones by total violation. A failed
//! trial is always bad, so g learns where trials fail. With several
//! objectives the feasible trials fill the group front by front (the
//! fronts of [`super::adaptive::fronts`]), the front that does not fit is
//! cut by crowding distance (the most isolated first, its two ends
//! always), and infeasible trials follow by violation, as under
//! constrained domination. Ties go to the earlier trial.
//!
//! Estimators (sec. 3.2-3.4). l and g are mixtures over their group of
//! product kernels across the D dimensions, in the unit cube of
//! [`Dim::to_unit`] (log scales are linear there), plus a prior kernel of
//! weight 1 centred at 0.5 with bandwidth 1. A float has a Gaussian kernel
//! truncated to [0, 1]; the group's kernels share a Scott-type bandwidth,
//! sigma = b n^(-1 / (D + 4)) for a group of n, within [0.01, 1] (0.01 is
//! Watanabe's minimum). Optuna's multivariate rule has b = 0.2 and the
//! "magic clip" floor 1 / min(100, n + 2); b = 0.1 with the floor 0.01
//! (`Tpe::bandwidth`) measured better on all four test problems: in
//! development runs over 40 seeds, TPE's share of the pairs it wins
//! against random rose from 77 to 91 % on Branin at 60 trials and from 68
//! to 84 % on Gramacy at 100 (`measure_batch_modes` prints b = 0.2 beside
//! the default).
//!
//! An integer is a discretised float: the same kernel with a bandwidth of
//! at least half a cell, samples snapped to the cell's centre (a legal
//! integer) and the density read there (the midpoint rule for the cell's
//! mass, within a few percent at that floor; the cell width cancels in
//! l / g). A category has Optuna's Aitchison-Aitken-type kernel: mass 1 on
//! the observed category plus a = 1 / (n + 1) on each, normalised; its
//! prior is uniform. Observations weigh 1 in l (with several objectives
//! too, where Optuna weighs by hypervolume contribution); in g they take
//! Optuna's ramp, 1 for the latest 25 and rising linearly from 1 / n for
//! the older ones, so early exploration counts less once the history is
//! long.
//!
//! Acquisition (sec. 3.5): `candidates` points drawn from l; the one with
//! the largest log l(x) - log g(x) is suggested.
//!
//! Batches. [`BatchMode::ConstantLiar`] adds each suggested point to g as
//! a failed trial (weight 1, g's bandwidth kept) before the next is drawn,
//! so a batch spreads out; [`BatchMode::Independent`] draws every point of
//! the batch from the same l and g with fresh candidates. The liar is the
//! default from `measure_batch_modes`: at worst a little behind (it wins
//! 41 % of the pairs of 40 seeds, Branin at batch 4 and 80 trials), it is
//! clearly ahead early in a run at batches of 8 and 16 (76 % and 66 % on
//! Branin at 40 trials), and level on Hartmann-6 (43 to 55 %).
//!
//! Start-up. While fewer than `startup` trials have finished, the batch is
//! a Latin hypercube of max(startup, finished + n) strata per dimension
//! that takes, in each dimension, the strata the history fills least, so
//! successive start-up batches extend one design instead of repeating.
//!
//! Cost. A group's kernels share their bandwidths, so a kernel's log
//! density is a constant (its weight, its truncation and -h c^2, with
//! h = 1 / (2 sigma^2), computed once per call) plus x times 2 h c in each
//! Gaussian dimension, plus -h x^2, which every kernel shares: g is a flat
//! dimension-major array swept once per candidate by one multiply-add per
//! kernel and dimension, then a branch-free exponential. The truncation
//! terms are branch-free as well (the tail beyond 5.5 sigma, under the
//! tail formula's own error of 1.5e-7, counts as 0, so that of the far
//! bound is mostly not computed). Both loops vectorise, and run compiled
//! for AVX2 where the processor has it, with the same results bit for bit
//! ([`crate::numeric::has_avx2`]). Past [`max_bad`] bad trials g is thinned ([`thin`]):
//! 2048 up to 8 dimensions, fewer beyond, as kernels times dimensions set
//! the cost. With two objectives the split sorts only the points that the
//! fronts of the latest 1024 leave ([`pareto_best_2d`]), about O(N), not
//! O(N x front). None of this changes a suggestion beyond rounding except
//! the thinning in more than 8 dimensions (`measure_suggestion_cost`
//! prints the cost at 10 000 trials).

use super::adaptive::{Dim, Observed, Sampler, Space};
use super::tpe_split::{good_group, MAX_GOOD};
#[cfg(test)]
use super::tpe_split::{pareto_best, pareto_best_2d};
use super::Rng;

/// How the points of one batch are kept apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BatchMode {
    /// Each suggested point joins g as a failed trial before the next.
    ConstantLiar,
    /// Every point from the same l and g, each with fresh candidates.
    Independent,
}

/// The TPE sampler's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Tpe {
    /// Space-filling trials before the model takes over (10).
    pub startup: usize,
    /// Candidates drawn from l per suggested point (24; at least 1).
    pub candidates: usize,
    /// How a batch's points are kept apart (the constant liar).
    pub batch_mode: BatchMode,
    /// The Scott-type bandwidth constant b in the unit cube (0.1).
    pub bandwidth: f64,
}

impl Default for Tpe {
    fn default() -> Self {
        Tpe {
            startup: 10,
            candidates: 24,
            batch_mode: BatchMode::ConstantLiar,
            bandwidth: 0.1,
        }
    }
}

/// The most kernels g keeps from the history (see [`thin`]) in up to 8
/// dimensions; in more, g keeps `MAX_BAD * 8 / D` (at least 64), so that
/// kernels times dimensions, which a suggestion's cost follows, stay
/// bounded ([`max_bad`]).
const MAX_BAD: usize = 2048;
/// Watanabe's minimum bandwidth in the unit cube.
const MIN_BANDWIDTH: f64 = 0.01;
const PRIOR_WEIGHT: f64 = 1.0;
const LN_SQRT_TAU: f64 = 0.918_938_533_204_672_8;

pub use super::tpe_split::gamma;

impl Sampler for Tpe {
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
        let dims = &space.dims;
        if history.len() < self.startup || dims.is_empty() || n == 0 {
            return latin_hypercube(space, history, n, self.startup, rng);
        }
        // The split reads the outcomes of all trials; only the trials that
        // become kernels (at most MAX_GOOD + max_bad) are read for their
        // coordinates, and one with a non-finite coordinate (which no
        // sampler suggests) is left out of both groups.
        let usable: Vec<&Observed> = history.iter().filter(|t| t.x.len() == dims.len()).collect();
        let mut good = good_group(&usable);
        let mut is_good = vec![false; usable.len()];
        good.iter().for_each(|&i| is_good[i] = true);
        good.retain(|&i| all_finite(&usable[i].x));
        let bad: Vec<usize> = (0..usable.len()).filter(|&i| !is_good[i]).collect();
        let liar = self.batch_mode == BatchMode::ConstantLiar;
        let b = self.bandwidth;
        let l = Parzen::new(dims, b, &usable, &good, &vec![1.0; good.len()], 0);
        let (bad, weights) = thin(bad, max_bad(dims.len()));
        let (bad, weights): (Vec<usize>, Vec<f64>) = (bad.into_iter().zip(weights))
            .filter(|(i, _)| all_finite(&usable[*i].x))
            .unzip();
        let lies = if liar { n } else { 0 };
        let mut g = Parzen::new(dims, b, &usable, &bad, &weights, lies);

        let mut scratch = vec![0.0; l.cap.max(g.cap)];
        let (mut cand, mut best) = (vec![0.0; dims.len()], vec![0.0; dims.len()]);
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let mut best_score = f64::NEG_INFINITY;
            for c in 0..self.candidates.max(1) {
                l.sample(rng, &mut cand);
                let score = l.log_pdf(&cand, &mut scratch) - g.log_pdf(&cand, &mut scratch);
                if c == 0 || score > best_score {
                    best_score = score;
                    best.copy_from_slice(&cand);
                }
            }
            if liar {
                g.push(&best, 1.0);
            }
            let x: Vec<f64> = dims
                .iter()
                .zip(&best)
                .map(|(d, u)| from_model(d, *u))
                .collect();
            out.push(space.legal(&x));
        }
        out
    }
}

/// Whether every value is finite, without the early exit of `all`, so
/// that the loop vectorises.
fn all_finite(x: &[f64]) -> bool {
    x.iter().fold(true, |ok, v| ok & v.is_finite())
}

/// Appends x in the model's coordinates: the unit cube for floats and
/// integers (cell centres), the category's index for choices.
fn to_model(dims: &[Dim], x: &[f64], out: &mut Vec<f64>) {
    for (d, v) in dims.iter().zip(x) {
        out.push(match *d {
            // d.to_unit(d.legal(v)) for a finite v, written out for the
            // common case, as every kernel's every coordinate comes here.
            Dim::Float { lo, hi, log: false } if hi > lo => {
                ((v.clamp(lo, hi) - lo) / (hi - lo)).clamp(0.0, 1.0)
            }
            Dim::Choice(_) => d.index(*v) as f64,
            _ => d.to_unit(d.legal(*v)),
        });
    }
}

fn from_model(d: &Dim, u: f64) -> f64 {
    match d {
        Dim::Choice(c) => c[(u as usize).min(c.len() - 1)],
        _ => d.from_unit(u),
    }
}

/// The start-up batch (see the module's comment).
pub(super) fn latin_hypercube(
    space: &Space,
    history: &[Observed],
    n: usize,
    startup: usize,
    rng: &mut Rng,
) -> Vec<Vec<f64>> {
    if n == 0 {
        return Vec::new();
    }
    let m = startup.max(history.len() + n);
    let mut out = vec![Vec::with_capacity(space.dims.len()); n];
    for (d, dim) in space.dims.iter().enumerate() {
        let mut used = vec![0usize; m];
        for v in history
            .iter()
            .filter_map(|t| t.x.get(d))
            .filter(|v| v.is_finite())
        {
            used[((dim.to_unit(*v) * m as f64) as usize).min(m - 1)] += 1;
        }
        let mut strata: Vec<(usize, f64, usize)> =
            (0..m).map(|s| (used[s], rng.uniform(), s)).collect();
        strata.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        for (p, (_, _, s)) in out.iter_mut().zip(strata) {
            p.push(dim.from_unit((s as f64 + rng.uniform()) / m as f64));
        }
    }
    out
}

/// The most kernels g keeps in `dims` dimensions (see `MAX_BAD`): 2048 up
/// to 8 dimensions, 546 in 30. Scott's bandwidth, n^(-1 / (D + 4)), shows
/// how little more kernels sharpen a density in many dimensions: in 30,
/// 2048 kernels rather than 546 narrow it by 4 %.
fn max_bad(dims: usize) -> usize {
    (MAX_BAD * 8 / dims.max(1)).clamp(64, MAX_BAD)
}

/// g's kernels (trial indices, in order) and weights: every bad trial
/// with Optuna's ramp weight; past `max` (even) of them, the latest
/// `max / 2` as they are and, of the older ones, the newest of every
/// run of `stride` trials with its run's total weight (so g's mass is
/// kept and the cost of a suggestion stays bounded).
fn thin(bad: Vec<usize>, max: usize) -> (Vec<usize>, Vec<f64>) {
    let weights = ramp(bad.len());
    if bad.len() <= max {
        return (bad, weights);
    }
    let old = bad.len() - max / 2;
    let stride = old.div_ceil(max / 2);
    let runs = (0..old.div_ceil(stride)).rev().map(|r| old - r * stride);
    let mut kept: Vec<(usize, f64)> = Vec::with_capacity(max);
    for end in runs {
        let start = end.saturating_sub(stride);
        kept.push((bad[end - 1], weights[start..end].iter().sum()));
    }
    kept.extend(
        bad[old..]
            .iter()
            .zip(&weights[old..])
            .map(|(&i, &w)| (i, w)),
    );
    kept.into_iter().unzip()
}

/// Optuna's default weights for a group in trial order.
fn ramp(n: usize) -> Vec<f64> {
    let old = n.saturating_sub(MAX_GOOD);
    let lo = 1.0 / n as f64;
    let weight = |i: usize| match i {
        i if i >= old => 1.0,
        _ if old == 1 => lo,
        i => lo + (1.0 - lo) * i as f64 / (old - 1) as f64,
    };
    (0..n).map(weight).collect()
}

/// One dimension's kernel.
#[derive(Debug, Clone, Copy)]
enum Kernel {
    /// A Gaussian truncated to [0, 1]; `cells`: an integer's level count.
    Gauss {
        sigma: f64,
        half_precision: f64,
        cells: Option<usize>,
    },
    /// A category: the log masses on the observed one and on any other;
    /// `share`: the probability that a draw is uniform over all `count`.
    Category {
        count: usize,
        hit: f64,
        miss: f64,
        share: f64,
    },
}

/// A Parzen estimator in model coordinates: kernels on observations (at
/// most `cap`) in flat dimension-major arrays, and the prior kernel.
struct Parzen {
    kernels: Vec<Kernel>,
    cap: usize,
    len: usize,
    /// Kernel k's centre in dimension d is `centre[d * cap + k]`.
    centre: Vec<f64>,
    /// In a Gaussian dimension d, 2 h_d c_kd (h_d = 1 / (2 sigma_d^2)),
    /// at the same place: -h (x - c)^2 = -h x^2 + 2 h c x - h c^2, so that
    /// the part that depends on both the kernel and x is one product.
    slope: Vec<f64>,
    /// Kernel k's log weight minus its Gaussian normalising terms and
    /// minus h_d c_kd^2 in each Gaussian dimension.
    base: Vec<f64>,
    weight: Vec<f64>,
    /// The sum of the weights, the prior's included.
    total: f64,
    prior_base: f64,
}

impl Parzen {
    /// The estimator of the trials `members` with these weights,
    /// with room for `extra` more kernels (the lies).
    fn new(
        dims: &[Dim],
        b: f64,
        trials: &[&Observed],
        members: &[usize],
        weights: &[f64],
        extra: usize,
    ) -> Parzen {
        let n = members.len() as f64;
        let scott = b * n.max(1.0).powf(-1.0 / (dims.len() as f64 + 4.0));
        let sigma = if scott > MIN_BANDWIDTH {
            scott.min(1.0)
        } else {
            MIN_BANDWIDTH
        };
        let a = PRIOR_WEIGHT / (n + 1.0);
        let gauss = |s: f64, cells| Kernel::Gauss {
            sigma: s,
            half_precision: 0.5 / (s * s),
            cells,
        };
        let kernel = |d: &Dim| match d {
            Dim::Float { .. } => gauss(sigma, None),
            Dim::Int { .. } => {
                let cells = d.levels().unwrap_or(1).max(1);
                gauss(sigma.max(0.5 / cells as f64), Some(cells))
            }
            Dim::Choice(c) => {
                let total = 1.0 + a * c.len() as f64;
                Kernel::Category {
                    count: c.len(),
                    hit: ((1.0 + a) / total).ln(),
                    miss: (a / total).ln(),
                    share: a * c.len() as f64 / total,
                }
            }
        };
        let kernels: Vec<Kernel> = dims.iter().map(kernel).collect();
        let prior_norm = |k: &Kernel| match *k {
            Kernel::Gauss { .. } => LN_SQRT_TAU + log_inside(0.5, 1.0, false),
            Kernel::Category { count, .. } => (count as f64).ln(),
        };
        let prior_base = PRIOR_WEIGHT.ln() - kernels.iter().map(prior_norm).sum::<f64>();
        let cap = members.len() + extra;
        let mut p = Parzen {
            kernels,
            cap,
            len: 0,
            centre: vec![0.0; cap * dims.len()],
            slope: vec![0.0; cap * dims.len()],
            base: vec![0.0; cap],
            weight: vec![0.0; cap],
            total: PRIOR_WEIGHT,
            prior_base,
        };
        // Centres and weights kernel by kernel; then, per Gaussian
        // dimension, every kernel's normalising terms in one pass over
        // that dimension's centres, a loop without branches or calls that
        // vectorises. The terms are subtracted in the order of `push`.
        let mut x = Vec::with_capacity(dims.len());
        for (k, (&i, &w)) in members.iter().zip(weights).enumerate() {
            x.clear();
            to_model(dims, &trials[i].x, &mut x);
            for (d, v) in x.iter().enumerate() {
                p.centre[d * cap + k] = *v;
            }
            p.base[k] = w.ln();
            p.weight[k] = w;
            p.total += w;
            p.len += 1;
        }
        let len = p.len;
        for (d, kernel) in p.kernels.iter().enumerate() {
            if let Kernel::Gauss {
                sigma,
                half_precision,
                ..
            } = *kernel
            {
                let shape = Shape::of(sigma, half_precision);
                let column = d * cap..d * cap + len;
                let (centres, slopes) = (&p.centre[column.clone()], &mut p.slope[column]);
                shape.fill(centres, &mut p.base[..len], slopes);
            }
        }
        p
    }

    /// Adds a kernel at x with weight w > 0 (within the capacity).
    fn push(&mut self, x: &[f64], w: f64) {
        let k = self.len;
        if k == self.cap {
            return;
        }
        self.len += 1;
        let mut base = w.ln();
        for (d, kernel) in self.kernels.iter().enumerate() {
            self.centre[d * self.cap + k] = x[d];
            if let Kernel::Gauss {
                sigma,
                half_precision,
                ..
            } = *kernel
            {
                let shape = Shape::of(sigma, half_precision);
                base -= shape.constant(x[d], shape.near_only);
                self.slope[d * self.cap + k] = 2.0 * half_precision * x[d];
            }
        }
        self.base[k] = base;
        self.weight[k] = w;
        self.total += w;
    }

    /// log p(x); `scratch` holds at least `len` values. A kernel's log
    /// term is `base` plus x_d times `slope` over the Gaussian dimensions
    /// (one multiply-add each) plus the category terms, plus -h_d x_d^2
    /// over the Gaussian dimensions, which all kernels share (`offset`) and
    /// which is added once, to the largest term. Rounding of the expanded
    /// square costs some 1e-16 h D, under 1e-11 for the smallest
    /// bandwidth, nothing beside a log density's scale.
    fn log_pdf(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if crate::numeric::has_avx2() {
            // SAFETY: the processor has AVX2.
            return unsafe { self.log_pdf_avx2(x, scratch) };
        }
        self.log_pdf_here(x, scratch)
    }

    /// [`Parzen::log_pdf_here`] compiled for AVX2 (see [`crate::numeric::has_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn log_pdf_avx2(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        self.log_pdf_here(x, scratch)
    }

    #[inline(always)]
    fn log_pdf_here(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        let acc = &mut scratch[..self.len];
        acc.copy_from_slice(&self.base[..self.len]);
        let (mut prior, mut offset) = (self.prior_base, 0.0);
        for (d, kernel) in self.kernels.iter().enumerate() {
            let column = d * self.cap..d * self.cap + self.len;
            let xd = x[d];
            match *kernel {
                Kernel::Gauss { half_precision, .. } => {
                    for (a, s) in acc.iter_mut().zip(&self.slope[column]) {
                        *a += xd * s;
                    }
                    offset -= half_precision * xd * xd;
                    prior -= 0.5 * (xd - 0.5) * (xd - 0.5);
                }
                Kernel::Category { hit, miss, .. } => {
                    for (a, c) in acc.iter_mut().zip(&self.centre[column]) {
                        *a += if *c == xd { hit } else { miss };
                    }
                }
            }
        }
        // Four lanes each for the largest term and the sum of exponentials,
        // so that both loops vectorise.
        let mut top = [f64::NEG_INFINITY; 4];
        let mut chunks = acc.chunks_exact(4);
        for c in &mut chunks {
            for j in 0..4 {
                top[j] = if c[j] > top[j] { c[j] } else { top[j] };
            }
        }
        let rest = chunks.remainder().iter();
        let largest = rest.fold(top[0].max(top[1]).max(top[2].max(top[3])), |m, &a| m.max(a));
        let max = (largest + offset).max(prior);
        // a + offset - max for each kernel's a, as one subtraction; the
        // exponentials in place (a loop that vectorises at full width),
        // then summed in four lanes.
        let shift = max - offset;
        for a in acc.iter_mut() {
            *a = exp_neg(*a - shift);
        }
        let mut sums = [0.0; 4];
        let mut chunks = acc.chunks_exact(4);
        for c in &mut chunks {
            for j in 0..4 {
                sums[j] += c[j];
            }
        }
        let rest: f64 = chunks.remainder().iter().sum();
        let sum = (sums[0] + sums[1]) + (sums[2] + sums[3]) + rest + exp_neg(prior - max);
        max + sum.ln() - self.total.ln()
    }

    /// A draw into `out`: a kernel by weight, then every dimension from it.
    fn sample(&self, rng: &mut Rng, out: &mut [f64]) {
        let mut r = rng.uniform() * self.total;
        let mut pick = None; // the prior
        for (k, w) in self.weight[..self.len].iter().enumerate() {
            r -= w;
            if r < 0.0 {
                pick = Some(k);
                break;
            }
        }
        for (d, kernel) in self.kernels.iter().enumerate() {
            let centre = pick.map(|k| self.centre[d * self.cap + k]);
            out[d] = match *kernel {
                Kernel::Gauss { sigma, cells, .. } => {
                    let (mu, s) = centre.map_or((0.5, 1.0), |c| (c, sigma));
                    let u = truncated_normal(mu, s, rng);
                    let snap =
                        |c: usize| ((u * c as f64).floor().min(c as f64 - 1.0) + 0.5) / c as f64;
                    cells.map_or(u, snap)
                }
                Kernel::Category { count, share, .. } => match centre {
                    Some(c) if rng.uniform() >= share => c,
                    _ => rng.below(count) as f64,
                },
            };
        }
    }
}

/// A normal deviate conditioned on [0, 1], by rejection: mu is in [0, 1]
/// and sigma <= 1, so at least 34 % of draws are kept; after 64 misses,
/// mu.
fn truncated_normal(mu: f64, sigma: f64, rng: &mut Rng) -> f64 {
    for _ in 0..64 {
        let v = mu + sigma * rng.normal();
        if (0.0..=1.0).contains(&v) {
            return v;
        }
    }
    mu
}

/// What a Gaussian dimension's kernels share, for their constant terms.
#[derive(Clone, Copy)]
struct Shape {
    /// ln sqrt(2 pi) + ln sigma.
    norm: f64,
    inverse: f64,
    half_precision: f64,
    near_only: bool,
}

impl Shape {
    fn of(sigma: f64, half_precision: f64) -> Self {
        Shape {
            norm: LN_SQRT_TAU + sigma.ln(),
            inverse: 1.0 / sigma,
            half_precision,
            near_only: far_tail_vanishes(sigma),
        }
    }

    /// What a kernel centred at c subtracts from its log weight: its
    /// normalising terms and h c^2 (see [`Parzen::slope`]). `near_only`
    /// is the shape's, passed apart so that a loop can be specialised.
    #[inline(always)]
    fn constant(&self, c: f64, near_only: bool) -> f64 {
        self.norm + log_inside(c, self.inverse, near_only) + self.half_precision * c * c
    }

    /// One dimension's kernels at `centres`: their constants subtracted
    /// from `base`, their slopes 2 h c.
    fn fill(&self, centres: &[f64], base: &mut [f64], slopes: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if crate::numeric::has_avx2() {
            // SAFETY: the processor has AVX2.
            return unsafe { self.fill_avx2(centres, base, slopes) };
        }
        self.fill_here(centres, base, slopes)
    }

    /// [`Shape::fill_here`] compiled for AVX2 (see [`crate::numeric::has_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn fill_avx2(&self, centres: &[f64], base: &mut [f64], slopes: &mut [f64]) {
        self.fill_here(centres, base, slopes)
    }

    #[inline(always)]
    fn fill_here(&self, centres: &[f64], base: &mut [f64], slopes: &mut [f64]) {
        // Two loops, so that neither has a branch (plain `for` loops, which
        // stay inside this function and so inside its AVX2 copy).
        if self.near_only {
            for (b, &c) in base.iter_mut().zip(centres) {
                *b -= self.constant(c, true);
            }
        } else {
            for (b, &c) in base.iter_mut().zip(centres) {
                *b -= self.constant(c, false);
            }
        }
        for (s, &c) in slopes.iter_mut().zip(centres) {
            *s = 2.0 * self.half_precision * c;
        }
    }
}

/// The log of the mass in [0, 1] of a normal of mean mu in [0, 1] and
/// sigma <= 1 (at least Phi(1) - 1/2 = 0.34), `inverse` being 1 / sigma.
/// Without branches, so that the loop over a dimension's kernels in
/// [`Parzen::new`] vectorises. When 0.5 / sigma is past `TAIL_CUT` the
/// tail beyond the farther bound is 0 by [`upper_tail`]'s cut, whatever
/// mu, so only the nearer one is computed ([`far_tail_vanishes`]): the
/// same value at half the cost.
#[inline(always)]
fn log_inside(mu: f64, inverse: f64, near_only: bool) -> f64 {
    let outside = if near_only {
        upper_tail(mu.min(1.0 - mu) * inverse)
    } else {
        upper_tail(mu * inverse) + upper_tail((1.0 - mu) * inverse)
    };
    ln_mass(1.0 - outside)
}

/// Whether the tail beyond the farther of 0 and 1 is 0 for every mean in
/// [0, 1] (see [`log_inside`]).
fn far_tail_vanishes(sigma: f64) -> bool {
    0.5 / sigma > TAIL_CUT
}

/// ln m for m in [1/3, 1], without branches: m = 2^e f with e = 0 or -1
/// and f in [0.68, 1.42), and ln f = 2 atanh s with s = (f - 1) / (f + 1),
/// |s| < 0.2, by its series to s^23 (absolute error under 1e-16; the
/// error of [`upper_tail`], 1e-7, is far larger, and either is nothing
/// beside a log density's scale).
#[inline(always)]
fn ln_mass(m: f64) -> f64 {
    let low = m < std::f64::consts::FRAC_1_SQRT_2;
    let f = if low { 2.0 * m } else { m };
    let s = (f - 1.0) / (f + 1.0);
    let s2 = s * s;
    // 1 / (2j + 1) for j = 11 down to 0.
    const ODD: [f64; 11] = [
        1.0 / 21.0,
        1.0 / 19.0,
        1.0 / 17.0,
        1.0 / 15.0,
        1.0 / 13.0,
        1.0 / 11.0,
        1.0 / 9.0,
        1.0 / 7.0,
        1.0 / 5.0,
        1.0 / 3.0,
        1.0,
    ];
    let mut p = 1.0 / 23.0;
    for c in ODD {
        p = p * s2 + c;
    }
    let ln_f = 2.0 * s * p;
    if low {
        ln_f - std::f64::consts::LN_2
    } else {
        ln_f
    }
}

/// Where [`upper_tail`] is cut to 0: P(Z > 5.5) = 1.9e-8 is below the
/// formula's own error, so a log mass changes by less than that.
const TAIL_CUT: f64 = 5.5;

/// P(Z > t) for t >= 0 (Abramowitz and Stegun 7.1.26: absolute error
/// under 1.5e-7, ample beside masses of at least 0.34); 0 beyond
/// `TAIL_CUT`. Both sides of the cut are computed and one is selected, so
/// that loops over it vectorise.
#[inline(always)]
fn upper_tail(t: f64) -> f64 {
    let x = t * std::f64::consts::FRAC_1_SQRT_2;
    let s = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = 0.254_829_592
        + s * (-0.284_496_736 + s * (1.421_413_741 + s * (-1.453_152_027 + s * 1.061_405_429)));
    let tail = 0.5 * s * poly * exp_neg(-x * x);
    if t > TAIL_CUT {
        0.0
    } else {
        tail
    }
}

/// e^x for x <= 0 (e^-700 below -700), without branches so that loops
/// over it vectorise: x = k ln 2 + r with |r| <= ln 2 / 2 (Cody and
/// Waite), e^r by its Taylor series to r^11 in Horner form (relative
/// error under 1e-14), 2^k written into the exponent's bits.
#[inline(always)]
fn exp_neg(x: f64) -> f64 {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 x 2^52: adding it rounds
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let x = if x < -700.0 { -700.0 } else { x };
    let t = x * std::f64::consts::LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    const FACTORIALS: [f64; 11] = [
        3628800.0, 362880.0, 40320.0, 5040.0, 720.0, 120.0, 24.0, 6.0, 2.0, 1.0, 1.0,
    ];
    let mut p = 1.0 / 39916800.0; // 1 / 11!
    for f in FACTORIALS {
        p = p * r + 1.0 / f;
    }
    p * f64::from_bits(t.to_bits().wrapping_add(1023) << 52)
}

#[cfg(test)]
mod tests {
    use super::super::adaptive::fronts;
    use super::super::problems::{hypervolume_2d, Problem};
    use super::*;

    /// A study of `trials` in batches of `batch`; `None`: random search.
    fn drive(
        tpe: Option<&Tpe>,
        problem: Problem,
        trials: usize,
        batch: usize,
        seed: u64,
    ) -> Vec<Observed> {
        let space = problem.space();
        let mut history: Vec<Observed> = Vec::new();
        while history.len() < trials {
            let k = batch.min(trials - history.len());
            let mut rng = Rng::new(seed.wrapping_mul(1_000_003) ^ history.len() as u64);
            let points = match tpe {
                Some(t) => t.suggest(&space, &history, k, &mut rng),
                None => (0..k).map(|_| space.random(&mut rng)).collect(),
            };
            history.extend(points.iter().map(|x| problem.evaluate(x)));
        }
        history
    }

    fn best(history: &[Observed]) -> f64 {
        let feasible = history.iter().filter(|t| t.feasible());
        feasible
            .filter_map(|t| Some(t.values.as_ref()?[0]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Minus the ZDT hypervolume from (1.1, 10): at 160 trials neither
    /// sampler reaches the box of `ZDT_REFERENCE` (that needs the mean of
    /// x2..x30 under 0.2; random's best is near 0.36, TPE's near 0.29),
    /// and f2 <= g <= 10 everywhere.
    fn hypervolume(history: &[Observed]) -> f64 {
        let points = history
            .iter()
            .filter_map(|t| t.values.as_ref().map(|v| [v[0], v[1]]));
        -hypervolume_2d(&points.collect::<Vec<_>>(), [1.1, 10.0])
    }

    fn median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        0.5 * (v[(v.len() - 1) / 2] + v[v.len() / 2])
    }

    /// The Mann-Whitney count: of the pairs (a_i, b_j), those a wins
    /// (smaller), ties a half.
    fn wins(a: &[f64], b: &[f64]) -> f64 {
        let pair = |x: &f64, y: &f64| {
            if x < y {
                1.0
            } else if x == y {
                0.5
            } else {
                0.0
            }
        };
        a.iter()
            .map(|x| b.iter().map(|y| pair(x, y)).sum::<f64>())
            .sum()
    }

    /// TPE against random search over seeds 0..10 (smaller scores are
    /// better): TPE's median must be better and the difference
    /// significant, one-sided Mann-Whitney p < 0.05: TPE wins at least 73
    /// of the 100 pairs (U <= 27 for random at 10 against 10). Over 40
    /// seeds TPE wins 84 % to 100 % of the pairs in every case here.
    fn assert_beats_random(
        problem: Problem,
        trials: usize,
        batch: usize,
        score: fn(&[Observed]) -> f64,
    ) {
        let run = |t: Option<&Tpe>| {
            (0..10)
                .map(|s| score(&drive(t, problem, trials, batch, s)))
                .collect::<Vec<_>>()
        };
        let (tpe, random) = (run(Some(&Tpe::default())), run(None));
        let won = wins(&tpe, &random);
        let (a, b) = (median(tpe), median(random));
        println!(
            "{} at {trials}, batch {batch}: median {a:.4}, random {b:.4}, {won} of 100 pairs",
            problem.name()
        );
        assert!(
            a < b && won >= 73.0,
            "{problem:?}: {a} against {b}, {won} of 100"
        );
    }

    fn mixed() -> Space {
        let float = |lo, hi, log| Dim::Float { lo, hi, log };
        let choices = Dim::Choice(vec![24.0, 30.0, 36.0]);
        Space {
            dims: vec![
                float(-2.0, 3.0, false),
                float(1e-4, 10.0, true),
                Dim::Int { lo: 3, hi: 9 },
                choices,
                Dim::Int { lo: 0, hi: 1 },
            ],
        }
    }

    /// A history on `mixed()` with failures, NaNs and infeasible trials.
    fn mixed_history(len: usize, seed: u64) -> Vec<Observed> {
        let mut rng = Rng::new(seed);
        let trial = |i: usize, x: Vec<f64>| {
            let y = (x[0] - 1.0).powi(2) + x[1].ln().abs() + (x[2] - 5.0).abs() + x[3] / 30.0;
            let (values, violation) = match i % 7 {
                0 => (None, 0.0),
                1 => (Some(vec![f64::NAN]), 0.0),
                2 => (Some(vec![y]), x[4] + 0.5),
                _ => (Some(vec![y]), 0.0),
            };
            Observed {
                x,
                values,
                violation,
                margins: Vec::new(),
            }
        };
        (0..len)
            .map(|i| trial(i, mixed().random(&mut rng)))
            .collect()
    }

    #[test]
    fn every_suggestion_is_legal_over_a_mixed_space() {
        let space = mixed();
        for seed in 0..30 {
            for len in [0, 4, 9, 10, 11, 25, 60, 200] {
                let history = mixed_history(len, seed);
                for batch_mode in [BatchMode::ConstantLiar, BatchMode::Independent] {
                    let tpe = Tpe {
                        batch_mode,
                        ..Tpe::default()
                    };
                    for n in [1, 3, 8] {
                        let points = tpe.suggest(&space, &history, n, &mut Rng::new(seed + 100));
                        assert_eq!(points.len(), n);
                        assert!(points.iter().all(|p| space.contains(p)), "{points:?}");
                    }
                }
            }
        }
        let failed: Vec<Observed> = mixed_history(30, 1)
            .into_iter()
            .map(|t| Observed { values: None, ..t })
            .collect();
        let points = Tpe::default().suggest(&space, &failed, 4, &mut Rng::new(1));
        assert!(points.len() == 4 && points.iter().all(|p| space.contains(p)));
        let empty = Space { dims: vec![] };
        assert_eq!(
            Tpe::default().suggest(&empty, &failed, 2, &mut Rng::new(1)),
            vec![Vec::<f64>::new(); 2]
        );
    }

    #[test]
    fn identical_inputs_give_identical_outputs() {
        for len in [3, 40, 300] {
            let history = mixed_history(len, 5);
            let bits = |seed| -> Vec<u64> {
                let points = Tpe::default().suggest(&mixed(), &history, 8, &mut Rng::new(seed));
                points.concat().iter().map(|v| v.to_bits()).collect()
            };
            assert_eq!(bits(9), bits(9));
            assert_ne!(bits(9), bits(10));
        }
    }

    #[test]
    fn start_up_batches_extend_one_latin_hypercube() {
        let (space, tpe) = (
            Problem::Branin.space(),
            Tpe {
                startup: 12,
                ..Tpe::default()
            },
        );
        let mut history = Vec::new();
        for b in 0..3 {
            let points = tpe.suggest(&space, &history, 4, &mut Rng::new(b));
            history.extend(points.iter().map(|x| Problem::Branin.evaluate(x)));
        }
        for (d, dim) in space.dims.iter().enumerate() {
            let mut strata: Vec<usize> = history
                .iter()
                .map(|t| (dim.to_unit(t.x[d]) * 12.0) as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..12).collect::<Vec<_>>());
        }
    }

    #[test]
    fn the_split_ranks_feasible_then_infeasible_and_never_failed() {
        let t = |v: Option<f64>, violation| Observed {
            x: vec![],
            values: v.map(|y| vec![y]),
            violation,
            margins: Vec::new(),
        };
        let mut trials: Vec<Observed> = (0..30).map(|i| t(Some(100.0 - i as f64), 0.0)).collect();
        trials.extend((0..40).map(|i| t(Some(-1.0), 1.0 + i as f64)));
        trials.extend((0..30).map(|_| t(None, 0.0)));
        trials.push(t(Some(f64::NAN), 0.0));
        // 70 completed: 7 good, the smallest objectives (trials 23..30).
        assert_eq!(
            good_group(&trials.iter().collect::<Vec<_>>()),
            (23..30).collect::<Vec<_>>()
        );
        // 2 feasible and 40 infeasible: both, then the 3 least violations.
        assert_eq!(
            good_group(&trials[28..].iter().collect::<Vec<_>>()),
            [0, 1, 2, 3, 4]
        );
        assert_eq!(
            [gamma(0), gamma(1), gamma(10), gamma(11), gamma(1000)],
            [0, 1, 1, 2, 25]
        );
        let w = ramp(27);
        assert_eq!([w[0], w[1], w[2], w[26]], [1.0 / 27.0, 1.0, 1.0, 1.0]);
        // Thinning keeps the latest half, the order and the total weight.
        assert_eq!(
            [max_bad(4), max_bad(8), max_bad(30), max_bad(1000)],
            [MAX_BAD, MAX_BAD, 546, 64]
        );
        for (n, max) in [
            (100, MAX_BAD),
            (MAX_BAD + 1, MAX_BAD),
            (10_000, MAX_BAD),
            (10_000, 546),
        ] {
            let (kept, weights) = thin((0..n).map(|i| 3 * i).collect(), max);
            let (total, half) = (ramp(n).iter().sum::<f64>(), max.min(n) / 2);
            assert!(kept.len() <= max && kept.windows(2).all(|p| p[0] < p[1]));
            assert!(kept[kept.len() - half..]
                .iter()
                .zip(n - half..)
                .all(|(&k, i)| k == 3 * i));
            assert!(
                (weights.iter().sum::<f64>() - total).abs() < 1e-9 * total,
                "{n}"
            );
        }
    }

    #[test]
    fn the_pareto_split_takes_whole_fronts_of_the_reference_sort() {
        let mut rng = Rng::new(3);
        for n in [12, 40, 150, 400] {
            let mut trial = |i: usize| {
                let (a, b) = (rng.uniform(), rng.uniform());
                let values = (!i.is_multiple_of(9)).then(|| vec![a, 1.0 - a.sqrt() + b]);
                Observed {
                    x: vec![],
                    values,
                    violation: if i.is_multiple_of(5) { b } else { 0.0 },
                    margins: Vec::new(),
                }
            };
            let trials: Vec<Observed> = (0..n).map(&mut trial).collect();
            let refs: Vec<&Observed> = trials.iter().collect();
            let good = good_group(&refs);
            assert_eq!(
                good.len(),
                gamma(trials.iter().filter(|t| t.values.is_some()).count())
            );
            let mut taken = 0;
            for front in fronts(&refs) {
                let inside = front.iter().filter(|i| good.contains(i)).count();
                assert!(
                    inside == front.len() || taken + inside == good.len(),
                    "n {n}"
                );
                taken += inside;
            }
        }
    }

    #[test]
    fn the_two_objective_split_equals_the_archive_peeling() {
        let mut rng = Rng::new(17);
        for case in 0..400 {
            let n = 1 + rng.below([10, 100, 6000][case % 3]);
            // Coarse values (ties, duplicates, signed zeros) or fine ones;
            // in some cases the latest trials are the worst, so that the
            // sample's fronts filter little or fall short.
            let coarse = case % 2 == 0;
            let drift = if case % 5 == 4 { 1e-3 } else { 0.0 };
            let value = |rng: &mut Rng| {
                if coarse {
                    let v = rng.below(7) as f64 - 3.0;
                    if v == 0.0 && rng.uniform() < 0.5 {
                        -0.0
                    } else {
                        v
                    }
                } else {
                    rng.normal()
                }
            };
            let values: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    let shift = drift * i as f64;
                    vec![value(&mut rng) + shift, value(&mut rng) + shift]
                })
                .collect();
            let objectives = |i: usize| values[i].as_slice();
            let pool: Vec<usize> = (0..n).filter(|_| rng.uniform() < 0.9).collect();
            for k in [0, 1, 2, 7, 25] {
                let mut fast = pareto_best_2d(&pool, k, &objectives);
                let mut reference = pareto_best(pool.clone(), k, &objectives);
                fast.sort_unstable();
                reference.sort_unstable();
                assert_eq!(fast, reference, "case {case}, k {k}");
            }
        }
    }

    #[test]
    fn simd_and_portable_loops_agree() {
        let history = mixed_history(3000, 4);
        let space = mixed();
        let usable: Vec<&Observed> = history.iter().collect();
        let members: Vec<usize> = (0..usable.len()).step_by(3).collect();
        let weights: Vec<f64> = (0..members.len()).map(|k| 0.5 + (k % 7) as f64).collect();
        for b in [0.01, 0.1, 2.0] {
            let p = Parzen::new(&space.dims, b, &usable, &members, &weights, 0);
            // The constants as the portable loop computes them.
            let mut base: Vec<f64> = weights.iter().map(|w| w.ln()).collect();
            let mut slopes = vec![0.0; members.len()];
            for (d, kernel) in p.kernels.iter().enumerate() {
                if let Kernel::Gauss {
                    sigma,
                    half_precision,
                    ..
                } = *kernel
                {
                    let centres = &p.centre[d * p.cap..d * p.cap + p.len];
                    Shape::of(sigma, half_precision).fill_here(centres, &mut base, &mut slopes);
                    assert_eq!(slopes, p.slope[d * p.cap..d * p.cap + p.len]);
                }
            }
            assert_eq!(base, p.base);
            let (mut scratch, mut rng) = (vec![0.0; p.cap], Rng::new(2));
            let mut x = vec![0.0; space.dims.len()];
            for _ in 0..200 {
                p.sample(&mut rng, &mut x);
                let (fast, here) = (
                    p.log_pdf(&x, &mut scratch),
                    p.log_pdf_here(&x, &mut scratch),
                );
                assert_eq!(fast.to_bits(), here.to_bits());
            }
        }
    }

    #[test]
    fn the_fast_exponential_and_tail_match_the_library() {
        for k in 0..=70_000 {
            let x = -k as f64 / 100.0;
            assert!((exp_neg(x) - x.exp()).abs() <= 1e-14 * x.exp(), "{x}");
        }
        assert_eq!(exp_neg(-1e9), exp_neg(-700.0));
        // P(Z > 1) and P(Z > 2.5).
        assert!((upper_tail(1.0) - 0.158_655_253_931_457).abs() < 1e-7);
        assert!((upper_tail(2.5) - 0.006_209_665_325_776).abs() < 1e-7);
        assert_eq!(upper_tail(TAIL_CUT * 1.01), 0.0);
        assert!(upper_tail(TAIL_CUT) < 5e-8);
        for k in 0..=100_000 {
            let m = 1.0 / 3.0 + (2.0 / 3.0) * k as f64 / 100_000.0;
            assert!((ln_mass(m) - m.ln()).abs() <= 4e-16, "{m}");
        }
        // The truncation term against ln_1p of the same tails.
        for sigma in [0.01, 0.08, 0.09, 0.3, 1.0] {
            let inverse = 1.0 / sigma;
            for k in 0..=1000 {
                let mu = k as f64 / 1000.0;
                let outside = upper_tail(mu * inverse) + upper_tail((1.0 - mu) * inverse);
                let reference = (-outside).ln_1p();
                let both = log_inside(mu, inverse, false);
                assert!((both - reference).abs() <= 3e-16, "{mu} {sigma}");
                if far_tail_vanishes(sigma) {
                    assert_eq!(log_inside(mu, inverse, true), both, "{mu} {sigma}");
                }
            }
        }
    }

    #[test]
    fn tpe_beats_random_on_branin() {
        assert_beats_random(Problem::Branin, 60, 1, best);
        assert_beats_random(Problem::Branin, 60, 8, best);
    }

    #[test]
    fn tpe_finds_better_feasible_points_on_gramacy() {
        assert_beats_random(Problem::Gramacy, 100, 1, best);
        assert_beats_random(Problem::Gramacy, 100, 8, best);
    }

    #[test]
    fn tpe_beats_random_hypervolume_on_zdt1() {
        assert_beats_random(Problem::Zdt1, 160, 8, hypervolume);
    }

    /// The figures behind the defaults: median best of seeds 0..10 after
    /// 40, 80 and 160 trials, and the fraction of the pairs of seeds 0..40
    /// in which the liar beats independent draws.
    #[test]
    #[ignore]
    fn measure_batch_modes() {
        let budgets = [40, 80, 160];
        let independent = Tpe {
            batch_mode: BatchMode::Independent,
            ..Tpe::default()
        };
        let wide = Tpe {
            bandwidth: 0.2,
            ..Tpe::default()
        };
        for problem in [Problem::Branin, Problem::Hartmann6] {
            println!(
                "{} (optimum {:.4}) after {budgets:?} trials",
                problem.name(),
                problem.optimum()
            );
            let runs = |t: Option<&Tpe>, b, seeds| {
                (0..seeds)
                    .map(|s| drive(t, problem, 160, b, s))
                    .collect::<Vec<_>>()
            };
            let bests = |runs: &[Vec<Observed>], t: usize| {
                runs.iter().map(|h| best(&h[..t])).collect::<Vec<_>>()
            };
            let row = |label: String, runs: &[Vec<Observed>]| {
                let cells = budgets.map(|t| format!("{:9.4}", median(bests(&runs[..10], t))));
                println!("  {label:<34}{}", cells.concat());
            };
            row("random".into(), &runs(None, 1, 10));
            for batch in [1, 4, 8, 16] {
                let (liar, alone) = (
                    runs(Some(&Tpe::default()), batch, 40),
                    runs(Some(&independent), batch, 40),
                );
                row(format!("batch {batch:>2}, ConstantLiar"), &liar);
                row(format!("batch {batch:>2}, Independent"), &alone);
                row(
                    format!("batch {batch:>2}, ConstantLiar, b = 0.2"),
                    &runs(Some(&wide), batch, 10),
                );
                let p = budgets
                    .map(|t| format!("{:9.2}", wins(&bests(&liar, t), &bests(&alone, t)) / 1600.0));
                println!(
                    "  {:<34}{}",
                    format!("batch {batch:>2}, P(liar better), 40 seeds"),
                    p.concat()
                );
            }
        }
    }

    /// The median of 21 timed calls, in ms; call r draws from `Rng::new(r)`.
    fn median_ms(mut call: impl FnMut(&mut Rng) -> Vec<Vec<f64>>) -> f64 {
        let mut ms: Vec<f64> = (0..21)
            .map(|r| {
                let mut rng = Rng::new(r);
                let start = std::time::Instant::now();
                std::hint::black_box(call(&mut rng));
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        ms[10]
    }

    /// 10 000 trials on [0, 1]^d as in a long run: 70 % of the
    /// coordinates near an optimum at 0.3, one objective.
    fn near_optimum_history(d: usize) -> Vec<Observed> {
        let mut rng = Rng::new(1);
        let mut coordinate = |i: usize| {
            if i % 10 < 7 {
                (0.3 + 0.05 * rng.normal()).clamp(0.0, 1.0)
            } else {
                rng.uniform()
            }
        };
        let mut trial = |i: usize| {
            let x: Vec<f64> = (0..d).map(|_| coordinate(i)).collect();
            let y = x.iter().map(|v| (v - 0.3) * (v - 0.3)).sum();
            Observed {
                x,
                values: Some(vec![y]),
                violation: 0.0,
                margins: Vec::new(),
            }
        };
        (0..10_000).map(&mut trial).collect()
    }

    /// Suggestion cost with 10 000 finished trials (run in release mode):
    /// the median call with n = 1 and with n = 8, on 4-D and 6-D single-
    /// objective histories and on ZDT1 (30-D, two objectives; the history
    /// of a TPE run of 10 000 trials in batches of 8).
    #[test]
    #[ignore]
    fn measure_suggestion_cost() {
        let unit = |d: usize| Space {
            dims: vec![
                Dim::Float {
                    lo: 0.0,
                    hi: 1.0,
                    log: false
                };
                d
            ],
        };
        let start = std::time::Instant::now();
        let zdt1 = drive(Some(&Tpe::default()), Problem::Zdt1, 10_000, 8, 1);
        println!("(ZDT1's history: {:.1} s)", start.elapsed().as_secs_f64());
        let cases = [
            ("4-D, one objective", unit(4), near_optimum_history(4)),
            ("6-D, one objective", unit(6), near_optimum_history(6)),
            ("ZDT1, 30-D, two objectives", Problem::Zdt1.space(), zdt1),
        ];
        for (label, space, history) in &cases {
            for batch_mode in [BatchMode::ConstantLiar, BatchMode::Independent] {
                let tpe = Tpe {
                    batch_mode,
                    ..Tpe::default()
                };
                let one = median_ms(|rng| tpe.suggest(space, history, 1, rng));
                let eight = median_ms(|rng| tpe.suggest(space, history, 8, rng));
                println!(
                    "{label}, 10 000 trials, {batch_mode:?}: n = 1 {one:.3} ms a call; \
                     n = 8 {eight:.3} ms a call, {:.3} ms a point",
                    eight / 8.0
                );
            }
        }
    }
}
