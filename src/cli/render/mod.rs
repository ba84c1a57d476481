//! Human-readable tables for every report the CLI prints (the same reports
//! `--json` prints as they are).

mod runs;

pub use runs::{coupled, motion, motor_step, tune};

use super::load::NamedDesign;
use feedopt::gear::{Mate, Tolerances};
use feedopt::range::num;
use feedopt::report::gear::{PaperReport, StiffnessReport};
use feedopt::report::study::Summary;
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
