//! The tuner's entry points for a drive: the plant a target names (the
//! closed-form rigid or two-mass plant of [`super::response`], or the
//! drive's own loop of [`super::drive_loop`]), tuned by the
//! convex-concave procedure of [`super::pi`], or the margins of given
//! gains on it.

use super::drive_loop::{
    tune_drive_within, with_target_current, DriveLoop, DEFAULT_FEED_M_S, DEFAULT_FRICTION_N,
};
use super::margins::{analyse, analyse_loop, SpeedLoop};
use super::pi::{tune_plant_within, TuneError, TuneStop, TuneTarget, TunedGains};
use super::response::{PlantModel, SpeedPlant};
use crate::budget::Budget;
use crate::drive::frf::OperatingPoint;
use crate::drive::servo::Control;
use crate::drive::{DriveModel, FeedDrive};
use crate::motor::control::current_pi_by_cancellation;

/// Tune the speed PI of a drive.
pub fn tune(drive: &FeedDrive, target: &TuneTarget) -> Result<TunedGains, TuneError> {
    tune_within(drive, target, &Budget::unlimited())
}

/// [`tune`] that stops when `budget` runs out (checked every iteration).
pub fn tune_within(
    drive: &FeedDrive,
    target: &TuneTarget,
    budget: &Budget,
) -> Result<TunedGains, TuneError> {
    if target.plant == PlantModel::Drive {
        let (model, op) = default_point(drive)?;
        return tune_drive_within(&model, &op, Control::Sampled, target, budget);
    }
    tune_plant_within(&plant_for(drive, target)?, target, budget)
}

/// The drive's model and the steady feed [`PlantModel::Drive`] is
/// linearised about when no study gives one.
fn default_point(drive: &FeedDrive) -> Result<(DriveModel, OperatingPoint), TuneError> {
    let model = drive.model().map_err(|e| TuneError::Invalid {
        field: "grade",
        detail: e.to_string(),
    })?;
    let op = OperatingPoint::at_feed(&model, DEFAULT_FEED_M_S, DEFAULT_FRICTION_N);
    Ok((model, op))
}

/// The plant a target asks for: its delay and set-point weight checked, the
/// current PIs redesigned by cancellation when it names a bandwidth.
fn plant_for(drive: &FeedDrive, target: &TuneTarget) -> Result<SpeedPlant, TuneError> {
    target.validate()?;
    let mut drive = drive.clone();
    if let Some(bw) = target.current_bandwidth_rad_s {
        let (kp, ki) = current_pi_by_cancellation(&drive.motor, bw);
        drive.gains.current_kp = kp;
        drive.gains.current_ki = ki;
    }
    Ok(SpeedPlant::from_drive(&drive, target.plant, target.delay_s))
}

/// Margins of given speed gains on a drive, in the tuner's result form
/// (no iterations): for comparing hand-set or published gains.
pub fn analyse_gains(
    drive: &FeedDrive,
    target: &TuneTarget,
    kp: f64,
    ki: f64,
) -> Result<TunedGains, TuneError> {
    for (field, v, range) in [
        ("kp", kp, super::limits::SPEED_KP),
        ("ki", ki, super::limits::SPEED_KI),
    ] {
        range.check(v).map_err(|e| TuneError::Invalid {
            field,
            detail: e.to_string(),
        })?;
    }
    if target.plant == PlantModel::Drive {
        target.validate()?;
        let (model, op) = default_point(drive)?;
        let model = with_target_current(&model, target);
        let plant = DriveLoop::new(&model, &op, Control::Sampled, target.delay_s)?;
        let margins = analyse_loop(&plant, kp, ki, target.setpoint_weight);
        let (current_kp, current_ki) = plant.current_gains();
        return Ok(TunedGains {
            kp,
            ki,
            margins,
            current_kp,
            current_ki,
            iterations: 0,
            qp_solves: 0,
            ki_history: Vec::new(),
            grid_points: 0,
            stopped: TuneStop::GivenGains,
        });
    }
    let plant = plant_for(drive, target)?;
    let margins = analyse(&plant, kp, ki, target.setpoint_weight);
    Ok(TunedGains {
        kp,
        ki,
        margins,
        current_kp: plant.current_kp,
        current_ki: plant.current_ki,
        iterations: 0,
        qp_solves: 0,
        ki_history: Vec::new(),
        grid_points: 0,
        stopped: TuneStop::GivenGains,
    })
}
