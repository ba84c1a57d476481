//! Time-varying mesh stiffness of the helical mesh by the potential-energy
//! method with slice integration (the curve it yields is
//! [`super::stiffness_curve`], the ISO 6336-1 method B cross-check
//! [`super::iso6336`]).
//!
//! Per unit face width, one tooth pair is a series of compliances
//! (MODEL.md section 3; Yang & Lin 1987, Tian 2004, Sainsot et al. 2004):
//!
//! * Hertz: 1/k_h = 4 (1 - nu^2) / (pi E)                      (per width)
//! * pinion (and mate gear) tooth, an involute cantilever clamped at the base
//!   circle, integrated over alpha in [-alpha_1, alpha_2] with
//!   h(alpha) = sin(alpha) + (alpha_2 - alpha) cos(alpha):
//!   - bending: 3 [1 + cos(a1) ((a2 - a) sin(a) - cos(a))]^2 (a2 - a) cos(a) / (2 E h^3)
//!   - shear:   1.2 (1 + nu) (a2 - a) cos(a) cos^2(a1) / (E h)
//!   - axial:   (a2 - a) cos(a) sin^2(a1) / (2 E h)
//! * fillet foundation after Sainsot et al. (2004):
//!   1/k_f = cos^2(a1)/E [L (u_f/S_f)^2 + M (u_f/S_f) + P (1 + Q tan^2(a1))],
//!   with u_f the distance from the root circle to the point where the line
//!   of action crosses the tooth centreline (radius r_b / cos(a1)),
//!   S_f = 2 r_f theta_f the root width, theta_f = alpha_2 (the flank is
//!   taken radial between the base and the root circle, as the paper's
//!   integrals clamp the tooth at the base circle) and h = r_f / r_int.
//!
//! The rack tooth: taken literally, "a gear of infinite radius" makes the
//! involute integrals diverge. We model it as what it is, a straight-flank
//! trapezoid cantilever (flank angle alpha_t, height h_a + h_f, thickness
//! pi m_t / 2 at the datum line) loaded at the contact height by the normal
//! force at the constant load angle alpha_t, and integrate the same bending,
//! shear and compression energies in closed form. Its foundation is the rack
//! bar, an elastic half-plane rather than a hub with a bore, so it uses the
//! half-plane coefficients of the same formula (Weber 1949, O'Donnell 1960,
//! as tabulated in the gear-compliance literature, e.g. Cornell 1981):
//! L* = 16.67/pi, M* = 2 (1 - nu), P* = 1.534, Q* = 0.4167.
//!
//! Slices: the face width is cut into N slices of width b/N; slice j is a
//! spur pair staggered along the line of action by z_j tan(beta_b). The
//! per-width pair stiffness k'(s) is tabulated once along the path of contact
//! (64 Simpson panels, quadratic within each panel) together with its
//! integral C(s). Each curve sample is the mean stiffness over its 1/M of
//! the mesh period, obtained exactly from C, so the period mean equals
//! (b / p_bt) C(path length) for every N and M.

use super::geometry::MateGeometry;
pub use super::stiffness_curve::StiffnessCurve;
use super::{GearDesign, Mate};
use crate::numeric::GaussLegendre;

/// Sainsot's polynomial fits: X = A/theta_f^2 + B h^2 + C h/theta_f + D/theta_f + E h + F.
const SAINSOT: [[f64; 6]; 4] = [
    [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
    [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
    [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],
    [
        -6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904,
    ],
];

/// Foundation coefficients (L, M, P, Q) of Sainsot's form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoundationCoefficients {
    pub l: f64,
    pub m: f64,
    pub p: f64,
    pub q: f64,
}

impl FoundationCoefficients {
    /// Sainsot et al. (2004) for a gear body with a bore:
    /// theta_f the half tooth angle at the root, h = r_f / r_int.
    pub fn sainsot(theta_f: f64, h: f64) -> Self {
        let eval = |c: &[f64; 6]| {
            c[0] / (theta_f * theta_f)
                + c[1] * h * h
                + c[2] * h / theta_f
                + c[3] / theta_f
                + c[4] * h
                + c[5]
        };
        Self {
            l: eval(&SAINSOT[0]),
            m: eval(&SAINSOT[1]),
            p: eval(&SAINSOT[2]),
            q: eval(&SAINSOT[3]),
        }
    }

    /// Elastic half-plane (Weber, O'Donnell): the rack bar under a tooth.
    pub fn half_plane(poisson_ratio: f64) -> Self {
        Self {
            l: 16.67 / std::f64::consts::PI,
            m: 2.0 * (1.0 - poisson_ratio),
            p: 1.534,
            q: 0.4167,
        }
    }

    /// Foundation compliance per unit width, m^2/N.
    pub fn compliance(&self, e: f64, load_angle: f64, u_f: f64, s_f: f64) -> f64 {
        let r = u_f / s_f;
        load_angle.cos().powi(2) / e
            * (self.l * r * r + self.m * r + self.p * (1.0 + self.q * load_angle.tan().powi(2)))
    }
}

/// Compliances of one tooth per unit face width (m^2/N): a force F spread
/// over width L deflects the tooth along the line of action by q F / L.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ToothCompliance {
    pub bending: f64,
    pub shear: f64,
    pub axial: f64,
    pub foundation: f64,
}

impl ToothCompliance {
    pub fn total(&self) -> f64 {
        self.bending + self.shear + self.axial + self.foundation
    }
}

/// Compliances of one tooth pair in contact at one point, per unit width.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PairCompliance {
    pub hertz: f64,
    pub pinion: ToothCompliance,
    pub mate: ToothCompliance,
}

impl PairCompliance {
    pub fn total(&self) -> f64 {
        self.hertz + self.pinion.total() + self.mate.total()
    }
    /// Pair stiffness per unit width, N/m per m.
    pub fn stiffness_per_width(&self) -> f64 {
        1.0 / self.total()
    }
}

/// An involute tooth as the PEM integrals see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InvoluteTooth {
    pub base_radius_m: f64,
    pub root_radius_m: f64,
    pub bore_radius_m: f64,
    /// Half tooth angle at the base circle, alpha_2.
    pub half_tooth_angle_base_rad: f64,
}

impl InvoluteTooth {
    /// Load angle alpha_1 for a contact at distance `s` from the tooth's own
    /// base tangent point: alpha_1 + alpha_2 is the roll angle s / r_b.
    pub fn load_angle(&self, s: f64) -> f64 {
        s / self.base_radius_m - self.half_tooth_angle_base_rad
    }

    /// The paper's integrals (Gauss-Legendre, 32 nodes: the integrands are
    /// smooth and the rule is exact to 1e-12 here, see the tests).
    pub fn compliance(&self, s: f64, e: f64, nu: f64) -> ToothCompliance {
        let a1 = self.load_angle(s);
        let a2 = self.half_tooth_angle_base_rad;
        let (sin1, cos1) = a1.sin_cos();
        let rule = GaussLegendre::order32();
        let (mut bend, mut shear, mut axial) = (0.0, 0.0, 0.0);
        // One pass over the nodes for the three integrals.
        let half = 0.5 * (a2 + a1);
        let mid = 0.5 * (a2 - a1);
        for (x, w) in rule.nodes_weights() {
            let a = mid + half * x;
            let (sa, ca) = a.sin_cos();
            let lever = (a2 - a) * ca;
            let h = sa + lever;
            let moment = 1.0 + cos1 * ((a2 - a) * sa - ca);
            bend += w * 3.0 * moment * moment * lever / (2.0 * h * h * h);
            shear += w * 1.2 * (1.0 + nu) * lever * cos1 * cos1 / h;
            axial += w * lever * sin1 * sin1 / (2.0 * h);
        }
        let scale = half / e;
        let theta_f = a2;
        let s_f = 2.0 * self.root_radius_m * theta_f;
        let u_f = self.base_radius_m / cos1 - self.root_radius_m;
        let coeffs =
            FoundationCoefficients::sainsot(theta_f, self.root_radius_m / self.bore_radius_m);
        ToothCompliance {
            bending: bend * scale,
            shear: shear * scale,
            axial: axial * scale,
            foundation: coeffs.compliance(e, a1, u_f, s_f),
        }
    }
}

/// A rack tooth: straight-flank trapezoid cantilever on a half-plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RackTooth {
    /// Flank angle (transverse pressure angle).
    pub flank_angle_rad: f64,
    /// Half thickness at the root line.
    pub root_half_thickness_m: f64,
    /// Height of the datum line above the root line (h_f).
    pub datum_height_m: f64,
    /// Tooth height h_a + h_f.
    pub height_m: f64,
}

impl RackTooth {
    /// Half thickness at height `y` above the root line.
    pub fn half_thickness(&self, y: f64) -> f64 {
        self.root_half_thickness_m - y * self.flank_angle_rad.tan()
    }

    /// Closed-form compliances for a contact at height `y_c` above the root.
    ///
    /// With w(y) = w0 - y tan(a), the bending moment per unit force at height
    /// y is cos(a) (u_f - y), u_f = y_c - w(y_c) tan(a) the height where the
    /// line of action crosses the centreline. Then per unit width
    /// q_b = 3 cos^2(a)/(2E) int (u_f - y)^2 / w^3 dy,
    /// q_s = 1.2 (1 + nu) cos^2(a)/E int dy / w,
    /// q_a = sin^2(a)/(2E) int dy / w, all over 0..y_c, and with u = w,
    /// c = w0 - u_f tan(a): int (u_f - y)^2/w^3 dy = [ln u + 2c/u - c^2/(2u^2)] / tan^3(a)
    /// between w(y_c) and w0; int dy / w = ln(w0 / w(y_c)) / tan(a).
    pub fn compliance(&self, y_c: f64, e: f64, nu: f64) -> ToothCompliance {
        let a = self.flank_angle_rad;
        let t = a.tan();
        let (sa, ca) = a.sin_cos();
        let w0 = self.root_half_thickness_m;
        let wc = self.half_thickness(y_c);
        let u_f = self.crossing_height(y_c);
        let c = w0 - u_f * t;
        let antiderivative = |u: f64| u.ln() + 2.0 * c / u - c * c / (2.0 * u * u);
        let int_bend = (antiderivative(w0) - antiderivative(wc)) / (t * t * t);
        let int_inv_w = (w0 / wc).ln() / t;
        let foundation = FoundationCoefficients::half_plane(nu).compliance(e, a, u_f, 2.0 * w0);
        ToothCompliance {
            bending: 3.0 * ca * ca / (2.0 * e) * int_bend,
            shear: 1.2 * (1.0 + nu) * ca * ca / e * int_inv_w,
            axial: sa * sa / (2.0 * e) * int_inv_w,
            foundation,
        }
    }

    /// Height above the root where the line of action through a contact at
    /// `y_c` crosses the tooth centreline (u_f of the foundation term).
    pub fn crossing_height(&self, y_c: f64) -> f64 {
        y_c - self.half_thickness(y_c) * self.flank_angle_rad.tan()
    }
}

/// Number of Simpson panels of the per-width stiffness table along the path.
const TABLE_PANELS: usize = 64;

/// Per-width pair stiffness along the path of contact, tabulated once per
/// design, and the slicing that turns it into the helical mesh stiffness.
#[derive(Debug, Clone)]
pub struct MeshStiffness {
    path_start_m: f64,
    path_length_m: f64,
    base_pitch_m: f64,
    face_width_m: f64,
    /// Stagger along the line of action across the whole face, b tan(beta_b).
    face_stagger_m: f64,
    panel_m: f64,
    /// k' at panel ends (TABLE_PANELS + 1) and mid-points (TABLE_PANELS), N/m per m.
    nodes: Vec<f64>,
    mids: Vec<f64>,
    /// C at panel ends: integral of k' from the path start, N/m.
    cumulative: Vec<f64>,
    pinion: InvoluteTooth,
    mate: MateTooth,
    youngs_modulus_pa: f64,
    poisson_ratio: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum MateTooth {
    Rack {
        tooth: RackTooth,
        pitch_point_m: f64,
        sin_alpha_t: f64,
        datum_offset_m: f64,
    },
    Gear {
        tooth: InvoluteTooth,
        line_length_m: f64,
    },
}

impl MeshStiffness {
    /// Build the per-width table for a design (about 2 x 129 PEM evaluations).
    pub fn new(design: &GearDesign) -> Self {
        let g = design.geometry();
        let pinion = InvoluteTooth {
            base_radius_m: g.base_radius_m,
            root_radius_m: g.root_radius_m,
            bore_radius_m: design.bore_radius_m,
            half_tooth_angle_base_rad: g.half_tooth_angle_base_rad,
        };
        let mate = match (&design.mate, &g.mate) {
            (
                Mate::Rack,
                MateGeometry::Rack {
                    addendum_m,
                    dedendum_m,
                    root_half_thickness_m,
                    ..
                },
            ) => MateTooth::Rack {
                tooth: RackTooth {
                    flank_angle_rad: g.transverse_pressure_angle_rad,
                    root_half_thickness_m: *root_half_thickness_m,
                    datum_height_m: *dedendum_m,
                    height_m: addendum_m + dedendum_m,
                },
                pitch_point_m: g.pitch_point_m,
                sin_alpha_t: g.transverse_pressure_angle_rad.sin(),
                datum_offset_m: design.profile_shift * design.normal_module_m,
            },
            (
                Mate::Gear { .. },
                MateGeometry::Gear {
                    base_radius_m,
                    root_radius_m,
                    half_tooth_angle_base_rad,
                    ..
                },
            ) => {
                // The mate's hub is scaled like the pinion's: same r_f / r_int.
                let h = g.root_radius_m / design.bore_radius_m;
                MateTooth::Gear {
                    tooth: InvoluteTooth {
                        base_radius_m: *base_radius_m,
                        root_radius_m: *root_radius_m,
                        bore_radius_m: root_radius_m / h,
                        half_tooth_angle_base_rad: *half_tooth_angle_base_rad,
                    },
                    line_length_m: g.mate_line_length_m.expect("gear mates have a line length"),
                }
            }
            _ => unreachable!("geometry is derived from the design's mate"),
        };
        let mut model = MeshStiffness {
            path_start_m: g.path_start_m,
            path_length_m: g.path_length_m(),
            base_pitch_m: g.transverse_base_pitch_m,
            face_width_m: design.face_width_m,
            face_stagger_m: design.face_width_m * g.base_helix_angle_rad.tan(),
            panel_m: g.path_length_m() / TABLE_PANELS as f64,
            nodes: Vec::with_capacity(TABLE_PANELS + 1),
            mids: Vec::with_capacity(TABLE_PANELS),
            cumulative: Vec::with_capacity(TABLE_PANELS + 1),
            pinion,
            mate,
            youngs_modulus_pa: design.youngs_modulus_pa,
            poisson_ratio: design.poisson_ratio,
        };
        let h = model.panel_m;
        let start = model.path_start_m;
        model.nodes = (0..=TABLE_PANELS)
            .map(|i| {
                model
                    .pair_compliance(start + h * i as f64)
                    .stiffness_per_width()
            })
            .collect();
        model.mids = (0..TABLE_PANELS)
            .map(|i| {
                model
                    .pair_compliance(start + h * (i as f64 + 0.5))
                    .stiffness_per_width()
            })
            .collect();
        let mut c = 0.0;
        model.cumulative.push(0.0);
        for i in 0..TABLE_PANELS {
            c += h / 6.0 * (model.nodes[i] + 4.0 * model.mids[i] + model.nodes[i + 1]);
            model.cumulative.push(c);
        }
        model
    }

    /// Compliances of one tooth pair in contact at `s` (absolute, from the
    /// pinion's base tangent point), evaluated directly by the PEM.
    pub fn pair_compliance(&self, s: f64) -> PairCompliance {
        let (e, nu) = (self.youngs_modulus_pa, self.poisson_ratio);
        let hertz = 4.0 * (1.0 - nu * nu) / (std::f64::consts::PI * e);
        let pinion = self.pinion.compliance(s, e, nu);
        let mate = match &self.mate {
            MateTooth::Rack {
                tooth,
                pitch_point_m,
                sin_alpha_t,
                datum_offset_m,
            } => {
                // Height above the rack root: the datum line is x m_n beyond
                // the rolling line; towards the pinion centre is up.
                let y_c = tooth.datum_height_m + datum_offset_m + (pitch_point_m - s) * sin_alpha_t;
                tooth.compliance(y_c, e, nu)
            }
            MateTooth::Gear {
                tooth,
                line_length_m,
            } => tooth.compliance(line_length_m - s, e, nu),
        };
        PairCompliance {
            hertz,
            pinion,
            mate,
        }
    }

    /// Height above the rack root of a contact at `s` (rack mates only).
    pub fn rack_contact_height(&self, s: f64) -> Option<f64> {
        match &self.mate {
            MateTooth::Rack {
                tooth,
                pitch_point_m,
                sin_alpha_t,
                datum_offset_m,
            } => Some(tooth.datum_height_m + datum_offset_m + (pitch_point_m - s) * sin_alpha_t),
            MateTooth::Gear { .. } => None,
        }
    }

    pub fn path_start_m(&self) -> f64 {
        self.path_start_m
    }
    pub fn path_length_m(&self) -> f64 {
        self.path_length_m
    }

    /// Tabulated per-width pair stiffness at `u` metres past the path start
    /// (zero outside the path), N/m per m.
    pub fn per_width_at(&self, u: f64) -> f64 {
        if !(0.0..=self.path_length_m).contains(&u) {
            return 0.0;
        }
        let (i, t) = self.panel(u);
        let (k0, km, k1) = (self.nodes[i], self.mids[i], self.nodes[i + 1]);
        k0 * (2.0 * t - 1.0) * (t - 1.0) + km * 4.0 * t * (1.0 - t) + k1 * t * (2.0 * t - 1.0)
    }

    /// Integral of the per-width stiffness from the path start to `u`
    /// (clamped to the path), N/m.
    #[inline]
    pub fn cumulative_at(&self, u: f64) -> f64 {
        if u <= 0.0 {
            return 0.0;
        }
        if u >= self.path_length_m {
            return self.cumulative[TABLE_PANELS];
        }
        let (i, t) = self.panel(u);
        let (k0, km, k1) = (self.nodes[i], self.mids[i], self.nodes[i + 1]);
        let t2 = t * t;
        let t3 = t2 * t;
        self.cumulative[i]
            + self.panel_m
                * (k0 * (2.0 * t3 / 3.0 - 1.5 * t2 + t)
                    + km * (2.0 * t2 - 4.0 * t3 / 3.0)
                    + k1 * (2.0 * t3 / 3.0 - 0.5 * t2))
    }

    #[inline]
    fn panel(&self, u: f64) -> (usize, f64) {
        let x = u / self.panel_m;
        let i = (x as usize).min(TABLE_PANELS - 1);
        (i, x - i as f64)
    }

    /// Exact period-mean mesh stiffness, (b / p_bt) times the integral of the
    /// per-width stiffness along the path of contact, N/m.
    pub fn mean_n_per_m(&self) -> f64 {
        self.face_width_m / self.base_pitch_m * self.cumulative[TABLE_PANELS]
    }

    /// Mesh stiffness of the whole face in the limit of infinitely many
    /// slices, at a mesh phase (0..1), N/m.
    pub fn continuous_face_at(&self, mesh_phase: f64) -> f64 {
        let phase = mesh_phase.rem_euclid(1.0);
        let (n_lo, n_hi) = self.pair_range(phase, phase, self.face_stagger_m);
        let mut sum = 0.0;
        for n in n_lo..=n_hi {
            let lead = (phase + n as f64) * self.base_pitch_m;
            if self.face_stagger_m > 1e-12 * self.base_pitch_m {
                sum += (self.cumulative_at(lead) - self.cumulative_at(lead - self.face_stagger_m))
                    / self.face_stagger_m;
            } else {
                sum += self.per_width_at(lead);
            }
        }
        sum * self.face_width_m
    }

    /// Range of tooth-pair indices n whose contact lines can touch the path
    /// for phases in [lo, hi] and stagger up to `stagger`.
    fn pair_range(&self, lo: f64, hi: f64, stagger: f64) -> (i64, i64) {
        let p = self.base_pitch_m;
        let n_lo = (-hi - 1.0).floor() as i64;
        let n_hi = ((self.path_length_m + stagger) / p - lo + 1.0).ceil() as i64;
        (n_lo, n_hi)
    }

    /// The mesh stiffness curve over one mesh period by slice integration:
    /// `slices` slices across the face, `positions` samples per period, each
    /// the mean over its 1/positions of the period.
    pub fn curve(&self, slices: usize, positions: usize) -> StiffnessCurve {
        let slices = slices.max(1);
        let positions = positions.max(2);
        let p = self.base_pitch_m;
        let ds = p / positions as f64;
        let dz = self.face_width_m / slices as f64;
        let stagger_per_slice = self.face_stagger_m / slices as f64;
        let mut samples = vec![0.0; positions];
        for (m, sample) in samples.iter_mut().enumerate() {
            let lo = m as f64 * ds;
            let mut sum = 0.0;
            for j in 0..slices {
                let offset = (j as f64 + 0.5) * stagger_per_slice;
                let a0 = lo - offset;
                // Pairs whose interval [a0 + n p, a0 + n p + ds] meets the path.
                let n_lo = ((-a0 - ds) / p).floor() as i64;
                let n_hi = ((self.path_length_m - a0) / p).ceil() as i64;
                for n in n_lo..=n_hi {
                    let a = a0 + n as f64 * p;
                    sum += self.cumulative_at(a + ds) - self.cumulative_at(a);
                }
            }
            *sample = sum * dz / ds;
        }
        StiffnessCurve::new(slices, samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gear::geometry::involute;
    use crate::gear::iso6336::{iso6336, Iso6336Reading};
    use crate::gear::{GearSpec, PAPER_BORE_TO_PITCH_RATIO};
    use crate::numeric::simpson;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Direct Euler-Bernoulli/Timoshenko beam integration of an involute
    /// tooth in Cartesian coordinates, independent of the alpha
    /// parametrisation: the flank point at radius rho sits at polar angle
    /// psi = alpha_2 - inv(alpha_rho) from the centreline, so
    /// y = rho cos(psi), half thickness w = rho sin(psi). The load angle is
    /// the pressure angle at the contact minus the contact's polar angle.
    fn beam_compliance(tooth: &InvoluteTooth, s: f64, e: f64, nu: f64) -> (f64, f64, f64) {
        let rb = tooth.base_radius_m;
        let a2 = tooth.half_tooth_angle_base_rad;
        let profile = |rho: f64| {
            let alpha_rho = (rb / rho).min(1.0).acos();
            let psi = a2 - involute(alpha_rho);
            (rho * psi.cos(), rho * psi.sin())
        };
        let rho_c = (rb * rb + s * s).sqrt();
        let alpha_c = (rb / rho_c).acos();
        let (y_c, w_c) = profile(rho_c);
        let a1 = alpha_c - (a2 - involute(alpha_c));
        let (s1, c1) = a1.sin_cos();
        let n = 200_000;
        let (mut qb, mut qs, mut qa) = (0.0, 0.0, 0.0);
        let mut prev = profile(rb);
        for i in 1..=n {
            // Cluster points near the base circle where dy/drho is singular.
            let t = i as f64 / n as f64;
            let rho = rb + (rho_c - rb) * t * t;
            let cur = profile(rho);
            let dy = cur.0 - prev.0;
            let y = 0.5 * (cur.0 + prev.0);
            let w = 0.5 * (cur.1 + prev.1);
            let moment = c1 * (y_c - y) - s1 * w_c;
            qb += 12.0 * moment * moment / (e * (2.0 * w).powi(3)) * dy;
            qs += 1.2 * 2.0 * (1.0 + nu) * c1 * c1 / (e * 2.0 * w) * dy;
            qa += s1 * s1 / (e * 2.0 * w) * dy;
            prev = cur;
        }
        (qb, qs, qa)
    }

    #[test]
    fn involute_compliances_match_direct_beam_integration() {
        for design in [GearDesign::paper(), GearDesign::paper_rack()] {
            let model = MeshStiffness::new(&design);
            let g = design.geometry();
            for frac in [0.0, 0.3, 0.5, 0.8, 1.0] {
                let s = g.path_start_m + frac * g.path_length_m();
                let pem =
                    model
                        .pinion
                        .compliance(s, design.youngs_modulus_pa, design.poisson_ratio);
                let (qb, qs, qa) = beam_compliance(
                    &model.pinion,
                    s,
                    design.youngs_modulus_pa,
                    design.poisson_ratio,
                );
                assert!(
                    rel(pem.bending, qb) < 1e-4,
                    "bending at {frac}: {} vs {qb}",
                    pem.bending
                );
                assert!(
                    rel(pem.shear, qs) < 1e-4,
                    "shear at {frac}: {} vs {qs}",
                    pem.shear
                );
                assert!(
                    rel(pem.axial, qa) < 1e-4,
                    "axial at {frac}: {} vs {qa}",
                    pem.axial
                );
            }
        }
    }

    #[test]
    fn rack_closed_form_matches_numerical_integration() {
        let design = GearDesign::paper_rack();
        let model = MeshStiffness::new(&design);
        let MateTooth::Rack { tooth, .. } = model.mate else {
            panic!("rack mate")
        };
        let (e, nu) = (design.youngs_modulus_pa, design.poisson_ratio);
        let a = tooth.flank_angle_rad;
        let (sa, ca) = a.sin_cos();
        for frac in [0.05, 0.4, 0.7, 0.95] {
            let y_c = frac * tooth.height_m;
            let wc = tooth.half_thickness(y_c);
            let closed = tooth.compliance(y_c, e, nu);
            // The moment of the normal force about the section at height y.
            let moment = |y: f64| ca * (y_c - y) - sa * wc;
            let qb = simpson(0.0, y_c, 4000, |y| {
                12.0 * moment(y).powi(2) / (e * (2.0 * tooth.half_thickness(y)).powi(3))
            });
            let qs = simpson(0.0, y_c, 4000, |y| {
                1.2 * 2.0 * (1.0 + nu) * ca * ca / (e * 2.0 * tooth.half_thickness(y))
            });
            let qa = simpson(0.0, y_c, 4000, |y| {
                sa * sa / (e * 2.0 * tooth.half_thickness(y))
            });
            assert!(rel(closed.bending, qb) < 1e-9, "{} vs {qb}", closed.bending);
            assert!(rel(closed.shear, qs) < 1e-9);
            assert!(rel(closed.axial, qa) < 1e-9);
        }
    }

    #[test]
    fn rack_contact_runs_from_tip_to_the_pinion_tip_contact() {
        let design = GearDesign::paper_rack();
        let model = MeshStiffness::new(&design);
        let g = design.geometry();
        let h_top = model.rack_contact_height(g.path_start_m).unwrap();
        let rack_height = 2.25 * design.normal_module_m;
        assert!(
            (h_top - rack_height).abs() < 1e-12,
            "contact starts at the rack tip"
        );
        // At the pitch point the contact is on the rack datum line (h_f above the root).
        let h_pitch = model.rack_contact_height(g.pitch_point_m).unwrap();
        assert!((h_pitch - 1.25 * design.normal_module_m).abs() < 1e-12);
        let h_end = model.rack_contact_height(g.path_end_m).unwrap();
        assert!(h_end > 0.0 && h_end < h_pitch);
    }

    #[test]
    fn compliances_are_positive_along_the_path() {
        for design in [GearDesign::paper(), GearDesign::paper_rack()] {
            let model = MeshStiffness::new(&design);
            let g = design.geometry();
            for i in 0..=50 {
                let s = g.path_start_m + g.path_length_m() * i as f64 / 50.0;
                let c = model.pair_compliance(s);
                for t in [c.pinion, c.mate] {
                    assert!(
                        t.bending > 0.0 && t.shear > 0.0 && t.axial >= 0.0 && t.foundation > 0.0,
                        "{c:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn table_reproduces_direct_pem_evaluation() {
        for design in [GearDesign::paper(), GearDesign::paper_rack()] {
            let model = MeshStiffness::new(&design);
            for i in 0..97 {
                let u = model.path_length_m() * (i as f64 + 0.37) / 97.0;
                let direct = model
                    .pair_compliance(model.path_start_m() + u)
                    .stiffness_per_width();
                let err = rel(model.per_width_at(u), direct);
                // Quadratic on 64 panels: interpolation error ~ (h/L)^3, about 1e-7.
                assert!(err < 1e-6, "at {u}: relative error {err}");
            }
            assert_eq!(model.per_width_at(-1e-9), 0.0);
            assert_eq!(model.per_width_at(model.path_length_m() + 1e-9), 0.0);
        }
    }

    /// Period mean = (b / p_bt) * integral of k' along the path, whatever N;
    /// the integral here is a fine Simpson rule on the direct PEM, not the table.
    #[test]
    fn mean_is_independent_of_slices_and_equals_the_path_integral() {
        for design in [GearDesign::paper(), GearDesign::paper_rack()] {
            let model = MeshStiffness::new(&design);
            let g = design.geometry();
            let integral = simpson(g.path_start_m, g.path_end_m, 2000, |s| {
                model.pair_compliance(s).stiffness_per_width()
            });
            let want = design.face_width_m / g.transverse_base_pitch_m * integral;
            assert!(
                rel(model.mean_n_per_m(), want) < 1e-9,
                "{} vs {want}",
                model.mean_n_per_m()
            );
            for slices in [1, 7, 20, 50, 200] {
                for positions in [64, 256, 1000] {
                    let c = model.curve(slices, positions);
                    assert!(
                        rel(c.mean_n_per_m, want) < 1e-9,
                        "N={slices} M={positions}: {}",
                        c.mean_n_per_m
                    );
                }
            }
        }
    }

    #[test]
    fn ripple_converges_to_the_continuous_face_limit() {
        let design = GearDesign::paper_rack();
        let model = MeshStiffness::new(&design);
        let positions = 512;
        let exact: Vec<f64> = (0..positions)
            .map(|m| model.continuous_face_at((m as f64 + 0.5) / positions as f64))
            .collect();
        let lo = exact.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = exact.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let ripple_limit = (hi - lo) / model.mean_n_per_m();
        let mut errors = Vec::new();
        for slices in [5, 10, 20, 40, 80, 160] {
            let c = model.curve(slices, positions);
            let max_dev = c
                .samples_n_per_m()
                .iter()
                .zip(&exact)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                / c.mean_n_per_m;
            errors.push((slices, (c.ripple() - ripple_limit).abs(), max_dev));
        }
        let eps_alpha = design.geometry().eps_alpha;
        for &(slices, _, max_dev) in &errors {
            // N slices differ from the continuous face by at most one slice's
            // entry and one exit step, each about k' b/N over the mean
            // k' b eps_alpha: 2 / (N eps_alpha).
            assert!(max_dev < 2.0 / (slices as f64 * eps_alpha), "{errors:?}");
        }
        let (_, ripple_err, curve_err) = *errors.last().unwrap();
        assert!(ripple_err < 0.01 && curve_err < 0.01, "{errors:?}");
    }

    #[test]
    fn spur_gear_is_independent_of_slicing_and_alternates_single_and_double_contact() {
        let mut spec: GearSpec = GearDesign::paper_rack().spec();
        spec.helix_deg = 0.0;
        spec.bore_radius_mm = None;
        let design = GearDesign::new(&spec).unwrap();
        assert!(
            (design.bore_radius_m - PAPER_BORE_TO_PITCH_RATIO * design.geometry().pitch_radius_m)
                .abs()
                < 1e-15
        );
        let model = MeshStiffness::new(&design);
        let a = model.curve(1, 200);
        let b = model.curve(37, 200);
        for (x, y) in a.samples_n_per_m().iter().zip(b.samples_n_per_m()) {
            assert!(rel(*x, *y) < 1e-12);
        }
        // 1 < eps_alpha < 2: the double-contact stretch carries about twice the single.
        let eps = design.geometry().eps_alpha;
        assert!(eps > 1.0 && eps < 2.0);
        assert!(
            a.max_n_per_m / a.min_n_per_m > 1.6,
            "{} {}",
            a.max_n_per_m,
            a.min_n_per_m
        );
        // A helical face with eps_beta ~ 1.5 smooths most of that out.
        assert!(
            MeshStiffness::new(&GearDesign::paper_rack())
                .curve(50, 200)
                .ripple()
                < 0.5 * a.ripple()
        );
    }

    #[test]
    fn stiffness_lookup_interpolates_and_wraps() {
        let c = MeshStiffness::new(&GearDesign::paper_rack()).curve(50, 256);
        for m in [0, 17, 255] {
            assert!(rel(c.stiffness_at(c.phase_of(m)), c.samples_n_per_m()[m]) < 1e-12);
        }
        assert!(rel(c.stiffness_at(0.3), c.stiffness_at(1.3)) < 1e-12);
        assert!(rel(c.stiffness_at(-0.7), c.stiffness_at(0.3)) < 1e-12);
        // Between two samples the lookup lies between them.
        let (lo, hi) = (c.samples_n_per_m()[10], c.samples_n_per_m()[11]);
        let mid = c.stiffness_at((11.0) / 256.0);
        assert!(mid >= lo.min(hi) - 1e-6 && mid <= lo.max(hi) + 1e-6);
        assert!((mid - 0.5 * (lo + hi)).abs() < 1e-6 * lo);
        // The same numbers to the bit as the lookup by the standard
        // library's floor and rem_euclid, at phases of either sign, on and
        // between samples, at whole numbers, beyond 2^52 and not finite.
        let reference = |phase: f64| {
            let s = c.samples_n_per_m();
            let n = s.len();
            let x = (phase - phase.floor()) * n as f64 - 0.5;
            let xf = x.floor();
            let t = x - xf;
            let i = (xf as i64).rem_euclid(n as i64) as usize;
            let j = if i + 1 == n { 0 } else { i + 1 };
            s[i] * (1.0 - t) + s[j] * t
        };
        let mut phases = vec![0.0, -0.0, 1.0, -1.0, 3.0, 1e16, -1e16, 0.5 / 256.0];
        phases.extend((0..20_000).map(|k| (k as f64 - 10_000.0) * 0.001_953_125 * 1.37));
        phases.extend((0..512).map(|k| k as f64 / 512.0));
        for p in phases {
            assert_eq!(c.stiffness_at(p).to_bits(), reference(p).to_bits(), "{p}");
        }
        assert!(c.stiffness_at(f64::NAN).is_nan() && reference(f64::NAN).is_nan());
    }

    /// The rack mesh: MODEL.md expects a PEM mean near 6e8 N/m; the PEM and
    /// ISO 6336, two independent methods, agree within a few percent as the
    /// paper found for its reading.
    #[test]
    fn rack_mesh_mean_is_near_6e8_and_agrees_with_iso() {
        let design = GearDesign::paper_rack();
        let mean = MeshStiffness::new(&design).mean_n_per_m();
        assert!(rel(mean, 6.0e8) < 0.10, "{mean}");
        let iso = iso6336(&design, Iso6336Reading::ISO).mesh_n_per_m;
        assert!(rel(mean, iso) < 0.05, "{mean} vs {iso}");
    }

    /// The paper's own bore is unknown. Its value 5.0925e8 N/m must lie in
    /// the span our model gives for the plausible bores of this pinion: from
    /// the Table 3 annulus / a shaft for the 200 W motor's rated torque (r_int
    /// = 8 mm) to a 25 mm catalogue bore (12.5 mm). The mean falls as the
    /// bore shrinks (more body between the tooth and the clamped shaft).
    #[test]
    fn papers_mean_lies_within_the_span_of_plausible_bores() {
        let mean_at = |bore_mm: f64| {
            let mut spec = GearDesign::paper().spec();
            spec.bore_radius_mm = Some(bore_mm);
            MeshStiffness::new(&GearDesign::new(&spec).unwrap()).mean_n_per_m()
        };
        let (small, large) = (mean_at(8.0), mean_at(12.5));
        assert!(small < 5.0925e8 && 5.0925e8 < large, "{small} .. {large}");
        let mut last = 0.0;
        for bore in [6.0, 8.0, 10.0, 12.0, 14.0, 16.0] {
            let m = mean_at(bore);
            assert!(m > last, "mean must rise with the bore");
            last = m;
        }
    }

    #[test]
    fn foundation_coefficients_by_hand() {
        // theta_f = 0.07007 rad, h = 3.6660 (Table 1 pinion, r_int = 8 mm)
        let c = FoundationCoefficients::sainsot(0.070066, 3.6660);
        // P = -50.952e-5/theta^2 + 0.1855 h^2 + 0.0538e-4 h/theta + 0.0533/theta + 0.2895 h + 0.9236
        let p = -50.952e-5 / 0.070066f64.powi(2)
            + 185.5e-3 * 3.666f64.powi(2)
            + 0.0538e-4 * 3.666 / 0.070066
            + 53.3e-3 / 0.070066
            + 0.2895 * 3.666
            + 0.9236;
        assert!(rel(c.p, p) < 1e-4, "{} vs {p}", c.p);
        assert!(rel(c.p, 5.134) < 1e-3, "{}", c.p);
        let half = FoundationCoefficients::half_plane(0.25);
        assert!(rel(half.l, 5.3062) < 1e-4);
    }
}
