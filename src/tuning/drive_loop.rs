//! The speed tuner's plant when it tunes on the drive itself
//! ([`super::PlantModel::Drive`]): the speed loop of the linearised drive
//! ([`crate::drive::frf::SpeedLoopPlant`]) with its drive-train mode, its
//! closed current loop and, under sampled control, the loops' delays,
//! holds, speed filter and backward-Euler PI, as the trial will run them.
//! The rigid and two-mass plants lack the mode: gains tuned on them at
//! M_s 1.4 cross the paper drive's 506 Hz resonance peak with the sampled
//! loops' phase lag and leave it unstable.
//!
//! There is no state space to take eigenvalues of (the sampled blocks are
//! not rational in s), so stability is judged by the Nyquist criterion on
//! a dense scan. The open loop with the current loop closed has no
//! unstable pole (the current loop's own stability is checked first), so
//! the closed loop is stable exactly when 1 + L(j w) makes no net turn
//! about 0: its phase, followed from the lowest frequency (where the
//! integrators put L at -90 or -180 deg) to the speed loop's Nyquist
//! frequency (where |L| < 1 and 1 + L is near 1), must end where it began
//! its last half turn, |arg_unwrapped - arg| < pi. An encirclement of -1
//! adds 2 pi.

use super::margins::{log_grid, Point, SpeedLoop, POINTS_PER_DECADE};
use super::pi::{tune_plant_within, TuneError, TuneTarget, TunedGains};
use crate::budget::Budget;
use crate::drive::frf::{OperatingPoint, SpeedLoopPlant};
use crate::drive::servo::Control;
use crate::drive::DriveModel;
use crate::motor::control::current_pi_by_cancellation;
use nalgebra::Complex;
use std::f64::consts::PI;

/// The steady feed, m/s, and the Coulomb friction, N, that `feedopt tune`
/// and the REST tuner linearise the drive about (the paper's 50 mm/s
/// against 313.6 N, MODEL.md section 7).
pub const DEFAULT_FEED_M_S: f64 = 0.05;
pub const DEFAULT_FRICTION_N: f64 = 313.6;

/// The lowest frequency of every grid, rad/s (that of the closed-form
/// plants).
const FROM_RAD_S: f64 = 0.1;
/// The scan before its refinement: twice the closed-form plants' working
/// grid, 120 points a decade (1.9 % apart); the refinement then halves
/// the spacing wherever the loop turns or changes fast (the drive-train
/// mode, whose phase swings by 180 deg over about 2 zeta of its frequency,
/// a few per cent), so that 1 + L turns by well under half a turn between
/// points everywhere.
const SCAN_PER_DECADE: usize = POINTS_PER_DECADE * 2;

/// Refinement of the scan: at most this turn of g and this change of
/// ln |g| between neighbours, by at most this many halvings (1/16 of the
/// even spacing, 0.12 %).
const TURN_PER_POINT_RAD: f64 = 0.05;
const GAIN_STEP: f64 = 0.05;
const REFINE_LEVELS: usize = 4;

/// The drive's speed loop, per unit gains, with an extra loop delay.
pub struct DriveLoop {
    plant: SpeedLoopPlant,
    delay_s: f64,
    range: (f64, f64),
    scan: Vec<Point>,
    torque_constant_n_m_per_a: f64,
    current: (f64, f64),
}

impl DriveLoop {
    /// The speed loop of `model` about `op` under `control`, with
    /// `delay_s` more delay than the drive's own. An unstable current loop
    /// is an error: no speed PI can be tuned around it.
    pub fn new(
        model: &DriveModel,
        op: &OperatingPoint,
        control: Control,
        delay_s: f64,
    ) -> Result<Self, TuneError> {
        Self::of_plant(model, SpeedLoopPlant::new(model, op, control), delay_s)
    }

    /// [`Self::new`] with every frequency solved by the dense LU the
    /// structured solve replaced (for the tune bench to print beside it).
    #[doc(hidden)]
    pub fn new_dense_reference(
        model: &DriveModel,
        op: &OperatingPoint,
        control: Control,
        delay_s: f64,
    ) -> Result<Self, TuneError> {
        let plant = SpeedLoopPlant::new(model, op, control).with_dense_solve();
        Self::of_plant(model, plant, delay_s)
    }

    fn of_plant(
        model: &DriveModel,
        plant: SpeedLoopPlant,
        delay_s: f64,
    ) -> Result<Self, TuneError> {
        let current = plant.current_loop_margins();
        if let (Some(fc), Some(pm)) = (current.crossover_hz, current.phase_margin_deg) {
            if pm <= 0.0 {
                return Err(TuneError::Unstable(format!(
                    "the drive's current loop (kp {:.4e} V/A, ki {:.4e} V/(A s)) has a phase margin of {pm:.1} deg at {fc:.1} Hz; no speed PI can be tuned around it",
                    model.control.current_q.kp, model.control.current_q.ki
                )));
            }
        }
        let range = (FROM_RAD_S, plant.nyquist_rad_s());
        let mut this = Self {
            plant,
            delay_s,
            range,
            scan: Vec::new(),
            torque_constant_n_m_per_a: model.drive.motor.torque_constant_n_m_per_a(),
            current: (model.control.current_q.kp, model.control.current_q.ki),
        };
        let coarse: Vec<Point> = log_grid(range.0, range.1, SCAN_PER_DECADE)
            .into_iter()
            .map(|w| this.point(w))
            .collect();
        this.scan = this.refined(coarse);
        Ok(this)
    }

    /// The scan with points halving every interval over which the loop's
    /// phase turns by more than [`TURN_PER_POINT_RAD`] or its gain changes by
    /// more than [`GAIN_STEP`] (the drive-train mode and its antiresonance,
    /// whose |S| peak the even grid would miss by percents), up to
    /// [`REFINE_LEVELS`] halvings.
    fn refined(&self, coarse: Vec<Point>) -> Vec<Point> {
        let mut scan = coarse;
        for _ in 0..REFINE_LEVELS {
            let mut next = Vec::with_capacity(scan.len() * 2);
            let mut added = false;
            for pair in scan.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                next.push(a);
                let ratio = b.g / a.g;
                if ratio.arg().abs() > TURN_PER_POINT_RAD || ratio.norm().ln().abs() > GAIN_STEP {
                    next.push(self.point((a.w * b.w).sqrt()));
                    added = true;
                }
            }
            next.extend(scan.last().copied());
            scan = next;
            if !added {
                break;
            }
        }
        scan
    }

    /// The Nyquist criterion on the scan (module docs).
    fn nyquist_stable(&self, kp: f64, ki: f64) -> bool {
        let one = Complex::new(1.0, 0.0);
        let (Some(first), Some(last)) = (self.scan.first(), self.scan.last()) else {
            return false;
        };
        // Still gain at the Nyquist frequency (or none to read): the scan
        // cannot judge it.
        let top = last.loop_gain(kp, ki).norm();
        if top.is_nan() || top >= 1.0 {
            return false;
        }
        let mut prev = one + first.loop_gain(kp, ki);
        let start = prev.arg();
        let mut turned = 0.0;
        for p in &self.scan[1..] {
            let next = one + p.loop_gain(kp, ki);
            turned += (next / prev).arg();
            prev = next;
        }
        (start + turned - prev.arg()).abs() < PI
    }
}

impl SpeedLoop for DriveLoop {
    fn point(&self, w: f64) -> Point {
        Point {
            w,
            g: self.plant.unit_loop(w) * Complex::from_polar(1.0, -w * self.delay_s),
            h: self.plant.integral(w),
        }
    }
    fn range_rad_s(&self) -> (f64, f64) {
        self.range
    }
    /// The refined scan serves as the tuner's grid too: its resonance
    /// needs the density, and its points are already computed.
    fn grid(&self) -> Vec<Point> {
        self.scan.clone()
    }
    fn scan(&self) -> Vec<Point> {
        self.scan.clone()
    }
    fn stable(&self, kp: f64, ki: f64) -> bool {
        self.nyquist_stable(kp, ki)
    }
    fn proportional_stable(&self, kp: f64) -> bool {
        self.nyquist_stable(kp, 0.0)
    }
    fn torque_constant_n_m_per_a(&self) -> f64 {
        self.torque_constant_n_m_per_a
    }
    fn current_gains(&self) -> (f64, f64) {
        self.current
    }
    /// Not predicted: the drive's loop has no state space here (the
    /// trial's own start-up gives the overshoot of the nonlinear model).
    fn step_overshoot_pct(&self, _kp: f64, _ki: f64, _b: f64, _crossover: f64) -> f64 {
        f64::NAN
    }
}

/// The model with its current PIs redesigned by cancellation when the
/// target names a bandwidth (both axes, as [`super::tune`] does).
pub(super) fn with_target_current(model: &DriveModel, target: &TuneTarget) -> DriveModel {
    let mut model = model.clone();
    if let Some(bw) = target.current_bandwidth_rad_s {
        let (kp, ki) = current_pi_by_cancellation(&model.drive.motor, bw);
        let mut gains = model.drive.gains;
        gains.current_kp = kp;
        gains.current_ki = ki;
        model.set_gains(gains);
    }
    model
}

/// Tune the speed PI on the drive's own speed loop about `op` under
/// `control` (the target's plant is not read; its delay is extra to the
/// drive's own). Stops when `budget` runs out.
///
/// A tune is a function of the linearised drive's numbers and the target
/// alone, so one already made on this thread for the same numbers, to the
/// bit, is returned instead of made again ([`Reuse`]). The key holds every
/// number of the linearised drive, the position loop's too (which the
/// speed loop does not read: a safe excess), so designs that differ only
/// where the linearisation does not look share one tune: the accuracy
/// grade, which moves only the meshing error, is the one a study varies.
/// A failed tune is kept as well (its failure is as deterministic), an
/// exhausted budget not; a kept tune is returned only while the budget
/// lasts.
pub fn tune_drive_within(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    target: &TuneTarget,
    budget: &Budget,
) -> Result<TunedGains, TuneError> {
    target.validate()?;
    let model = with_target_current(model, target);
    let plant = SpeedLoopPlant::new(&model, op, control);
    let key = tune_key(&plant, &model, target);
    if let Some(done) = REUSE.with(|r| r.borrow_mut().find(&key)) {
        budget.check()?;
        return done;
    }
    let tuned = DriveLoop::of_plant(&model, plant, target.delay_s)
        .and_then(|plant| tune_plant_within(&plant, target, budget));
    // An exhausted budget says nothing about the plant: not kept.
    if !matches!(tuned, Err(TuneError::OutOfBudget(_))) {
        REUSE.with(|r| r.borrow_mut().keep(key, tuned.clone()));
    }
    tuned
}

/// What a tune on the drive reads: the speed-loop plant's numbers
/// ([`SpeedLoopPlant::fingerprint`]), what [`DriveLoop`] takes from the
/// model beside it, and the target, as bits.
fn tune_key(plant: &SpeedLoopPlant, model: &DriveModel, target: &TuneTarget) -> Vec<u64> {
    let TuneTarget {
        ms,
        plant: plant_model,
        delay_s,
        setpoint_weight,
        current_bandwidth_rad_s,
    } = target;
    let mut key = plant.fingerprint();
    key.push(*plant_model as u64);
    key.push(u64::from(current_bandwidth_rad_s.is_some()));
    key.extend(
        [
            *ms,
            *delay_s,
            *setpoint_weight,
            current_bandwidth_rad_s.unwrap_or(0.0),
            model.drive.motor.torque_constant_n_m_per_a(),
            model.control.current_q.kp,
            model.control.current_q.ki,
        ]
        .map(f64::to_bits),
    );
    key
}

/// The tunes (and failures) this thread made last, by key: at most 64,
/// the oldest made dropped first. A key is about 260 numbers (2 kB); a tune
/// keeps its k_i history, at most 20 passes of 300 iterations, so an entry
/// is at most about 50 kB and this thread's at most about 3 MB (measured
/// tunes keep a history of 10 to 30 numbers).
#[derive(Default)]
pub struct Reuse {
    kept: std::collections::VecDeque<(Vec<u64>, Result<TunedGains, TuneError>)>,
    hits: usize,
    misses: usize,
}

impl Reuse {
    const KEPT: usize = 64;

    fn find(&mut self, key: &[u64]) -> Option<Result<TunedGains, TuneError>> {
        if REUSE_OFF.with(|off| off.get()) {
            return None;
        }
        let found = self
            .kept
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, t)| t.clone());
        match found {
            Some(_) => self.hits += 1,
            None => self.misses += 1,
        }
        found
    }

    fn keep(&mut self, key: Vec<u64>, tuned: Result<TunedGains, TuneError>) {
        if REUSE_OFF.with(|off| off.get()) {
            return;
        }
        if self.kept.len() == Self::KEPT {
            self.kept.pop_front();
        }
        self.kept.push_back((key, tuned));
    }

    /// This thread's lookups since it started, while reuse was on: (those
    /// that found a tune, those that did not and so made one).
    pub fn counts() -> (usize, usize) {
        REUSE.with(|r| {
            let r = r.borrow();
            (r.hits, r.misses)
        })
    }

    /// Run `f` with every tune on this thread made afresh (the bench's
    /// baseline, and the tests' reference).
    #[doc(hidden)]
    pub fn without<R>(f: impl FnOnce() -> R) -> R {
        crate::switch::with(&REUSE_OFF, true, f)
    }
}

thread_local! {
    static REUSE: std::cell::RefCell<Reuse> = std::cell::RefCell::new(Reuse::default());
    static REUSE_OFF: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// The margins of given speed gains on the drive's own speed loop.
pub fn analyse_on_drive(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    kp: f64,
    ki: f64,
) -> Result<super::Margins, TuneError> {
    let plant = DriveLoop::new(model, op, control, 0.0)?;
    Ok(super::margins::analyse_loop(&plant, kp, ki, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::FeedDrive;
    use crate::gear::GearDesign;

    /// The paper drive on its rack at `grade` and `helix_deg`, tuned for
    /// M_s 1.4 about 50 mm/s under sampled control, with this thread's
    /// (found, made) counts moved by the call.
    fn tune(grade: u32, helix_deg: f64, ms: f64) -> (TunedGains, (usize, usize)) {
        let mut spec = GearDesign::paper_rack().spec();
        spec.helix_deg = helix_deg;
        let mut drive = FeedDrive::with_gear(GearDesign::new(&spec).unwrap());
        drive.grade = grade;
        let model = drive.model().unwrap();
        let op = OperatingPoint::at_feed(&model, DEFAULT_FEED_M_S, DEFAULT_FRICTION_N);
        let target = TuneTarget {
            ms,
            plant: crate::tuning::PlantModel::Drive,
            ..TuneTarget::default()
        };
        let before = Reuse::counts();
        let tuned = tune_drive_within(&model, &op, Control::Sampled, &target, &Budget::unlimited())
            .unwrap();
        let after = Reuse::counts();
        (tuned, (after.0 - before.0, after.1 - before.1))
    }

    #[test]
    fn a_tune_is_reused_only_for_the_same_plant_and_target_and_is_the_fresh_one_to_the_bit() {
        // Each test runs on its own thread: the counts start here.
        let (first, made) = tune(6, 19.5283, 1.4);
        assert_eq!(made, (0, 1));
        // The grade moves only the meshing error, which the linearised
        // speed loop does not see: the same tune, found.
        let (other_grade, found) = tune(9, 19.5283, 1.4);
        assert_eq!(found, (1, 0));
        // (Debug prints each number to round trip, NaN included, which
        // PartialEq would not equate.)
        let bits = |t: &TunedGains| format!("{t:?}");
        assert_eq!(bits(&other_grade), bits(&first));
        let fresh = Reuse::without(|| tune(9, 19.5283, 1.4));
        assert_eq!(fresh.1, (0, 0), "no lookup with reuse off");
        assert_eq!(
            bits(&fresh.0),
            bits(&first),
            "a found tune is the fresh one, to the bit"
        );
        // Another helix (another mean mesh stiffness) or another M_s: made.
        let (other_helix, made) = tune(6, 25.0, 1.4);
        assert_eq!(made, (0, 1));
        assert_ne!(other_helix.ki, first.ki);
        let (other_ms, made) = tune(6, 19.5283, 2.0);
        assert_eq!(made, (0, 1));
        assert!(other_ms.ki > first.ki, "a looser bound allows more k_i");
    }

    #[test]
    fn the_fingerprint_sees_the_feed_and_the_loop_rates() {
        let model = FeedDrive::paper_rack().model().unwrap();
        let at = |feed_m_s: f64, model: &DriveModel| {
            let op = OperatingPoint::at_feed(model, feed_m_s, DEFAULT_FRICTION_N);
            SpeedLoopPlant::new(model, &op, Control::Sampled).fingerprint()
        };
        let base = at(0.05, &model);
        assert_eq!(base, at(0.05, &model));
        assert_ne!(
            base,
            at(0.001, &model),
            "the friction's slope moves with the feed"
        );
        let mut slower = model.clone();
        slower.drive.servo.speed_loop_hz /= 2.0;
        assert_ne!(base, at(0.05, &slower));
    }
}
