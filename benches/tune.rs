//! Bench: one speed-PI tune (CCP with clarabel, grid refinement, final
//! verification) of the rigid plant at M_s = 1.4, and the other cases the
//! external check runs; then the drive plant (the linearised drive's own
//! speed loop, sampled and continuous), which a sampled study trial tunes
//! on, beside them in the same run. Prints figures; asserts nothing.
//! Run: cargo bench --bench tune

use feedopt::drive::params::without_kept_curves;
use feedopt::drive::FeedDrive;
use feedopt::tuning::drive_loop::Reuse;
use feedopt::tuning::{tune, PlantModel, TuneTarget};
use std::time::Instant;

fn main() {
    drive_scan_both_ways();
    let drive = FeedDrive::paper();
    for plant in [PlantModel::Rigid, PlantModel::TwoMass, PlantModel::Drive] {
        for (ms, delay_us) in [(1.4, 0.0), (2.0, 0.0), (1.4, 250.0), (2.0, 250.0)] {
            let target = TuneTarget {
                ms,
                plant,
                delay_s: delay_us * 1e-6,
                ..TuneTarget::default()
            };
            let mut walls = Vec::new();
            let mut last = None;
            for _ in 0..21 {
                let t0 = Instant::now();
                // The drive plant at the paper's 50 mm/s, sampled (the
                // default point of `feedopt tune --plant drive`), each
                // tune made afresh (not found on the thread).
                let t = Reuse::without(|| without_kept_curves(|| tune(&drive, &target)))
                    .expect("tunable");
                walls.push(t0.elapsed().as_secs_f64() * 1e3);
                last = Some(t);
            }
            walls.sort_by(|a, b| a.total_cmp(b));
            let t = last.unwrap();
            println!(
                "tune {plant:?} M_s {ms} delay {delay_us} us: {:.2} ms (median of 21; goal <= 10 ms for rigid 1.4) {} points, kp {:.5e} ki {:.5e} M_s {:.5} PM {:.2} deg GM {} crossover {:.1} rad/s, {} iterations, {} QPs",
                walls[10],
                t.grid_points,
                t.kp,
                t.ki,
                t.margins.ms,
                t.margins.phase_margin_deg,
                t.margins.gain_margin_db.map_or("inf".into(), |g| format!("{g:.2} dB")),
                t.margins.crossover_rad_s,
                t.iterations,
                t.qp_solves
            );
            if plant == PlantModel::Drive {
                // The same tune found on the thread (its model and plant
                // still built: what a trial of another grade pays).
                tune(&drive, &target).expect("tunable");
                let mut found = Vec::new();
                for _ in 0..21 {
                    let t0 = Instant::now();
                    tune(&drive, &target).expect("tunable");
                    found.push(t0.elapsed().as_secs_f64() * 1e3);
                }
                found.sort_by(|a, b| a.total_cmp(b));
                println!("  the same tune found on the thread: {:.2} ms", found[10]);
            }
        }
    }
}

/// The drive plant's scan (its frequency points, refinement and current-loop
/// check), built with the structured solve and with the dense 17 x 17 LU it
/// replaced, in the same run, and the gains each tunes to.
fn drive_scan_both_ways() {
    use feedopt::drive::frf::OperatingPoint;
    use feedopt::drive::servo::Control;
    use feedopt::tuning::{tune_plant, DriveLoop};
    let model = FeedDrive::paper().model().expect("the paper drive builds");
    let op = OperatingPoint::at_feed(&model, 0.05, 313.6);
    let target = TuneTarget {
        ms: 1.4,
        plant: PlantModel::Drive,
        ..TuneTarget::default()
    };
    for (name, dense) in [("structured", false), ("dense LU", true)] {
        let mut walls = Vec::new();
        let mut plant = None;
        for _ in 0..21 {
            let t0 = Instant::now();
            let p = if dense {
                DriveLoop::new_dense_reference(&model, &op, Control::Sampled, 0.0)
            } else {
                DriveLoop::new(&model, &op, Control::Sampled, 0.0)
            }
            .expect("the paper drive's current loop is stable");
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            plant = Some(p);
        }
        walls.sort_by(|a, b| a.total_cmp(b));
        let t = tune_plant(&plant.unwrap(), &target).expect("tunable");
        println!(
            "drive plant's scan, sampled, solved {name}: {:.2} ms (median of 21); tuned kp {:.6e} ki {:.6e} M_s {:.6}",
            walls[10], t.kp, t.ki, t.margins.ms
        );
    }
}
