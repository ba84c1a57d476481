//! Bench: the 10 s paper-coupled run (dead time on) on one core, time per
//! simulated second, a 16-feed sweep on all cores, and the accuracy kept
//! against a 1 us RK4 reference of the same model, and the cost against
//! simulated time from 1.5 to 100 s, and the time loop compiled for AVX2
//! against the x86-64 baseline. Prints figures.
//! Run: cargo bench --bench simulate

use feedopt::analysis::Peak;
use feedopt::drive::{
    score_coupled, simulate_coupled, without_wide_loops, CoupledScenario, CoupledScores,
    DriveModel, FeedDrive, Method,
};
use rayon::prelude::*;
use std::time::Instant;

fn run(model: &DriveModel, sc: &CoupledScenario) -> (f64, CoupledScores) {
    let t0 = Instant::now();
    let r = simulate_coupled(model, sc).expect("the paper drive is stable");
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    (wall, score_coupled(model, sc, &r))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn line(peaks: &[Peak], hz: f64) -> Option<f64> {
    peaks
        .iter()
        .find(|p| (p.hz - hz).abs() < 0.2)
        .map(|p| p.amplitude)
}

fn main() {
    let model = FeedDrive::paper().model().unwrap();
    let mut base = CoupledScenario::paper();
    base.dead_time_v = Some(6.2);

    let mut reference_sc = base.clone();
    reference_sc.method = Method::Rk4 { step_s: 1e-6 };
    let (ref_wall, reference) = run(&model, &reference_sc);
    println!("reference: RK4 at 1 us, 10 s with dead time: {ref_wall:.0} ms");

    for (name, step_us) in [
        ("ETD2", 100.0),
        ("ETD2", 200.0),
        ("ETD-AB2", 100.0),
        ("ETD-AB2", 50.0),
    ] {
        let mut sc = base.clone();
        let step_s = step_us * 1e-6;
        sc.method = if name == "ETD2" {
            Method::Etd2 { step_s }
        } else {
            Method::EtdAb2 { step_s }
        };
        let walls: Vec<f64> = (0..7).map(|_| run(&model, &sc).0).collect();
        let (_, s) = run(&model, &sc);
        let wall = median(walls);
        println!(
            "simulate paper-coupled 10 s, dead time on, {name} {step_us} us, one core: {wall:.1} ms (median of 7), {:.2} ms per simulated second; goal <= 10 ms, limit 100 ms",
            wall / 10.0
        );
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs() * 100.0;
        println!(
            "  accuracy vs RK4 1 us: TE RMS {:+.4} % ({:.5} vs {:.5} um)",
            rel(s.te_rms_um, reference.te_rms_um),
            s.te_rms_um,
            reference.te_rms_um
        );
        for (name, hz) in [
            ("shaft", s.characteristic.f_shaft_hz),
            ("mesh", s.characteristic.f_mesh_hz),
        ] {
            if let (Some(a), Some(b)) = (line(&s.te_peaks, hz), line(&reference.te_peaks, hz)) {
                println!(
                    "  TE {name} line {hz:.3} Hz: {a:.5} vs {b:.5} um ({:.4} %)",
                    rel(a, b)
                );
            }
        }
        let top = reference.accel_peaks[0].amplitude;
        let mut worst: (f64, f64) = (0.0, 0.0);
        for p in reference
            .accel_peaks
            .iter()
            .filter(|p| p.hz < 1000.0 && p.amplitude > 0.05 * top)
        {
            if let Some(a) = line(&s.accel_peaks, p.hz) {
                let e = rel(a, p.amplitude);
                if e > worst.1 {
                    worst = (p.hz, e);
                }
            }
        }
        let f6 = s.characteristic.f_motor_hz;
        if let (Some(a), Some(b)) = (line(&s.accel_peaks, f6), line(&reference.accel_peaks, f6)) {
            println!(
                "  accel 6 f_e line {f6:.2} Hz: {a:.6} vs {b:.6} m/s^2 ({:.3} %)",
                rel(a, b)
            );
        }
        println!(
            "  accel lines below 1 kHz (over 5 % of the largest): worst {:.3} % at {:.1} Hz",
            worst.1, worst.0
        );
    }

    // The time loop compiled for AVX2 (where the processor has it, the
    // default) against the x86-64 baseline, runs alternated so that the
    // machine's drift falls on both (the same numbers to the bit:
    // tests/simulate.rs checks it).
    let mut sc = base.clone();
    sc.method = Method::Etd2 { step_s: 100e-6 };
    let (mut wide, mut narrow) = (Vec::new(), Vec::new());
    for _ in 0..9 {
        wide.push(run(&model, &sc).0);
        narrow.push(without_wide_loops(|| run(&model, &sc).0));
    }
    println!(
        "ETD2 100 us, the time loop compiled for AVX2: {:.1} ms (median of 9), at the x86-64 baseline: {:.1} ms",
        median(wide),
        median(narrow)
    );

    // Scale: the cost of a run against simulated time, 1 to 100 s (the
    // fastest of 3 each, so that the machine's drift does not bend the
    // line), simulation and scoring apart. Linear means a constant cost per
    // simulated second.
    println!("scale with simulated time (ETD2 100 us, dead time on, one core, fastest of 3):");
    for duration_s in [1.5, 3.0, 10.0, 30.0, 100.0] {
        let mut sc = base.clone();
        sc.duration_s = duration_s;
        sc.window_start_s = 1.0;
        let (mut sim_ms, mut score_ms) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..3 {
            let t0 = Instant::now();
            let r = simulate_coupled(&model, &sc).expect("the paper drive is stable");
            let t1 = Instant::now();
            std::hint::black_box(score_coupled(&model, &sc, &r));
            sim_ms = sim_ms.min((t1 - t0).as_secs_f64() * 1e3);
            score_ms = score_ms.min(t1.elapsed().as_secs_f64() * 1e3);
        }
        println!(
            "  {duration_s:>5} s: simulate {sim_ms:8.1} ms ({:.2} ms per simulated second), \
             score {score_ms:7.1} ms ({:.2} ms per second of window)",
            sim_ms / duration_s,
            score_ms / (duration_s - sc.window_start_s)
        );
    }

    let drive = FeedDrive::paper();
    let feeds: Vec<f64> = (0..16).map(|k| 10.0 + 5.0 * k as f64).collect();
    let t0 = Instant::now();
    let results: Vec<(f64, f64)> = feeds
        .par_iter()
        .map(|&feed| {
            let mut sc = base.clone();
            sc.motor_speed_rad_s = drive.motor_rad_s(feed * 1e-3);
            (feed, run(&model, &sc).1.te_rms_um)
        })
        .collect();
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    println!(
        "16-feed sweep ({}..{} mm/s, 10 s each, dead time on) on {} threads: {wall:.0} ms, {:.1} ms per run",
        feeds[0],
        feeds[15],
        rayon::current_num_threads(),
        wall / 16.0
    );
    let list: Vec<String> = results
        .iter()
        .map(|(f, r)| format!("{f:.0}:{r:.2}"))
        .collect();
    println!("  TE RMS um by feed mm/s: {}", list.join(" "));
}
