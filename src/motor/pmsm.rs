//! Permanent-magnet synchronous motor in the rotor (d-q) frame, MODEL.md
//! section 6 (amplitude-invariant transforms, so power carries a 3/2):
//!
//! L_d di_d/dt = u_d - R i_d + omega_e L_q i_q
//! L_q di_q/dt = u_q - R i_q - omega_e (L_d i_d + psi_f)
//! T_e = 3/2 p_n i_q (i_d (L_d - L_q) + psi_f),  omega_e = p_n omega_m
//!
//! and the inverter's dead time as a voltage error per phase.

use super::transforms::Dq;

/// Motor parameters, SI.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PmsmParams {
    pub ld_h: f64,
    pub lq_h: f64,
    pub resistance_ohm: f64,
    pub pole_pairs: u32,
    /// Permanent-magnet flux linkage psi_f, V s/rad (Wb).
    pub flux_linkage_wb: f64,
    /// Rotor inertia, kg m^2.
    pub inertia_kg_m2: f64,
}

impl PmsmParams {
    /// Table 4 of the paper (a Panasonic A6-class servo).
    pub fn paper() -> Self {
        Self {
            ld_h: 0.02682,
            lq_h: 0.02682,
            resistance_ohm: 18.7,
            pole_pairs: 2,
            flux_linkage_wb: 0.1717,
            inertia_kg_m2: 1.7e-5,
        }
    }

    /// Torque constant K_t = 3/2 p_n psi_f, N m/A (0.5151 for the paper's motor).
    pub fn torque_constant_n_m_per_a(&self) -> f64 {
        1.5 * self.pole_pairs as f64 * self.flux_linkage_wb
    }

    /// Electromagnetic torque, N m.
    #[inline]
    pub fn torque_n_m(&self, i: Dq) -> f64 {
        1.5 * self.pole_pairs as f64 * i.q * (i.d * (self.ld_h - self.lq_h) + self.flux_linkage_wb)
    }

    /// Current derivatives (A/s) for applied voltages `u` at mechanical speed
    /// `omega_m` (rad/s).
    #[inline]
    pub fn current_derivatives(&self, i: Dq, u: Dq, omega_m: f64) -> Dq {
        let omega_e = self.pole_pairs as f64 * omega_m;
        Dq {
            d: (u.d - self.resistance_ohm * i.d + omega_e * self.lq_h * i.q) / self.ld_h,
            q: (u.q
                - self.resistance_ohm * i.q
                - omega_e * (self.ld_h * i.d + self.flux_linkage_wb))
                / self.lq_h,
        }
    }

    /// Electrical input power 3/2 (u_d i_d + u_q i_q), W.
    pub fn electrical_power_w(&self, i: Dq, u: Dq) -> f64 {
        1.5 * (u.d * i.d + u.q * i.q)
    }

    /// Copper loss 3/2 R (i_d^2 + i_q^2), W.
    pub fn copper_loss_w(&self, i: Dq) -> f64 {
        1.5 * self.resistance_ohm * (i.d * i.d + i.q * i.q)
    }

    /// Energy in the winding inductances, 3/4 (L_d i_d^2 + L_q i_q^2), J.
    pub fn magnetic_energy_j(&self, i: Dq) -> f64 {
        0.75 * (self.ld_h * i.d * i.d + self.lq_h * i.q * i.q)
    }
}

/// Inverter dead time: each phase's applied voltage loses U_dt sign(i_x),
/// with the sign smoothed over |i_x| < i_s (`smoothing_current_a`) by the
/// C2 quintic (15 u - 10 u^3 + 3 u^5) / 8, u = i_x / i_s, and exact beyond,
/// so the model stays twice differentiable at current zero crossings. (The
/// quintic needs neither a square root nor a division: the dead time was a
/// quarter of a coupled run with x / sqrt(x^2 + i_s^2).) U_dt = T_dead f_pwm U_dc
/// (6.2 V for 2 us, 10 kHz, 310 V). Its d-q image carries the 6 f_e ripple
/// of the paper's spectra.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DeadTime {
    pub voltage_v: f64,
    /// Half-width of the sign's smooth transition, A.
    pub smoothing_current_a: f64,
}

/// The smoothed sign of [`DeadTime`].
#[inline]
pub fn smooth_sign(x: f64, half_width: f64) -> f64 {
    let u = x / half_width;
    if u >= 1.0 {
        1.0
    } else if u <= -1.0 {
        -1.0
    } else {
        let u2 = u * u;
        u * (15.0 - u2 * (10.0 - 3.0 * u2)) * 0.125
    }
}

impl DeadTime {
    pub fn new(voltage_v: f64) -> Self {
        Self {
            voltage_v,
            smoothing_current_a: 0.04,
        }
    }

    /// U_dt from the dead time, PWM frequency and DC-link voltage.
    pub fn from_inverter(dead_time_s: f64, pwm_hz: f64, dc_link_v: f64) -> Self {
        Self::new(dead_time_s * pwm_hz * dc_link_v)
    }

    /// Voltage error in the rotor frame (to add to the commanded u_d, u_q)
    /// for phase currents `i` at electrical angle `theta_e`: inverse Park and
    /// Clarke to the phases, the drop per phase, and back, with one sin_cos
    /// (the b and c axes are the a axis turned by -+120 deg).
    #[inline(always)]
    pub fn voltage_error_dq(&self, i: Dq, theta_e: f64) -> Dq {
        self.voltage_error_at(i, crate::numeric::sin_cos(theta_e))
    }

    /// [`Self::voltage_error_dq`] with the electrical angle's sine turned
    /// from the last call's ([`crate::numeric::Turning`]).
    #[inline(always)]
    pub fn voltage_error_dq_turned(
        &self,
        i: Dq,
        theta_e: f64,
        turn: &mut crate::numeric::Turning,
    ) -> Dq {
        self.voltage_error_at(i, turn.sin_cos(theta_e))
    }

    /// The error at an electrical angle of sine `s` and cosine `c`.
    #[inline(always)]
    fn voltage_error_at(&self, i: Dq, (s, c): (f64, f64)) -> Dq {
        const C120: f64 = -0.5;
        const S120: f64 = 0.866_025_403_784_438_6;
        // Unit vectors of the three phase axes in the rotor frame.
        let axes = [
            (c, -s),
            (c * C120 + s * S120, -(s * C120 - c * S120)),
            (c * C120 - s * S120, -(s * C120 + c * S120)),
        ];
        let inv_width = 1.0 / self.smoothing_current_a;
        let mut out = Dq::default();
        for (ad, aq) in axes {
            let phase = ad * i.d + aq * i.q;
            let drop = -self.voltage_v * smooth_sign(phase * inv_width, 1.0);
            // Clarke (2/3) then Park of a single phase's voltage.
            out.d += 2.0 / 3.0 * drop * ad;
            out.q += 2.0 / 3.0 * drop * aq;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The one-sin_cos form equals the transform chain it replaces.
    #[test]
    fn dead_time_equals_the_transform_chain() {
        use crate::motor::transforms::{abc_to_dq, dq_to_abc, Abc};
        let dt = DeadTime::new(6.2);
        for k in 0..50 {
            let th = -3.0 + 0.37 * k as f64;
            let i = Dq {
                d: 0.05 * (k as f64).sin(),
                q: 0.4 - 0.01 * k as f64,
            };
            let p = dq_to_abc(i, th);
            let sign = |x: f64| smooth_sign(x, 0.04);
            let drop = Abc {
                a: -6.2 * sign(p.a),
                b: -6.2 * sign(p.b),
                c: -6.2 * sign(p.c),
            };
            let want = abc_to_dq(drop, th);
            let got = dt.voltage_error_dq(i, th);
            assert!(
                (got.d - want.d).abs() < 1e-12 && (got.q - want.q).abs() < 1e-12,
                "{got:?} vs {want:?}"
            );
        }
    }

    #[test]
    fn smooth_sign_is_c2_and_exact_outside_its_width() {
        assert_eq!(smooth_sign(0.05, 0.04), 1.0);
        assert_eq!(smooth_sign(-0.3, 0.04), -1.0);
        assert_eq!(smooth_sign(0.0, 0.04), 0.0);
        let h = 1e-6;
        let f = |x: f64| smooth_sign(x, 1.0);
        // Value, slope and curvature continuous at u = 1.
        assert!((f(1.0 - h) - 1.0).abs() < 1e-12);
        assert!(((f(1.0) - f(1.0 - h)) / h).abs() < 1e-6);
        let curv = (f(1.0 - 2e-3) - 2.0 * f(1.0 - 1e-3) + f(1.0)) / 1e-6;
        assert!(curv.abs() < 0.1, "{curv}");
        // Odd and monotone.
        for k in 0..100 {
            let u = k as f64 / 100.0;
            assert_eq!(f(-u), -f(u));
            assert!(f(u + 0.01) >= f(u));
        }
    }

    #[test]
    fn paper_torque_constant() {
        let m = PmsmParams::paper();
        assert!((m.torque_constant_n_m_per_a() - 0.51510).abs() < 1e-5);
        assert!(
            (m.torque_n_m(Dq { d: 0.7, q: 2.0 }) - 2.0 * 0.5151).abs() < 1e-12,
            "L_d = L_q: no reluctance torque"
        );
    }

    /// The d-q model conserves energy exactly: electrical power = copper loss
    /// + d/dt(magnetic energy) + T_e omega_m, for any state and voltages.
    #[test]
    fn power_balance_holds_pointwise() {
        let mut m = PmsmParams::paper();
        m.lq_h = 0.04; // salient too, so the reluctance torque is exercised
        for k in 0..10 {
            let i = Dq {
                d: -1.0 + 0.3 * k as f64,
                q: 2.0 - 0.5 * k as f64,
            };
            let u = Dq {
                d: 40.0 * (k as f64).sin(),
                q: 100.0 - 17.0 * k as f64,
            };
            let omega = -50.0 + 20.0 * k as f64;
            let di = m.current_derivatives(i, u, omega);
            let de_dt = 1.5 * (m.ld_h * i.d * di.d + m.lq_h * i.q * di.q);
            let lhs = m.electrical_power_w(i, u);
            let rhs = m.copper_loss_w(i) + de_dt + m.torque_n_m(i) * omega;
            assert!(
                (lhs - rhs).abs() < 1e-9 * lhs.abs().max(1.0),
                "{lhs} vs {rhs}"
            );
        }
    }

    #[test]
    fn steady_state_voltage_at_speed() {
        // i_d = 0, constant i_q: u_q = R i_q + omega_e psi_f, u_d = -omega_e L_q i_q.
        let m = PmsmParams::paper();
        let (iq, omega) = (1.2, 78.6);
        let we = 2.0 * omega;
        let u = Dq {
            d: -we * m.lq_h * iq,
            q: m.resistance_ohm * iq + we * m.flux_linkage_wb,
        };
        let di = m.current_derivatives(Dq { d: 0.0, q: iq }, u, omega);
        assert!(di.d.abs() < 1e-9 && di.q.abs() < 1e-9);
    }

    /// Dead time with sinusoidal currents on the q axis: the mean d-q error is
    /// the square wave's fundamental, 4 U_dt / pi against the current, and
    /// the ripple repeats six times per electrical revolution.
    #[test]
    fn dead_time_mean_and_sixth_harmonic() {
        let dt = DeadTime {
            voltage_v: 6.2,
            smoothing_current_a: 1e-6,
        };
        let i = Dq { d: 0.0, q: 1.5 };
        let n = 6000;
        let samples: Vec<Dq> = (0..n)
            .map(|k| dt.voltage_error_dq(i, 2.0 * PI * (k as f64 + 0.5) / n as f64))
            .collect();
        let mean_q = samples.iter().map(|v| v.q).sum::<f64>() / n as f64;
        let mean_d = samples.iter().map(|v| v.d).sum::<f64>() / n as f64;
        assert!((mean_q + 4.0 * 6.2 / PI).abs() < 0.002, "{mean_q}");
        assert!(mean_d.abs() < 1e-3, "{mean_d}");
        // Period pi/3 in theta_e: a 6 f_e line and no lower harmonic.
        let shift = n / 6;
        for k in 0..n - shift {
            assert!((samples[k].q - samples[k + shift].q).abs() < 1e-9);
        }
        let harmonic = |h: f64, pick: fn(&Dq) -> f64| {
            let (mut c, mut s) = (0.0, 0.0);
            for (k, v) in samples.iter().enumerate() {
                let th = 2.0 * PI * (k as f64 + 0.5) / n as f64;
                c += pick(v) * (h * th).cos();
                s += pick(v) * (h * th).sin();
            }
            2.0 * c.hypot(s) / n as f64
        };
        // The phase square wave's 5th (negative sequence) and 7th (positive)
        // harmonics, 4 U / (5 pi) and 4 U / (7 pi), both land at 6 theta_e in
        // the rotor frame: on q they subtract, on d they add.
        let square = 4.0 * 6.2 / PI;
        let q6 = harmonic(6.0, |v| v.q);
        let d6 = harmonic(6.0, |v| v.d);
        assert!((q6 - square * (1.0 / 5.0 - 1.0 / 7.0)).abs() < 2e-3, "{q6}");
        assert!((d6 - square * (1.0 / 5.0 + 1.0 / 7.0)).abs() < 2e-3, "{d6}");
        for h in [1.0, 2.0, 3.0, 4.0, 5.0] {
            assert!(
                harmonic(h, |v| v.q) < 1e-6 && harmonic(h, |v| v.d) < 1e-6,
                "harmonic {h}"
            );
        }
        assert!((DeadTime::from_inverter(2e-6, 10e3, 310.0).voltage_v - 6.2).abs() < 1e-12);
    }
}
