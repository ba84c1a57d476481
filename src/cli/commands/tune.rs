//! `feedopt tune`: the speed PI for a sensitivity bound, or the margins of
//! given gains. The flags form a [`TuneSpec`], converted to the tuner's
//! target as every other edge converts it.

use crate::cli::args::TuneArgs;
use crate::cli::{load, render, show, CliError};
use feedopt::drive::FeedDrive;
use feedopt::gear::Preset;
use feedopt::report::tune::tune_report;
use feedopt::study::TuneSpec;
use feedopt::tuning::{analyse_gains, tune};

pub fn run(args: &TuneArgs) -> Result<(), CliError> {
    let named = load::design_from(Some(Preset::Paper), args.design.as_deref())?;
    let spec = TuneSpec {
        ms: args.ms,
        delay_us: args.delay_us,
        plant: args.plant,
        setpoint_weight: args.setpoint_weight,
        current_bandwidth_rad_s: args.current_bandwidth_rad_s,
        position_ms: None,
    };
    let target = spec
        .target()
        .map_err(|e| CliError::Usage(format!("--{}: {}", e.field.replace('_', "-"), e.detail)))?;
    let started = std::time::Instant::now();
    let drive = FeedDrive::with_gear(named.design.clone());
    let tuned = match (args.kp, args.ki) {
        (Some(kp), Some(ki)) => analyse_gains(&drive, &target, kp, ki),
        _ => tune(&drive, &target),
    }?;
    let report = tune_report(
        &named.source,
        &target,
        &tuned,
        started.elapsed().as_secs_f64() * 1e3,
    );
    show(args.json, &report, || render::tune(&report));
    Ok(())
}
