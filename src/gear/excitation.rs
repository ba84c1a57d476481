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
use crate::numeric::Turning;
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
        let (shaft, mesh) = self.angles(pinion_angle_rad);
        self.of_sin_cos(
            crate::numeric::sin_cos(shaft),
            crate::numeric::sin_cos(mesh),
        )
    }

    /// [`Self::error_and_slope`] with the two angles' sines turned from
    /// the last call's ([`Turning`]: the pinion moves little between
    /// evaluations), `turns` one per angle: shaft, mesh.
    #[inline(always)]
    pub fn error_and_slope_turned(
        &self,
        pinion_angle_rad: f64,
        turns: &mut [Turning; 2],
    ) -> (f64, f64) {
        let (shaft, mesh) = self.angles(pinion_angle_rad);
        self.of_sin_cos(turns[0].sin_cos(shaft), turns[1].sin_cos(mesh))
    }

    /// The shaft-order and the mesh-order term's angles, rad.
    #[inline(always)]
    fn angles(&self, pinion_angle_rad: f64) -> (f64, f64) {
        (
            pinion_angle_rad + self.phase_shaft_rad,
            self.teeth as f64 * pinion_angle_rad + self.phase_mesh_rad,
        )
    }

    /// e and de/dtheta from the sines and cosines of the two angles.
    #[inline(always)]
    fn of_sin_cos(&self, (sa, ca): (f64, f64), (sn, cn): (f64, f64)) -> (f64, f64) {
        let z = self.teeth as f64;
        (
            0.5 * (self.fp_m * sa + self.fi_prime_m * sn),
            0.5 * (self.fp_m * ca + self.fi_prime_m * z * cn),
        )
    }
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
