//! Bench: the cost of the sampled digital servo against the continuous
//! model, per 10 s paper-coupled run (dead time on) on one core, with the
//! sampled plant stepped both ways (the forcing form, the default, and the
//! dense form before it), the three alternated in one run so that the
//! machine's drift falls on all; and the position-loop motions. Prints
//! figures.
//! Run: cargo bench --bench servo

use feedopt::budget::Budget;
use feedopt::drive::motion::{MotionKind, MotionSpec};
use feedopt::drive::servo::Control;
use feedopt::drive::{
    score_coupled, simulate_coupled, simulate_motion, CoupledScenario, FeedDrive, PlantStep,
};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let model = FeedDrive::paper().model().unwrap();
    let mut continuous = CoupledScenario::paper();
    continuous.dead_time_v = Some(6.2);
    let sampled = CoupledScenario {
        control: Control::Sampled,
        ..continuous.clone()
    };
    let dense = CoupledScenario {
        plant_step: PlantStep::Dense,
        ..sampled.clone()
    };
    let time = |sc: &CoupledScenario| {
        let t0 = Instant::now();
        let run = simulate_coupled(&model, sc).expect("the paper drive is stable");
        (t0.elapsed().as_secs_f64() * 1e3, run)
    };
    let runs = [&continuous, &dense, &sampled];
    // Warm up each (page faults, caches).
    for sc in runs {
        time(sc);
    }
    let mut walls = [Vec::new(), Vec::new(), Vec::new()];
    let mut steps = [0; 3];
    let mut te_rms = [0.0; 3];
    for _ in 0..15 {
        for (k, sc) in runs.iter().enumerate() {
            let (w, run) = time(sc);
            walls[k].push(w);
            steps[k] = run.steps;
            te_rms[k] = score_coupled(&model, sc, &run).te_rms_um;
        }
    }
    let fastest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let m: Vec<f64> = walls.iter().map(|v| median(v.clone())).collect();
    println!(
        "10 s paper-coupled run with dead time, one core, median of 15 (fastest), alternated:"
    );
    println!(
        "  continuous (ETD2 at 100 us, {} steps):             {:.1} ms ({:.1}), TE RMS {:.6} um",
        steps[0],
        m[0],
        fastest(&walls[0]),
        te_rms[0]
    );
    for (k, name) in [(1, "dense  "), (2, "forcing")] {
        println!(
            "  sampled, {name} plant step (16/8/4 kHz, {} steps): {:.1} ms ({:.1}), {:.1} ns a step, TE RMS {:.6} um",
            steps[k],
            m[k],
            fastest(&walls[k]),
            m[k] * 1e6 / steps[k] as f64,
            te_rms[k]
        );
    }
    println!(
        "  forcing / dense: {:.2} (median), {:.2} (fastest); sampled (forcing) / continuous: {:.2} (goal <= 1.5)",
        m[2] / m[1],
        fastest(&walls[2]) / fastest(&walls[1]),
        m[2] / m[0]
    );
    for kind in [MotionKind::Move, MotionKind::Reversal, MotionKind::Sine] {
        let spec = MotionSpec::of(kind);
        let base = CoupledScenario {
            control: Control::Sampled,
            ..CoupledScenario::paper()
        };
        let mut walls = Vec::new();
        let mut simulated = 0.0;
        for _ in 0..7 {
            let t0 = Instant::now();
            let run = simulate_motion(&model, &spec, &base, &Budget::unlimited()).unwrap();
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            simulated = run.scenario.duration_s;
        }
        println!(
            "  {} ({simulated:.2} s simulated, sampled): {:.1} ms",
            kind.as_str(),
            median(walls)
        );
    }
}
