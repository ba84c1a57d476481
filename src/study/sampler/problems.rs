//! Standard test problems with known optima, for the samplers' tests and
//! benchmark: Branin (Dixon and Szego 1978), Hartmann-6, a constrained
//! problem of Gramacy et al. (2016), and ZDT1 and ZDT2 (Zitzler, Deb and
//! Thiele 2000) for two objectives, with the 2-D hypervolume.

use super::adaptive::{Dim, Observed, Space};

/// A problem: its space, its evaluation and what is known of its optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Problem {
    /// 2-D, min 0.397887 at (-pi, 12.275), (pi, 2.275), (9.42478, 2.475).
    Branin,
    /// 6-D on [0, 1]^6, min -3.32237 at
    /// (0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573).
    Hartmann6,
    /// min x1 + x2 on [0, 1]^2 subject to
    /// c1 = 1.5 - x1 - 2 x2 - 0.5 sin(2 pi (x1^2 - 2 x2)) <= 0 and
    /// c2 = x1^2 + x2^2 - 1.5 <= 0: min 0.5998 at (0.1954, 0.4044).
    Gramacy,
    /// 30-D on [0, 1]^30, two objectives, convex front f2 = 1 - sqrt(f1).
    Zdt1,
    /// 30-D on [0, 1]^30, two objectives, concave front f2 = 1 - f1^2.
    Zdt2,
}

/// The reference point of the ZDT hypervolumes.
pub const ZDT_REFERENCE: [f64; 2] = [1.1, 1.1];

impl Problem {
    pub const ALL: [Problem; 5] = [
        Problem::Branin,
        Problem::Hartmann6,
        Problem::Gramacy,
        Problem::Zdt1,
        Problem::Zdt2,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Problem::Branin => "branin",
            Problem::Hartmann6 => "hartmann6",
            Problem::Gramacy => "gramacy",
            Problem::Zdt1 => "zdt1",
            Problem::Zdt2 => "zdt2",
        }
    }

    pub fn by_name(name: &str) -> Option<Problem> {
        Problem::ALL.into_iter().find(|p| p.name() == name)
    }

    pub fn space(self) -> Space {
        let unit = |n: usize| Space {
            dims: (0..n)
                .map(|_| Dim::Float {
                    lo: 0.0,
                    hi: 1.0,
                    log: false,
                })
                .collect(),
        };
        match self {
            Problem::Branin => Space {
                dims: vec![
                    Dim::Float {
                        lo: -5.0,
                        hi: 10.0,
                        log: false,
                    },
                    Dim::Float {
                        lo: 0.0,
                        hi: 15.0,
                        log: false,
                    },
                ],
            },
            Problem::Hartmann6 => unit(6),
            Problem::Gramacy => unit(2),
            Problem::Zdt1 | Problem::Zdt2 => unit(30),
        }
    }

    pub fn objectives(self) -> usize {
        match self {
            Problem::Zdt1 | Problem::Zdt2 => 2,
            _ => 1,
        }
    }

    /// The best value (single objective) or the true front's hypervolume
    /// from [`ZDT_REFERENCE`] (two objectives).
    pub fn optimum(self) -> f64 {
        match self {
            Problem::Branin => 0.397_887_357_729_738,
            Problem::Hartmann6 => -3.322_368_011_415_51,
            Problem::Gramacy => 0.599_8,
            // 1.1^2 minus the area above the front inside the box:
            // ZDT1: 0.1 + 2/3 + 0.11; ZDT2: 0.1 + 1/3 + 0.11.
            Problem::Zdt1 => 0.1 + 2.0 / 3.0 + 0.11,
            Problem::Zdt2 => 0.1 + 1.0 / 3.0 + 0.11,
        }
    }

    /// The objectives and constraint violation at x.
    pub fn evaluate(self, x: &[f64]) -> Observed {
        let (values, margins) = match self {
            Problem::Branin => {
                let (x1, x2) = (x[0], x[1]);
                let pi = std::f64::consts::PI;
                let (b, c, t) = (5.1 / (4.0 * pi * pi), 5.0 / pi, 1.0 / (8.0 * pi));
                let f =
                    (x2 - b * x1 * x1 + c * x1 - 6.0).powi(2) + 10.0 * (1.0 - t) * x1.cos() + 10.0;
                (vec![f], vec![])
            }
            Problem::Hartmann6 => (vec![hartmann6(x)], vec![]),
            Problem::Gramacy => {
                let (x1, x2) = (x[0], x[1]);
                let c1 = 1.5
                    - x1
                    - 2.0 * x2
                    - 0.5 * (std::f64::consts::TAU * (x1 * x1 - 2.0 * x2)).sin();
                let c2 = x1 * x1 + x2 * x2 - 1.5;
                (vec![x1 + x2], vec![c1, c2])
            }
            Problem::Zdt1 | Problem::Zdt2 => {
                let n = x.len();
                let g = 1.0 + 9.0 * x[1..].iter().sum::<f64>() / (n - 1) as f64;
                let f1 = x[0];
                let r = f1 / g;
                let f2 = if self == Problem::Zdt1 {
                    g * (1.0 - r.sqrt())
                } else {
                    g * (1.0 - r * r)
                };
                (vec![f1, f2], vec![])
            }
        };
        Observed {
            x: x.to_vec(),
            values: Some(values),
            violation: margins.iter().map(|m| m.max(0.0)).sum(),
            margins,
        }
    }
}

fn hartmann6(x: &[f64]) -> f64 {
    const ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const P: [[f64; 6]; 4] = [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ];
    -(0..4)
        .map(|i| {
            let s: f64 = (0..6).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            ALPHA[i] * (-s).exp()
        })
        .sum::<f64>()
}

/// The hypervolume of a set of 2-objective points (minimised) dominated
/// inside the box up to `reference`; points outside it add nothing.
pub fn hypervolume_2d(points: &[[f64; 2]], reference: [f64; 2]) -> f64 {
    let mut p: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|q| q[0] < reference[0] && q[1] < reference[1])
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut hv = 0.0;
    let mut best_f2 = reference[1];
    for q in p {
        if q[1] < best_f2 {
            hv += (reference[0] - q[0]) * (best_f2 - q[1]);
            best_f2 = q[1];
        }
    }
    hv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_known_optima_evaluate_to_the_stated_values() {
        let v = |p: Problem, x: &[f64]| p.evaluate(x).values.unwrap()[0];
        for x in [
            [-std::f64::consts::PI, 12.275],
            [std::f64::consts::PI, 2.275],
            [9.42478, 2.475],
        ] {
            assert!((v(Problem::Branin, &x) - Problem::Branin.optimum()).abs() < 1e-5);
        }
        let h = [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573];
        assert!((v(Problem::Hartmann6, &h) - Problem::Hartmann6.optimum()).abs() < 1e-5);
        let g = Problem::Gramacy.evaluate(&[0.1954, 0.4044]);
        assert!((g.values.unwrap()[0] - 0.5998).abs() < 1e-4);
        assert!(g.violation < 1e-3, "{}", g.violation);
    }

    #[test]
    fn the_true_fronts_have_the_stated_hypervolume() {
        for p in [Problem::Zdt1, Problem::Zdt2] {
            // On the front every x_i (i >= 2) is 0.
            let front: Vec<[f64; 2]> = (0..=20_000)
                .map(|k| {
                    let mut x = vec![0.0; 30];
                    x[0] = k as f64 / 20_000.0;
                    let v = p.evaluate(&x).values.unwrap();
                    [v[0], v[1]]
                })
                .collect();
            let hv = hypervolume_2d(&front, ZDT_REFERENCE);
            assert!((hv - p.optimum()).abs() < 1e-3, "{p:?}: {hv}");
        }
    }
}
