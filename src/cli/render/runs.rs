//! The runs' and the tuner's tables: the motor-step test, the coupled
//! run, a motion, a speed-PI tuning.

use feedopt::analysis::PeakLabel;
use feedopt::range::num;
use feedopt::report::simulate::{CoupledReport, MotorStepReport};
use feedopt::report::tune::TuneReport;
use std::fmt::Write as _;

fn peaks_table(s: &mut String, title: &str, unit: &str, rows: &[(f64, f64, PeakLabel, u32)]) {
    let _ = writeln!(s, "\n{title}");
    let _ = writeln!(s, "  {:>10}  {:>14}  label", "Hz", unit);
    for (hz, a, label, order) in rows {
        let name = serde_json::to_value(label).unwrap();
        let name = name.as_str().unwrap_or("?");
        if *order > 0 {
            let _ = writeln!(s, "  {hz:>10.3}  {a:>14.6}  {name} (order {order})");
        } else {
            let _ = writeln!(s, "  {hz:>10.3}  {a:>14.6}  {name}");
        }
    }
}

pub fn motor_step(r: &MotorStepReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Motor alone: 500 -> {} r/min at 0.4 s, load 0.2 -> 0.64 N m at 0.6 s, dead time {}",
        r.final_rpm,
        r.dead_time_v
            .map_or("off".to_string(), |v| format!("{v} V"))
    );
    let _ = writeln!(s, "  overshoot                 {:>10.3} %  (paper 2.6 %, MODEL.md continuous model about 3.2 %)", r.overshoot_pct);
    let _ = writeln!(
        s,
        "  settling (2 % band)       {:>10.2} ms (paper about 20 ms, MODEL.md about 23 ms)",
        r.settling_ms
    );
    let _ = writeln!(s, "  6 f_e                     {:>10.2} Hz", r.f_motor_hz);
    let rows: Vec<_> = r
        .speed_peaks
        .iter()
        .map(|p| (p.hz, p.amplitude_rpm, p.label, p.order))
        .collect();
    peaks_table(
        &mut s,
        "Motor speed spectrum, steady state from 0.65 s",
        "r/min",
        &rows,
    );
    let _ = writeln!(s, "\n{} steps in {:.1} ms", r.steps, r.wall_ms);
    s
}

pub fn coupled(r: &CoupledReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Coupled drive ({}): {:.2} r/min = {:.3} mm/s for {} s, friction {} N, grade {}, meshing error {}, dead time {}",
        r.source,
        r.motor_rpm,
        r.speed_mm_s,
        r.duration_s,
        r.friction_n,
        r.grade,
        if r.mesh_error { "on" } else { "off" },
        r.dead_time_v.map_or("off".to_string(), |v| format!("{v} V"))
    );
    let _ = writeln!(
        s,
        "  final displacement        {:>12.4} mm",
        r.final_displacement_mm
    );
    let _ = writeln!(
        s,
        "  transmission error from {} s: mean {:.4} um, RMS {:.4} um, peak-to-peak {:.4} um",
        r.window_start_s, r.te_mean_um, r.te_rms_um, r.te_pp_um
    );
    let _ = writeln!(
        s,
        "  analysis window {:.3} s from {} s: {}",
        r.window_s,
        r.window_start_s,
        match r.window_revolutions {
            0 => "less than one pinion revolution (statistics depend on the runout's phase)"
                .to_string(),
            1 => "1 whole pinion revolution".to_string(),
            n => format!("{n} whole pinion revolutions"),
        }
    );
    for o in r.te_orders.iter().filter(|o| !o.resolved) {
        let _ = writeln!(
            s,
            "  TE order {} {} at {:.4} Hz unresolved: {}",
            o.label.as_str(),
            o.k,
            o.hz,
            o.reason.as_deref().unwrap_or("")
        );
    }
    let _ = writeln!(
        s,
        "  f_shaft {:.4} Hz, f_mesh {:.4} Hz, 6 f_e {:.3} Hz; resonances {:?} Hz",
        r.f_shaft_hz,
        r.f_mesh_hz,
        r.f_motor_hz,
        r.resonances_hz
            .iter()
            .map(|f| (f * 10.0).round() / 10.0)
            .collect::<Vec<_>>()
    );
    let rows: Vec<_> = r
        .te_peaks
        .iter()
        .map(|p| (p.hz, p.amplitude_um, p.label, p.order))
        .collect();
    peaks_table(&mut s, "Transmission-error spectrum", "um", &rows);
    let rows: Vec<_> = r
        .accel_peaks
        .iter()
        .map(|p| (p.hz, p.amplitude_m_s2, p.label, p.order))
        .collect();
    peaks_table(&mut s, "Load-acceleration spectrum", "m/s^2", &rows);
    let rows: Vec<_> = r
        .speed_peaks
        .iter()
        .map(|p| (p.hz, p.amplitude_rpm, p.label, p.order))
        .collect();
    peaks_table(&mut s, "Motor-speed spectrum", "r/min", &rows);
    let _ = writeln!(
        s,
        "\n{} steps of {} us in {:.1} ms",
        r.steps, r.step_us, r.wall_ms
    );
    s
}

pub fn tune(r: &TuneReport) -> String {
    let mut s = String::new();
    let plant = serde_json::to_value(r.plant)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let what = if r.iterations == 0 {
        "Given speed PI".to_string()
    } else {
        format!("Speed PI for M_s <= {}", r.ms_target)
    };
    let plant = if r.plant == feedopt::tuning::PlantModel::Drive {
        use feedopt::tuning::drive_loop::{DEFAULT_FEED_M_S, DEFAULT_FRICTION_N};
        format!(
            "{plant} plant (its sampled loops, linearised at {} mm/s against {} N)",
            DEFAULT_FEED_M_S * 1e3,
            DEFAULT_FRICTION_N
        )
    } else {
        format!("{plant} plant")
    };
    let _ = writeln!(
        s,
        "{what} on the {plant} ({}), {} loop delay {} us, current PI {} V/A, {} V/(A s)",
        r.source,
        if r.plant == feedopt::tuning::PlantModel::Drive {
            "extra"
        } else {
            "lumped"
        },
        r.delay_us,
        r.current_kp,
        r.current_ki
    );
    if !r.stable {
        let _ = writeln!(
            s,
            "  the closed loop is UNSTABLE: the margins below describe no working loop"
        );
    }
    let _ = writeln!(s, "  kp                        {:>14.6e} A per rad/s", r.kp);
    let _ = writeln!(s, "  ki                        {:>14.6e} A per rad", r.ki);
    // A quantity that does not exist for these gains reads as a word.
    let or = |v: Option<f64>, word: &str, f: &dyn Fn(f64) -> String| v.map_or(word.to_string(), f);
    let _ = writeln!(
        s,
        "  M_s (dense, refined)      {:>14.5} at {} rad/s",
        r.ms,
        or(r.ms_frequency_rad_s, "-", &|w| format!("{w:.1}"))
    );
    let _ = writeln!(
        s,
        "  phase margin              {:>14} deg",
        or(r.phase_margin_deg, "no crossover", &|v| format!("{v:.2}"))
    );
    let gm = r
        .gain_margin_db
        .map_or("infinite".to_string(), |g| format!("{g:.2}"));
    let _ = writeln!(s, "  gain margin               {gm:>14} dB");
    let _ = writeln!(
        s,
        "  crossover                 {:>14} rad/s",
        or(r.crossover_rad_s, "none", &|v| format!("{v:.1}"))
    );
    let _ = writeln!(
        s,
        "  load-step integrated error{:>14} rad per N m (= 1 / (K_t ki))",
        or(r.load_step_ie_rad_per_n_m, "unbounded", &|v| format!(
            "{v:.4e}"
        ))
    );
    let _ = writeln!(
        s,
        "  speed-step overshoot      {:>14} % with set-point weight {}",
        or(
            r.step_overshoot_pct,
            if r.plant == feedopt::tuning::PlantModel::Drive {
                "not predicted"
            } else {
                "unsettled"
            },
            &|v| format!("{v:.2}")
        ),
        r.setpoint_weight
    );
    let _ = writeln!(s, "  closed loop stable        {:>14}", r.stable);
    let _ = writeln!(s, "  stopped                   {:>14}", r.stopped.as_str());
    let _ = writeln!(
        s,
        "\n{} convex-concave iterations, {} QP solves (clarabel), {} frequencies, {:.1} ms",
        r.iterations, r.qp_solves, r.grid_points, r.wall_ms
    );
    s
}

pub fn motion(r: &feedopt::report::simulate::MotionReport) -> String {
    let mut s = String::new();
    let opt = |v: Option<f64>, unit: &str| match v {
        Some(v) => format!("{v:.3} {unit}"),
        None => "-".to_string(),
    };
    let _ = writeln!(
        s,
        "{} at {} mm/s, {} control, {} position loop, k_v {} 1/s (feed-forward: speed {}, acceleration {}), speed PI {:.4e} A/(rad/s), {:.4e} A/rad",
        r.scenario,
        num(r.motion.feed_mm_s),
        r.control,
        r.feedback,
        num(r.kv_per_s),
        num(r.velocity_feedforward),
        num(r.acceleration_feedforward),
        r.speed_kp,
        r.speed_ki
    );
    let _ = writeln!(
        s,
        "  following error RMS   {:.3} um",
        r.following_error_rms_um
    );
    let _ = writeln!(
        s,
        "  following error max   {:.3} um",
        r.following_error_max_um
    );
    let _ = writeln!(
        s,
        "  reversal spike        {}",
        opt(r.reversal_spike_um, "um")
    );
    let _ = writeln!(
        s,
        "  settle (1 um band)    {}{}",
        opt(r.settle_ms, "ms"),
        r.settle_note
            .as_deref()
            .map(|n| format!(" ({n})"))
            .unwrap_or_default()
    );
    let _ = writeln!(s, "  error at rest         {:.3} um", r.final_error_um);
    let _ = writeln!(
        s,
        "  {} s simulated in {} steps of {} us, {:.1} ms",
        num(r.duration_s),
        r.steps,
        num(r.step_us),
        r.wall_ms
    );
    s
}
