//! Bench: where one trial's time goes. The 10 s paper-coupled scenario
//! with the speed PI tuned for M_s 1.4 (250 us loop delay), scored and its
//! artifacts built, one core: the median wall time of every phase of
//! `study::evaluate_profiled` over 15 trials of a helix x grade space,
//! then the serialisation of what a trial stores and the database write
//! of a 32-trial study on one thread (per trial). Prints figures; asserts
//! nothing. Run: cargo bench --bench trial

use feedopt::budget::Budget;
use feedopt::drive::params::without_kept_curves;
use feedopt::drive::score::same_fit;
use feedopt::drive::{
    score_coupled, score_coupled_baseline, simulate_coupled, without_wide_loops, CoupledScenario,
    FeedDrive,
};
use feedopt::store::Store;
use feedopt::study::run::Phases;
use feedopt::study::{evaluate_profiled, sample, Outcome, Params, StudySpec};
use feedopt::tuning::drive_loop::Reuse;
use feedopt::worker::runner;
use std::time::Instant;

/// The profile's study as it was measured since issue 3: the continuous
/// model, tuned on the rigid plant with 250 us of lumped delay.
const SPEC: &str = r#"{"name":"trial profile","scenario":{"duration_s":10,"control":"continuous"},
    "gear":{"helix_deg":{"range":[12,28]},"grade":{"range":[4,9],"int":true}},
    "controller":{"tune":{"ms":1.4,"delay_us":250,"plant":"rigid"}},
    "objectives":[{"metric":"te_rms_um","direction":"min"}],
    "sampler":{"kind":"lhs","trials":15,"seed":5}}"#;

/// The same study with today's defaults: sampled control, tuned on the
/// sampled drive's own speed loop.
const SAMPLED_SPEC: &str = r#"{"name":"trial profile, sampled","scenario":{"duration_s":10},
    "gear":{"helix_deg":{"range":[12,28]},"grade":{"range":[4,9],"int":true}},
    "controller":{"tune":{"ms":1.4}},
    "objectives":[{"metric":"te_rms_um","direction":"min"}],
    "sampler":{"kind":"lhs","trials":15,"seed":5}}"#;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The sampled study with the plant stepped as before the forcing form.
const SAMPLED_DENSE_SPEC: &str = r#"{"name":"trial profile, sampled, dense plant step","scenario":{"duration_s":10,"plant_step":"dense"},
    "gear":{"helix_deg":{"range":[12,28]},"grade":{"range":[4,9],"int":true}},
    "controller":{"tune":{"ms":1.4}},
    "objectives":[{"metric":"te_rms_um","direction":"min"}],
    "sampler":{"kind":"lhs","trials":15,"seed":5}}"#;

/// A grid over three helix angles and the six grades (the grade study of
/// api/examples, 10 s): a tune made for one grade serves the other five.
const GRID_SPEC: &str = r#"{"name":"trial profile, helix x grade grid","scenario":{"duration_s":10},
    "gear":{"helix_deg":{"choices":[15,19.5283,25]},"grade":{"range":[4,9],"int":true}},
    "controller":{"tune":{"ms":1.4}},
    "objectives":[{"metric":"te_rms_um","direction":"min"}],
    "sampler":{"kind":"grid","trials":18,"seed":1}}"#;

fn main() {
    profile(&[(
        "one trial, paper-coupled 10 s, continuous, tuned on the rigid plant (M_s 1.4, 250 us)",
        SPEC,
        Tunes::Reused,
    )]);
    // The two plant steps trial by trial, so that the machine's drift
    // falls on both.
    profile(&[
        (
            "one trial, paper-coupled 10 s, sampled, tuned on the sampled drive (M_s 1.4)",
            SAMPLED_SPEC,
            Tunes::Reused,
        ),
        (
            "the same, the plant stepped dense (before the forcing form)",
            SAMPLED_DENSE_SPEC,
            // Its tune is the forcing trial's: made afresh, so that the
            // two trials' totals compare.
            Tunes::Fresh,
        ),
    ]);
    // A tune found on the thread against every tune made afresh, trial by
    // trial (means: a study pays for every trial).
    profile(&[
        (
            "one trial of a helix x grade grid (3 x 6), sampled, tunes and curves reused",
            GRID_SPEC,
            Tunes::Reused,
        ),
        (
            "the same grid, every tune and stiffness curve made afresh (the curve twice a trial)",
            GRID_SPEC,
            Tunes::Fresh,
        ),
        (
            "the same grid, tunes reused, the time loop at the x86-64 baseline (no AVX2)",
            GRID_SPEC,
            Tunes::ReusedNarrow,
        ),
    ]);
    the_rest();
}

/// Whether a trial may take a tune (and a stiffness curve) this thread
/// already made for the same plant (gear), the default, or makes each
/// afresh.
#[derive(Clone, Copy, PartialEq)]
enum Tunes {
    Reused,
    Fresh,
    /// Reused, with the time loop compiled for the x86-64 baseline only
    /// (`without_wide_loops`): the AVX2 build's baseline.
    ReusedNarrow,
}

/// Evaluate one trial with its tunes as asked.
fn evaluate_with(tunes: Tunes, spec: &StudySpec, p: &Params) -> (Outcome, Phases) {
    match tunes {
        Tunes::Reused => evaluate_profiled(spec, p, &Budget::unlimited()),
        Tunes::Fresh => Reuse::without(|| {
            without_kept_curves(|| evaluate_profiled(spec, p, &Budget::unlimited()))
        }),
        Tunes::ReusedNarrow => {
            without_wide_loops(|| evaluate_profiled(spec, p, &Budget::unlimited()))
        }
    }
}

/// The phases of each study's trials, medians and means, the studies'
/// trials taken in turn.
fn profile(studies: &[(&str, &str, Tunes)]) {
    struct Laps {
        names: Vec<&'static str>,
        laps: Vec<Vec<f64>>,
        walls: Vec<f64>,
        encode_ms: Vec<f64>,
        stored_bytes: Vec<f64>,
    }
    let specs: Vec<StudySpec> = studies
        .iter()
        .map(|(_, json, _)| serde_json::from_str(json).expect("the bench's spec parses"))
        .collect();
    let trials: Vec<_> = specs.iter().map(sample).collect();
    // One trial each to warm the caches and the allocator, not counted
    // (its tune not kept for the trials counted).
    for (spec, t) in specs.iter().zip(&trials) {
        evaluate_with(Tunes::Fresh, spec, &t[0]);
    }
    let (found_before, made_before) = Reuse::counts();
    let mut all: Vec<Laps> = specs
        .iter()
        .map(|_| Laps {
            names: Vec::new(),
            laps: Vec::new(),
            walls: Vec::new(),
            encode_ms: Vec::new(),
            stored_bytes: Vec::new(),
        })
        .collect();
    for k in 0..trials[0].len() {
        for (((spec, t), laps), (_, _, tunes)) in
            specs.iter().zip(&trials).zip(&mut all).zip(studies)
        {
            let (outcome, phases) = evaluate_with(*tunes, spec, &t[k]);
            let Outcome::Complete {
                metrics,
                artifacts,
                wall_ms,
            } = outcome
            else {
                panic!("the bench's trials complete: {outcome:?}");
            };
            for (j, (name, ms)) in phases.0.iter().enumerate() {
                if laps.names.len() <= j {
                    laps.names.push(name);
                    laps.laps.push(Vec::new());
                }
                laps.laps[j].push(*ms);
            }
            laps.walls.push(wall_ms);
            let t = Instant::now();
            let m = serde_json::to_string(&metrics).expect("metrics serialise");
            let a = serde_json::to_string(&artifacts).expect("artifacts serialise");
            laps.encode_ms.push(t.elapsed().as_secs_f64() * 1e3);
            laps.stored_bytes.push((m.len() + a.len()) as f64);
        }
    }
    let (found, made) = Reuse::counts();
    for ((label, _, _), laps) in studies.iter().zip(all) {
        let n = laps.walls.len();
        let wall_mean = mean(&laps.walls);
        let wall = median(laps.walls);
        println!(
            "{label}, one core: {wall:.2} ms (median of {n}; mean {wall_mean:.2}; goal <= 10 ms)"
        );
        for (name, v) in laps.names.iter().zip(laps.laps) {
            let m = mean(&v);
            let ms = median(v);
            println!(
                "  {name:<50} {ms:>7.3} ms  {:>5.1} %   mean {m:>7.3} ms",
                ms / wall * 100.0
            );
        }
        println!(
            "  {:<50} {:>7.3} ms  ({:.0} bytes of metrics and artifacts JSON)",
            "serialisation (metrics, artifacts)",
            median(laps.encode_ms),
            median(laps.stored_bytes)
        );
    }
    println!(
        "  tunes on the drive over the trials counted: {} found on the thread, {} made",
        found - found_before,
        made - made_before
    );
}

/// The scores beside their first version, and the store's write.
fn the_rest() {
    let spec: StudySpec = serde_json::from_str(SPEC).expect("the bench's spec parses");

    // The scores beside their first version, interleaved so that the
    // machine's drift falls on both alike (the fastest of each, and the
    // median), on the paper run.
    let model = FeedDrive::paper().model().expect("the paper drive builds");
    let scenario = CoupledScenario::paper();
    let run = simulate_coupled(&model, &scenario).expect("the paper run is stable");
    let (mut now, mut before) = (Vec::new(), Vec::new());
    let mut same = true;
    for _ in 0..11 {
        let t = Instant::now();
        let a = score_coupled_baseline(&model, &scenario, &run);
        before.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let b = score_coupled(&model, &scenario, &run);
        now.push(t.elapsed().as_secs_f64() * 1e3);
        same &= same_fit(&a, &b);
    }
    let fastest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "scores of the paper run: {:.2} ms (fastest {:.2}), first version {:.2} ms (fastest \
         {:.2}); the same statistics and orders: {same}",
        median(now.clone()),
        fastest(&now),
        median(before.clone()),
        fastest(&before)
    );

    // The database: a 32-trial study of the same space on one thread.
    let dir = std::env::temp_dir().join(format!("feedopt-bench-trial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let url = format!("sqlite://{}", dir.join("bench.db").display());
    let mut spec = spec;
    spec.sampler.trials = 32;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("a runtime");
    let summary = rt.block_on(async {
        let store = Store::open(&url).await.expect("the bench's database opens");
        let id = store
            .create_study(&spec, &sample(&spec))
            .await
            .expect("the study is stored");
        runner::run_study(&store, id, 1, |_| {})
            .await
            .expect("the study runs")
    });
    let per_trial = |s: f64| s / summary.completed.max(1) as f64 * 1e3;
    println!(
        "study of {} trials on one thread: {:.2} ms a trial in all, of which the database \
         {:.3} ms ({:.1} trials/s)",
        summary.completed,
        per_trial(summary.wall_s),
        per_trial(summary.db_s),
        summary.completed as f64 / summary.wall_s
    );
    std::fs::remove_dir_all(dir).ok();
}
