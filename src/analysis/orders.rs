//! Order analysis: the amplitude and phase of a signal at frequencies known
//! exactly (the orders of a run: pinion rotation, mesh, their sidebands, the
//! motor's 6 f_e, the drive's resonances), by one linear least-squares fit of
//! all of them together with the mean, over the analysis window.
//!
//! Model: x(t_n) = c + sum_j (a_j cos w_j t_n + b_j sin w_j t_n), t_n the
//! sample times from the start of the run, so phases compare across runs.
//! A tone A cos(w t + phi) reads a = A cos(phi), b = -A sin(phi).
//!
//! The Gram matrix of the basis is built in closed form (sums of cosines
//! over n = 0..N-1 are Dirichlet kernels), and the projections by one
//! complex rotation per order and sample, so a fit costs O(N J + J^3) for N
//! samples and J orders, not O(N J^2). All signals of a run share the Gram
//! matrix (the same window and orders).
//!
//! Resolvability. An order is reported as a number only when the window can
//! tell it apart:
//! - periods: the window holds at least [`MIN_PERIODS`] of its periods; an
//!   order that is a whole harmonic of a base frequency whose whole periods
//!   the window spans (the pinion rotation, in windows of whole revolutions:
//!   every shaft, mesh, sideband and 6 f_e order) needs one period, since it
//!   is then exactly orthogonal to the mean and to every other harmonic;
//! - neighbours: its variance inflation in the joint fit, VIF = (G^-1)_jj
//!   G_jj, is at most [`MAX_VIF`] (two tones closer than about half a bin,
//!   0.5 / T, are confounded and inflate it). Orders closer than a quarter
//!   bin to an order already fitted are not fitted at all.
//!
//! Otherwise the order is `resolved: false` with the reason, and no number.
//! The error bound, for tones of known frequency in white noise of standard
//! deviation sigma: each coefficient's standard deviation is
//! sigma sqrt(2 VIF / N), so a resolved amplitude is within
//! 5 sigma sqrt(2 VIF / N) of the truth with overwhelming probability
//! (tested on random tone sets), and exact to rounding without noise.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Periods a non-harmonic order needs in the window.
pub const MIN_PERIODS: f64 = 2.0;
/// The largest variance inflation a resolved order may have.
pub const MAX_VIF: f64 = 1.5;
/// Orders with at least this many periods in the window are fitted (even
/// when they are not resolved), so that their energy is not mistaken for
/// their neighbours'.
pub const MIN_FITTED_PERIODS: f64 = 0.2;

/// What an order is.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum OrderLabel {
    /// k times the pinion's rotation frequency.
    Shaft,
    /// k times the mesh frequency (teeth times the rotation).
    Mesh,
    /// Mesh plus rotation.
    SidebandUpper,
    /// Mesh minus rotation.
    SidebandLower,
    /// k times six times the motor's electrical frequency (dead time).
    #[serde(rename = "motor_6fe")]
    Motor6fe,
    /// The k-th oscillatory mode of the closed-loop drive.
    Resonance,
    /// k times the rack's segment-pass frequency v / L_s.
    SegmentPass,
}

impl OrderLabel {
    pub fn as_str(self) -> &'static str {
        match self {
            OrderLabel::Shaft => "shaft",
            OrderLabel::Mesh => "mesh",
            OrderLabel::SidebandUpper => "sideband_upper",
            OrderLabel::SidebandLower => "sideband_lower",
            OrderLabel::Motor6fe => "motor_6fe",
            OrderLabel::Resonance => "resonance",
            OrderLabel::SegmentPass => "segment_pass",
        }
    }
}

/// An order to fit: its kind, its number and its exact frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Order {
    pub label: OrderLabel,
    pub k: u32,
    pub hz: f64,
}

/// One order of one signal, as measured. `amplitude` and `phase_deg` are
/// `None` when the order is not resolved; `reason` then says why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct OrderLine {
    pub label: OrderLabel,
    pub k: u32,
    pub hz: f64,
    /// In the signal's unit (um, m/s^2, r/min).
    pub amplitude: Option<f64>,
    /// Of A cos(2 pi f t + phase), t from the start of the run, degrees.
    pub phase_deg: Option<f64>,
    /// Periods of the order in the window.
    pub periods: f64,
    pub resolved: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The analysis window of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Time of the first sample, s (from the start of the run).
    pub start_s: f64,
    pub samples: usize,
    pub rate_hz: f64,
    /// The base frequency whose whole periods the window spans, if any,
    /// and how many: (f_base, periods).
    pub whole_periods_of: Option<(f64, u32)>,
}

impl Window {
    pub fn length_s(&self) -> f64 {
        self.samples as f64 / self.rate_hz
    }
}

/// sum_{n=0}^{N-1} exp(i (theta n + phi)) as (re, im).
fn dirichlet(theta: f64, phi: f64, n: usize) -> (f64, f64) {
    // exp(i theta n) only sees theta modulo 2 pi: reduce it to (-pi, pi].
    let theta = theta - TAU * (theta / TAU).round();
    let half = 0.5 * theta;
    let s = half.sin();
    let nf = n as f64;
    // The sum is exp(i (phi + (N-1) theta / 2)) sin(N theta / 2) / sin(theta / 2),
    // and N exp(i phi) in the limit theta -> 0.
    let mag = if s.abs() < 1e-14 {
        nf
    } else {
        (nf * half).sin() / s
    };
    let arg = phi + (nf - 1.0) * half;
    (mag * arg.cos(), mag * arg.sin())
}

/// Sums over the window of the products of two basis functions of
/// frequencies (theta_a, theta_b) per sample and phases (p_a, p_b):
/// (cos cos, cos sin, sin cos, sin sin).
fn products(ta: f64, pa: f64, tb: f64, pb: f64, n: usize) -> [f64; 4] {
    let (dc, ds) = dirichlet(ta - tb, pa - pb, n);
    let (sc, ss) = dirichlet(ta + tb, pa + pb, n);
    [
        0.5 * (dc + sc), // cos a cos b
        0.5 * (ss - ds), // cos a sin b
        0.5 * (ss + ds), // sin a cos b
        0.5 * (dc - sc), // sin a sin b
    ]
}

/// The fit of a set of orders over a window: which orders were fitted,
/// the inverse Gram matrix, and each order's reason for not being trusted.
pub struct OrderFit {
    window: Window,
    orders: Vec<Order>,
    /// Index into the fitted columns (order j: 1 + 2 f, 2 + 2 f), or None.
    column: Vec<Option<usize>>,
    verdict: Vec<Result<(), String>>,
    gram_inv: nalgebra::DMatrix<f64>,
    /// Per fitted order: phase step per sample and phase of the first sample.
    steps: Vec<(f64, f64)>,
}

fn describe(o: &Order) -> String {
    format!(
        "{} k={} ({} Hz)",
        o.label.as_str(),
        o.k,
        crate::range::num(o.hz)
    )
}

impl OrderFit {
    /// Decide what can be fitted and build the (inverse) Gram matrix.
    pub fn new(window: Window, orders: &[Order]) -> Self {
        let t = window.length_s();
        let nyquist = 0.5 * window.rate_hz;
        let harmonic = |o: &Order| {
            window.whole_periods_of.is_some_and(|(base, periods)| {
                let h = o.hz / base;
                periods >= 1 && (h - h.round()).abs() < 1e-9 * h.max(1.0) && h.round() >= 1.0
            })
        };
        let mut verdict = Vec::with_capacity(orders.len());
        let mut fitted: Vec<usize> = Vec::new();
        for (j, o) in orders.iter().enumerate() {
            let periods = o.hz * t;
            let need = if harmonic(o) { 1.0 } else { MIN_PERIODS };
            let v = if !(o.hz > 0.0 && o.hz < nyquist) {
                Err(format!(
                    "{} Hz is outside 0..{} Hz, the record's band",
                    crate::range::num(o.hz),
                    crate::range::num(nyquist)
                ))
            } else if periods < need - o.hz / window.rate_hz - 1e-9 {
                // (A window of whole periods is whole to within a sample.)
                Err(format!(
                    "the {} s window holds {} of its periods; {} are needed",
                    crate::range::num(t),
                    crate::range::num((periods * 100.0).round() / 100.0),
                    need
                ))
            } else if let Some(&other) = fitted
                .iter()
                .find(|&&f| (orders[f].hz - o.hz).abs() < 0.25 / t)
            {
                Err(format!(
                    "it coincides with {} within a quarter of the window's {} Hz resolution",
                    describe(&orders[other]),
                    crate::range::num(1.0 / t)
                ))
            } else {
                Ok(())
            };
            // An order with at least one period in the band is fitted even
            // when it is not trusted (its energy then does not leak into the
            // others), unless it coincides with one already fitted.
            let coincides = fitted
                .iter()
                .any(|&f| (orders[f].hz - o.hz).abs() < 0.25 / t);
            if o.hz > 0.0 && o.hz < nyquist && periods >= MIN_FITTED_PERIODS && !coincides {
                fitted.push(j);
            }
            verdict.push(v);
        }
        let mut column = vec![None; orders.len()];
        for (f, &j) in fitted.iter().enumerate() {
            column[j] = Some(1 + 2 * f);
        }
        let n = window.samples;
        let dt = 1.0 / window.rate_hz;
        let steps: Vec<(f64, f64)> = fitted
            .iter()
            .map(|&j| {
                let w = TAU * orders[j].hz;
                (w * dt, w * window.start_s)
            })
            .collect();
        let m = 1 + 2 * fitted.len();
        let mut g = nalgebra::DMatrix::<f64>::zeros(m, m);
        g[(0, 0)] = n as f64;
        for (a, &(ta, pa)) in steps.iter().enumerate() {
            // With the constant column: theta_b = 0, phase 0.
            let p = products(ta, pa, 0.0, 0.0, n);
            let (ca, sa) = (1 + 2 * a, 2 + 2 * a);
            g[(ca, 0)] = p[0];
            g[(0, ca)] = p[0];
            g[(sa, 0)] = p[2];
            g[(0, sa)] = p[2];
            for (b, &(tb, pb)) in steps.iter().enumerate().skip(a) {
                let q = products(ta, pa, tb, pb, n);
                let (cb, sb) = (1 + 2 * b, 2 + 2 * b);
                g[(ca, cb)] = q[0];
                g[(ca, sb)] = q[1];
                g[(sa, cb)] = q[2];
                g[(sa, sb)] = q[3];
                g[(cb, ca)] = q[0];
                g[(sb, ca)] = q[1];
                g[(cb, sa)] = q[2];
                g[(sb, sa)] = q[3];
            }
        }
        let gram_inv = g
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| g.clone().pseudo_inverse(1e-12).unwrap_or(g.clone() * 0.0));
        // Variance inflation of each fitted order (the worse of its two columns).
        for (j, col) in column.iter().enumerate() {
            if let (Some(c), Ok(())) = (col, &verdict[j]) {
                let vif = [*c, c + 1]
                    .iter()
                    .map(|&i| gram_inv[(i, i)] * g[(i, i)])
                    .fold(0.0, f64::max);
                if !(vif <= MAX_VIF) {
                    let near = fitted
                        .iter()
                        .filter(|&&f| f != j)
                        .min_by(|&&x, &&y| {
                            (orders[x].hz - orders[j].hz)
                                .abs()
                                .total_cmp(&(orders[y].hz - orders[j].hz).abs())
                        })
                        .map_or("the mean".to_string(), |&f| describe(&orders[f]));
                    verdict[j] = Err(format!(
                        "the window cannot separate it from {near}: its variance inflation is {} (at most {MAX_VIF})",
                        crate::range::num((vif * 100.0).round() / 100.0)
                    ));
                }
            }
        }
        OrderFit {
            window,
            orders: orders.to_vec(),
            column,
            verdict,
            gram_inv,
            steps,
        }
    }

    /// The orders of one signal (its samples over the window).
    pub fn lines(&self, signal: &[f64]) -> Vec<OrderLine> {
        self.analyse(signal).0
    }

    /// The orders of one signal, and what the fit leaves of it: the signal
    /// less its mean and every fitted order (resolved or not), where the
    /// lines no order explains are to be found.
    pub fn analyse(&self, signal: &[f64]) -> (Vec<OrderLine>, Vec<f64>) {
        self.analyse_all(&[signal])
            .pop()
            .expect("one signal in, one out")
    }

    /// [`OrderFit::analyse`] of several signals of the same window at once:
    /// each order's cosine and sine are generated once for all of them,
    /// and four orders at a time side by side (independent rotations the
    /// processor overlaps, in lanes the compiler vectorises). Every
    /// product and sum is the one [`OrderFit::analyse`] of a signal alone
    /// would take, in the same order, so the results are the same to the
    /// bit. The trial bench times it beside [`OrderFit::analyse_each`] of
    /// each signal.
    pub fn analyse_all(&self, signals: &[&[f64]]) -> Vec<(Vec<OrderLine>, Vec<f64>)> {
        let m = 1 + 2 * self.steps.len();
        let lens: Vec<usize> = signals
            .iter()
            .map(|s| self.window.samples.min(s.len()))
            .collect();
        let longest = lens.iter().copied().max().unwrap_or(0);
        let mut out = Vec::with_capacity(signals.len());
        let mut coefs = Vec::with_capacity(signals.len());
        for (signal, &n) in signals.iter().zip(&lens) {
            let mut rhs = nalgebra::DVector::<f64>::zeros(m);
            rhs[0] = signal[..n].iter().sum();
            coefs.push(rhs);
        }
        // Projections: rhs[1 + 2 f] = sum x_k cos, rhs[2 + 2 f] = sum x_k sin,
        // every signal from the same rotation (a signal shorter than the
        // window stops adding at its end).
        for (g, group) in self.steps.chunks(LANES).enumerate() {
            let mut sums = vec![([0.0; LANES], [0.0; LANES]); signals.len()];
            rotate_lanes(group, longest, |k, c, s| {
                for ((re, im), (signal, &n)) in sums.iter_mut().zip(signals.iter().zip(&lens)) {
                    if k < n {
                        let x = signal[k];
                        for l in 0..LANES {
                            re[l] += x * c[l];
                            im[l] += x * s[l];
                        }
                    }
                }
            });
            for (rhs, (re, im)) in coefs.iter_mut().zip(&sums) {
                for l in 0..group.len() {
                    rhs[1 + 2 * (g * LANES + l)] = re[l];
                    rhs[2 + 2 * (g * LANES + l)] = im[l];
                }
            }
        }
        let coefs: Vec<nalgebra::DVector<f64>> =
            coefs.iter().map(|rhs| &self.gram_inv * rhs).collect();
        let mut residuals: Vec<Vec<f64>> = signals
            .iter()
            .zip(&coefs)
            .zip(&lens)
            .map(|((signal, coef), &n)| signal[..n].iter().map(|x| x - coef[0]).collect())
            .collect();
        // Each sample less order 0, then 1, ...: the sequence of the
        // subtractions is that of one order at a time over all samples,
        // every signal's from the same rotation (one rotation instead of
        // one per signal: 4.0 to 3.2 ms for the paper run's three signals
        // and 23 orders).
        for (g, group) in self.steps.chunks(LANES).enumerate() {
            let lanes: Vec<([f64; LANES], [f64; LANES])> = coefs
                .iter()
                .map(|coef| {
                    let (mut a, mut b) = ([0.0; LANES], [0.0; LANES]);
                    for l in 0..group.len() {
                        a[l] = coef[1 + 2 * (g * LANES + l)];
                        b[l] = coef[2 + 2 * (g * LANES + l)];
                    }
                    (a, b)
                })
                .collect();
            // Idle lanes subtract a * 1 + b * 0 = 0 with a = b = 0,
            // which leaves every residual as it was, to the bit.
            rotate_lanes(group, longest, |k, c, s| {
                for (residual, (a, b)) in residuals.iter_mut().zip(&lanes) {
                    if let Some(r) = residual.get_mut(k) {
                        let mut v = *r;
                        for l in 0..LANES {
                            v -= a[l] * c[l] + b[l] * s[l];
                        }
                        *r = v;
                    }
                }
            });
        }
        for (coef, residual) in coefs.iter().zip(residuals) {
            out.push((self.lines_of(coef), residual));
        }
        out
    }

    /// [`OrderFit::analyse`] one order at a time over all samples, as
    /// it was first written: the baseline the trial bench times beside
    /// [`OrderFit::analyse_all`] (and the tests' reference for it).
    pub fn analyse_each(&self, signal: &[f64]) -> (Vec<OrderLine>, Vec<f64>) {
        let n = self.window.samples.min(signal.len());
        let m = 1 + 2 * self.steps.len();
        let mut rhs = nalgebra::DVector::<f64>::zeros(m);
        rhs[0] = signal[..n].iter().sum();
        for (f, &step) in self.steps.iter().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            rotate(step, n, |k, c, s| {
                re += signal[k] * c;
                im += signal[k] * s;
            });
            rhs[1 + 2 * f] = re;
            rhs[2 + 2 * f] = im;
        }
        let coef = &self.gram_inv * rhs;
        let mut residual: Vec<f64> = signal[..n].iter().map(|x| x - coef[0]).collect();
        for (f, &step) in self.steps.iter().enumerate() {
            let (a, b) = (coef[1 + 2 * f], coef[2 + 2 * f]);
            rotate(step, n, |k, c, s| residual[k] -= a * c + b * s);
        }
        (self.lines_of(&coef), residual)
    }

    fn lines_of(&self, coef: &nalgebra::DVector<f64>) -> Vec<OrderLine> {
        let t = self.window.length_s();
        self.orders
            .iter()
            .enumerate()
            .map(|(j, o)| {
                let fit = self.column[j].map(|c| (coef[c], coef[c + 1]));
                let (amplitude, phase_deg, reason) = match (&self.verdict[j], fit) {
                    (Ok(()), Some((a, b))) => {
                        (Some(a.hypot(b)), Some((-b).atan2(a).to_degrees()), None)
                    }
                    (Err(e), _) => (None, None, Some(e.clone())),
                    (Ok(()), None) => (None, None, Some("not fitted".to_string())),
                };
                OrderLine {
                    label: o.label,
                    k: o.k,
                    hz: o.hz,
                    resolved: amplitude.is_some(),
                    amplitude,
                    phase_deg,
                    periods: o.hz * t,
                    reason,
                }
            })
            .collect()
    }
}

/// Orders generated side by side in [`rotate_lanes`].
const LANES: usize = 4;

/// [`rotate`] of up to [`LANES`] orders at once: `f(k, cos, sin)` with
/// lane l the phase `phase_l + step_l k` (lanes past the group's orders
/// hold a zero step and phase, cos 1 and sin 0, which the callers skip
/// or multiply by zero). Each lane's numbers are exactly those of
/// [`rotate`] for its order.
fn rotate_lanes(
    group: &[(f64, f64)],
    n: usize,
    mut f: impl FnMut(usize, &[f64; LANES], &[f64; LANES]),
) {
    let (mut step, mut phase) = ([0.0; LANES], [0.0; LANES]);
    for (l, &(st, ph)) in group.iter().enumerate() {
        step[l] = st;
        phase[l] = ph;
    }
    let (mut ds, mut dc) = ([0.0; LANES], [1.0; LANES]);
    let (mut s, mut c) = ([0.0; LANES], [1.0; LANES]);
    for l in 0..LANES {
        (ds[l], dc[l]) = step[l].sin_cos();
        (s[l], c[l]) = phase[l].sin_cos();
    }
    for k in 0..n {
        f(k, &c, &s);
        if (k + 1) % 1024 == 0 {
            for l in 0..LANES {
                (s[l], c[l]) = crate::numeric::sin_cos(phase[l] + step[l] * (k + 1) as f64);
            }
        } else {
            for l in 0..LANES {
                let c1 = c[l] * dc[l] - s[l] * ds[l];
                s[l] = s[l] * dc[l] + c[l] * ds[l];
                c[l] = c1;
            }
        }
    }
}

/// Call `f(k, cos, sin)` of the phase `phase + step k` for k in 0..n, by
/// rotation, re-seeded exactly every 1024 samples so that rounding cannot
/// build up over long windows. (One order at a time, for
/// [`OrderFit::analyse_each`].)
fn rotate(step: (f64, f64), n: usize, mut f: impl FnMut(usize, f64, f64)) {
    let (step, phase) = step;
    let (ds, dc) = step.sin_cos();
    let (mut s, mut c) = phase.sin_cos();
    for k in 0..n {
        f(k, c, s);
        if (k + 1) % 1024 == 0 {
            let (s1, c1) = crate::numeric::sin_cos(phase + step * (k + 1) as f64);
            s = s1;
            c = c1;
        } else {
            let c1 = c * dc - s * ds;
            s = s * dc + c * ds;
            c = c1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator for the tests (splitmix64).
    struct Rng(u64);

    impl Rng {
        fn new(seed: u64) -> Self {
            Rng(seed)
        }
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }
    }

    fn tone_signal(
        rate: f64,
        n: usize,
        start: f64,
        tones: &[(f64, f64, f64)],
        mean: f64,
        noise: f64,
        rng: &mut Rng,
    ) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let t = start + k as f64 / rate;
                // Box-Muller for Gaussian noise.
                let g = if noise > 0.0 {
                    let (u1, u2) = (rng.uniform().max(1e-300), rng.uniform());
                    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
                } else {
                    0.0
                };
                mean + noise * g
                    + tones
                        .iter()
                        .map(|(a, f, p)| a * (TAU * f * t + p.to_radians()).cos())
                        .sum::<f64>()
            })
            .collect()
    }

    fn order(label: OrderLabel, k: u32, hz: f64) -> Order {
        Order { label, k, hz }
    }

    /// The fit of tones (amplitude, Hz, phase) as resonance orders over n
    /// samples from `start_s`, no base period.
    fn fit_of_tones(tones: &[(f64, f64, f64)], start_s: f64, n: usize, rate: f64) -> OrderFit {
        let orders: Vec<Order> = tones
            .iter()
            .enumerate()
            .map(|(k, t)| order(OrderLabel::Resonance, k as u32 + 1, t.1))
            .collect();
        let window = Window {
            start_s,
            samples: n,
            rate_hz: rate,
            whole_periods_of: None,
        };
        OrderFit::new(window, &orders)
    }

    #[test]
    fn several_signals_and_orders_at_once_equal_one_at_a_time_to_the_bit() {
        let mut rng = Rng::new(11);
        let rate = 5000.0;
        // 1 to 9 orders: full groups of four, and groups with idle lanes.
        for count in 1..=9usize {
            let n = 20_000 + 777 * count;
            let tones: Vec<(f64, f64, f64)> = (0..count)
                .map(|k| {
                    (
                        1.0 + k as f64,
                        3.0 + 37.0 * k as f64 + rng.uniform(),
                        20.0 * k as f64,
                    )
                })
                .collect();
            let fit = fit_of_tones(&tones, 1.3, n, rate);
            let signals: Vec<Vec<f64>> = (0..3)
                .map(|s| tone_signal(rate, n, 1.3, &tones, 0.1 * s as f64, 0.3, &mut rng))
                .collect();
            let refs: Vec<&[f64]> = signals.iter().map(|s| s.as_slice()).collect();
            let together = fit.analyse_all(&refs);
            for (signal, (lines, residual)) in signals.iter().zip(&together) {
                let (expected_lines, expected) = fit.analyse_each(signal);
                assert_eq!(residual, &expected, "{count} orders");
                assert_eq!(lines, &expected_lines, "{count} orders");
            }
        }
    }

    #[test]
    fn the_closed_form_gram_matrix_equals_the_direct_sums() {
        let (n, dt) = (777, 1.0 / 500.0);
        for &(fa, fb, start) in &[(3.1, 7.9, 0.4), (12.0, 12.0, 1.0), (0.7, 249.0, 2.3)] {
            let (ta, pa, tb, pb) = (
                TAU * fa * dt,
                TAU * fa * start,
                TAU * fb * dt,
                TAU * fb * start,
            );
            let q = products(ta, pa, tb, pb, n);
            let mut d = [0.0; 4];
            for k in 0..n {
                let (a, b) = (ta * k as f64 + pa, tb * k as f64 + pb);
                d[0] += a.cos() * b.cos();
                d[1] += a.cos() * b.sin();
                d[2] += a.sin() * b.cos();
                d[3] += a.sin() * b.sin();
            }
            for i in 0..4 {
                assert!(
                    (q[i] - d[i]).abs() < 1e-9 * n as f64,
                    "{fa} {fb}: {q:?} vs {d:?}"
                );
            }
        }
    }

    #[test]
    fn known_tones_are_recovered_exactly_without_noise_and_within_the_bound_with_it() {
        let mut rng = Rng::new(7);
        let rate = 5000.0;
        // The worst error without noise (relative) and with it (in units of
        // sigma sqrt(2 / N), one coefficient's standard deviation at VIF 1).
        let (mut worst_exact, mut worst_sigmas, mut resolved) = (0.0f64, 0.0f64, 0usize);
        for trial in 0..40 {
            // 2 to 6 tones at random frequencies 0.5..400 Hz, 3..12 s windows.
            let t_len = 3.0 + 9.0 * rng.uniform();
            let n = (t_len * rate) as usize;
            let count = 2 + (rng.next_u64() % 5) as usize;
            let tones: Vec<(f64, f64, f64)> = (0..count)
                .map(|_| {
                    (
                        0.1 + 10.0 * rng.uniform(),
                        0.5 + 400.0 * rng.uniform(),
                        -180.0 + 360.0 * rng.uniform(),
                    )
                })
                .collect();
            let fit = fit_of_tones(&tones, 1.0, n, rate);
            for noise in [0.0, 0.5] {
                let x = tone_signal(rate, n, 1.0, &tones, 3.0, noise, &mut rng);
                for (line, tone) in fit.lines(&x).iter().zip(&tones) {
                    let Some(a) = line.amplitude else {
                        // Unresolved only for a reason the rule names.
                        let r = line.reason.as_deref().unwrap();
                        assert!(
                            r.contains("separate")
                                || r.contains("coincides")
                                || r.contains("periods"),
                            "{r}"
                        );
                        continue;
                    };
                    resolved += 1;
                    if noise == 0.0 {
                        worst_exact = worst_exact.max((a - tone.0).abs() / tone.0);
                    } else {
                        worst_sigmas = worst_sigmas
                            .max((a - tone.0).abs() / (noise * (2.0 / n as f64).sqrt()));
                    }
                    let vif = 1.5; // the largest a resolved order may have
                    let bound = 5.0 * noise * (2.0 * vif / n as f64).sqrt() + 1e-9 * tone.0;
                    assert!(
                        (a - tone.0).abs() <= bound,
                        "trial {trial}, noise {noise}: {a} vs {} (bound {bound})",
                        tone.0
                    );
                    if noise == 0.0 {
                        let dp =
                            (line.phase_deg.unwrap() - tone.2 + 540.0).rem_euclid(360.0) - 180.0;
                        assert!(
                            dp.abs() < 1e-6,
                            "phase {} vs {}",
                            line.phase_deg.unwrap(),
                            tone.2
                        );
                    }
                }
            }
        }
        eprintln!(
            "{resolved} resolved amplitudes: worst relative error {worst_exact:.1e} without noise, \
             worst {worst_sigmas:.2} sigma sqrt(2/N) with it (bound 5 sqrt(1.5) = 6.12)"
        );
        assert!(resolved > 150, "the rule refused too much: {resolved}");
    }

    #[test]
    fn a_tone_with_too_few_periods_is_unresolved_not_taken_from_another_peak() {
        // The case: the pinion at 30 mm/s turns at 0.150 Hz; a 9 s
        // window holds 1.35 of its periods. With a strong line elsewhere
        // (the mesh, 4.5 Hz) the shaft order is reported unresolved.
        let rate = 5000.0;
        let n = (9.0 * rate) as usize;
        let tones = [(12.2, 0.15, 30.0), (7.0, 4.5, 0.0)];
        let mut rng = Rng::new(1);
        let x = tone_signal(rate, n, 1.0, &tones, 190.0, 0.0, &mut rng);
        let orders = [
            order(OrderLabel::Shaft, 1, 0.15),
            order(OrderLabel::Mesh, 1, 4.5),
        ];
        let window = Window {
            start_s: 1.0,
            samples: n,
            rate_hz: rate,
            whole_periods_of: None,
        };
        let lines = OrderFit::new(window, &orders).lines(&x);
        assert!(!lines[0].resolved && lines[0].amplitude.is_none());
        assert!(
            lines[0]
                .reason
                .as_deref()
                .unwrap()
                .contains("1.35 of its periods"),
            "{:?}",
            lines[0].reason
        );
        assert!((lines[1].amplitude.unwrap() - 7.0).abs() < 1e-6);
        // Over whole periods of the rotation, one period is enough.
        let whole = Window {
            samples: (rate / 0.15) as usize,
            whole_periods_of: Some((0.15, 1)),
            ..window
        };
        let x = tone_signal(rate, whole.samples, 1.0, &tones, 190.0, 0.0, &mut rng);
        let lines = OrderFit::new(whole, &orders).lines(&x);
        assert!(
            (lines[0].amplitude.unwrap() - 12.2).abs() < 1e-3,
            "{:?}",
            lines[0]
        );
    }

    #[test]
    fn neighbours_closer_than_half_a_bin_are_not_trusted() {
        let rate = 1000.0;
        let n = 4000; // 4 s: bins of 0.25 Hz
        let window = Window {
            start_s: 0.0,
            samples: n,
            rate_hz: rate,
            whole_periods_of: None,
        };
        let near = [
            order(OrderLabel::Mesh, 1, 10.0),
            order(OrderLabel::Resonance, 1, 10.05),
        ];
        let lines = OrderFit::new(window, &near).lines(&vec![0.0; n]);
        assert!(
            lines[0].resolved,
            "fitted first, it keeps its place: {:?}",
            lines[0]
        );
        assert!(!lines[1].resolved && lines[1].reason.as_deref().unwrap().contains("coincides"));
        let close = [
            order(OrderLabel::Mesh, 1, 10.0),
            order(OrderLabel::Resonance, 1, 10.1),
        ];
        let lines = OrderFit::new(window, &close).lines(&vec![0.0; n]);
        assert!(!lines[0].resolved && !lines[1].resolved, "{lines:?}");
        assert!(lines[1]
            .reason
            .as_deref()
            .unwrap()
            .contains("variance inflation"));
        let apart = [
            order(OrderLabel::Mesh, 1, 10.0),
            order(OrderLabel::Resonance, 1, 10.5),
        ];
        let lines = OrderFit::new(window, &apart).lines(&vec![0.0; n]);
        assert!(lines.iter().all(|l| l.resolved), "{lines:?}");
    }
}
