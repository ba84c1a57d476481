//! The feed drive's parameters: gear + mechanics + motor + controller
//! (MODEL.md sections 1, 5, 6), SI units.

use super::servo::{PositionLoop, ServoLoops};
use crate::gear::excitation::MeshingError;
use crate::gear::{AccuracyError, GearDesign, RackError};
use crate::gear::{MeshStiffness, StiffnessCurve};
use crate::motor::{ControlGains, PmsmParams, VectorControl};
use serde::{Deserialize, Serialize};

/// Table 3 of the paper, plus the mesh damping it leaves out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mechanics {
    pub motor_inertia_kg_m2: f64,
    pub pinion_inertia_kg_m2: f64,
    pub pinion_mass_kg: f64,
    pub load_mass_kg: f64,
    /// Reducer torsional stiffness, on theta_m - i theta_g (motor side), N m/rad.
    pub reducer_stiffness_n_m_per_rad: f64,
    pub reducer_damping_n_m_s_per_rad: f64,
    /// Pinion support (bearing) stiffness and damping along the feed.
    pub support_stiffness_n_per_m: f64,
    pub support_damping_n_s_per_m: f64,
    pub ratio: f64,
    /// Mesh damping ratio on the pinion mass: c_n = 2 zeta sqrt(k_mean m_g).
    pub mesh_damping_ratio: f64,
    /// Velocity scale of the smoothed Coulomb friction tanh(v / v_s), m/s.
    pub friction_velocity_scale_m_s: f64,
}

impl Mechanics {
    pub fn paper() -> Self {
        Self {
            motor_inertia_kg_m2: 1.7e-5,
            pinion_inertia_kg_m2: 3.7703e-4,
            pinion_mass_kg: 0.7,
            load_mass_kg: 300.0,
            reducer_stiffness_n_m_per_rad: 24_064.0,
            reducer_damping_n_m_s_per_rad: 0.041,
            support_stiffness_n_per_m: 4.843e9,
            support_damping_n_s_per_m: 3489.7,
            ratio: 50.0,
            mesh_damping_ratio: 0.06,
            friction_velocity_scale_m_s: 1e-3,
        }
    }
}

/// Limits of the drive electronics (the paper's runs reach none).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Limits {
    pub current_a: Option<f64>,
    pub voltage_v: Option<f64>,
}

/// A complete feed drive.
#[derive(Debug, Clone)]
pub struct FeedDrive {
    pub gear: GearDesign,
    pub mechanics: Mechanics,
    pub motor: PmsmParams,
    pub gains: ControlGains,
    pub limits: Limits,
    /// ISO 1328 accuracy grade of the pinion (sets the meshing error).
    pub grade: u32,
    /// The rack's own deviations (None: an ideal rack, the paper's model).
    pub rack: Option<RackError>,
    /// Mesh stiffness curve sampling.
    pub slices: usize,
    pub positions: usize,
    /// The digital drive's loop rates and sensors (used under sampled control).
    pub servo: ServoLoops,
    /// The position loop (used by the scenarios that close it).
    pub position: PositionLoop,
}

/// Everything the simulation needs, derived once from a [`FeedDrive`].
#[derive(Debug, Clone)]
pub struct DriveModel {
    pub drive: FeedDrive,
    pub curve: StiffnessCurve,
    pub mesh_damping_n_s_per_m: f64,
    pub meshing_error: MeshingError,
    pub control: VectorControl,
    pub pitch_radius_m: f64,
    pub cos_alpha_n: f64,
    /// Reciprocals and products the inner loop would otherwise divide for.
    pub(crate) k: Constants,
}

/// Precomputed reciprocals of [`DriveModel`] (divisions were the largest
/// cost of an evaluation after the dead time).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Constants {
    pub inv_ratio: f64,
    pub inv_jm: f64,
    pub inv_jg: f64,
    pub inv_mg: f64,
    pub inv_ml: f64,
    pub inv_vs: f64,
    pub inv_ld: f64,
    pub inv_lq: f64,
    /// z / 2 pi: mesh phase per pinion radian.
    pub phase_per_rad: f64,
}

/// A stiffness curve this thread built, and what it was built from.
struct Built {
    gear: GearDesign,
    slices: usize,
    positions: usize,
    curve: StiffnessCurve,
}

/// How many curves a thread keeps (the oldest built dropped first; a
/// curve is 256 numbers).
const CURVES_KEPT: usize = 8;

thread_local! {
    /// The curves this thread built last.
    static CURVES: std::cell::RefCell<std::collections::VecDeque<Built>> =
        const { std::cell::RefCell::new(std::collections::VecDeque::new()) };
    static CURVES_OFF: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    /// Curves found on this thread, for the tests.
    static CURVES_FOUND: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Run `f` with every stiffness curve on this thread built afresh (the
/// trial bench's baseline).
#[doc(hidden)]
pub fn without_kept_curves<R>(f: impl FnOnce() -> R) -> R {
    crate::switch::with(&CURVES_OFF, true, f)
}

/// The mesh stiffness curve of `gear` sliced so, the one this thread
/// last built for an equal gear and slicing when there is one (the same
/// numbers: the curve reads nothing else).
pub(crate) fn stiffness_curve(
    gear: &GearDesign,
    slices: usize,
    positions: usize,
) -> StiffnessCurve {
    if CURVES_OFF.with(|off| off.get()) {
        return MeshStiffness::new(gear).curve(slices, positions);
    }
    let same = |b: &Built| b.gear == *gear && b.slices == slices && b.positions == positions;
    let found = CURVES.with(|c| c.borrow().iter().find(|b| same(b)).map(|b| b.curve.clone()));
    if let Some(curve) = found {
        CURVES_FOUND.with(|n| n.set(n.get() + 1));
        return curve;
    }
    let curve = MeshStiffness::new(gear).curve(slices, positions);
    CURVES.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() == CURVES_KEPT {
            c.pop_front();
        }
        c.push_back(Built {
            gear: gear.clone(),
            slices,
            positions,
            curve: curve.clone(),
        });
    });
    curve
}

impl FeedDrive {
    /// Tables 1, 3 and 4 of the paper: the `paper` gear reading (mate a
    /// 30-tooth gear, the mesh the paper simulates), grade 6.
    pub fn paper() -> Self {
        Self::with_gear(GearDesign::paper())
    }

    /// The same drive on the real rack.
    pub fn paper_rack() -> Self {
        Self::with_gear(GearDesign::paper_rack())
    }

    pub fn with_gear(gear: GearDesign) -> Self {
        Self {
            gear,
            mechanics: Mechanics::paper(),
            motor: PmsmParams::paper(),
            gains: ControlGains::paper(),
            limits: Limits::default(),
            grade: 6,
            rack: None,
            slices: 50,
            positions: 256,
            servo: ServoLoops::default(),
            position: PositionLoop::default(),
        }
    }

    /// Derive the stiffness curve, mesh damping, meshing error and controller.
    ///
    /// The stiffness curve is a function of the gear and its slicing alone:
    /// one this thread built for the same ones is taken instead of built
    /// again (about 1 ms; a study's trials of one gear, its grades or its
    /// controllers, build it once).
    pub fn model(&self) -> Result<DriveModel, AccuracyError> {
        self.model_with_curve(stiffness_curve(&self.gear, self.slices, self.positions))
    }

    fn model_with_curve(&self, curve: StiffnessCurve) -> Result<DriveModel, AccuracyError> {
        let m = &self.mechanics;
        let c_n = 2.0 * m.mesh_damping_ratio * (curve.mean_n_per_m * m.pinion_mass_kg).sqrt();
        let meshing_error = MeshingError::from_grade(&self.gear, self.grade)?;
        Ok(DriveModel {
            curve,
            mesh_damping_n_s_per_m: c_n,
            meshing_error,
            control: VectorControl::new(self.gains, self.limits.current_a, self.limits.voltage_v),
            pitch_radius_m: self.gear.geometry().pitch_radius_m,
            cos_alpha_n: self.gear.normal_pressure_angle_rad().cos(),
            k: Constants {
                inv_ratio: 1.0 / m.ratio,
                inv_jm: 1.0 / m.motor_inertia_kg_m2,
                inv_jg: 1.0 / m.pinion_inertia_kg_m2,
                inv_mg: 1.0 / m.pinion_mass_kg,
                inv_ml: 1.0 / m.load_mass_kg,
                inv_vs: 1.0 / m.friction_velocity_scale_m_s,
                inv_ld: 1.0 / self.motor.ld_h,
                inv_lq: 1.0 / self.motor.lq_h,
                phase_per_rad: self.gear.teeth() as f64 / std::f64::consts::TAU,
            },
            drive: self.clone(),
        })
    }

    /// Carriage speed for a motor speed, m/s: v = omega_m r / i.
    pub fn feed_m_s(&self, motor_rad_s: f64) -> f64 {
        motor_rad_s * self.gear.geometry().pitch_radius_m / self.mechanics.ratio
    }

    /// Motor speed for a carriage speed, rad/s.
    pub fn motor_rad_s(&self, feed_m_s: f64) -> f64 {
        feed_m_s * self.mechanics.ratio / self.gear.geometry().pitch_radius_m
    }

    /// Total inertia reflected to the motor (rigid drive), kg m^2.
    pub fn reflected_inertia_kg_m2(&self) -> f64 {
        let m = &self.mechanics;
        let r = self.gear.geometry().pitch_radius_m;
        m.motor_inertia_kg_m2
            + (m.pinion_inertia_kg_m2 + (m.pinion_mass_kg + m.load_mass_kg) * r * r)
                / (m.ratio * m.ratio)
    }
}

impl DriveModel {
    /// New controller gains on a built model (the stiffness curve and the
    /// meshing error do not depend on them): the drive's copy and the
    /// controller both, with the drive's limits.
    pub fn set_gains(&mut self, gains: ControlGains) {
        self.drive.gains = gains;
        self.control = VectorControl::new(
            gains,
            self.drive.limits.current_a,
            self.drive.limits.voltage_v,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A curve found on the thread is the one built afresh, to the bit, and
    /// only an equal gear and slicing find it.
    #[test]
    fn a_curve_found_on_the_thread_is_the_fresh_one() {
        let fresh = |d: &FeedDrive| MeshStiffness::new(&d.gear).curve(d.slices, d.positions);
        // The model's curve, and how many curves its build found (each
        // test has its own thread).
        let build = |d: &FeedDrive| {
            let before = CURVES_FOUND.with(|n| n.get());
            let curve = d.model().unwrap().curve;
            (curve, CURVES_FOUND.with(|n| n.get()) - before)
        };
        let d = FeedDrive::paper();
        let (first, found) = build(&d);
        assert_eq!((&first, found), (&fresh(&d), 0));
        let mut graded = d.clone();
        graded.grade = 9;
        let (curve, found) = build(&graded);
        assert_eq!((&curve, found), (&first, 1), "another grade finds it");
        let mut finer = d.clone();
        finer.slices = 20;
        let mut spec = d.gear.spec();
        spec.helix_deg = 25.0;
        let other = FeedDrive::with_gear(GearDesign::new(&spec).unwrap());
        for (what, drive) in [("slicing", finer), ("helix", other)] {
            let (curve, found) = build(&drive);
            assert_eq!(
                (&curve, found),
                (&fresh(&drive), 0),
                "another {what} builds its own"
            );
            assert_ne!(curve, first, "another {what}");
        }
        // Past the curves kept, the oldest is built again: the same numbers.
        for teeth in 20..(20 + CURVES_KEPT as u32) {
            let mut spec = d.gear.spec();
            spec.teeth = teeth;
            build(&FeedDrive::with_gear(GearDesign::new(&spec).unwrap()));
        }
        let (curve, found) = build(&d);
        assert_eq!((&curve, found), (&first, 0), "built again once dropped");
    }

    #[test]
    fn reflected_inertia_and_mesh_damping_match_model_md() {
        let d = FeedDrive::paper();
        assert!(
            (d.reflected_inertia_kg_m2() - 1.3902e-4).abs() < 5e-8,
            "{}",
            d.reflected_inertia_kg_m2()
        );
        let m = d.model().unwrap();
        // MODEL.md: damping ratio 0.06 on the pinion mass is about 2.3e3 N s/m
        // at the paper's 5.0925e8 N/m; ours follows our own mean stiffness.
        assert!((2.0 * 0.06 * (5.0925e8f64 * 0.7).sqrt() - 2.3e3).abs() < 0.05e3);
        let want = 2.0 * 0.06 * (m.curve.mean_n_per_m * 0.7).sqrt();
        assert!(
            (m.mesh_damping_n_s_per_m - want).abs() < 1e-9 * want,
            "{}",
            m.mesh_damping_n_s_per_m
        );
        // 750.73 r/min is 50.05 mm/s with r = 31.831 mm.
        let v = d.feed_m_s(750.73 * 2.0 * std::f64::consts::PI / 60.0);
        assert!((v * 1e3 - 50.04).abs() < 0.01, "{v}");
    }
}
