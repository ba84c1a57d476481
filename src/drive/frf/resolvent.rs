//! The plant's resolvent (j w I - A)^{-1} at many frequencies, and the
//! frequency's 17 x 17 system solved through it.
//!
//! A's core (see [`Resolvent`]) is balanced and reduced once to upper
//! Hessenberg form, Q H Q^T (Q orthogonal). At each frequency j w I - H is
//! then upper Hessenberg too, and Gaussian
//! elimination with partial pivoting between neighbouring rows factors it
//! in O(n^2) (n - 1 row operations of falling length) instead of the O(n^3)
//! of a dense LU. The system's top-left block is always j w I - A (the
//! controller rows and columns are the only ones that change with the loops
//! closed), so the controller outputs come from its 4 x 4 Schur complement.
//!
//! Measured on the 2-core Xeon (`cargo bench --bench tune`, the same run):
//! the sampled drive plant's scan of 1045 frequencies in 4.1 ms against
//! 7.7 ms by the dense LU, the same tuned gains to seven digits.

use super::*;

type CxVect = SVector<Cx, STATES>;

/// (j w I - A)^{-1} by parts. A state whose row of A is zero (the PI
/// integrals of the plant with no controller) is v / (j w) at once; one
/// whose column is zero within the rest and whose row reads no other such
/// state (the motor lag, a pure integral of the speed) comes last from the
/// others. The core left (the mechanics and the windings) is balanced,
/// D^{-1} A D with D powers of two (Parlett and Reinsch: its entries span
/// 1 to 1e11, stiffness over mass against resistance over inductance), and
/// reduced to Hessenberg form D^{-1} A D = Q H Q^T once.
#[derive(Debug, Clone)]
pub(super) struct Resolvent {
    a: Mat,
    first: Vec<usize>,
    last: Vec<usize>,
    core: Vec<usize>,
    scale: [f64; STATES],
    /// Q and H of the core, row-major (the first `core.len()` rows and
    /// columns).
    q: [[f64; STATES]; STATES],
    h: [[f64; STATES]; STATES],
}

impl Resolvent {
    pub(super) fn new(a: &Mat) -> Self {
        let n = STATES;
        let first: Vec<usize> = (0..n)
            .filter(|&i| (0..n).all(|j| a[(i, j)] == 0.0))
            .collect();
        let rest: Vec<usize> = (0..n).filter(|i| !first.contains(i)).collect();
        let zero_column = |j: usize| rest.iter().all(|&i| i == j || a[(i, j)] == 0.0);
        let mut last: Vec<usize> = rest.iter().copied().filter(|&j| zero_column(j)).collect();
        // A last state may not read another (they are solved independently).
        let reads_last =
            |i: usize, last: &[usize]| last.iter().any(|&k| k != i && a[(i, k)] != 0.0);
        while let Some(pos) = last.iter().position(|&i| reads_last(i, &last)) {
            last.remove(pos);
        }
        let core: Vec<usize> = rest.iter().copied().filter(|i| !last.contains(i)).collect();
        let nc = core.len();
        let core_a = DMatrix::from_fn(nc, nc, |i, j| a[(core[i], core[j])]);
        let d = crate::numeric::balance(&core_a);
        let b = DMatrix::from_fn(nc, nc, |i, j| core_a[(i, j)] * d[j] / d[i]);
        let (q_core, h_core) = b.hessenberg().unpack();
        let (mut q, mut h, mut scale) = (
            [[0.0; STATES]; STATES],
            [[0.0; STATES]; STATES],
            [1.0; STATES],
        );
        for i in 0..nc {
            scale[i] = d[i];
            for j in 0..nc {
                q[i][j] = q_core[(i, j)];
                h[i][j] = h_core[(i, j)];
            }
        }
        Self {
            a: *a,
            first,
            last,
            core,
            scale,
            q,
            h,
        }
    }

    /// v_k <- (j w I - A)^{-1} v_k for every vector; false where j w I - A
    /// is singular (w = 0 with the PI integrals' zero rows).
    pub(super) fn solve(&self, w: f64, v: &mut [CxVect]) -> bool {
        const MAX: usize = 5;
        assert!(v.len() <= MAX, "at most {MAX} right-hand sides");
        let k_count = v.len();
        let zero = Cx::new(0.0, 0.0);
        let jw = Cx::new(0.0, w);
        let diag = |i: usize| jw - self.a[(i, i)];
        let mut y = [CxVect::zeros(); MAX];
        let y = &mut y[..k_count];
        for &i in &self.first {
            if diag(i) == zero {
                return false;
            }
            for (yk, vk) in y.iter_mut().zip(v.iter()) {
                yk[i] = vk[i] / diag(i);
            }
        }
        // The rest's right-hand sides take the first states' columns.
        for (yk, vk) in y.iter().zip(v.iter_mut()) {
            for &i in self.core.iter().chain(&self.last) {
                for &j in &self.first {
                    vk[i] += self.a[(i, j)] * yk[j];
                }
            }
        }
        // The core: T = j w I - H (row-major) with right-hand sides Q^T D^{-1} v.
        let nc = self.core.len();
        let mut t = [[zero; STATES]; STATES];
        for (i, row) in t.iter_mut().enumerate().take(nc) {
            // Below the subdiagonal H is zero.
            for (j, entry) in row
                .iter_mut()
                .enumerate()
                .take(nc)
                .skip(i.saturating_sub(1))
            {
                *entry = Cx::new(-self.h[i][j], 0.0);
            }
            row[i].im += w;
        }
        let mut u = [[zero; STATES]; MAX];
        let u = &mut u[..k_count];
        for (uk, vk) in u.iter_mut().zip(v.iter()) {
            let mut scaled = [zero; STATES];
            for j in 0..nc {
                scaled[j] = vk[self.core[j]] / self.scale[j];
            }
            for j in 0..nc {
                let qj = &self.q[j];
                for i in 0..nc {
                    uk[i] += scaled[j] * qj[i];
                }
            }
        }
        // Elimination of the subdiagonal, pivoting row k against row k + 1.
        for k in 0..nc.saturating_sub(1) {
            if t[k + 1][k].norm_sqr() > t[k][k].norm_sqr() {
                t.swap(k, k + 1);
                for uk in u.iter_mut() {
                    uk.swap(k, k + 1);
                }
            }
            if t[k][k] == zero {
                return false;
            }
            let l = t[k + 1][k] / t[k][k];
            if l != zero {
                let (upper, lower) = t.split_at_mut(k + 1);
                let (pivot, next) = (&upper[k], &mut lower[0]);
                for j in k + 1..nc {
                    next[j] -= l * pivot[j];
                }
                for uk in u.iter_mut() {
                    let above = uk[k];
                    uk[k + 1] -= l * above;
                }
            }
            t[k + 1][k] = zero;
        }
        if nc > 0 && t[nc - 1][nc - 1] == zero {
            return false;
        }
        // Back-substitution, then y = D Q u.
        for (uk, yk) in u.iter_mut().zip(y.iter_mut()) {
            for i in (0..nc).rev() {
                let mut s = uk[i];
                for j in i + 1..nc {
                    s -= t[i][j] * uk[j];
                }
                uk[i] = s / t[i][i];
            }
            for i in 0..nc {
                let mut s = zero;
                for j in 0..nc {
                    s += uk[j] * self.q[i][j];
                }
                yk[self.core[i]] = s * self.scale[i];
            }
        }
        // The last states from everything else.
        for &i in &self.last {
            if diag(i) == zero {
                return false;
            }
            for (yk, vk) in y.iter_mut().zip(v.iter()) {
                let mut s = vk[i];
                for &j in &self.core {
                    s += self.a[(i, j)] * yk[j];
                }
                yk[i] = s / diag(i);
            }
        }
        v.copy_from_slice(y);
        true
    }
}

/// The four controller outputs among the unknowns.
const SIGNALS: usize = UNKNOWNS - STATES;

/// M z = rhs for a system whose top-left block is j w I - A (every
/// `Linearised::system`): the states' rows give z_x = R (r_x - M_xs z_s)
/// with R = (j w I - A)^{-1}, and the controller rows the Schur complement
/// (M_ss - M_sx R M_xs) z_s = r_s - M_sx R r_x. NaN where M is singular.
pub(super) fn solve_structured(res: &Resolvent, w: f64, m: &System, rhs: &Unknowns) -> Unknowns {
    let zero = Cx::new(0.0, 0.0);
    let nan = || Unknowns::repeat(Cx::new(f64::NAN, f64::NAN));
    // R r_x and R M_xs's columns, those that are not zero (in every system
    // but the compliance's r_x is zero, and only u_d and u_q reach the
    // plant).
    let mut vectors = [CxVect::zeros(); 1 + SIGNALS];
    let mut which = [0usize; 1 + SIGNALS]; // 0: r_x, 1 + b: column b
    let mut count = 0;
    for (slot, c) in std::iter::once(None)
        .chain((0..SIGNALS).map(Some))
        .enumerate()
    {
        let v = CxVect::from_fn(|i, _| match c {
            None => rhs[i],
            Some(b) => m[(i, STATES + b)],
        });
        if v.iter().any(|x| *x != zero) {
            vectors[count] = v;
            which[count] = slot;
            count += 1;
        }
    }
    if !res.solve(w, &mut vectors[..count]) {
        return nan();
    }
    let mut y_r = CxVect::zeros();
    let mut y_s = [None; SIGNALS];
    for (v, &slot) in vectors[..count].iter().zip(&which[..count]) {
        match slot {
            0 => y_r = *v,
            b => y_s[b - 1] = Some(*v),
        }
    }
    let mut schur = SMatrix::<Cx, SIGNALS, SIGNALS>::zeros();
    let mut r_s = SVector::<Cx, SIGNALS>::zeros();
    for a in 0..SIGNALS {
        let row = STATES + a;
        r_s[a] = rhs[row];
        for j in 0..STATES {
            r_s[a] -= m[(row, j)] * y_r[j];
        }
        for (b, yb) in y_s.iter().enumerate() {
            let mut s = m[(row, STATES + b)];
            if let Some(yb) = yb {
                for j in 0..STATES {
                    s -= m[(row, j)] * yb[j];
                }
            }
            schur[(a, b)] = s;
        }
    }
    let Some(z_s) = schur.lu().solve(&r_s) else {
        return nan();
    };
    let mut z = Unknowns::zeros();
    for i in 0..STATES {
        let mut s = y_r[i];
        for (b, yb) in y_s.iter().enumerate() {
            if let Some(yb) = yb {
                s -= yb[i] * z_s[b];
            }
        }
        z[i] = s;
    }
    for b in 0..SIGNALS {
        z[STATES + b] = z_s[b];
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plant with a non-finite entry (a broken design) is balanced and
    /// reduced without hanging, and its solve answers NaN, not a number.
    #[test]
    fn a_broken_plant_ends_in_nan() {
        let mut a = -Mat::identity();
        a[(0, 1)] = f64::INFINITY;
        a[(1, 0)] = 1.0;
        let r = Resolvent::new(&a);
        let mut v = [CxVect::from_element(Cx::new(1.0, 0.0))];
        let solved = r.solve(1.0, &mut v);
        assert!(!solved || v[0].iter().any(|x| !x.re.is_finite()));
    }
}
