//! Ranking: constraint handling, the best trial for one objective, and the
//! Pareto front (non-dominated set). Infeasible trials never rank above
//! feasible ones: they enter only when no trial is feasible, ordered by
//! their total constraint violation.

use super::run::Metrics;
use super::space::{Constraint, Direction, StudySpec};

/// Each constraint's `measure(value, constraint)` in the spec's order,
/// infinite where the metric is missing or NaN: such a value cannot be
/// shown to hold (an infinite one, e.g. a gain margin, compares as such).
fn per_constraint<'a>(
    spec: &'a StudySpec,
    m: &'a Metrics,
    measure: impl Fn(f64, &Constraint) -> f64 + 'a,
) -> impl Iterator<Item = f64> + 'a {
    spec.constraints.iter().map(
        move |c| match m.get(&c.metric).copied().filter(|v| !v.is_nan()) {
            Some(v) => measure(v, c),
            None => f64::INFINITY,
        },
    )
}

/// Total violation of a trial's constraints (0 when feasible).
pub fn violation(spec: &StudySpec, m: &Metrics) -> f64 {
    per_constraint(spec, m, |v, c| {
        let over = c.max.map_or(0.0, |max| (v - max).max(0.0));
        let under = c.min.map_or(0.0, |min| (min - v).max(0.0));
        over + under
    })
    .sum()
}

/// Each constraint's signed margin, in the spec's order: for an upper
/// bound ln(value / max) when both are positive (scale-free, and the tail
/// of a quantity such as M_s compressed), else value - max; for a lower
/// bound the same with min and value swapped; the larger of the two for
/// both. <= 0 exactly where the constraint holds; infinite when the
/// metric is missing or NaN, as the violation is. What the GP models
/// (`sampler::gp`); the total violation stays [`violation`].
pub fn margins(spec: &StudySpec, m: &Metrics) -> Vec<f64> {
    let gap = |hi: f64, lo: f64| {
        if hi > 0.0 && lo > 0.0 {
            (hi / lo).ln()
        } else {
            hi - lo
        }
    };
    per_constraint(spec, m, |v, c| {
        let over = c.max.map_or(f64::NEG_INFINITY, |max| gap(v, max));
        let under = c.min.map_or(f64::NEG_INFINITY, |min| gap(min, v));
        over.max(under)
    })
    .collect()
}

/// Objective vector, every component to be minimised.
pub fn objectives(spec: &StudySpec, m: &Metrics) -> Vec<f64> {
    spec.objectives
        .iter()
        .map(|o| {
            let v = m.get(&o.metric).copied().unwrap_or(f64::INFINITY);
            match o.direction {
                Direction::Min => v,
                Direction::Max => -v,
            }
        })
        .collect()
}

fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
}

/// Indices of the non-dominated points. Two objectives: sort by the first
/// (ties by the second) and sweep, O(n log n); more: pairwise, O(n^2 m).
pub fn non_dominated(points: &[Vec<f64>]) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    if points[0].len() == 2 {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| {
            points[a][0]
                .total_cmp(&points[b][0])
                .then(points[a][1].total_cmp(&points[b][1]))
        });
        let mut front = Vec::new();
        let mut best_second = f64::INFINITY;
        let mut last: Option<&Vec<f64>> = None;
        for i in order {
            let p = &points[i];
            // Keep exact duplicates of a front point too (neither dominates).
            if p[1] < best_second || last.is_some_and(|l| l == p) {
                front.push(i);
                best_second = best_second.min(p[1]);
                last = Some(p);
            }
        }
        front.sort();
        return front;
    }
    (0..points.len())
        .filter(|&i| !points.iter().any(|q| dominates(q, &points[i])))
        .collect()
}

/// The Pareto front of completed trials (numbers), feasible ones first.
pub fn pareto(spec: &StudySpec, trials: &[(i64, Metrics)]) -> Vec<i64> {
    let feasible: Vec<&(i64, Metrics)> = trials
        .iter()
        .filter(|(_, m)| violation(spec, m) == 0.0)
        .collect();
    let pool: Vec<&(i64, Metrics)> = if feasible.is_empty() {
        // Nothing feasible: the least-violating trials.
        let least = trials
            .iter()
            .map(|(_, m)| violation(spec, m))
            .fold(f64::INFINITY, f64::min);
        trials
            .iter()
            .filter(|(_, m)| violation(spec, m) == least)
            .collect()
    } else {
        feasible
    };
    let points: Vec<Vec<f64>> = pool.iter().map(|(_, m)| objectives(spec, m)).collect();
    non_dominated(&points)
        .into_iter()
        .map(|i| pool[i].0)
        .collect()
}

/// The best trial on the first objective: feasible first, then by
/// violation; ties by trial number.
pub fn best(spec: &StudySpec, trials: &[(i64, Metrics)]) -> Option<i64> {
    trials
        .iter()
        .min_by(|(na, a), (nb, b)| {
            violation(spec, a)
                .total_cmp(&violation(spec, b))
                .then(objectives(spec, a)[0].total_cmp(&objectives(spec, b)[0]))
                .then(na.cmp(nb))
        })
        .map(|(n, _)| *n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::sampler::Rng;

    #[test]
    fn two_objective_sweep_equals_brute_force() {
        let mut rng = Rng::new(3);
        for n in [1, 2, 10, 200] {
            let pts: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    vec![
                        (rng.uniform() * 20.0).floor(),
                        (rng.uniform() * 20.0).floor(),
                    ]
                })
                .collect();
            let brute: Vec<usize> = (0..n)
                .filter(|&i| !pts.iter().any(|q| dominates(q, &pts[i])))
                .collect();
            assert_eq!(non_dominated(&pts), brute, "n = {n}");
        }
    }

    fn metrics(pairs: &[(&str, f64)]) -> Metrics {
        pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
    }

    #[test]
    fn three_objectives_and_constraints() {
        let spec: StudySpec = serde_json::from_str(
            r#"{"name":"p","objectives":[{"metric":"te_rms_um","direction":"min"},{"metric":"cost","direction":"min"}],
                "constraints":[{"metric":"te_pp_um","max":10}],"sampler":{"kind":"random","trials":1},"grade_costs":{"6":1}}"#,
        )
        .unwrap();
        let m = |rms: f64, cost: f64, pp: f64| {
            metrics(&[("te_rms_um", rms), ("cost", cost), ("te_pp_um", pp)])
        };
        // Trial 3 dominates everything but violates the constraint: it must not rank.
        let trials = vec![
            (1, m(5.0, 1.0, 9.0)),
            (2, m(3.0, 2.0, 9.0)),
            (3, m(1.0, 0.5, 12.0)),
            (4, m(6.0, 3.0, 5.0)),
        ];
        assert_eq!(pareto(&spec, &trials), vec![1, 2]);
        assert_eq!(best(&spec, &trials), Some(2));
        let pts = vec![
            vec![1.0, 2.0, 3.0],
            vec![2.0, 1.0, 3.0],
            vec![2.0, 2.0, 3.0],
        ];
        assert_eq!(non_dominated(&pts), vec![0, 1]);
    }

    #[test]
    fn margins_are_signed_log_ratios_or_differences_and_agree_with_the_violation() {
        let spec: StudySpec = serde_json::from_str(
            r#"{"name":"p","objectives":[{"metric":"te_rms_um","direction":"min"}],
                "constraints":[{"metric":"ms","max":1.6},{"metric":"phase_margin_deg","min":45},
                               {"metric":"te_mean_um","min":-1,"max":1}],
                "sampler":{"kind":"random","trials":1}}"#,
        )
        .unwrap();
        let m = |ms: f64, pm: f64, mean: f64| {
            metrics(&[("ms", ms), ("phase_margin_deg", pm), ("te_mean_um", mean)])
        };
        let inside = margins(&spec, &m(1.2, 60.0, 0.5));
        assert!((inside[0] - (1.2f64 / 1.6).ln()).abs() < 1e-15);
        assert!((inside[1] - (45.0f64 / 60.0).ln()).abs() < 1e-15);
        // Two bounds: the nearer side, 0.5 of 1 (a log ratio), not 1.5
        // above -1 (a difference: -1 is not positive).
        assert!((inside[2] - 0.5f64.ln()).abs() < 1e-15);
        assert_eq!(violation(&spec, &m(1.2, 60.0, 0.5)), 0.0);
        let outside = margins(&spec, &m(3.2, 30.0, -1.5));
        assert!((outside[0] - 2f64.ln()).abs() < 1e-15 && outside[1] > 0.0);
        assert!((outside[2] - 0.5).abs() < 1e-15);
        assert!(violation(&spec, &m(3.2, 30.0, -1.5)) > 0.0);
        // A missing metric is infeasible on either side, in both measures.
        let missing: Metrics = Metrics::new();
        assert!(margins(&spec, &missing).iter().all(|v| *v == f64::INFINITY));
        assert_eq!(violation(&spec, &missing), f64::INFINITY);
        let mut no_margin = m(1.2, f64::NAN, 0.5);
        assert_eq!(violation(&spec, &no_margin), f64::INFINITY);
        no_margin.insert("phase_margin_deg".into(), f64::INFINITY);
        assert_eq!(violation(&spec, &no_margin), 0.0);
    }
}
