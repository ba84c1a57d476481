//! Bench: the speed sweep of issue 12, 19 feeds from 10 to 100 mm/s, two
//! pinion revolutions each (1 s start-up + 2 x C / v: 41 s at 10 mm/s,
//! 5 s at 100 mm/s), the paper drive at grade 6.
//!
//! 1. The stored sweep as `feedopt sweep --feeds 10:100:5` runs it, on 1
//!    and 2 threads: wall time and trials/s.
//! 2. Where a trial's time goes, feed by feed on one core: the coupled
//!    integration, the order analysis (one least-squares fit of every
//!    order on TE, acceleration and motor speed), the FFTs of the fit's
//!    residuals, and the rest of the trial (tuning-free margins, start-up
//!    metrics, artifact decimation); the share of the order analysis.
//!
//! Prints figures; asserts nothing. Run: cargo bench --bench sweep

use feedopt::analysis::{OrderFit, Spectrum};
use feedopt::drive::score::{analysis_window, characteristic, orders};
use feedopt::drive::{score_coupled, simulate_coupled, FeedDrive};
use feedopt::gear::{GearDesign, Preset};
use feedopt::store::Store;
use feedopt::study::sweep::SweepSpec;
use feedopt::study::{evaluate, ControllerSpace, Params};
use feedopt::worker::runner;
use std::time::Instant;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn main() {
    let feeds: Vec<f64> = (0..19).map(|k| 10.0 + 5.0 * k as f64).collect();
    let sweep = SweepSpec {
        name: "bench sweep".into(),
        design: GearDesign::preset(Preset::Paper),
        grade: 6,
        feeds_mm_s: feeds.clone(),
        revolutions: 2,
        dead_time_v: None,
        control: None,
        controller: ControllerSpace::default(),
    };
    let spec = sweep.study().expect("a valid sweep");
    let circumference_m = GearDesign::preset(Preset::Paper)
        .geometry()
        .pitch_circumference_m;
    let simulated_s: f64 = feeds
        .iter()
        .map(|v| spec.scenario.duration_for(circumference_m, *v))
        .sum();
    println!(
        "sweep: {} feeds 10..100 mm/s, 2 revolutions each, {simulated_s:.0} s simulated in all",
        feeds.len()
    );

    // 1. The stored sweep, as the CLI runs it.
    let dir = std::env::temp_dir().join(format!("feedopt-bench-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let url = format!("sqlite://{}", dir.join("bench.db").display());
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    for threads in [1usize, 2] {
        let s = rt.block_on(async {
            let store = Store::open(&url).await.unwrap();
            let trials = feedopt::study::sample(&spec);
            let id = store.create_study(&spec, &trials).await.unwrap();
            runner::run_study(&store, id, threads, |_| {})
                .await
                .unwrap()
        });
        println!(
            "stored sweep on {threads} thread(s): {:.3} s wall, {:.1} trials/s, database {:.3} s",
            s.wall_s,
            s.completed as f64 / s.wall_s,
            s.db_s
        );
    }
    std::fs::remove_dir_all(&dir).ok();

    // 2. Where the time goes, one core.
    let drive = {
        let mut d = FeedDrive::with_gear(GearDesign::preset(Preset::Paper));
        d.grade = 6;
        d
    };
    let model = drive.model().unwrap();
    println!(
        "{:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "feed", "sim s", "trial ms", "integr.", "orders", "FFTs", "orders %"
    );
    let trials = feedopt::study::sample(&spec);
    let (mut trial_sum, mut sim_sum, mut orders_sum, mut fft_sum) = (0.0, 0.0, 0.0, 0.0);
    for v in &feeds {
        let sc = spec.scenario.to_coupled(&drive, *v).unwrap();
        // The whole trial as a study evaluates it (median of 3).
        let params: &Params = trials
            .iter()
            .find(|p| p.get("feed_mm_s") == Some(v))
            .expect("a trial per feed");
        let trial = median((0..3).map(|_| {
            let t = Instant::now();
            let _ = evaluate(&spec, params);
            ms(t)
        }));
        let t = Instant::now();
        let run = simulate_coupled(&model, &sc).unwrap();
        let sim = ms(t);
        let rec = &run.record;
        let rate = rec.rate_hz();
        let c = characteristic(&model, sc.motor_speed_rad_s);
        let (first, w) = analysis_window(&rec.time_s, rate, sc.window_start_s, c.f_shaft_hz);
        let cols = [
            &rec.transmission_error_um[first..first + w.samples],
            &rec.load_accel_m_s2[first..first + w.samples],
            &rec.motor_speed_rpm[first..first + w.samples],
        ];
        let t = Instant::now();
        let fit = OrderFit::new(w, &orders(&c, false, 0.5 * rate));
        // As a trial scores: the three signals' orders together, then the
        // spectra of the TE and acceleration residuals over their smooth
        // tail (a trial takes no speed spectrum).
        let rests: Vec<Vec<f64>> = fit.analyse_all(&cols).into_iter().map(|r| r.1).collect();
        let ord = ms(t);
        let t = Instant::now();
        for r in &rests[..2] {
            std::hint::black_box(Spectrum::of_smooth_tail(r, rate));
        }
        let fft = ms(t);
        std::hint::black_box(score_coupled(&model, &sc, &run));
        println!(
            "{v:>8.0} {:>7.2} {trial:>9.2} {sim:>9.2} {ord:>9.2} {fft:>9.2} {:>8.1}%",
            sc.duration_s,
            ord / trial * 100.0
        );
        trial_sum += trial;
        sim_sum += sim;
        orders_sum += ord;
        fft_sum += fft;
    }
    println!(
        "{:>8} {:>7.0} {trial_sum:>9.1} {sim_sum:>9.1} {orders_sum:>9.1} {fft_sum:>9.1} {:>8.1}%",
        "all",
        simulated_s,
        orders_sum / trial_sum * 100.0
    );
    println!(
        "shares of the one-core trial time: integration {:.1} %, order analysis {:.1} %, residual FFTs {:.1} %, the rest {:.1} %",
        sim_sum / trial_sum * 100.0,
        orders_sum / trial_sum * 100.0,
        fft_sum / trial_sum * 100.0,
        (trial_sum - sim_sum - orders_sum - fft_sum) / trial_sum * 100.0
    );
}

fn median(it: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = it.collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}
