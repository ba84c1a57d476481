//! The ISO 6336-1 method B cross-check of the mesh stiffness (MODEL.md
//! section 3): the single and mesh stiffness from the virtual tooth numbers,
//! as the standard writes it and as the paper read it.

use super::{GearDesign, Mate};

/// How to read ISO 6336-1 method B.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VirtualTeeth {
    /// ISO 6336-1: z_n = z / (cos^2(beta_b) cos(beta)).
    Iso,
    /// The common approximation z_n = z / cos^3(beta).
    CosCubed,
}

/// Options of the ISO 6336 cross-check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iso6336Reading {
    pub virtual_teeth: VirtualTeeth,
    /// Apply the basic-rack factor C_B (otherwise C_B = 1).
    pub basic_rack_factor: bool,
}

impl Iso6336Reading {
    /// The standard as written.
    pub const ISO: Self = Self {
        virtual_teeth: VirtualTeeth::Iso,
        basic_rack_factor: true,
    };
    /// The reading that reproduces the paper's ISO value (1.67% from its PEM
    /// mean): z / cos^3(beta) and no basic-rack factor.
    pub const PAPER: Self = Self {
        virtual_teeth: VirtualTeeth::CosCubed,
        basic_rack_factor: false,
    };
}

/// ISO 6336-1 method B single and mesh stiffness.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Iso6336Stiffness {
    pub virtual_teeth_pinion: f64,
    /// `None` for a rack (z_n2 infinite).
    pub virtual_teeth_mate: Option<f64>,
    pub q_prime_mm_um_per_n: f64,
    pub c_m: f64,
    pub c_r: f64,
    pub c_b: f64,
    /// Single stiffness c', N/(mm um).
    pub single_n_per_mm_um: f64,
    /// Mesh stiffness c_gamma_alpha = c' (0.75 eps_alpha + 0.25), N/(mm um).
    pub mesh_n_per_mm_um: f64,
    /// c' b, N/m.
    pub single_n_per_m: f64,
    /// c_gamma_alpha b, N/m.
    pub mesh_n_per_m: f64,
}

/// ISO 6336-1 method B, MODEL.md section 3: q' from the virtual tooth
/// numbers and profile shifts (mate unshifted), c'_th = 1/q',
/// c' = c'_th C_M C_R C_B cos(beta) with C_M = 0.8, C_R = 1 (solid blanks),
/// C_B = [1 + 0.5 (1.2 - h_fP/m_n)][1 - 0.02 (20 deg - alpha_Pn)].
pub fn iso6336(design: &GearDesign, reading: Iso6336Reading) -> Iso6336Stiffness {
    let g = design.geometry();
    let beta = design.helix_angle_rad;
    let cos_b = beta.cos();
    let virtual_of = |z: f64| match reading.virtual_teeth {
        VirtualTeeth::Iso => z / (g.base_helix_angle_rad.cos().powi(2) * cos_b),
        VirtualTeeth::CosCubed => z / cos_b.powi(3),
    };
    let zn1 = virtual_of(design.teeth as f64);
    let zn2 = match design.mate {
        Mate::Rack => None,
        Mate::Gear { teeth } => Some(virtual_of(teeth as f64)),
    };
    let inv2 = zn2.map_or(0.0, |z| 1.0 / z);
    let x1 = design.profile_shift;
    let x2 = 0.0;
    let q = 0.04723 + 0.15551 / zn1 + 0.25791 * inv2
        - 0.00635 * x1
        - 0.11654 * x1 / zn1
        - 0.00193 * x2
        - 0.24188 * x2 * inv2
        + 0.00529 * x1 * x1
        + 0.00182 * x2 * x2;
    let c_m = 0.8;
    let c_r = 1.0;
    let c_b = if reading.basic_rack_factor {
        (1.0 + 0.5 * (1.2 - design.dedendum_factor))
            * (1.0 - 0.02 * (20.0 - design.normal_pressure_angle_rad.to_degrees()))
    } else {
        1.0
    };
    let single = c_m * c_r * c_b * cos_b / q;
    let mesh = single * (0.75 * g.eps_alpha + 0.25);
    let b_mm = design.face_width_m * 1e3;
    Iso6336Stiffness {
        virtual_teeth_pinion: zn1,
        virtual_teeth_mate: zn2,
        q_prime_mm_um_per_n: q,
        c_m,
        c_r,
        c_b,
        single_n_per_mm_um: single,
        mesh_n_per_mm_um: mesh,
        single_n_per_m: single * b_mm * 1e6,
        mesh_n_per_m: mesh * b_mm * 1e6,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Hand calculation of ISO 6336-1 method B for Table 1:
    /// z_n = 30 / (cos^2 18.3073 cos 19.5283) = 35.316; C_B = 0.975.
    /// Gear mate: q' = 0.04723 + 0.41342 / 35.316 = 0.058936 -> c' = 12.473,
    /// c_ga = 12.473 (0.75 * 1.5258 + 0.25) = 17.392 N/(mm um) -> 4.870e8 N/m.
    /// Rack: q' = 0.04723 + 0.15551 / 35.316 = 0.051633 -> c' = 14.237,
    /// c_ga = 21.237 -> 5.946e8 N/m.
    #[test]
    fn iso_6336_values_for_both_mates() {
        let gear = iso6336(&GearDesign::paper(), Iso6336Reading::ISO);
        assert!(rel(gear.virtual_teeth_pinion, 35.316) < 1e-4);
        assert!((gear.c_b - 0.975).abs() < 1e-12);
        let rack = iso6336(&GearDesign::paper_rack(), Iso6336Reading::ISO);
        assert!(rack.virtual_teeth_mate.is_none());
        for (got, single, mesh) in [(gear, 12.473, 4.870e8), (rack, 14.237, 5.946e8)] {
            let (s, m) = (got.single_n_per_mm_um, got.mesh_n_per_m);
            assert!(rel(s, single) < 2e-4, "{s} vs {single}");
            assert!(rel(m, mesh) < 5e-4, "{m} vs {mesh}");
        }
    }

    /// The paper's ISO value is its PEM mean 5.0925e8 over 1.0167: only the
    /// z / cos^3(beta), C_B = 1 reading of the gear pair gives it.
    #[test]
    fn paper_reading_of_iso_6336_reproduces_the_papers_value() {
        let paper_iso = 5.0925e8 / 1.0167;
        let got = iso6336(&GearDesign::paper(), Iso6336Reading::PAPER).mesh_n_per_m;
        assert!(rel(got, paper_iso) < 3e-4, "{got} vs {paper_iso}");
        let as_written = iso6336(&GearDesign::paper(), Iso6336Reading::ISO).mesh_n_per_m;
        assert!(rel(as_written, paper_iso) > 0.02);
    }
}
