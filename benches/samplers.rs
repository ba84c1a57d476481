//! Bench: the samplers on standard problems with known optima (Branin,
//! Hartmann-6, Gramacy's constrained problem, ZDT1 and ZDT2) and on
//! feedopt's own design problems (`api/examples/gear-pi-study.json`: helix,
//! face width and the speed PI under M_s <= 1.6; `te-cost-study.json`: TE
//! against cost). Every sampler runs in batches as a study does (the
//! default batch of 8, seeded per batch), 10 seeds, 160 trials; the
//! trials go to `target/samplers-feedopt.json`, which
//! `benches/samplers_merge.py` prints beside Optuna's (`bash
//! benches/samplers.sh` runs both). Also printed: the cost of one
//! suggestion with 10 000 finished trials, and the batch-size trade-off.
//!
//! Run: cargo bench --bench samplers   (TRIALS=, SEEDS=, SEED0=, PROBLEMS=a,b, SAMPLERS=a,b to narrow)

use feedopt::study::ask::{batch_len, batch_seed, sampler, Shape, Varying};
use feedopt::study::sampler::adaptive::{Observed, Sampler, Space};
use feedopt::study::sampler::gp::{self, Fantasy, Gp};
use feedopt::study::sampler::problems::Problem;
use feedopt::study::sampler::{latin_hypercube, Rng};
use feedopt::study::space::{Direction, SamplerKind, DEFAULT_BATCH};
use feedopt::study::{evaluate, Outcome, StudySpec};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::time::Instant;

#[derive(Clone)]
enum Target {
    Problem(Problem),
    Spec(&'static str, Box<StudySpec>),
}

impl Target {
    fn name(&self) -> &'static str {
        match self {
            Target::Problem(p) => p.name(),
            Target::Spec(n, _) => n,
        }
    }

    fn space(&self) -> Space {
        match self {
            Target::Problem(p) => p.space(),
            Target::Spec(_, s) => Varying::of(s).space,
        }
    }

    fn objectives(&self) -> usize {
        match self {
            Target::Problem(p) => p.objectives(),
            Target::Spec(_, s) => s.objectives.len(),
        }
    }

    /// Objectives in their own directions (as the merge script reads
    /// them) and the minimised observation the samplers see.
    fn evaluate(&self, x: &[f64]) -> (Value, Observed) {
        match self {
            Target::Problem(p) => {
                let o = p.evaluate(x);
                (json!({"values": o.values, "violation": o.violation}), o)
            }
            Target::Spec(_, spec) => {
                let v = Varying::of(spec);
                let params = v.params(x);
                match evaluate(spec, &params) {
                    Outcome::Complete { metrics, .. } => {
                        let raw: Option<Vec<f64>> = spec
                            .objectives
                            .iter()
                            .map(|o| metrics.get(&o.metric).copied())
                            .collect();
                        let o = v.observe(spec, &params, Some(&metrics));
                        (json!({"values": raw, "violation": o.violation}), o)
                    }
                    Outcome::Failed { .. } => {
                        let o = v.observe(spec, &params, None);
                        (json!({"values": null, "violation": 0.0}), o)
                    }
                }
            }
        }
    }

    fn directions(&self) -> Vec<&'static str> {
        match self {
            Target::Problem(p) => vec!["min"; p.objectives()],
            Target::Spec(_, s) => s
                .objectives
                .iter()
                .map(|o| match o.direction {
                    Direction::Min => "min",
                    Direction::Max => "max",
                })
                .collect(),
        }
    }
}

fn spec(file: &str) -> Box<StudySpec> {
    let path = format!("{}/api/examples/{file}", env!("CARGO_MANIFEST_DIR"));
    let s: StudySpec = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    s.validate().unwrap();
    Box::new(s)
}

/// Latin hypercube of n points in the space, for the `lhs` baseline.
fn lhs(space: &Space, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    latin_hypercube(n, space.dims.len(), rng)
        .iter()
        .map(|u| {
            space
                .dims
                .iter()
                .zip(u)
                .map(|(d, u)| d.from_unit(*u))
                .collect()
        })
        .collect()
}

/// One run: `trials` trials of `kind` in batches of `batch`, the first
/// batch sized as a study sizes it (`batch_len`: the start-up alone when
/// it is smaller); `kind` "auto-full" is `auto` with a whole first batch
/// (the rule before), for the trade-off table.
fn run(target: &Target, kind: &str, seed: u64, trials: usize, batch: usize) -> (Vec<Value>, f64) {
    let space = target.space();
    let mut history: Vec<Observed> = Vec::new();
    let mut out = Vec::new();
    let mut suggest_s = 0.0;
    let up_front = match kind {
        "random" => {
            let mut rng = Rng::new(seed);
            Some(
                (0..trials)
                    .map(|_| space.random(&mut rng))
                    .collect::<Vec<_>>(),
            )
        }
        "lhs" => Some(lhs(&space, trials, &mut Rng::new(seed))),
        _ => None,
    };
    let k = match kind {
        "tpe" => SamplerKind::Tpe,
        "nsga2" => SamplerKind::Nsga2,
        "cmaes" => SamplerKind::Cmaes,
        _ => SamplerKind::Auto,
    };
    let shape = Shape {
        objectives: target.objectives(),
        categorical: space.dims.iter().any(|d| d.is_categorical()),
        budget: trials,
        dims: space.dims.len(),
    };
    let s: Box<dyn Sampler + Send + Sync> = if kind == "gp-liar" {
        Box::new(Gp {
            startup: gp::startup_for(space.dims.len()),
            fantasy: Fantasy::Liar,
            ..Gp::default()
        })
    } else {
        sampler(k, shape, seed)
    };
    let startup = if kind == "auto-full" { 0 } else { s.startup() };
    let mut b = 0u64;
    while history.len() < trials {
        let n = batch_len(batch, startup, b).min(trials - history.len());
        let points = match &up_front {
            Some(all) => all[history.len()..history.len() + n].to_vec(),
            None => {
                let t = Instant::now();
                let mut rng = Rng::new(batch_seed(seed, b));
                let p = s.suggest(&space, &history, n, &mut rng);
                suggest_s += t.elapsed().as_secs_f64();
                p
            }
        };
        // A batch's trials run in parallel in a study; here one after the
        // other (seeds run in parallel instead).
        for x in points.iter().take(n) {
            let x = space.legal(x);
            let (raw, o) = target.evaluate(&x);
            out.push(raw);
            history.push(o);
        }
        b += 1;
    }
    (out, suggest_s)
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let trials = env_usize("TRIALS", 160);
    let seeds = env_usize("SEEDS", 10) as u64;
    // The first seed: the default runs seeds 0..SEEDS; SEED0=10 runs others
    // than those the defaults were chosen on (a held-out check).
    let seed0 = env_usize("SEED0", 0) as u64;
    let mut targets: Vec<Target> = Problem::ALL.iter().map(|p| Target::Problem(*p)).collect();
    targets.push(Target::Spec("gear-pi", spec("gear-pi-study.json")));
    targets.push(Target::Spec("te-cost", spec("te-cost-study.json")));
    if let Ok(only) = std::env::var("PROBLEMS") {
        let keep: Vec<&str> = only.split(',').collect();
        targets.retain(|t| keep.contains(&t.name()));
    }
    let mut samplers = vec!["random", "lhs", "tpe", "nsga2", "cmaes", "auto"];
    if let Ok(only) = std::env::var("SAMPLERS") {
        let keep: Vec<&str> = only.split(',').collect();
        samplers.retain(|s| keep.contains(s));
    }
    println!(
        "samplers: {trials} trials, {seeds} seeds, batches of {DEFAULT_BATCH}, on {} threads",
        rayon::current_num_threads()
    );

    // Suggestion cost with 10 000 finished trials (random history): per
    // suggested point, in a batch of 8.
    for (name, target) in [
        (
            "gear-pi (4-D, 1 objective)",
            Target::Spec("gear-pi", spec("gear-pi-study.json")),
        ),
        ("zdt1 (30-D, 2 objectives)", Target::Problem(Problem::Zdt1)),
    ] {
        let space = target.space();
        let mut rng = Rng::new(1);
        let history: Vec<Observed> = (0..10_000)
            .map(|_| {
                let x = space.random(&mut rng);
                let values: Vec<f64> = (0..target.objectives()).map(|_| rng.uniform()).collect();
                Observed {
                    x,
                    values: Some(values),
                    violation: if rng.uniform() < 0.2 {
                        rng.uniform()
                    } else {
                        0.0
                    },
                    margins: Vec::new(),
                }
            })
            .collect();
        // auto with this history runs TPE (the GP hands over at 256).
        for kind in ["tpe", "nsga2", "cmaes", "auto"] {
            if kind == "cmaes" && target.objectives() > 1 {
                continue;
            }
            let k = match kind {
                "tpe" => SamplerKind::Tpe,
                "nsga2" => SamplerKind::Nsga2,
                "cmaes" => SamplerKind::Cmaes,
                _ => SamplerKind::Auto,
            };
            let shape = Shape {
                objectives: target.objectives(),
                categorical: false,
                budget: 20_000,
                dims: space.dims.len(),
            };
            let s = sampler(k, shape, 1);
            let reps = 5;
            let t = Instant::now();
            for r in 0..reps {
                std::hint::black_box(s.suggest(&space, &history, 8, &mut Rng::new(r)));
            }
            let per_point_ms = t.elapsed().as_secs_f64() * 1e3 / (reps * 8) as f64;
            println!(
                "suggestion cost, {name}, {kind}: {per_point_ms:.3} ms per point with 10 000 trials of history (goal <= 1 ms)"
            );
        }
    }

    // The runs, seeds in parallel.
    let mut runs = Vec::new();
    let mut problems = serde_json::Map::new();
    for target in &targets {
        problems.insert(
            target.name().into(),
            json!({"directions": target.directions()}),
        );
        for &kind in &samplers {
            if kind == "cmaes" && target.objectives() > 1 {
                continue;
            }
            let t = Instant::now();
            let results: Vec<(u64, Vec<Value>, f64)> = (seed0..seed0 + seeds)
                .into_par_iter()
                .map(|seed| {
                    let (tr, s) = run(target, kind, seed, trials, DEFAULT_BATCH);
                    (seed, tr, s)
                })
                .collect();
            eprintln!(
                "{:<10} {:<7} {:.1} s",
                target.name(),
                kind,
                t.elapsed().as_secs_f64()
            );
            for (seed, tr, s) in results {
                runs.push(
                    json!({"problem": target.name(), "sampler": kind, "seed": seed,
                                 "suggest_s": s, "trials": tr}),
                );
            }
        }
    }

    // The batch trade-off: auto on Branin, Hartmann-6 and the gear + PI
    // problem, batch 1 to 16, and the GP's constant liar beside its
    // Kriging believer at 8 and 16.
    let trade_off = std::env::var("BATCHES").map_or(true, |v| v != "0");
    let mut trade_targets = vec![
        Target::Problem(Problem::Branin),
        Target::Problem(Problem::Hartmann6),
    ];
    if std::env::var("PROBLEMS").map_or(true, |p| p.contains("gear-pi")) {
        trade_targets.push(Target::Spec("gear-pi", spec("gear-pi-study.json")));
    }
    for target in trade_targets.iter().filter(|_| trade_off) {
        let settings = [
            (1usize, "auto"),
            (4, "auto"),
            (8, "auto"),
            (16, "auto"),
            (8, "auto-full"),
            (8, "gp-liar"),
            (16, "gp-liar"),
        ];
        for (batch, kind) in settings {
            let t = Instant::now();
            let results: Vec<Vec<Value>> = (0..seeds)
                .into_par_iter()
                .map(|seed| run(target, kind, seed, trials, batch).0)
                .collect();
            eprintln!(
                "{:<10} {kind}-b{batch} {:.1} s",
                target.name(),
                t.elapsed().as_secs_f64()
            );
            for (seed, tr) in results.into_iter().enumerate() {
                runs.push(json!({"problem": format!("{}-batch", target.name()), "sampler": format!("{kind}-b{batch}"),
                                 "seed": seed, "trials": tr}));
            }
        }
        problems.insert(
            format!("{}-batch", target.name()),
            json!({"directions": ["min"]}),
        );
    }
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/samplers-feedopt.json");
    std::fs::write(
        &out,
        serde_json::to_string(&json!({"tool": "feedopt", "problems": problems, "runs": runs}))
            .unwrap(),
    )
    .unwrap();
    println!("trials written to target/samplers-feedopt.json; the table: python3 benches/samplers_merge.py target/samplers-feedopt.json [target/samplers-optuna.json]");
}
