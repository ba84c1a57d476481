//! Human-readable tables for every report the CLI prints (the same reports
//! `--json` prints as they are).

use super::load::NamedDesign;
use feedopt::analysis::PeakLabel;
use feedopt::gear::{Mate, Tolerances};
use feedopt::range::num;
use feedopt::report::gear::{PaperReport, StiffnessReport};
use feedopt::report::simulate::{CoupledReport, MotorStepReport};
use feedopt::report::study::Summary;
use feedopt::report::tune::TuneReport;
use feedopt::store::StudyRow;
use feedopt::study::grades::GradeComparison;
use feedopt::study::manufacturing::OptionsResult;
use std::fmt::Write as _;

fn mate_text(mate: &Mate) -> String {
    match mate {
        Mate::Rack => "rack".to_string(),
        Mate::Gear { teeth } => format!("{teeth}-tooth helical gear"),
    }
}

/// Human-readable stiffness table.
pub fn stiffness(r: &StiffnessReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Helical mesh stiffness: {} (mate: {})",
        r.source,
        mate_text(&r.mate)
    );
    let _ = writeln!(s, "\nGeometry");
    let rows = [
        ("transverse module", r.transverse_module_mm, "mm", 5),
        (
            "transverse pressure angle",
            r.transverse_pressure_angle_deg,
            "deg",
            4,
        ),
        ("base helix angle", r.base_helix_deg, "deg", 4),
        ("pitch radius", r.pitch_radius_mm, "mm", 4),
        ("base radius", r.base_radius_mm, "mm", 4),
        ("tip radius", r.tip_radius_mm, "mm", 4),
        ("root radius", r.root_radius_mm, "mm", 4),
        ("bore radius", r.bore_radius_mm, "mm", 3),
        ("transverse base pitch", r.base_pitch_mm, "mm", 5),
        ("pitch circumference", r.pitch_circumference_mm, "mm", 3),
        ("eps_alpha", r.eps_alpha, "", 4),
        ("eps_beta", r.eps_beta, "", 4),
        ("eps_gamma", r.eps_gamma, "", 4),
        ("shaft frequency", r.f_shaft_hz, "Hz", 4),
        ("mesh frequency", r.f_mesh_hz, "Hz", 4),
    ];
    for (name, v, unit, digits) in rows {
        let _ = writeln!(s, "  {name:<28}{v:>12.digits$} {unit}");
    }
    let _ = writeln!(s, "  (frequencies at a feed of {} mm/s)", r.feed_mm_s);
    let _ = writeln!(
        s,
        "\nPotential-energy method ({} slices x {} positions per mesh period)",
        r.slices, r.positions
    );
    for (name, v) in [
        ("mean", r.pem_mean_n_per_m),
        ("min", r.pem_min_n_per_m),
        ("max", r.pem_max_n_per_m),
    ] {
        let _ = writeln!(s, "  {name:<28}{v:>12.4e} N/m");
    }
    let _ = writeln!(
        s,
        "  {:<28}{:>12.2} %",
        "ripple (max-min)/mean", r.pem_ripple_pct
    );
    let _ = writeln!(s, "\nISO 6336-1 method B");
    let zn2 = r
        .iso6336_virtual_teeth_mate
        .map_or("inf (rack)".to_string(), |z| format!("{z:.3}"));
    let _ = writeln!(
        s,
        "  {:<28}{:>12} (z / (cos^2 beta_b cos beta); mate {zn2})",
        "virtual teeth",
        format!("{:.3}", r.iso6336_virtual_teeth_pinion)
    );
    let _ = writeln!(s, "  {:<28}{:>12.4}", "C_B", r.iso6336_c_b);
    let _ = writeln!(
        s,
        "  {:<28}{:>12.4e} N/m",
        "single stiffness c' b", r.iso6336_single_n_per_m
    );
    let _ = writeln!(
        s,
        "  {:<28}{:>12.4e} N/m",
        "mesh stiffness c_ga b", r.iso6336_n_per_m
    );
    let _ = writeln!(s, "  {:<28}{:>12.2} %", "PEM vs ISO", r.deviation_pct);
    let _ = writeln!(
        s,
        "  {:<28}{:>12.4e} N/m (z / cos^3 beta, C_B = 1; PEM vs it {:.2} %)",
        "paper's reading", r.iso6336_paper_reading_n_per_m, r.deviation_paper_reading_pct
    );
    s
}

pub fn tolerances(named: &NamedDesign, rows: &[Tolerances]) -> String {
    let d = &named.design;
    let g = d.geometry();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "ISO 1328-1 tolerances: {} (d = {:.3} mm, m_n = {:.3} mm, b = {:.1} mm, eps_gamma = {:.4} with the {})",
        named.source,
        2.0 * g.pitch_radius_m * 1e3,
        d.normal_module_m() * 1e3,
        d.face_width_m() * 1e3,
        g.eps_gamma,
        mate_text(&d.mate())
    );
    let _ = writeln!(
        s,
        "\n{:>5} {:>9} {:>9} {:>11} {:>10} {:>12} {:>8} {:>9}",
        "grade", "f_pt um", "F_p um", "F_alpha um", "F_beta um", "f'i/K um", "K", "f'i um"
    );
    for t in rows {
        let _ = writeln!(
            s,
            "{:>5} {:>9.1} {:>9.1} {:>11.1} {:>10.1} {:>12.1} {:>8.4} {:>9.2}",
            t.grade,
            t.fpt_um,
            t.fp_um,
            t.f_alpha_um,
            t.f_beta_um,
            t.fi_prime_over_k_um,
            t.k,
            t.fi_prime_um
        );
    }
    s
}

pub fn paper_report(r: &PaperReport) -> String {
    let p = &r.paper_reported;
    let mut s = String::new();
    let mut row = |name: &str, paper: String, gear: String, rack: String| {
        let _ = writeln!(s, "{name:<42}{paper:>14}{gear:>14}{rack:>14}");
    };
    let e = |v: f64| format!("{v:.4e}");
    let f = |v: f64, digits: usize| format!("{v:.digits$}");
    row(
        "",
        "paper reports".into(),
        "paper".into(),
        "paper-rack".into(),
    );
    row(
        "PEM mean mesh stiffness, N/m",
        e(p.pem_mean_n_per_m),
        e(r.paper.pem_mean_n_per_m),
        e(r.paper_rack.pem_mean_n_per_m),
    );
    row(
        "PEM ripple (max-min)/mean, %",
        "-".into(),
        f(r.paper.pem_ripple_pct, 2),
        f(r.paper_rack.pem_ripple_pct, 2),
    );
    row(
        "ISO 6336 as written, N/m",
        "-".into(),
        e(r.paper.iso6336_n_per_m),
        e(r.paper_rack.iso6336_n_per_m),
    );
    row(
        "PEM vs ISO as written, %",
        "-".into(),
        f(r.paper.deviation_pct, 2),
        f(r.paper_rack.deviation_pct, 2),
    );
    row(
        "ISO 6336, paper's reading, N/m",
        e(p.pem_mean_n_per_m / (1.0 + p.iso_deviation_pct / 100.0)),
        e(r.paper.iso6336_paper_reading_n_per_m),
        e(r.paper_rack.iso6336_paper_reading_n_per_m),
    );
    row(
        "PEM vs ISO paper's reading, %",
        f(p.iso_deviation_pct, 2),
        f(r.paper.deviation_paper_reading_pct, 2),
        f(r.paper_rack.deviation_paper_reading_pct, 2),
    );
    row(
        "eps_alpha",
        "1.6556 (rack)".into(),
        f(r.paper.eps_alpha, 4),
        f(r.paper_rack.eps_alpha, 4),
    );
    row(
        "eps_beta",
        "1.4896".into(),
        f(r.paper.eps_beta, 4),
        f(r.paper_rack.eps_beta, 4),
    );
    row(
        "grade 6 F_p, um",
        f(p.fp_um, 1),
        f(r.grade_6_paper.fp_um, 1),
        f(r.grade_6_paper_rack.fp_um, 1),
    );
    row(
        "grade 6 f'_i, um",
        f(p.fi_prime_um, 2),
        f(r.grade_6_paper.fi_prime_um, 2),
        f(r.grade_6_paper_rack.fi_prime_um, 2),
    );
    let _ = writeln!(
        s,
        "\nThe paper preset reads the mate as a 30-tooth gear (Table 1's \"N1(2) = 30\"); paper-rack is the real machine."
    );
    let _ = writeln!(
        s,
        "Bore radius {:.3} mm, from Table 3 (J_g = m_g (r^2 + r_int^2) / 2); the PEM mean depends on it (README, \"Bore radius\").",
        r.paper.bore_radius_mm
    );
    s
}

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

pub fn summary(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "study {}: {}, {} trials, {} completed, {} failed, {:.2} s ({:.3} s in the database)",
        s.study_id, s.state, s.trials, s.completed, s.failed, s.wall_s, s.db_s
    );
    if let Some(b) = &s.best {
        let params: Vec<String> = b
            .params
            .iter()
            .map(|(k, v)| format!("{k} {}", num(*v)))
            .collect();
        let _ = writeln!(out, "best trial {}: {}", b.number, params.join(", "));
        let metrics: Vec<String> = b
            .metrics
            .iter()
            .map(|(k, v)| format!("{k} {v:.6}"))
            .collect();
        let _ = writeln!(out, "  {}", metrics.join(", "));
    }
    let _ = writeln!(out, "pareto front: {:?}", s.pareto);
    out
}

pub fn grades(c: &GradeComparison) -> String {
    if let Some(o) = &c.options {
        return options(&c.tolerance, o);
    }
    let mut s = String::new();
    let tol = &c.tolerance;
    let _ = writeln!(
        s,
        "Grade comparison, tolerance {} {}{}",
        tol.metric,
        tol.max.map_or(String::new(), |m| format!("<= {}", num(m))),
        tol.min.map_or(String::new(), |m| format!(" >= {}", num(m)))
    );
    let _ = writeln!(
        s,
        "\n{:>5} {:>10} {:>11} {:>10} {:>8} {:>9} {:>6}",
        "grade", "cost", "TE RMS um", "TE pp um", "F_p um", "f'_i um", "meets"
    );
    // A failed grade has no numbers: a dash, and the error after the row.
    let cell = |v: Option<f64>, width: usize, digits: usize| {
        v.map_or(format!("{:>width$}", "-"), |v| {
            format!("{v:>width$.digits$}")
        })
    };
    for r in &c.grades {
        let _ = writeln!(
            s,
            "{:>5} {:>10.2} {} {} {} {} {:>6}{}",
            r.grade,
            r.cost,
            cell(r.te_rms_um, 11, 4),
            cell(r.te_pp_um, 10, 4),
            cell(r.fp_um, 8, 1),
            cell(r.fi_prime_um, 9, 2),
            if r.meets_tolerance { "yes" } else { "no" },
            r.error
                .as_ref()
                .map_or(String::new(), |e| format!("  ({e})"))
        );
    }
    let _ = writeln!(
        s,
        "\nrecommended: {}",
        c.recommended_grade
            .map_or("none meets the tolerance".to_string(), |g| format!(
                "grade {g} (the cheapest that meets it)"
            ))
    );
    s
}

/// `study list`: one line per study.
pub fn study_list(rows: &[StudyRow]) -> String {
    let mut s = format!(
        "{:>4}  {:<10} {:>8} {:>8} {:>8}  name\n",
        "id", "state", "trials", "done", "failed"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:>4}  {:<10} {:>8} {:>8} {:>8}  {}",
            r.id, r.state, r.trials_total, r.trials_done, r.trials_failed, r.name
        );
    }
    s
}

/// `sweep`: per feed the TE RMS and the main orders, then the crossings.
pub fn sweep(r: &feedopt::report::sweep::SweepReport) -> String {
    use feedopt::analysis::OrderLabel;
    let mut s = format!(
        "Sweep (study {}): transmission error by feed\n\n{:>9} {:>10} {:>11} {:>11} {:>11}\n",
        r.study_id, "mm/s", "RMS um", "shaft um", "mesh um", "mesh 2 um"
    );
    let amp = |f: &feedopt::report::sweep::SweepFeed, label: OrderLabel, k: u32| {
        f.orders
            .iter()
            .find(|o| o.label == label && o.k == k)
            .map_or("-".to_string(), |o| {
                o.amplitude_um
                    .map_or("unresolved".to_string(), |a| format!("{a:.4}"))
            })
    };
    for f in &r.feeds {
        let _ = writeln!(
            s,
            "{:>9} {:>10} {:>11} {:>11} {:>11}{}",
            num(f.feed_mm_s),
            f.te_rms_um.map_or("-".to_string(), |v| format!("{v:.4}")),
            amp(f, OrderLabel::Shaft, 1),
            amp(f, OrderLabel::Mesh, 1),
            amp(f, OrderLabel::Mesh, 2),
            f.error
                .as_ref()
                .map_or(String::new(), |e| format!("  ({e})"))
        );
    }
    if r.crossings.is_empty() {
        s.push_str("\nno order meets a resonance inside the swept feeds\n");
    } else {
        s.push_str("\ncrossings (order frequency = a mode of the closed-loop drive):\n");
        for c in &r.crossings {
            let _ = writeln!(
                s,
                "  {}; at {} mm/s the order is {} um",
                feedopt::study::sweep::describe(c),
                num(c.nearest_feed_mm_s),
                c.amplitude_um
                    .map_or("unresolved".to_string(), |a| format!("{a:.4}"))
            );
        }
    }
    s
}

/// The options table of a manufacturing comparison.
fn options(tol: &feedopt::study::space::Constraint, r: &OptionsResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Manufacturing options, tolerance {} {}{}, target yield {} %",
        tol.metric,
        tol.max.map_or(String::new(), |m| format!("<= {}", num(m))),
        tol.min.map_or(String::new(), |m| format!(" >= {}", num(m))),
        num(r.target_yield * 100.0)
    );
    let _ = writeln!(
        s,
        "\n{:<36} {:>5} {:>4} {:>9} {:>8} {:>17} {:>10} {:>8} {:>8} {:>7} {:>5}",
        "option",
        "grade",
        "rack",
        "cost",
        "yield %",
        "95 % interval",
        "cost/good",
        "p50 um",
        "p95 um",
        "samples",
        "meets"
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for o in &r.options {
        let _ = writeln!(
            s,
            "{:<36} {:>5} {:>4} {:>9.2} {:>8.2} {:>17} {:>10} {:>8} {:>8} {:>7} {:>5}",
            o.name,
            o.pinion_grade,
            o.rack_class,
            o.cost,
            o.r#yield * 100.0,
            format!(
                "{:.2}-{:.2}",
                o.yield_ci95[0] * 100.0,
                o.yield_ci95[1] * 100.0
            ),
            opt(o.cost_per_good_axis, 2),
            opt(o.te_rms_um_p50, 3),
            opt(o.te_rms_um_p95, 3),
            o.samples,
            if o.meets_target { "yes" } else { "no" }
        );
    }
    let _ = writeln!(s, "\nrecommended: {}", r.recommendation);
    for t in &r.ties {
        let _ = writeln!(
            s,
            "tie: {:?} with {:?}: {}",
            t.option,
            t.with,
            t.samples_to_separate.map_or(
                "equal cost per good axis, no number of samples separates them".to_string(),
                |n| format!("about {n} samples per option would separate them")
            )
        );
    }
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
