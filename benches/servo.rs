//! Bench: the cost of the sampled digital servo against the continuous
//! model, per 10 s paper-coupled run (dead time on) on one core, the two
//! alternated in one run so that the machine's drift falls on both; and
//! the position-loop motions. Prints figures.
//! Run: cargo bench --bench servo

use feedopt::budget::Budget;
use feedopt::drive::motion::{MotionKind, MotionSpec};
use feedopt::drive::servo::Control;
use feedopt::drive::{simulate_coupled, simulate_motion, CoupledScenario, FeedDrive};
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
    let time = |sc: &CoupledScenario| {
        let t0 = Instant::now();
        let run = simulate_coupled(&model, sc).expect("the paper drive is stable");
        (t0.elapsed().as_secs_f64() * 1e3, run.steps)
    };
    // Warm up both (page faults, caches).
    time(&continuous);
    time(&sampled);
    let (mut c, mut s) = (Vec::new(), Vec::new());
    let (mut c_steps, mut s_steps) = (0, 0);
    for _ in 0..15 {
        let (w, n) = time(&continuous);
        c.push(w);
        c_steps = n;
        let (w, n) = time(&sampled);
        s.push(w);
        s_steps = n;
    }
    let (cm, sm) = (median(c.clone()), median(s.clone()));
    let fastest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    println!("10 s paper-coupled run with dead time, one core, median of 15 (fastest):");
    println!(
        "  continuous (ETD2 at 100 us, {c_steps} steps):           {cm:.1} ms ({:.1})",
        fastest(&c)
    );
    println!(
        "  sampled (16/8/4 kHz, a step per current period, {s_steps} steps): {sm:.1} ms ({:.1})",
        fastest(&s)
    );
    println!(
        "  sampled / continuous: {:.2} (goal <= 1.5), {:.1} / {:.1} ns a step",
        sm / cm,
        sm * 1e6 / s_steps as f64,
        cm * 1e6 / c_steps as f64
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
