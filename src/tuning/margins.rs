//! The margins of a speed PI on its plant: the sensitivity peak M_s (the
//! true peak, refined between grid points by golden section), gain and
//! phase margins and the crossover (by bisection), the closed loop's
//! stability (its eigenvalues, the delay by a Pade approximant) and the
//! step response's overshoot. The frequency grids and the golden-section
//! search are shared with the tuner ([`super::pi`]), which keeps its
//! iterates inside the M_s bound these margins measure.

use super::response::{pade, SpeedPlant};
use crate::numeric::{eigenvalues, phi_propagators};
use nalgebra::{Complex, DMatrix};
use serde::Serialize;

/// Robustness and performance of a speed PI on a plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    /// max |S| on the dense grid.
    pub ms: f64,
    pub ms_frequency_rad_s: f64,
    pub phase_margin_deg: f64,
    /// `None` when the phase never crosses -180 deg (infinite margin).
    pub gain_margin_db: Option<f64>,
    pub crossover_rad_s: f64,
    /// Integrated speed error per N m of load-torque step, rad/(N m).
    pub load_step_ie_rad_per_n_m: f64,
    /// Overshoot of a speed step with set-point weight b, percent.
    pub step_overshoot_pct: f64,
    pub stable: bool,
}

/// Working grid: log-spaced, this many points per decade.
pub(super) const POINTS_PER_DECADE: usize = 60;

/// Frequency range of the grids: four decades below and two above the
/// plant's "rigid crossover" K_t / (J w) = 1 at unit gain scale, clipped to
/// [1e-2, 1e6] rad/s.
pub(super) fn frequency_range(plant: &SpeedPlant) -> (f64, f64) {
    (1e-1, 2e5_f64.max(10.0 / plant.delay_s.max(1e-9)).min(1e6))
}

pub(super) fn log_grid(lo: f64, hi: f64, per_decade: usize) -> Vec<f64> {
    let decades = (hi / lo).log10();
    let n = (decades * per_decade as f64).ceil() as usize + 1;
    (0..n)
        .map(|k| lo * 10f64.powf(decades * k as f64 / (n - 1) as f64))
        .collect()
}

/// |S(j w)| for gains (kp, ki).
pub(super) fn sensitivity(plant: &impl SpeedLoop, kp: f64, ki: f64, w: f64) -> f64 {
    plant.point(w).sensitivity(kp, ki)
}

/// A speed loop the tuner shapes and [`analyse_loop`] measures:
/// L(j w) = g(w) (k_p + k_i h(w)), affine in the gains, on a frequency
/// range, with a test of the closed loop's stability. [`SpeedPlant`] is
/// the closed-form rigid or two-mass plant; [`super::drive_loop::DriveLoop`]
/// the linearised drive itself.
pub trait SpeedLoop {
    /// The loop's response at w, rad/s.
    fn point(&self, w: f64) -> Point;
    /// The grids' range, rad/s.
    fn range_rad_s(&self) -> (f64, f64);
    /// The tuner's working grid.
    fn grid(&self) -> Vec<Point> {
        let (lo, hi) = self.range_rad_s();
        Point::all(self, &log_grid(lo, hi, POINTS_PER_DECADE))
    }
    /// The scan of the margins and of the tuner's start: four times denser.
    fn scan(&self) -> Vec<Point> {
        let (lo, hi) = self.range_rad_s();
        Point::all(self, &log_grid(lo, hi, POINTS_PER_DECADE * 4))
    }
    /// The closed loop with the PI (kp, ki), ki > 0, is stable.
    fn stable(&self, kp: f64, ki: f64) -> bool;
    /// The closed loop with the P controller kp is stable (the speed
    /// integrator aside).
    fn proportional_stable(&self, kp: f64) -> bool;
    /// K_t, N m/A (the load-step figure of merit).
    fn torque_constant_n_m_per_a(&self) -> f64;
    /// The current PI the loop was built with, (V/A, V/(A s)).
    fn current_gains(&self) -> (f64, f64);
    /// Overshoot of a speed step, percent (NaN where not predicted).
    fn step_overshoot_pct(&self, kp: f64, ki: f64, setpoint_weight: f64, crossover: f64) -> f64;
}

impl SpeedLoop for SpeedPlant {
    fn point(&self, w: f64) -> Point {
        Point::of(self, w)
    }
    fn range_rad_s(&self) -> (f64, f64) {
        frequency_range(self)
    }
    fn stable(&self, kp: f64, ki: f64) -> bool {
        closed_loop_stable(self, kp, ki)
    }
    fn proportional_stable(&self, kp: f64) -> bool {
        // With k_i = 0 the speed integrator is a decoupled zero eigenvalue;
        // the loop is stable when every other eigenvalue lies in the left
        // half plane.
        let (a, _, _) = closed_loop(self, kp, 0.0, 1.0);
        let n = a.nrows() - 1;
        // Eigenvalues that cannot be found count as unstable.
        eigenvalues(&a.view((0, 0), (n, n)).into_owned())
            .is_some_and(|l| l.iter().all(|l| l.re < 0.0))
    }
    fn torque_constant_n_m_per_a(&self) -> f64 {
        self.torque_constant_n_m_per_a
    }
    fn current_gains(&self) -> (f64, f64) {
        (self.current_kp, self.current_ki)
    }
    fn step_overshoot_pct(&self, kp: f64, ki: f64, b: f64, crossover: f64) -> f64 {
        step_overshoot(self, kp, ki, b, crossover)
    }
}

/// A frequency of the tuner's grid and the loop's response there, which
/// no gain changes: computed once per point, not at every look at |S|
/// (the tuner reads each point's |S| about 40 times; the same numbers to
/// the bit).
#[derive(Debug, Clone, Copy)]
pub struct Point {
    pub w: f64,
    /// The loop at unit k_p.
    pub g: Complex<f64>,
    /// The PI's integral part per unit k_i; `None` for the continuous
    /// 1 / (j w), kept in closed form.
    pub h: Option<Complex<f64>>,
}

impl Point {
    pub(super) fn of(plant: &SpeedPlant, w: f64) -> Self {
        Point {
            w,
            g: plant.response(w),
            h: None,
        }
    }

    pub(super) fn all(plant: &(impl SpeedLoop + ?Sized), ws: &[f64]) -> Vec<Point> {
        ws.iter().map(|&w| plant.point(w)).collect()
    }

    /// |S(j w)| for gains (kp, ki).
    pub(super) fn sensitivity(&self, kp: f64, ki: f64) -> f64 {
        1.0 / (Complex::new(1.0, 0.0) + self.loop_gain(kp, ki)).norm()
    }

    /// The PI at w per unit k_i: h, or -j / w.
    pub fn integral(&self) -> Complex<f64> {
        self.h.unwrap_or(Complex::new(0.0, -1.0 / self.w))
    }

    /// L(j w) = g (kp + ki h), h = 1 / (j w) in closed form when continuous.
    pub fn loop_gain(&self, kp: f64, ki: f64) -> Complex<f64> {
        match self.h {
            None => self.g * Complex::new(kp, -ki / self.w),
            Some(h) => self.g * (Complex::new(kp, 0.0) + h * ki),
        }
    }
}

/// Maximum of a unimodal f on [a, b] (in log frequency), 60 golden steps.
pub(super) fn golden_max(f: impl Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64) {
    crate::numeric::golden_max_log(f, a, b, 60)
}

/// Closed-loop state matrix of the speed loop (delay by a 4th-order Pade
/// approximant) and its input and output for a speed step with set-point
/// weight b: i* = kp (b r - w) + ki int(r - w).
pub fn closed_loop(
    plant: &SpeedPlant,
    kp: f64,
    ki: f64,
    b: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (ap, bp, cp) = plant.state_space();
    let (ad, bd, cd, dd) = pade(plant.delay_s, 4);
    let (np, nd) = (ap.nrows(), ad.nrows());
    let n = np + nd + 1;
    let mut a = DMatrix::zeros(n, n);
    let mut bin = DMatrix::zeros(n, 1);
    // Controller output i*_c = -kp y + ki I + kp b r, y = cp x_p.
    // Delay: x_d' = ad x_d + bd i*_c; plant input u = cd x_d + dd i*_c.
    let ic_x = |j: usize| -> f64 {
        // coefficient of state j in i*_c
        if j < np {
            -kp * cp[(0, j)]
        } else if j == np + nd {
            ki
        } else {
            0.0
        }
    };
    for i in 0..np {
        for j in 0..np {
            a[(i, j)] += ap[(i, j)];
        }
        for j in 0..n {
            a[(i, j)] += bp[(i, 0)] * dd * ic_x(j);
        }
        for j in 0..nd {
            a[(i, np + j)] += bp[(i, 0)] * cd[(0, j)];
        }
        bin[(i, 0)] += bp[(i, 0)] * dd * kp * b;
    }
    for i in 0..nd {
        for j in 0..nd {
            a[(np + i, np + j)] += ad[(i, j)];
        }
        for j in 0..n {
            a[(np + i, j)] += bd[(i, 0)] * ic_x(j);
        }
        bin[(np + i, 0)] += bd[(i, 0)] * kp * b;
    }
    // I' = r - y
    for j in 0..np {
        a[(n - 1, j)] -= cp[(0, j)];
    }
    bin[(n - 1, 0)] = 1.0;
    let mut c = DMatrix::zeros(1, n);
    for j in 0..np {
        c[(0, j)] = cp[(0, j)];
    }
    (a, bin, c)
}

pub(super) fn closed_loop_stable(plant: &SpeedPlant, kp: f64, ki: f64) -> bool {
    let (a, _, _) = closed_loop(plant, kp, ki, 1.0);
    eigenvalues(&a).is_some_and(|l| l.iter().all(|l| l.re < 0.0))
}

/// Margins, crossover and predictions of a speed PI on a plant. The scan
/// runs at four times the tuner's grid density; every local maximum of |S|
/// is then refined by golden section (so M_s is the true peak, not a grid
/// value), and every gain and phase crossover by bisection.
pub fn analyse(plant: &SpeedPlant, kp: f64, ki: f64, setpoint_weight: f64) -> Margins {
    analyse_loop(plant, kp, ki, setpoint_weight)
}

/// [`analyse`] of any [`SpeedLoop`].
pub fn analyse_loop(plant: &impl SpeedLoop, kp: f64, ki: f64, setpoint_weight: f64) -> Margins {
    let points = plant.scan();
    let scan: Vec<f64> = points.iter().map(|p| p.w).collect();
    let loop_at = |w: f64| plant.point(w).loop_gain(kp, ki);
    let ls: Vec<Complex<f64>> = points.iter().map(|p| p.loop_gain(kp, ki)).collect();
    let sv: Vec<f64> = points.iter().map(|p| p.sensitivity(kp, ki)).collect();
    let (mut ms, mut ms_w) = (sv[0], scan[0]);
    for i in 1..scan.len() - 1 {
        if sv[i] >= sv[i - 1] && sv[i] >= sv[i + 1] {
            let (w, peak) = golden_max(|w| sensitivity(plant, kp, ki, w), scan[i - 1], scan[i + 1]);
            if peak > ms {
                ms = peak;
                ms_w = w;
            }
        }
    }
    let mut crossover = None;
    let mut pm = f64::INFINITY;
    let mut gm: Option<f64> = None;
    for i in 1..scan.len() {
        let (w0, w) = (scan[i - 1], scan[i]);
        let (l0, l) = (ls[i - 1], ls[i]);
        if (l0.norm() - 1.0) * (l.norm() - 1.0) <= 0.0 && l0.norm() != l.norm() {
            let wc = bisect(|w| loop_at(w).norm() - 1.0, w0, w);
            let margin = 180.0 + loop_at(wc).arg().to_degrees();
            pm = pm.min(margin);
            crossover.get_or_insert(wc);
        }
        if l0.im * l.im <= 0.0 && (l0.re < 0.0 || l.re < 0.0) && l0.im != l.im {
            let w180 = bisect(|w| loop_at(w).im, w0, w);
            let l180 = loop_at(w180);
            if l180.re < 0.0 {
                let g = -20.0 * l180.norm().log10();
                gm = Some(gm.map_or(g, |x: f64| x.min(g)));
            }
        }
    }
    let stable = plant.stable(kp, ki);
    Margins {
        ms,
        ms_frequency_rad_s: ms_w,
        phase_margin_deg: pm,
        gain_margin_db: gm,
        crossover_rad_s: crossover.unwrap_or(f64::NAN),
        load_step_ie_rad_per_n_m: 1.0 / (plant.torque_constant_n_m_per_a() * ki),
        step_overshoot_pct: match (stable, crossover) {
            (true, Some(wc)) => plant.step_overshoot_pct(kp, ki, setpoint_weight, wc),
            _ => f64::NAN,
        },
        stable,
    }
}

fn bisect(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    crate::numeric::bisect_log(f, a, b, 80)
}

/// Overshoot of the unit speed step response of the closed loop, percent,
/// over 60 crossover periods at 100 samples a period (exact discretisation
/// of the linear loop).
fn step_overshoot(plant: &SpeedPlant, kp: f64, ki: f64, b: f64, crossover: f64) -> f64 {
    let (a, bin, c) = closed_loop(plant, kp, ki, b);
    let n = a.nrows();
    let period = std::f64::consts::TAU / crossover;
    let h = period / 100.0;
    let (phi, gamma, _) = phi_propagators(&a, h);
    let g = &gamma * &bin;
    let mut x = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut peak = f64::NEG_INFINITY;
    for _ in 0..(100 * 60) {
        for i in 0..n {
            let mut v = g[(i, 0)];
            for j in 0..n {
                v += phi[(i, j)] * x[j];
            }
            next[i] = v;
        }
        std::mem::swap(&mut x, &mut next);
        let y: f64 = (0..n).map(|j| c[(0, j)] * x[j]).sum();
        peak = peak.max(y);
    }
    (peak - 1.0) * 100.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::FeedDrive;
    use crate::tuning::PlantModel;

    /// MODEL.md section 10: the paper's speed gains on the rigid coupled
    /// drive have M_s about 1.58 and a phase margin about 37 deg.
    #[test]
    fn papers_gains_on_the_rigid_drive() {
        let rigid = SpeedPlant::from_drive(&FeedDrive::paper(), PlantModel::Rigid, 0.0);
        let m = analyse(&rigid, 0.013, 1.3, 1.0);
        assert!((m.ms - 1.58).abs() < 0.02, "M_s {}", m.ms);
        assert!(
            (m.phase_margin_deg - 37.0).abs() < 1.5,
            "PM {}",
            m.phase_margin_deg
        );
        assert!(m.stable);
    }
}
