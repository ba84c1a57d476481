//! What an adaptive sampler sees and returns: the varying parameters as
//! [`Dim`]s, the finished trials as [`Observed`] points (objectives to be
//! minimised, a constraint violation, or failed), and the [`Sampler`]
//! trait: n new points from the history and a generator seeded for the
//! batch. Pure: no I/O, no clock, and no global state but the replay memo
//! of [`super::memo`], which changes the cost of a call and never its
//! result, so a batch is a function of the seed and the history alone.

use super::Rng;
use crate::study::param::Param;

/// One varying parameter as an adaptive sampler sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// A float in [lo, hi], uniform or log-uniform (lo > 0 when log).
    Float { lo: f64, hi: f64, log: bool },
    /// An integer in [lo, hi], both included.
    Int { lo: i64, hi: i64 },
    /// One of these values, as unordered categories.
    Choice(Vec<f64>),
}

impl Dim {
    /// The dimension of a parameter that varies (`None` when it is fixed).
    pub fn of(p: &Param) -> Option<Dim> {
        match p {
            Param::Fixed(_) => None,
            Param::Range {
                range: [lo, hi],
                int: true,
                ..
            } => Some(Dim::Int {
                lo: lo.round() as i64,
                hi: hi.round() as i64,
            }),
            Param::Range {
                range: [lo, hi],
                log,
                ..
            } => Some(Dim::Float {
                lo: *lo,
                hi: *hi,
                log: *log,
            }),
            Param::Choices { choices } => Some(Dim::Choice(choices.clone())),
        }
    }

    /// The value at u in [0, 1]: linear (or logarithmic) between the
    /// bounds for floats; for integers and choices, the cell of width
    /// 1 / count that holds u.
    pub fn from_unit(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Dim::Float { lo, hi, log: false } => lo + u * (hi - lo),
            Dim::Float { lo, hi, log: true } => {
                (lo.ln() + u * (hi.ln() - lo.ln())).exp().clamp(*lo, *hi)
            }
            Dim::Int { lo, hi } => {
                let n = (hi - lo + 1) as f64;
                ((*lo as f64) + (u * n).floor()).min(*hi as f64)
            }
            Dim::Choice(c) => c[((u * c.len() as f64).floor() as usize).min(c.len() - 1)],
        }
    }

    /// The inverse of [`Dim::from_unit`]: a float's position between its
    /// bounds (log-scaled when log), an integer's or a choice's cell
    /// centre.
    pub fn to_unit(&self, v: f64) -> f64 {
        match self {
            Dim::Float { lo, hi, log: false } => {
                if hi > lo {
                    ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
                } else {
                    0.5
                }
            }
            Dim::Float { lo, hi, log: true } => {
                if hi > lo {
                    ((v.ln() - lo.ln()) / (hi.ln() - lo.ln())).clamp(0.0, 1.0)
                } else {
                    0.5
                }
            }
            Dim::Int { lo, hi } => {
                let n = (hi - lo + 1) as f64;
                ((v.round() - *lo as f64 + 0.5) / n).clamp(0.0, 1.0)
            }
            Dim::Choice(c) => (self.index(v) as f64 + 0.5) / c.len() as f64,
        }
    }

    /// The nearest legal value: clamped to the bounds, integers rounded,
    /// choices snapped to the nearest listed value.
    pub fn legal(&self, v: f64) -> f64 {
        match self {
            Dim::Float { lo, hi, .. } => {
                if v.is_nan() {
                    0.5 * (lo + hi)
                } else {
                    v.clamp(*lo, *hi)
                }
            }
            Dim::Int { lo, hi } => {
                if v.is_nan() {
                    ((lo + hi) / 2) as f64
                } else {
                    v.round().clamp(*lo as f64, *hi as f64)
                }
            }
            Dim::Choice(c) => c[self.index(v)],
        }
    }

    /// A choice's index (the nearest value's); 0 for other kinds.
    pub fn index(&self, v: f64) -> usize {
        match self {
            Dim::Choice(c) => c
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1 - v).abs().total_cmp(&(b.1 - v).abs()))
                .map_or(0, |(i, _)| i),
            _ => 0,
        }
    }

    /// Number of distinct values (`None`: a continuous float).
    pub fn levels(&self) -> Option<usize> {
        match self {
            Dim::Float { .. } => None,
            Dim::Int { lo, hi } => Some((hi - lo + 1) as usize),
            Dim::Choice(c) => Some(c.len()),
        }
    }

    pub fn is_categorical(&self) -> bool {
        matches!(self, Dim::Choice(_))
    }
}

/// The search space: the varying parameters in a fixed order.
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    pub dims: Vec<Dim>,
}

impl Space {
    /// A uniformly random legal point.
    pub fn random(&self, rng: &mut Rng) -> Vec<f64> {
        self.dims
            .iter()
            .map(|d| d.from_unit(rng.uniform()))
            .collect()
    }

    /// Every coordinate made legal.
    pub fn legal(&self, x: &[f64]) -> Vec<f64> {
        self.dims.iter().zip(x).map(|(d, v)| d.legal(*v)).collect()
    }

    /// Whether every coordinate is legal (in bounds, integral, listed).
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dims.len()
            && self
                .dims
                .iter()
                .zip(x)
                .all(|(d, v)| v.is_finite() && d.legal(*v) == *v)
    }
}

/// A finished trial as the samplers see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The varying parameters' values, in the space's order and units.
    pub x: Vec<f64>,
    /// The objectives, each to be minimised (maximised ones negated);
    /// `None` when the trial failed.
    pub values: Option<Vec<f64>>,
    /// Total constraint violation: 0 when feasible, positive otherwise.
    pub violation: f64,
    /// Each constraint's signed margin (`study::pareto::margins`: <= 0
    /// where the constraint holds), in the spec's order: how far inside or
    /// outside, where `violation` reads 0 for every feasible trial. Empty
    /// when the trial failed or when only the total is known.
    pub margins: Vec<f64>,
}

impl Observed {
    pub fn feasible(&self) -> bool {
        self.values.is_some() && self.violation <= 0.0
    }
}

/// An adaptive sampler: `n` new legal points, from the finished trials of
/// all earlier batches (in trial-number order) and a generator seeded for
/// this batch. It must be a pure function of its arguments.
pub trait Sampler {
    fn suggest(
        &self,
        space: &Space,
        history: &[Observed],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>>;

    /// The space-filling trials it draws before it looks at a result (0:
    /// none, it reads the history from the first batch on). A study's
    /// first batch holds no more than these (see `study::ask::batch_len`).
    fn startup(&self) -> usize {
        0
    }
}

/// Whether a dominates b (all objectives no worse, one better; minimised).
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
}

/// Constrained domination (Deb 2002): a feasible point beats an
/// infeasible one; of two infeasible ones the smaller violation wins; of
/// two feasible ones, Pareto domination. Failed points lose to all.
pub fn constrained_dominates(a: &Observed, b: &Observed) -> bool {
    match (&a.values, &b.values) {
        (None, _) => false,
        (Some(_), None) => true,
        (Some(va), Some(vb)) => match (a.violation > 0.0, b.violation > 0.0) {
            (false, true) => true,
            (true, false) => false,
            (true, true) => a.violation < b.violation,
            (false, false) => dominates(va, vb),
        },
    }
}

/// Non-dominated fronts under constrained domination (fast non-dominated
/// sort, Deb et al. 2002): `fronts[0]` holds the indices of the best
/// front. O(M N^2).
pub fn fronts(points: &[&Observed]) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut dominated_by = vec![0usize; n];
    let mut dominating: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        for j in (i + 1)..n {
            if constrained_dominates(points[i], points[j]) {
                dominating[i].push(j);
                dominated_by[j] += 1;
            } else if constrained_dominates(points[j], points[i]) {
                dominating[j].push(i);
                dominated_by[i] += 1;
            }
        }
    }
    let mut out = Vec::new();
    let mut current: Vec<usize> = (0..n).filter(|i| dominated_by[*i] == 0).collect();
    while !current.is_empty() {
        let mut next = Vec::new();
        for &i in &current {
            for &j in &dominating[i] {
                dominated_by[j] -= 1;
                if dominated_by[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        out.push(current);
        current = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_maps_round_trip_and_stay_legal() {
        let dims = [
            Dim::Float {
                lo: 1.0,
                hi: 3.0,
                log: false,
            },
            Dim::Float {
                lo: 1e-3,
                hi: 10.0,
                log: true,
            },
            Dim::Int { lo: 4, hi: 9 },
            Dim::Choice(vec![24.0, 30.0, 36.0]),
        ];
        for d in &dims {
            for k in 0..=100 {
                let u = k as f64 / 100.0;
                let v = d.from_unit(u);
                assert_eq!(d.legal(v), v, "{d:?} at {u}");
                assert!((d.from_unit(d.to_unit(v)) - v).abs() <= 1e-9 * v.abs().max(1.0));
            }
        }
        assert_eq!(dims[2].legal(3.2), 4.0);
        assert_eq!(dims[3].legal(29.0), 30.0);
    }

    #[test]
    fn fronts_follow_constrained_domination() {
        let p = |v: &[f64], viol: f64| Observed {
            x: vec![],
            values: Some(v.to_vec()),
            violation: viol,
            margins: Vec::new(),
        };
        let pts = [
            p(&[1.0, 4.0], 0.0),
            p(&[2.0, 2.0], 0.0),
            p(&[3.0, 3.0], 0.0),
            p(&[0.0, 0.0], 1.0),
            Observed {
                x: vec![],
                values: None,
                violation: 0.0,
                margins: Vec::new(),
            },
        ];
        let refs: Vec<&Observed> = pts.iter().collect();
        assert_eq!(fronts(&refs), vec![vec![0, 1], vec![2], vec![3], vec![4]]);
    }
}
