//! The speed PI tuned on the drive itself (plant `drive`: the linearised
//! drive's own speed loop, its drive-train mode and, sampled, its loops'
//! delays, holds and filter), checked against what does not depend on the
//! tuner: |S| on an independent grid ten times denser, a brute-force
//! search, and the nonlinear sampled simulation, which must run where the
//! tuner's Nyquist test says stable and diverge where it says unstable.

use feedopt::budget::Budget;
use feedopt::drive::frf::{OperatingPoint, SpeedLoopPlant};
use feedopt::drive::servo::Control;
use feedopt::drive::{simulate_coupled, CoupledScenario, DriveModel, FeedDrive};
use feedopt::tuning::{tune, tune_drive_within, DriveLoop, PlantModel, SpeedLoop, TuneTarget};
use nalgebra::Complex;

fn paper() -> (DriveModel, OperatingPoint) {
    let model = FeedDrive::paper().model().unwrap();
    let op = OperatingPoint::at_feed(&model, 0.05, 313.6);
    (model, op)
}

fn target(ms: f64) -> TuneTarget {
    TuneTarget {
        ms,
        plant: PlantModel::Drive,
        ..TuneTarget::default()
    }
}

/// |S| from 0.1 rad/s to the speed loop's Nyquist frequency, 2400 points
/// a decade (ten times the tuner's scan, none of its points), straight
/// from the linearised drive: (|S|, rad/s) at every point.
fn dense_s(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    kp: f64,
    ki: f64,
) -> Vec<(f64, f64)> {
    let plant = SpeedLoopPlant::new(model, op, control);
    let (lo, hi) = (0.1f64, plant.nyquist_rad_s());
    let n = ((hi / lo).log10() * 2400.0) as usize;
    (0..n)
        .map(|k| {
            let w = lo * (hi / lo).powf((k as f64 + 0.5) / n as f64);
            let integral = plant.integral(w).unwrap_or(Complex::new(0.0, -1.0 / w));
            let l = plant.unit_loop(w) * (Complex::new(kp, 0.0) + integral * ki);
            (1.0 / (l + 1.0).norm(), w)
        })
        .collect()
}

/// The largest |S| of `s` between two frequencies, Hz: (|S|, Hz).
fn peak_between(s: &[(f64, f64)], from_hz: f64, to_hz: f64) -> (f64, f64) {
    let tau = std::f64::consts::TAU;
    s.iter()
        .filter(|(_, w)| (from_hz * tau..to_hz * tau).contains(w))
        .fold(
            (0.0, 0.0),
            |a, &(v, w)| if v > a.0 { (v, w / tau) } else { a },
        )
}

/// The bound holds on the dense grid and is active. On the sampled drive
/// at M_s 1.4 it binds twice: at the rigid-body crossover (6.5 Hz) and on
/// the drive-train mode (near 540 Hz), which the rigid plant does not
/// have and which caps k_p.
#[test]
fn tuned_on_the_drive_meets_ms_on_a_ten_times_denser_grid() {
    let (model, op) = paper();
    for control in [Control::Sampled, Control::Continuous] {
        for ms in [1.4, 2.0] {
            let t =
                tune_drive_within(&model, &op, control, &target(ms), &Budget::unlimited()).unwrap();
            let s = dense_s(&model, &op, control, t.kp, t.ki);
            let (dense, at_hz) = peak_between(&s, 0.0, 1e6);
            let (mode, mode_hz) = peak_between(&s, 400.0, 800.0);
            eprintln!(
                "{control:?} M_s {ms}: kp {:.4e} ki {:.4e}, dense M_s {dense:.5} at {at_hz:.1} Hz, {mode:.5} at {mode_hz:.1} Hz on the mode, crossover {:.2} Hz, PM {:.1} deg, {} points, {:?}",
                t.kp,
                t.ki,
                t.margins.crossover_rad_s / std::f64::consts::TAU,
                t.margins.phase_margin_deg,
                t.grid_points,
                t.stopped
            );
            assert!(t.margins.stable);
            assert!(dense <= ms * (1.0 + 2e-3), "{dense}");
            assert!(
                dense >= ms * (1.0 - 1e-2),
                "the bound should be active: {dense}"
            );
            if control == Control::Sampled && ms == 1.4 {
                assert!(at_hz < 20.0, "{at_hz}");
                assert!(
                    mode >= ms * (1.0 - 1e-2),
                    "the mode's peak {mode} at {mode_hz} Hz"
                );
            }
        }
    }
}

/// Brute force on the tuner's own scan: for each k_p of a fine scan, the
/// largest k_i whose |S| stays within the bound with the loop stable; the
/// best agrees with the convex-concave procedure within 1 %.
#[test]
fn brute_force_agrees_on_ki_on_the_sampled_drive() {
    let (model, op) = paper();
    let ms = 1.4;
    let t = tune_drive_within(
        &model,
        &op,
        Control::Sampled,
        &target(ms),
        &Budget::unlimited(),
    )
    .unwrap();
    let plant = DriveLoop::new(&model, &op, Control::Sampled, 0.0).unwrap();
    let scan = plant.scan();
    let feasible = |kp: f64, ki: f64| {
        scan.iter().all(|p| {
            let l = p.loop_gain(kp, ki);
            1.0 / (l + 1.0).norm() <= ms
        }) && plant.stable(kp, ki)
    };
    let mut best: (f64, f64) = (0.0, 0.0);
    for k in 1..=200 {
        let kp = t.kp * 2.0 * k as f64 / 200.0;
        if !feasible(kp, 1e-9) {
            continue;
        }
        let (mut a, mut b) = (0.0, t.ki * 3.0);
        for _ in 0..50 {
            let m = 0.5 * (a + b);
            if feasible(kp, m) {
                a = m
            } else {
                b = m
            }
        }
        if a > best.1 {
            best = (kp, a);
        }
    }
    eprintln!(
        "brute force kp {:.4e} ki {:.4e}; CCP kp {:.4e} ki {:.4e}",
        best.0, best.1, t.kp, t.ki
    );
    assert!((best.1 - t.ki).abs() < 0.01 * t.ki, "{best:?} vs {}", t.ki);
}

/// A 2 s run (1 s start-up, 1 s window) of the sampled nonlinear model with the given speed
/// gains: Ok(the motor speed's last 0.2 s span, r/min) or the divergence.
fn run_sampled(kp: f64, ki: f64) -> Result<f64, String> {
    let mut drive = FeedDrive::paper();
    drive.gains.speed_kp = kp;
    drive.gains.speed_ki = ki;
    let mut scenario = CoupledScenario::paper();
    scenario.duration_s = 2.0;
    scenario.control = Control::Sampled;
    let run = simulate_coupled(&drive.model().unwrap(), &scenario).map_err(|e| e.to_string())?;
    let rpm = &run.record.motor_speed_rpm;
    let tail = &rpm[rpm.len() * 4 / 5..];
    let (lo, hi) = tail
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    Ok(hi - lo)
}

/// The tuner's Nyquist test against the nonlinear sampled simulation: at
/// the paper's k_i, the k_p where the drive's loop turns unstable (found
/// by bisection on the test, in the drive-train mode) divides runs that
/// settle from runs that diverge. The gains tuned on the rigid plant with
/// the sampled loops' lumped delay lie beyond it and diverge; those tuned
/// on the drive run.
#[test]
fn the_nyquist_verdict_is_the_sampled_simulations() {
    let (model, op) = paper();
    let plant = DriveLoop::new(&model, &op, Control::Sampled, 0.0).unwrap();
    let ki = 1.3;
    let (mut a, mut b) = (0.013, 2.0);
    assert!(plant.stable(a, ki) && !plant.stable(b, ki));
    for _ in 0..40 {
        let m = (a * b).sqrt();
        if plant.stable(m, ki) {
            a = m
        } else {
            b = m
        }
    }
    let critical = a;
    let below = run_sampled(0.7 * critical, ki);
    let above = run_sampled(1.4 * critical, ki);
    eprintln!("critical kp {critical:.4e} at ki {ki}: 0.7x {below:?}, 1.4x {above:?}");
    assert!(matches!(below, Ok(span) if span < 50.0), "{below:?}");
    assert!(
        matches!(&above, Err(e) if e.contains("diverged")),
        "{above:?}"
    );

    let delay = FeedDrive::paper().servo.speed_loop_delay_s();
    let rigid = tune(
        &FeedDrive::paper(),
        &TuneTarget {
            ms: 1.4,
            delay_s: delay,
            ..TuneTarget::default()
        },
    )
    .unwrap();
    assert!(!plant.stable(rigid.kp, rigid.ki));
    let diverged = run_sampled(rigid.kp, rigid.ki);
    assert!(
        matches!(&diverged, Err(e) if e.contains("diverged")),
        "{diverged:?}"
    );
    let ours = tune_drive_within(
        &model,
        &op,
        Control::Sampled,
        &target(1.4),
        &Budget::unlimited(),
    )
    .unwrap();
    let settled = run_sampled(ours.kp, ours.ki);
    eprintln!(
        "rigid-tuned kp {:.4e} ki {:.4e}: {diverged:?}; drive-tuned kp {:.4e} ki {:.4e}: {settled:?}",
        rigid.kp, rigid.ki, ours.kp, ours.ki
    );
    assert!(matches!(settled, Ok(span) if span < 50.0), "{settled:?}");
}
