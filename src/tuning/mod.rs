//! Tuning of the servo loops (MODEL.md section 10): the speed-loop plant's
//! frequency response ([`response`]), the margins of a speed PI on it
//! ([`margins`]) and the M_s-constrained maximisation of the speed PI's
//! integral gain by a sequence of QPs ([`pi`]). The
//! current PIs are set by pole-zero cancellation
//! ([`crate::motor::control::current_pi_by_cancellation`]).

pub mod drive_loop;
pub mod entry;
pub mod margins;
pub mod pi;
pub mod position;
pub mod response;

pub use drive_loop::{analyse_on_drive, tune_drive_within, DriveLoop};
pub use entry::{analyse_gains, tune, tune_within};
pub use margins::{analyse, analyse_loop, Margins, SpeedLoop};
pub use pi::{tune_plant, TuneError, TuneStop, TuneTarget, TunedGains};

/// The ranges of the tuner's inputs (see [`crate::range`]). Gains are the
/// speed PI's (A per rad/s, A per rad) and the current PIs' (V/A, V/(A s)).
pub mod limits {
    use crate::range::Range;

    /// Maximum sensitivity: above 1 (1 allows no feedback); 2 is already
    /// aggressive, 10 is no robustness at all.
    pub const MS: Range = Range::above(1.0, 10.0, "");
    /// Loop delay (sampling and computation). 0 means none; a delay under
    /// [`DELAY_MIN_NONZERO_US`] is below anything a drive has and only
    /// makes the Pade approximant stiff.
    pub const DELAY_US: Range = Range::closed(0.0, 100_000.0, "us");
    pub const DELAY_MIN_NONZERO_US: f64 = 1.0;
    pub const SETPOINT_WEIGHT: Range = Range::closed(0.0, 1.0, "");
    pub const CURRENT_BANDWIDTH_RAD_S: Range = Range::closed(10.0, 1e6, "rad/s");
    pub const SPEED_KP: Range = Range::closed(0.0, 1e3, "A/(rad/s)");
    pub const SPEED_KI: Range = Range::closed(0.0, 1e6, "A/rad");
    pub const CURRENT_KP: Range = Range::closed(0.0, 1e5, "V/A");
    pub const CURRENT_KI: Range = Range::closed(0.0, 1e8, "V/(A s)");
}
pub use response::{PlantModel, SpeedPlant};
