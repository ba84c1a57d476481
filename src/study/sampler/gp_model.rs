//! The Gaussian process of [`super::gp`]: an exact GP on standardised
//! targets in the unit cube with an ARD Matern-5/2 kernel, its
//! hyperparameters by maximum a posteriori (weak log-normal priors,
//! L-BFGS on analytic gradients, from a fixed start), its Cholesky factor
//! kept by rows so that a fantasy extends it by one row, and the normal
//! distribution's tails in log space that the acquisition reads. The
//! choices and their reasons are in `gp.rs`'s opening comment.

use nalgebra::{DMatrix, DVector};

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

/// Buffers for predictions (kernel column and triangular solve).
#[derive(Default)]
pub(super) struct Scratch {
    k: Vec<f64>,
    v: Vec<f64>,
}

/// An exact GP on standardised targets, its Cholesky factor kept by rows
/// so that fantasies can extend it.
pub(super) struct Model {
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
    pub(super) fn fit(d: usize, x: Vec<f64>, y: &[f64]) -> Model {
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

    pub(super) fn standard(&self, y: f64) -> f64 {
        (y - self.mean) / self.scale
    }

    pub(super) fn worst(&self) -> f64 {
        self.z.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    pub(super) fn unstandard(&self, z: f64) -> f64 {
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
    pub(super) fn predict(&self, u: &[f64], s: &mut Scratch) -> (f64, f64) {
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
    pub(super) fn log_below(&self, u: &[f64], t: f64, s: &mut Scratch) -> f64 {
        let (mean, var) = self.predict(u, s);
        log_cdf((self.standard(t) - mean) / var.sqrt())
    }

    /// Adds u with the standardised value z (a fantasy), keeping the
    /// hyperparameters.
    pub(super) fn believe(&mut self, u: &[f64], z: f64, s: &mut Scratch) {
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
    use super::super::Rng;
    use super::*;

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
}
