//! What `feedopt stiffness`, `tolerances` and `report` print with `--json`:
//! the geometry, the potential-energy-method stiffness curve with its ISO
//! 6336 cross-check, ISO 1328 tolerances, and the paper's reported values
//! beside feedopt's. The keys are a stable interface.

use crate::gear::accuracy::{design_tolerances, AccuracyError, Tolerances};
use crate::gear::iso6336::{iso6336, Iso6336Reading};
use crate::gear::stiffness::MeshStiffness;
use crate::gear::{GearDesign, Mate};
use serde::Serialize;

/// One point of the stiffness curve.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CurvePoint {
    pub mesh_phase: f64,
    pub stiffness_n_per_m: f64,
}

/// `feedopt stiffness --json`. The first eleven keys are read by external
/// checks and never change; later keys may be added.
#[derive(Debug, Clone, Serialize)]
pub struct StiffnessReport {
    pub eps_alpha: f64,
    pub eps_beta: f64,
    pub eps_gamma: f64,
    pub pitch_radius_mm: f64,
    pub pem_mean_n_per_m: f64,
    pub pem_min_n_per_m: f64,
    pub pem_max_n_per_m: f64,
    /// ISO 6336-1 method B as written: z_n = z / (cos^2(beta_b) cos(beta)), C_B from the basic rack.
    pub iso6336_n_per_m: f64,
    /// (PEM mean - ISO) / ISO, percent.
    pub deviation_pct: f64,
    pub slices: usize,
    pub curve: Vec<CurvePoint>,
    pub source: String,
    pub mate: Mate,
    pub positions: usize,
    pub pem_ripple_pct: f64,
    pub bore_radius_mm: f64,
    pub transverse_module_mm: f64,
    pub transverse_pressure_angle_deg: f64,
    pub base_helix_deg: f64,
    pub base_radius_mm: f64,
    pub tip_radius_mm: f64,
    pub root_radius_mm: f64,
    pub base_pitch_mm: f64,
    pub pitch_circumference_mm: f64,
    pub feed_mm_s: f64,
    pub f_shaft_hz: f64,
    pub f_mesh_hz: f64,
    pub iso6336_virtual_teeth_pinion: f64,
    pub iso6336_virtual_teeth_mate: Option<f64>,
    pub iso6336_c_b: f64,
    pub iso6336_single_n_per_m: f64,
    /// The reading that reproduces the paper's ISO value: z / cos^3(beta), C_B = 1.
    pub iso6336_paper_reading_n_per_m: f64,
    pub deviation_paper_reading_pct: f64,
}

/// The stiffness report of a design (`source` says where it came from: a
/// preset or a file).
pub fn stiffness_report(
    source: &str,
    d: &GearDesign,
    slices: usize,
    positions: usize,
    feed_mm_s: f64,
) -> StiffnessReport {
    let g = d.geometry();
    let model = MeshStiffness::new(d);
    let curve = model.curve(slices, positions);
    let iso = iso6336(d, Iso6336Reading::ISO);
    let paper = iso6336(d, Iso6336Reading::PAPER);
    let mean = curve.mean_n_per_m;
    let feed = feed_mm_s * 1e-3;
    StiffnessReport {
        eps_alpha: g.eps_alpha,
        eps_beta: g.eps_beta,
        eps_gamma: g.eps_gamma,
        pitch_radius_mm: g.pitch_radius_m * 1e3,
        pem_mean_n_per_m: mean,
        pem_min_n_per_m: curve.min_n_per_m,
        pem_max_n_per_m: curve.max_n_per_m,
        iso6336_n_per_m: iso.mesh_n_per_m,
        deviation_pct: (mean - iso.mesh_n_per_m) / iso.mesh_n_per_m * 100.0,
        slices: curve.slices,
        curve: (0..curve.positions())
            .map(|m| CurvePoint {
                mesh_phase: curve.phase_of(m),
                stiffness_n_per_m: curve.samples_n_per_m()[m],
            })
            .collect(),
        source: source.to_string(),
        mate: d.mate(),
        positions: curve.positions(),
        pem_ripple_pct: curve.ripple() * 100.0,
        bore_radius_mm: d.bore_radius_m() * 1e3,
        transverse_module_mm: g.transverse_module_m * 1e3,
        transverse_pressure_angle_deg: g.transverse_pressure_angle_rad.to_degrees(),
        base_helix_deg: g.base_helix_angle_rad.to_degrees(),
        base_radius_mm: g.base_radius_m * 1e3,
        tip_radius_mm: g.tip_radius_m * 1e3,
        root_radius_mm: g.root_radius_m * 1e3,
        base_pitch_mm: g.transverse_base_pitch_m * 1e3,
        pitch_circumference_mm: g.pitch_circumference_m * 1e3,
        feed_mm_s,
        f_shaft_hz: g.shaft_frequency_hz(feed),
        f_mesh_hz: g.mesh_frequency_hz(feed, d.teeth()),
        iso6336_virtual_teeth_pinion: iso.virtual_teeth_pinion,
        iso6336_virtual_teeth_mate: iso.virtual_teeth_mate,
        iso6336_c_b: iso.c_b,
        iso6336_single_n_per_m: iso.single_n_per_m,
        iso6336_paper_reading_n_per_m: paper.mesh_n_per_m,
        deviation_paper_reading_pct: (mean - paper.mesh_n_per_m) / paper.mesh_n_per_m * 100.0,
    }
}

/// ISO 1328-1 tolerances of a design, one row per grade.
pub fn tolerance_rows(
    design: &GearDesign,
    grades: &[u32],
) -> Result<Vec<Tolerances>, AccuracyError> {
    grades
        .iter()
        .map(|&q| design_tolerances(design, q))
        .collect()
}

/// `feedopt report`: the paper's stiffness and tolerance results.
#[derive(Debug, Clone, Serialize)]
pub struct PaperReport {
    pub paper: StiffnessReport,
    pub paper_rack: StiffnessReport,
    pub grade_6_paper: Tolerances,
    pub grade_6_paper_rack: Tolerances,
    pub paper_reported: PaperReported,
}

/// The values the paper reports (MODEL.md sections 3-4).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PaperReported {
    pub pem_mean_n_per_m: f64,
    pub iso_deviation_pct: f64,
    pub fp_um: f64,
    pub fi_prime_um: f64,
}

pub const PAPER_REPORTED: PaperReported = PaperReported {
    pem_mean_n_per_m: 5.0925e8,
    iso_deviation_pct: 1.67,
    fp_um: 26.0,
    fi_prime_um: 10.24,
};

pub fn paper_report(slices: usize, positions: usize) -> Result<PaperReport, AccuracyError> {
    let (paper, rack) = (GearDesign::paper(), GearDesign::paper_rack());
    Ok(PaperReport {
        paper: stiffness_report("preset paper", &paper, slices, positions, 50.0),
        paper_rack: stiffness_report("preset paper-rack", &rack, slices, positions, 50.0),
        grade_6_paper: design_tolerances(&paper, 6)?,
        grade_6_paper_rack: design_tolerances(&rack, 6)?,
        paper_reported: PAPER_REPORTED,
    })
}
