//! Meshing error of the pinion-rack mesh, a displacement along the line of
//! action (MODEL.md section 4):
//!
//! e(theta) = 0.5 F_p sin(theta + phi_a) + 0.5 f' sin(z theta + phi_n)
//!
//! theta is the pinion angle (rad): the first term advances once per pinion
//! revolution (the cumulative pitch error, at the shaft frequency), the
//! second z times (the tooth-to-tooth composite error, at the mesh
//! frequency). Written in the angle rather than in time, it stays right
//! during speed transients. de/dtheta enters the mesh damping force through
//! e' = de/dtheta * theta'.

use super::accuracy::{design_tolerances, AccuracyError};
use super::GearDesign;
use serde::{Deserialize, Serialize};

/// Amplitudes (peak-to-peak values F_p and f') and phases of the meshing error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeshingError {
    /// Total cumulative pitch deviation F_p, m (the shaft-order term has
    /// amplitude F_p / 2).
    pub fp_m: f64,
    /// Tooth-to-tooth tangential composite deviation f'_i, m.
    pub fi_prime_m: f64,
    pub teeth: u32,
    /// Initial phase of the shaft-order term, rad.
    pub phase_shaft_rad: f64,
    /// Initial phase of the mesh-order term, rad.
    pub phase_mesh_rad: f64,
}

impl MeshingError {
    /// From user-given amplitudes in micrometres, phases zero.
    pub fn from_amplitudes_um(fp_um: f64, fi_prime_um: f64, teeth: u32) -> Self {
        Self {
            fp_m: fp_um * 1e-6,
            fi_prime_m: fi_prime_um * 1e-6,
            teeth,
            phase_shaft_rad: 0.0,
            phase_mesh_rad: 0.0,
        }
    }

    /// From the ISO 1328-1 tolerances of a design's grade: F_p and f'_i.
    pub fn from_grade(design: &GearDesign, grade: u32) -> Result<Self, AccuracyError> {
        let t = design_tolerances(design, grade)?;
        Ok(Self::from_amplitudes_um(
            t.fp_um,
            t.fi_prime_um,
            design.teeth,
        ))
    }

    /// No meshing error.
    pub fn none(teeth: u32) -> Self {
        Self::from_amplitudes_um(0.0, 0.0, teeth)
    }

    pub fn with_phases(mut self, shaft_rad: f64, mesh_rad: f64) -> Self {
        self.phase_shaft_rad = shaft_rad;
        self.phase_mesh_rad = mesh_rad;
        self
    }

    /// e(theta), m.
    #[inline]
    pub fn error_m(&self, pinion_angle_rad: f64) -> f64 {
        let z = self.teeth as f64;
        0.5 * self.fp_m * (pinion_angle_rad + self.phase_shaft_rad).sin()
            + 0.5 * self.fi_prime_m * (z * pinion_angle_rad + self.phase_mesh_rad).sin()
    }

    /// de/dtheta, m/rad.
    #[inline]
    pub fn slope_m_per_rad(&self, pinion_angle_rad: f64) -> f64 {
        let z = self.teeth as f64;
        0.5 * self.fp_m * (pinion_angle_rad + self.phase_shaft_rad).cos()
            + 0.5 * self.fi_prime_m * z * (z * pinion_angle_rad + self.phase_mesh_rad).cos()
    }

    /// e and de/dtheta together (one pair of sin_cos calls).
    #[inline(always)]
    pub fn error_and_slope(&self, pinion_angle_rad: f64) -> (f64, f64) {
        self.error_and_slope_at(&self.phases(pinion_angle_rad))
    }

    /// The sines and cosines of the two terms at a pinion angle.
    #[inline(always)]
    pub fn phases(&self, pinion_angle_rad: f64) -> ErrorPhases {
        let z = self.teeth as f64;
        ErrorPhases {
            pinion_angle_rad,
            shaft: crate::numeric::sin_cos(pinion_angle_rad + self.phase_shaft_rad),
            mesh: crate::numeric::sin_cos(z * pinion_angle_rad + self.phase_mesh_rad),
        }
    }

    /// [`Self::phases`] at a pinion angle near `near`'s, by angle addition
    /// from them (sin(a + d) = sin a cos d + cos a sin d, cos and sin of
    /// the small d by their series): the same values to a few units in the
    /// last place (tested) for a quarter of the cost, when the mesh term
    /// has turned by at most [`NEAR_RAD`]; farther, directly.
    #[inline(always)]
    pub fn phases_near(&self, pinion_angle_rad: f64, near: &ErrorPhases) -> ErrorPhases {
        let d = pinion_angle_rad - near.pinion_angle_rad;
        let z = self.teeth as f64;
        if !((z * d).abs() <= NEAR_RAD) {
            return self.phases(pinion_angle_rad);
        }
        let turn = |(s, c): (f64, f64), d: f64| {
            let (sd, cd) = crate::numeric::sin_cos_small(d);
            (s * cd + c * sd, c * cd - s * sd)
        };
        ErrorPhases {
            pinion_angle_rad,
            shaft: turn(near.shaft, d),
            mesh: turn(near.mesh, z * d),
        }
    }

    /// e and de/dtheta from the phases at the angle.
    #[inline(always)]
    pub fn error_and_slope_at(&self, p: &ErrorPhases) -> (f64, f64) {
        let z = self.teeth as f64;
        let ((sa, ca), (sn, cn)) = (p.shaft, p.mesh);
        (
            0.5 * (self.fp_m * sa + self.fi_prime_m * sn),
            0.5 * (self.fp_m * ca + self.fi_prime_m * z * cn),
        )
    }
}

/// How far (rad) the mesh term may turn for [`MeshingError::phases_near`]
/// to add angles rather than evaluate them: a 62.5 us step at the paper's
/// 7.5 Hz mesh frequency turns it by 3e-3 rad, a 100 us step at 1 m/s by
/// 0.1 rad (then direct).
pub const NEAR_RAD: f64 = 0.05;

/// The sines and cosines of the meshing error's two terms at one pinion
/// angle: (sin, cos) of theta + phi_a and of z theta + phi_n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorPhases {
    pub pinion_angle_rad: f64,
    shaft: (f64, f64),
    mesh: (f64, f64),
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn grade_6_amplitudes_and_periods() {
        let e = MeshingError::from_grade(&GearDesign::paper(), 6).unwrap();
        assert!((e.fp_m - 26e-6).abs() < 1e-12);
        assert!((e.fi_prime_m - 10.2372e-6).abs() < 1e-9);
        // Peak-to-peak over one revolution is at most F_p + f'.
        let n = 30 * 64;
        let values: Vec<f64> = (0..n)
            .map(|i| e.error_m(2.0 * PI * i as f64 / n as f64))
            .collect();
        let pp = values.iter().cloned().fold(f64::MIN, f64::max)
            - values.iter().cloned().fold(f64::MAX, f64::min);
        assert!(pp <= e.fp_m + e.fi_prime_m + 1e-12 && pp > e.fp_m);
        // Periodic in one revolution.
        assert!((e.error_m(0.3) - e.error_m(0.3 + 2.0 * PI)).abs() < 1e-18);
    }

    /// Angle addition from a nearby angle gives the direct values to the
    /// rounding of the direct one's argument (z theta + phi_n is computed to
    /// an ulp of itself, 2.3e-13 rad at 1400 rad), and falls back to them
    /// past NEAR_RAD.
    #[test]
    fn phases_near_are_the_direct_phases() {
        let e = MeshingError::from_amplitudes_um(26.0, 10.0, 30).with_phases(0.4, 1.1);
        for k in 0..2000 {
            let theta = -40.0 + 0.0437 * k as f64;
            let anchor = e.phases(theta);
            for d in [1e-9, -3.3e-6, 1e-4, -9.9e-4, 1.6e-3] {
                let near = e.phases_near(theta + d, &anchor);
                let direct = e.phases(theta + d);
                // Two arguments' rounding and a few ulps of the addition.
                let shaft_tol = 2.0 * f64::EPSILON * ((theta + 0.4).abs() + 4.0);
                let mesh_tol = 2.0 * f64::EPSILON * ((30.0 * theta + 1.1).abs() + 4.0);
                for (a, b, tol) in [
                    (near.shaft.0, direct.shaft.0, shaft_tol),
                    (near.shaft.1, direct.shaft.1, shaft_tol),
                    (near.mesh.0, direct.mesh.0, mesh_tol),
                    (near.mesh.1, direct.mesh.1, mesh_tol),
                ] {
                    assert!((a - b).abs() <= tol, "theta {theta} d {d}: {a} {b}");
                }
                let (ev, sv) = e.error_and_slope_at(&near);
                let (ed, sd) = e.error_and_slope(theta + d);
                assert!((ev - ed).abs() <= 0.5 * (26e-6 * shaft_tol + 10e-6 * mesh_tol));
                assert!((sv - sd).abs() <= 0.5 * (26e-6 * shaft_tol + 300e-6 * mesh_tol));
            }
            // Past NEAR_RAD of the mesh term: the direct values themselves.
            let far = theta + 2.0 * NEAR_RAD / 30.0;
            assert_eq!(e.phases_near(far, &anchor), e.phases(far));
        }
    }

    #[test]
    fn slope_is_the_derivative() {
        let e = MeshingError::from_amplitudes_um(26.0, 10.0, 30).with_phases(0.4, 1.1);
        for &theta in &[0.0, 0.2, 1.7, 5.0] {
            let h = 1e-6;
            let numeric = (e.error_m(theta + h) - e.error_m(theta - h)) / (2.0 * h);
            let (v, s) = e.error_and_slope(theta);
            assert!(
                (s - numeric).abs() < 1e-9 * s.abs().max(1e-6),
                "{s} vs {numeric}"
            );
            assert!((s - e.slope_m_per_rad(theta)).abs() < 1e-18);
            assert!((v - e.error_m(theta)).abs() < 1e-20);
        }
    }

    #[test]
    fn no_error_is_zero() {
        let e = MeshingError::none(30);
        assert_eq!(e.error_and_slope(1.234), (0.0, 0.0));
    }
}
