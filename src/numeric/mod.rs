//! Small numerical helpers shared by the physics modules: Gauss-Legendre
//! quadrature and Simpson's rule, a fast sin/cos for the inner loop, the
//! matrix exponential and the exponential integrators' propagators, and
//! eigenvalues with an iteration cap. Pure functions; none of them can run
//! without end, whatever the input.

use nalgebra::DMatrix;

mod trig;
use std::sync::OnceLock;
pub use trig::{sin_cos, Turning, TURN_MAX_RAD};

/// Whether this processor has AVX2, for the loops compiled twice (the
/// time loop, the TPE sampler's densities): the AVX2 build is taken where
/// it has. Only AVX2 is enabled, never fused multiply-add, and the code
/// never reassociates, so both builds do the same IEEE operations in the
/// same order: the same numbers to the bit on every x86-64 processor (each
/// caller's tests compare them).
#[cfg(target_arch = "x86_64")]
pub fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// Nodes and weights of the n-point Gauss-Legendre rule on [-1, 1].
///
/// Computed by Newton iteration on the Legendre recurrence (Golub-Welsch would
/// do as well); exact for polynomials of degree 2n - 1.
#[derive(Debug, Clone)]
pub struct GaussLegendre {
    nodes: Vec<f64>,
    weights: Vec<f64>,
}

impl GaussLegendre {
    pub fn new(n: usize) -> Self {
        assert!(n >= 1, "a quadrature rule needs at least one node");
        let mut nodes = vec![0.0; n];
        let mut weights = vec![0.0; n];
        let nf = n as f64;
        for i in 0..n.div_ceil(2) {
            // Tricomi's initial guess, then Newton on P_n.
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (p, d) = legendre_with_derivative(n, x);
                dp = d;
                let dx = p / d;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            let (_, d) = legendre_with_derivative(n, x);
            dp = if d != 0.0 { d } else { dp };
            let w = 2.0 / ((1.0 - x * x) * dp * dp);
            nodes[i] = -x;
            nodes[n - 1 - i] = x;
            weights[i] = w;
            weights[n - 1 - i] = w;
        }
        Self { nodes, weights }
    }

    /// The 32-point rule, built once per process.
    pub fn order32() -> &'static GaussLegendre {
        static RULE: OnceLock<GaussLegendre> = OnceLock::new();
        RULE.get_or_init(|| GaussLegendre::new(32))
    }

    /// (node, weight) pairs on [-1, 1].
    pub fn nodes_weights(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.nodes.iter().copied().zip(self.weights.iter().copied())
    }

    /// Integral of `f` over [a, b].
    #[inline]
    pub fn integrate(&self, a: f64, b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
        let half = 0.5 * (b - a);
        let mid = 0.5 * (b + a);
        let mut sum = 0.0;
        for (x, w) in self.nodes.iter().zip(&self.weights) {
            sum += w * f(mid + half * x);
        }
        sum * half
    }
}

fn legendre_with_derivative(n: usize, x: f64) -> (f64, f64) {
    let mut p0 = 1.0;
    let mut p1 = x;
    for k in 2..=n {
        let kf = k as f64;
        let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
        p0 = p1;
        p1 = p2;
    }
    let p = if n == 0 { 1.0 } else { p1 };
    let dp = n as f64 * (x * p - p0) / (x * x - 1.0);
    (p, dp)
}

/// Composite Simpson rule with `intervals` (rounded up to even) sub-intervals.
pub fn simpson(a: f64, b: f64, intervals: usize, mut f: impl FnMut(f64) -> f64) -> f64 {
    let n = intervals.max(2).div_ceil(2) * 2;
    let h = (b - a) / n as f64;
    let mut sum = f(a) + f(b);
    for i in 1..n {
        let w = if i % 2 == 1 { 4.0 } else { 2.0 };
        sum += w * f(a + h * i as f64);
    }
    sum * h / 3.0
}

/// floor(x) by truncation toward zero, exact for |x| < 2^52 (larger
/// values, and NaN, are left to the standard library): x86-64's baseline
/// has no rounding instruction, and f64::floor is a libm call, which
/// showed in the simulation's profile (the stiffness lookup, the encoder).
#[inline]
pub fn floor(x: f64) -> f64 {
    if x.abs() < 4.0e15 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// Eigenvalues of a square matrix by the real Schur decomposition, or
/// `None` when the matrix is not finite or the QR iteration does not
/// converge within its cap (nalgebra's own `complex_eigenvalues` iterates
/// without a limit, so a hostile matrix could hold a core forever).
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    if a.nrows() != a.ncols() || a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if a.nrows() == 0 {
        return Some(Vec::new());
    }
    let cap = 200 * a.nrows().max(10);
    let schur = nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, cap)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// Matrix exponential by balancing (exact powers of two), scaling and
/// squaring, and a Taylor series on the scaled matrix (norm <= 1/2, terms
/// until they fall below 1e-18 of the sum). One-off use: the integrators
/// build their propagators once per drive.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    assert_eq!(n, a.ncols(), "expm needs a square matrix");
    if a.iter().any(|v| !v.is_finite()) {
        // No exponential to take; NaN lets the caller's divergence check
        // say so (and the squaring count below stays finite).
        return DMatrix::from_element(n, n, f64::NAN);
    }
    let d = balance(a);
    let mut b = a.clone();
    for i in 0..n {
        for j in 0..n {
            b[(i, j)] *= d[j] / d[i];
        }
    }
    let norm = (0..n)
        .map(|j| (0..n).map(|i| b[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // At most 1100 squarings: 2^1100 exceeds every finite norm.
    let squarings = if norm > 0.5 {
        ((norm / 0.5).log2().ceil() as i32).min(1100)
    } else {
        0
    };
    let c = &b / 2f64.powi(squarings);
    let mut sum = DMatrix::<f64>::identity(n, n);
    let mut term = DMatrix::<f64>::identity(n, n);
    for k in 1..40 {
        term = &term * &c / k as f64;
        sum += &term;
        if term.abs().max() <= 1e-18 * sum.abs().max() {
            break;
        }
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    for i in 0..n {
        for j in 0..n {
            sum[(i, j)] *= d[i] / d[j];
        }
    }
    sum
}

/// Diagonal balancing (Parlett and Reinsch): D with powers of two such that
/// D^-1 A D has comparable row and column norms. Returns the diagonal.
pub(crate) fn balance(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0; n];
    let mut b = a.clone();
    for _ in 0..100 {
        let mut done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += b[(j, i)].abs();
                    r += b[(i, j)].abs();
                }
            }
            // Zero: nothing to balance; not finite (a broken design): the
            // scaling below would never end.
            if c == 0.0 || r == 0.0 || !(c + r).is_finite() {
                continue;
            }
            let mut f = 1.0;
            let s = c + r;
            let (mut c2, mut r2) = (c, r);
            while c2 < r2 / 2.0 {
                c2 *= 2.0;
                r2 /= 2.0;
                f *= 2.0;
            }
            while c2 >= r2 * 2.0 {
                c2 /= 2.0;
                r2 *= 2.0;
                f /= 2.0;
            }
            if (c2 + r2) < 0.95 * s {
                done = false;
                d[i] *= f;
                for j in 0..n {
                    b[(i, j)] /= f;
                    b[(j, i)] *= f;
                }
            }
        }
        if done {
            break;
        }
    }
    d
}

/// Propagators of the exponential integrators for x' = A x + N over a step
/// h: (e^{hA}, h phi_1(hA), h phi_2(hA)) with phi_1(z) = (e^z - 1)/z and
/// phi_2(z) = (e^z - 1 - z)/z^2, from one exponential of the augmented
/// block matrix [[hA, hI, 0], [0, 0, I], [0, 0, 0]], whose top row is
/// [e^{hA}, h phi_1(hA), h phi_2(hA)].
pub fn phi_propagators(a: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::<f64>::zeros(3 * n, 3 * n);
    for i in 0..n {
        for j in 0..n {
            m[(i, j)] = h * a[(i, j)];
        }
        m[(i, n + i)] = h;
        m[(n + i, 2 * n + i)] = 1.0;
    }
    let e = expm(&m);
    let phi0 = e.view((0, 0), (n, n)).into_owned();
    let phi1 = e.view((0, n), (n, n)).into_owned();
    let phi2 = e.view((0, 2 * n), (n, n)).into_owned();
    (phi0, phi1, phi2)
}

/// The eigendecomposition of the symmetric d x d matrix `c` (CMA-ES's
/// covariance, decomposed every generation or two) (column-major,
/// d = `eigenvalues.len()`): `q` ends with the eigenvectors as columns,
/// `eigenvalues` with the eigenvalues in the same order; `work` is a
/// buffer of d (d + 3). The textbook method (Golub and Van Loan, "Matrix
/// Computations", 4th ed., secs. 8.3.1 and 8.3.3): a Householder
/// reduction to tridiagonal form, accumulated in `q`, then implicit
/// symmetric QR steps with the Wilkinson shift, each a chase of Givens
/// rotations down the tridiagonal (kept as its diagonal and subdiagonal),
/// until every subdiagonal entry is below eps times its two diagonal
/// neighbours. nalgebra's `SymmetricEigen` does the same, with
/// allocations at every call (the tests compare the two). False if the
/// iterations do not settle.
pub fn symmetric_eigen(
    c: &[f64],
    q: &mut [f64],
    eigenvalues: &mut [f64],
    work: &mut [f64],
) -> bool {
    let n = eigenvalues.len();
    let (t, rest) = work.split_at_mut(n * n);
    let (v, rest) = rest.split_at_mut(n);
    let (w, sub) = rest.split_at_mut(n);
    // Column-major: entry (i, j) at j * n + i; t stays symmetric.
    t.copy_from_slice(c);
    q.fill(0.0);
    (0..n).for_each(|i| q[i * n + i] = 1.0);
    // Householder: zero column k below its subdiagonal with H = I - beta v
    // v^T on rows and columns k + 1.., where v = x - alpha e_1 and
    // alpha = -sign(x_1) |x|, x being that part of the column.
    for k in 0..n.saturating_sub(2) {
        let (lo, column) = (k + 1, &t[k * n..k * n + n]);
        let tail = column[k + 2..].iter().fold(0.0f64, |a, x| a.max(x.abs()));
        if tail == 0.0 {
            continue;
        }
        let norm = column[lo..].iter().map(|x| x * x).sum::<f64>().sqrt();
        let x0 = column[lo];
        let alpha = if x0 < 0.0 { norm } else { -norm };
        v[lo..].copy_from_slice(&column[lo..]);
        v[lo] = x0 - alpha;
        let beta = 2.0 / v[lo..].iter().map(|x| x * x).sum::<f64>();
        // p = beta T v, w = p - (beta / 2) (v^T p) v, T <- T - v w^T - w v^T.
        w[lo..].fill(0.0);
        for j in lo..n {
            let vj = beta * v[j];
            let column = &t[j * n + lo..j * n + n];
            w[lo..]
                .iter_mut()
                .zip(column)
                .for_each(|(wi, tij)| *wi += tij * vj);
        }
        let half = 0.5
            * beta
            * v[lo..]
                .iter()
                .zip(&w[lo..])
                .map(|(a, b)| a * b)
                .sum::<f64>();
        for i in lo..n {
            w[i] -= half * v[i];
        }
        for j in lo..n {
            let (vj, wj) = (v[j], w[j]);
            let column = &mut t[j * n + lo..j * n + n];
            for ((tij, vi), wi) in column.iter_mut().zip(&v[lo..]).zip(&w[lo..]) {
                *tij -= vi * wj + wi * vj;
            }
        }
        t[k * n + lo] = alpha;
        t[lo * n + k] = alpha;
        for i in k + 2..n {
            t[k * n + i] = 0.0;
            t[i * n + k] = 0.0;
        }
        // q <- q H, a column at a time: q_r. -= beta (q_r. . v) v^T.
        w.fill(0.0);
        for j in lo..n {
            let vj = v[j];
            w.iter_mut()
                .zip(&q[j * n..j * n + n])
                .for_each(|(s, qrj)| *s += qrj * vj);
        }
        for j in lo..n {
            let bvj = beta * v[j];
            q[j * n..j * n + n]
                .iter_mut()
                .zip(w.iter())
                .for_each(|(qrj, s)| *qrj -= s * bvj);
        }
    }
    // The tridiagonal: the diagonal in `eigenvalues`, the subdiagonal in
    // `sub` (sub[i] is entry (i + 1, i)).
    let diag = eigenvalues;
    for i in 0..n {
        diag[i] = t[i * n + i];
        if i + 1 < n {
            sub[i] = t[i * n + i + 1];
        }
    }
    let small = |diag: &[f64], sub: &[f64], i: usize| {
        sub[i].abs() <= f64::EPSILON * (diag[i].abs() + diag[i + 1].abs())
    };
    let (mut m, mut steps) = (n.saturating_sub(1), 0);
    while m > 0 {
        if small(diag, sub, m - 1) {
            sub[m - 1] = 0.0;
            m -= 1;
            continue;
        }
        steps += 1;
        if steps > 30 * n {
            return false;
        }
        let mut l = m - 1;
        while l > 0 && !small(diag, sub, l - 1) {
            l -= 1;
        }
        // The Wilkinson shift: the eigenvalue of the trailing 2 x 2 block
        // nearer its last diagonal entry.
        let delta = 0.5 * (diag[m - 1] - diag[m]);
        let e2 = sub[m - 1] * sub[m - 1];
        let root = (delta * delta + e2).sqrt();
        let mu = diag[m] - e2 / (delta + if delta < 0.0 { -root } else { root });
        // The chase: the rotation G of rows and columns k, k + 1 with
        // G^T (x, z) = (r, 0), x and z being entries (k, k - 1) and
        // (k + 1, k - 1), the latter the bulge (at k = l, the shifted
        // first column), so that G^T T G moves the bulge to (k + 2, k).
        let (mut x, mut z) = (diag[l] - mu, sub[l]);
        for k in l..m {
            // (No overflow: C's entries are far below 1e150.)
            let r = (x * x + z * z).sqrt();
            let (cos, sin) = if r == 0.0 { (1.0, 0.0) } else { (x / r, z / r) };
            if k > l {
                sub[k - 1] = r;
            }
            let (p, e, s) = (diag[k], sub[k], diag[k + 1]);
            diag[k] = cos * cos * p + 2.0 * cos * sin * e + sin * sin * s;
            diag[k + 1] = sin * sin * p - 2.0 * cos * sin * e + cos * cos * s;
            sub[k] = cos * sin * (s - p) + (cos * cos - sin * sin) * e;
            if k + 1 < m {
                z = sin * sub[k + 1];
                sub[k + 1] *= cos;
                x = sub[k];
            }
            let (qk, qk1) = q[k * n..k * n + 2 * n].split_at_mut(n);
            for (a, b) in qk.iter_mut().zip(qk1.iter_mut()) {
                (*a, *b) = (cos * *a + sin * *b, cos * *b - sin * *a);
            }
        }
    }
    true
}

/// Root of g between a and b (a sign change), bisected `steps` times in
/// log frequency (a, b > 0). A step that leaves the bracket as it was
/// (down to adjacent doubles, its midpoint is one of its ends) leaves it
/// so at every later step, since a step is a function of the bracket
/// alone: the search stops there with the answer all `steps` would give
/// (about 50 evaluations instead of 80 for a bracket a few per cent wide,
/// each a frequency-response solve in the tuner's margins).
pub fn bisect_log(g: impl Fn(f64) -> f64, mut a: f64, mut b: f64, steps: usize) -> f64 {
    let mut ga = g(a);
    for _ in 0..steps {
        let (a0, b0) = (a, b);
        let mid = (a * b).sqrt();
        let gm = g(mid);
        if ga * gm <= 0.0 {
            b = mid;
        } else {
            a = mid;
            ga = gm;
        }
        if a == a0 && b == b0 {
            break;
        }
    }
    (a * b).sqrt()
}

/// Maximum of a unimodal f on [a, b] by `steps` golden-section steps in log
/// frequency: (where, value).
pub fn golden_max_log(f: impl Fn(f64) -> f64, a: f64, b: f64, steps: usize) -> (f64, f64) {
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (a.ln(), b.ln());
    let mut x1 = hi - phi * (hi - lo);
    let mut x2 = lo + phi * (hi - lo);
    let (mut f1, mut f2) = (f(x1.exp()), f(x2.exp()));
    for _ in 0..steps {
        if f1 < f2 {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = f(x2.exp());
        } else {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = f(x1.exp());
        }
    }
    let x = 0.5 * (lo + hi);
    (x.exp(), f(x.exp()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bisection as it was, every step taken.
    fn bisect_log_every_step(g: impl Fn(f64) -> f64, mut a: f64, mut b: f64, steps: usize) -> f64 {
        let mut ga = g(a);
        for _ in 0..steps {
            let mid = (a * b).sqrt();
            let gm = g(mid);
            if ga * gm <= 0.0 {
                b = mid;
            } else {
                a = mid;
                ga = gm;
            }
        }
        (a * b).sqrt()
    }

    #[test]
    fn bisection_stopped_at_its_fixed_point_gives_every_steps_answer_to_the_bit() {
        use std::cell::Cell;
        let calls = Cell::new(0usize);
        let mut saved = 0;
        // Roots inside, at an end (g = 0 there) and brackets from a few
        // ulps to a decade wide, for several step counts.
        for (k, root) in [1.0, 3.7, 29.306481750569, 1e4, 2.5e-3]
            .into_iter()
            .enumerate()
        {
            for width in [1.0 + 4.0 * f64::EPSILON, 1.0001, 1.02, 10.0] {
                for (a, b) in [
                    (root / width, root * width),
                    (root, root * width),
                    (root / width, root),
                ] {
                    for steps in [0, 1, 20, 60, 80, 200] {
                        let g = |w: f64| {
                            calls.set(calls.get() + 1);
                            (w / root).ln() * (1.0 + k as f64)
                        };
                        let want = bisect_log_every_step(g, a, b, steps);
                        let before = calls.get();
                        let got = bisect_log(g, a, b, steps);
                        let used = calls.get() - before;
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "root {root} [{a}, {b}] {steps} steps"
                        );
                        assert!(used <= steps + 1);
                        saved += steps + 1 - used;
                    }
                }
            }
        }
        assert!(saved > 0, "the fixed point is reached within 200 steps");
        // A bracket 2 % wide is at its fixed point in about 50 steps: its
        // log width ln(101/99) = 0.020 halves each step down to that of
        // adjacent doubles near 100, 2^-46 / 100 = 1.4e-16, so about
        // log2(0.020 / 1.4e-16) = 47 steps, plus the evaluation at a and
        // the step that finds the bracket unchanged.
        let before = calls.get();
        bisect_log(
            |w| {
                calls.set(calls.get() + 1);
                w - 100.0
            },
            99.0,
            101.0,
            80,
        );
        let used = calls.get() - before;
        assert!((45..=60).contains(&used), "{used} evaluations");
    }

    #[test]
    fn gauss_legendre_is_exact_for_degree_2n_minus_1() {
        let rule = GaussLegendre::new(8);
        // x^15 + 3 x^14 on [0, 2]: 2^16/16 + 3 * 2^15/15
        let exact = 65536.0 / 16.0 + 3.0 * 32768.0 / 15.0;
        let got = rule.integrate(0.0, 2.0, |x| x.powi(15) + 3.0 * x.powi(14));
        assert!((got - exact).abs() / exact < 1e-13, "{got} vs {exact}");
        let weights: f64 = rule.weights.iter().sum();
        assert!((weights - 2.0).abs() < 1e-14);
    }

    #[test]
    fn gauss_legendre_32_integrates_smooth_functions() {
        let got = GaussLegendre::order32().integrate(0.0, std::f64::consts::PI, f64::sin);
        assert!((got - 2.0).abs() < 1e-14);
    }

    #[test]
    fn expm_of_a_damped_oscillator_matches_the_analytic_solution() {
        // x'' + 2 z w x' + w^2 x = 0 with very different scales (w = 9e4 rad/s).
        let (w, z, t) = (9.0e4_f64, 0.05_f64, 1.3e-4_f64);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * z * w]);
        let e = expm(&(&a * t));
        let wd = w * (1.0 - z * z).sqrt();
        let decay = (-z * w * t).exp();
        let x11 = decay * ((wd * t).cos() + z * w / wd * (wd * t).sin());
        let x12 = decay * (wd * t).sin() / wd;
        let x21 = -w * w * x12;
        assert!((e[(0, 0)] - x11).abs() < 1e-12, "{} vs {x11}", e[(0, 0)]);
        assert!((e[(0, 1)] - x12).abs() < 1e-12 * x12.abs().max(1e-9));
        assert!((e[(1, 0)] - x21).abs() < 1e-9 * x21.abs());
    }

    #[test]
    fn phi_propagators_of_a_scalar() {
        for &(lambda, h) in &[(-3.0e4_f64, 1e-4_f64), (-0.5, 1e-4), (2.0, 0.3)] {
            let z = lambda * h;
            let a = DMatrix::from_element(1, 1, lambda);
            let (e, p1, p2) = phi_propagators(&a, h);
            let phi1 = z.exp_m1() / z;
            let phi2 = (z.exp_m1() - z) / (z * z);
            assert!((e[(0, 0)] - z.exp()).abs() < 1e-13);
            assert!(
                (p1[(0, 0)] - h * phi1).abs() < 1e-12 * h,
                "{} vs {}",
                p1[(0, 0)],
                h * phi1
            );
            assert!(
                (p2[(0, 0)] - h * phi2).abs() < 1e-10 * h,
                "{} vs {}",
                p2[(0, 0)],
                h * phi2
            );
        }
    }

    #[test]
    fn simpson_is_exact_for_cubics() {
        let got = simpson(1.0, 3.0, 2, |x| x * x * x);
        assert!((got - 20.0).abs() < 1e-12);
    }

    #[test]
    fn the_eigendecomposition_matches_nalgebra() {
        // splitmix64 and Box-Muller: normal draws for the test matrices.
        let mut state = 8u64;
        let mut uniform = move || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut normal = move || {
            let (u1, u2) = (uniform().max(1e-300), uniform());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        for case in 0..300 {
            let n = 1 + case % 9;
            // A random covariance-like matrix, some with repeated or tiny
            // eigenvalues and some diagonal.
            let g: Vec<f64> = (0..n * n).map(|_| normal()).collect();
            let mut c = DMatrix::from_fn(n, n, |i, j| {
                (0..n).map(|k| g[i * n + k] * g[j * n + k]).sum::<f64>()
            });
            match case % 4 {
                1 => c = DMatrix::identity(n, n) * 2.5,
                2 => c = DMatrix::from_diagonal(&c.diagonal()),
                3 => c += DMatrix::identity(n, n) * 1e6,
                _ => {}
            }
            let (mut q, mut e, mut t) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n * (n + 3)]);
            assert!(
                symmetric_eigen(c.as_slice(), &mut q, &mut e, &mut t),
                "case {case}"
            );
            let q = DMatrix::from_column_slice(n, n, &q);
            let rebuilt = &q
                * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(e.clone()))
                * q.transpose();
            let scale = c.abs().max();
            assert!((&rebuilt - &c).abs().max() <= 1e-13 * scale, "case {case}");
            assert!((q.transpose() * &q - DMatrix::identity(n, n)).abs().max() <= 1e-13);
            let mut ours = e.clone();
            let mut theirs: Vec<f64> = nalgebra::SymmetricEigen::new(c.clone())
                .eigenvalues
                .iter()
                .copied()
                .collect();
            ours.sort_by(f64::total_cmp);
            theirs.sort_by(f64::total_cmp);
            for (a, b) in ours.iter().zip(&theirs) {
                assert!(
                    (a - b).abs() <= 1e-13 * scale,
                    "case {case}: {ours:?} {theirs:?}"
                );
            }
        }
    }
}
