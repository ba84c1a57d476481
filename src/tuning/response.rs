//! The speed-loop plant, from the q-current command i_q* to the motor
//! speed (MODEL.md section 10), in closed form for frequency responses and
//! as a state space for eigenvalues and step responses.
//!
//! Current loop closed by its PI C_i = k_pc + k_ic / s around the winding
//! L_q s + R, with the back-EMF K_e omega_m (K_e = p_n psi_f, V per rad/s),
//! torque T = K_t i_q (K_t = 3/2 p_n psi_f), and a mechanical admittance
//! M(s) = omega_m / T:
//!   rigid:    M = 1 / (J s), J = J_m + (J_g + (m_g + m_l) r^2) / i^2
//!   two-mass: M = (J_L s + Z) / (J_m s (J_L s + Z) + Z J_L s), Z = c_r + k_r / s,
//!             the reducer acting on theta_m - i theta_g (motor side), J_L the
//!             load side reflected to the motor.
//! Then G = K_t M C_i / (L s + R + C_i + K_e K_t M), times exp(-j w T_d) for a
//! loop delay (sampling and computation).

use crate::drive::FeedDrive;
use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};

/// Which mechanics the speed loop sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// The total inertia reflected to the motor.
    #[default]
    Rigid,
    /// Motor and load through the reducer's torsion (motor side).
    TwoMass,
    /// The drive itself, linearised about a steady feed: its drive-train
    /// mode and closed current loop, with the sampled loops' delays, holds
    /// and filter as its digital servo runs them
    /// ([`super::drive_loop::DriveLoop`]; a study tunes each trial at its
    /// own feed and control, `feedopt tune` and the REST tuner at
    /// [`super::drive_loop::DEFAULT_FEED_M_S`] under sampled control).
    Drive,
}

impl PlantModel {
    /// The one spelling of each model, in JSON, on the command line and in messages.
    pub const NAMES: [&'static str; 3] = ["rigid", "two-mass", "drive"];

    pub fn as_str(self) -> &'static str {
        match self {
            PlantModel::Rigid => "rigid",
            PlantModel::TwoMass => "two-mass",
            PlantModel::Drive => "drive",
        }
    }
}

impl std::fmt::Display for PlantModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

impl std::str::FromStr for PlantModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rigid" => Ok(PlantModel::Rigid),
            "two-mass" => Ok(PlantModel::TwoMass),
            "drive" => Ok(PlantModel::Drive),
            other => Err(format!(
                "unknown plant '{}' (one of: {})",
                other.chars().take(40).collect::<String>(),
                PlantModel::NAMES.join(", ")
            )),
        }
    }
}

/// The speed-loop plant, SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpeedPlant {
    pub model: PlantModel,
    pub torque_constant_n_m_per_a: f64,
    pub back_emf_v_s_per_rad: f64,
    pub inductance_h: f64,
    pub resistance_ohm: f64,
    pub current_kp: f64,
    pub current_ki: f64,
    pub motor_inertia_kg_m2: f64,
    /// Load side reflected to the motor: (J_g + (m_g + m_l) r^2) / i^2.
    pub load_inertia_kg_m2: f64,
    pub reducer_stiffness_n_m_per_rad: f64,
    pub reducer_damping_n_m_s_per_rad: f64,
    pub delay_s: f64,
}

impl SpeedPlant {
    /// From a drive, with its current PI gains.
    pub fn from_drive(drive: &FeedDrive, model: PlantModel, delay_s: f64) -> Self {
        let m = &drive.mechanics;
        let r = drive.gear.geometry().pitch_radius_m;
        let motor = &drive.motor;
        Self {
            model,
            torque_constant_n_m_per_a: motor.torque_constant_n_m_per_a(),
            back_emf_v_s_per_rad: motor.pole_pairs as f64 * motor.flux_linkage_wb,
            inductance_h: motor.lq_h,
            resistance_ohm: motor.resistance_ohm,
            current_kp: drive.gains.current_kp,
            current_ki: drive.gains.current_ki,
            motor_inertia_kg_m2: m.motor_inertia_kg_m2,
            load_inertia_kg_m2: (m.pinion_inertia_kg_m2
                + (m.pinion_mass_kg + m.load_mass_kg) * r * r)
                / (m.ratio * m.ratio),
            reducer_stiffness_n_m_per_rad: m.reducer_stiffness_n_m_per_rad,
            reducer_damping_n_m_s_per_rad: m.reducer_damping_n_m_s_per_rad,
            delay_s,
        }
    }

    pub fn total_inertia_kg_m2(&self) -> f64 {
        self.motor_inertia_kg_m2 + self.load_inertia_kg_m2
    }

    /// Mechanical admittance omega_m / T at s.
    fn admittance(&self, s: Complex<f64>) -> Complex<f64> {
        match self.model {
            // A closed-form plant is rigid or two-mass; the tuner's entry
            // points send `Drive` to the drive's own loop, never here.
            PlantModel::Rigid | PlantModel::Drive => (s * self.total_inertia_kg_m2()).inv(),
            PlantModel::TwoMass => {
                let z = Complex::new(self.reducer_damping_n_m_s_per_rad, 0.0)
                    + s.inv() * self.reducer_stiffness_n_m_per_rad;
                let jl = s * self.load_inertia_kg_m2;
                (jl + z) / (s * self.motor_inertia_kg_m2 * (jl + z) + z * jl)
            }
        }
    }

    /// G(j w) without the delay.
    pub fn response_no_delay(&self, w: f64) -> Complex<f64> {
        let s = Complex::new(0.0, w);
        let m = self.admittance(s);
        let ci = Complex::new(self.current_kp, 0.0) + s.inv() * self.current_ki;
        let kt = self.torque_constant_n_m_per_a;
        kt * m * ci
            / (s * self.inductance_h
                + self.resistance_ohm
                + ci
                + m * (self.back_emf_v_s_per_rad * kt))
    }

    /// G(j w) e^{-j w T_d}.
    pub fn response(&self, w: f64) -> Complex<f64> {
        self.response_no_delay(w) * Complex::from_polar(1.0, -w * self.delay_s)
    }

    /// State space (A, B, C) from i_q* to omega_m, no delay.
    /// States: rigid [i_q, current-PI integral, omega_m];
    /// two-mass [i_q, integral, omega_m, omega_load, twist].
    pub fn state_space(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let (l, r, kpc, kic) = (
            self.inductance_h,
            self.resistance_ohm,
            self.current_kp,
            self.current_ki,
        );
        let (kt, ke) = (self.torque_constant_n_m_per_a, self.back_emf_v_s_per_rad);
        let n = match self.model {
            PlantModel::Rigid | PlantModel::Drive => 3,
            PlantModel::TwoMass => 5,
        };
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 1);
        let mut c = DMatrix::zeros(1, n);
        // L i' = kpc (i* - i) + kic I - R i - ke w ;  I' = i* - i
        a[(0, 0)] = -(kpc + r) / l;
        a[(0, 1)] = kic / l;
        a[(0, 2)] = -ke / l;
        b[(0, 0)] = kpc / l;
        a[(1, 0)] = -1.0;
        b[(1, 0)] = 1.0;
        c[(0, 2)] = 1.0;
        match self.model {
            PlantModel::Rigid | PlantModel::Drive => {
                a[(2, 0)] = kt / self.total_inertia_kg_m2();
            }
            PlantModel::TwoMass => {
                let (jm, jl) = (self.motor_inertia_kg_m2, self.load_inertia_kg_m2);
                let (k, cr) = (
                    self.reducer_stiffness_n_m_per_rad,
                    self.reducer_damping_n_m_s_per_rad,
                );
                // jm w' = kt i - k th - cr (w - wl); jl wl' = k th + cr (w - wl); th' = w - wl
                a[(2, 0)] = kt / jm;
                a[(2, 2)] = -cr / jm;
                a[(2, 3)] = cr / jm;
                a[(2, 4)] = -k / jm;
                a[(3, 2)] = cr / jl;
                a[(3, 3)] = -cr / jl;
                a[(3, 4)] = k / jl;
                a[(4, 2)] = 1.0;
                a[(4, 3)] = -1.0;
            }
        }
        (a, b, c)
    }
}

/// Pade approximant of e^{-s T} of order n as a state space (A, B, C, D):
/// the controllable canonical form of N(-sigma) / N(sigma) in the
/// normalised variable sigma = s T, then A and B divided by T. (In s itself
/// the monic coefficients span T^-n: 27 orders of magnitude for n = 6 and
/// 250 us, which ruins the eigenvalues.)
pub fn pade(delay_s: f64, order: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, f64) {
    if delay_s <= 0.0 || order == 0 {
        return (
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 1),
            DMatrix::zeros(1, 0),
            1.0,
        );
    }
    let n = order;
    // c_k = (2n - k)! n! / ((2n)! k! (n - k)!): D(sigma) = sum c_k sigma^k, N(sigma) = D(-sigma).
    let fact = |m: usize| (1..=m).fold(1.0, |p, k| p * k as f64);
    let c: Vec<f64> = (0..=n)
        .map(|k| fact(2 * n - k) * fact(n) / (fact(2 * n) * fact(k) * fact(n - k)))
        .collect();
    let num: Vec<f64> = (0..=n)
        .map(|k| if k % 2 == 0 { c[k] } else { -c[k] })
        .collect();
    let lead = c[n];
    let dm: Vec<f64> = c.iter().map(|v| v / lead).collect();
    let nm: Vec<f64> = num.iter().map(|v| v / lead).collect();
    let dd = nm[n]; // direct feed-through, (-1)^n
    let mut a = DMatrix::zeros(n, n);
    for i in 0..n - 1 {
        a[(i, i + 1)] = 1.0 / delay_s;
    }
    for k in 0..n {
        a[(n - 1, k)] = -dm[k] / delay_s;
    }
    let mut b = DMatrix::zeros(n, 1);
    b[(n - 1, 0)] = 1.0 / delay_s;
    let mut cmat = DMatrix::zeros(1, n);
    for k in 0..n {
        cmat[(0, k)] = nm[k] - dd * dm[k];
    }
    (a, b, cmat, dd)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state_space_response(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        d: f64,
        w: f64,
    ) -> Complex<f64> {
        let n = a.nrows();
        let m = DMatrix::<Complex<f64>>::from_fn(n, n, |i, j| {
            // j w I - A
            Complex::new(-a[(i, j)], if i == j { w } else { 0.0 })
        });
        let bc = DMatrix::<Complex<f64>>::from_fn(n, 1, |i, _| Complex::new(b[(i, 0)], 0.0));
        let x = m.lu().solve(&bc).unwrap();
        (0..n).map(|i| x[i] * c[(0, i)]).sum::<Complex<f64>>() + d
    }

    #[test]
    fn closed_form_equals_the_state_space() {
        for model in [PlantModel::Rigid, PlantModel::TwoMass] {
            let p = SpeedPlant::from_drive(&FeedDrive::paper(), model, 0.0);
            let (a, b, c) = p.state_space();
            for &w in &[0.3, 10.0, 300.0, 5000.0, 4.0e4, 2.0e5] {
                let g = p.response(w);
                let h = state_space_response(&a, &b, &c, 0.0, w);
                assert!(
                    (g - h).norm() < 1e-9 * g.norm(),
                    "{model:?} at {w}: {g} vs {h}"
                );
            }
        }
    }

    /// Far below the current loop the plant is K_t / (J s) scaled by the
    /// current PI's integral gain against the back-EMF's "damping":
    /// G -> K_t / (J s) * k_ic / (k_ic + K_e K_t / J).
    #[test]
    fn rigid_plant_low_frequency_limit() {
        let p = SpeedPlant::from_drive(&FeedDrive::paper(), PlantModel::Rigid, 0.0);
        assert!((p.total_inertia_kg_m2() - 1.3902e-4).abs() < 5e-8);
        let (kt, ke, j) = (
            p.torque_constant_n_m_per_a,
            p.back_emf_v_s_per_rad,
            p.total_inertia_kg_m2(),
        );
        let w = 0.05;
        let g = p.response(w);
        let ideal =
            Complex::new(0.0, -kt / (j * w)) * (p.current_ki / (p.current_ki + ke * kt / j));
        assert!((g - ideal).norm() < 1e-3 * ideal.norm(), "{g} vs {ideal}");
    }

    #[test]
    fn pade_matches_the_delay_at_low_frequency_and_is_all_pass() {
        let t = 250e-6;
        let (a, b, c, d) = pade(t, 4);
        // Its poles: stable and of order 1/T.
        for l in a.complex_eigenvalues().iter() {
            assert!(
                l.re < 0.0 && l.norm() > 1.0 / t && l.norm() < 20.0 / t,
                "{l}"
            );
        }
        for &w in &[10.0, 1000.0, 5000.0] {
            let h = state_space_response(&a, &b, &c, d, w);
            assert!((h.norm() - 1.0).abs() < 1e-9, "all-pass: {}", h.norm());
            let exact = Complex::from_polar(1.0, -w * t);
            // (4,4) Pade: phase error (wT)^9 / 3e6 or so, 6e-7 at wT = 1.25.
            assert!((h - exact).norm() < 2e-6, "at {w}: {h} vs {exact}");
        }
    }
}
