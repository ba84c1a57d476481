//! The coupled electromechanical feed drive: parameters ([`params`]), the
//! ODE in relative coordinates ([`model`]), the integrators ([`integrate`])
//! the scenarios with their recorded outputs ([`simulate`]) and their
//! scores over whole pinion revolutions with order analysis ([`score`]).

pub mod frf;
pub mod held;
pub mod integrate;
pub mod model;
pub mod motion;
pub mod motor_step;
pub mod params;
pub mod score;
pub mod servo;
pub mod simulate;

pub use motor_step::{
    simulate_motor_step, simulate_motor_step_with, MotorStepResult, MotorStepScenario,
};
pub use params::{DriveModel, FeedDrive, Mechanics};
pub use score::{
    characteristic, score_coupled, score_coupled_baseline, score_range, score_trial,
    te_window_stats, CoupledScores,
};
pub use simulate::{
    simulate_coupled, simulate_coupled_within, simulate_motion, without_wide_loops, CoupledRun,
    CoupledScenario, Method, MotionRun, PlantStep, Record, SimError, MOTOR_SPEED_MAX_RAD_S,
};
