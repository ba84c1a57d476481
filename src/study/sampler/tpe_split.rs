//! TPE's split of the history into the good group l is built on and the
//! rest (g): feasible trials first (the gamma(n) best, or with several
//! objectives whole non-dominated fronts and the least crowded of the
//! front that does not fit), then infeasible ones by total violation;
//! failed trials never. With two objectives the fronts come from ENS-BS
//! over a filtered pool (see [`pareto_best_2d`]).

use super::adaptive::{dominates, Observed};

/// The largest good group, and how many of the latest bad trials weigh 1.
pub(super) const MAX_GOOD: usize = 25;

/// The good group's size among n completed trials.
pub fn gamma(n: usize) -> usize {
    n.div_ceil(10).min(MAX_GOOD)
}

/// The good group: indices into `trials`, ascending.
pub(super) fn good_group(trials: &[&Observed]) -> Vec<usize> {
    let mut feasible = Vec::new();
    let mut infeasible = Vec::new();
    let mut pairs = 0; // feasible trials with two objectives
    for (i, t) in trials.iter().enumerate() {
        match t.values.as_deref() {
            Some(v)
                if !v.is_empty() && v.iter().all(|y| y.is_finite()) && !t.violation.is_nan() =>
            {
                if t.violation > 0.0 {
                    infeasible.push((t.violation, i));
                } else {
                    feasible.push(i);
                    pairs += usize::from(v.len() == 2);
                }
            }
            _ => {}
        }
    }
    let k = gamma(feasible.len() + infeasible.len());
    let objectives = |i: usize| trials[i].values.as_deref().unwrap_or(&[]);
    let mut good = if !feasible.is_empty() && pairs == feasible.len() {
        pareto_best_2d(&feasible, k, &objectives)
    } else if feasible.iter().any(|&i| objectives(i).len() > 1) {
        pareto_best(feasible, k, &objectives)
    } else {
        smallest(feasible.iter().map(|&i| (objectives(i)[0], i)).collect(), k)
    };
    good.extend(smallest(infeasible, k - good.len()));
    good.sort_unstable();
    good
}

/// The indices of the k smallest keys (ties: the smaller index), O(N).
fn smallest(mut keyed: Vec<(f64, usize)>, k: usize) -> Vec<usize> {
    if k == 0 {
        return Vec::new();
    }
    if k < keyed.len() {
        keyed.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        keyed.truncate(k);
    }
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// The k best of `pool` under Pareto domination: whole fronts while they
/// fit, then the largest crowding distances of the next. Each front is
/// peeled with a non-dominated archive, O(N x front), so only the fronts
/// needed are computed.
pub(super) fn pareto_best<'a>(
    mut pool: Vec<usize>,
    k: usize,
    objectives: &dyn Fn(usize) -> &'a [f64],
) -> Vec<usize> {
    let mut chosen = Vec::new();
    while chosen.len() < k && !pool.is_empty() {
        let mut front: Vec<usize> = Vec::new();
        for &i in &pool {
            if !front
                .iter()
                .any(|&j| dominates(objectives(j), objectives(i)))
            {
                front.retain(|&j| !dominates(objectives(i), objectives(j)));
                front.push(i);
            }
        }
        front.sort_unstable();
        pool.retain(|i| front.binary_search(i).is_err());
        chosen.extend(least_crowded(front, k - chosen.len(), objectives));
    }
    chosen
}

/// A front (trial indices, ascending) whole when it fits in `room`, else
/// its `room` members of largest crowding distance (ties: the earlier).
fn least_crowded<'a>(
    front: Vec<usize>,
    room: usize,
    objectives: &dyn Fn(usize) -> &'a [f64],
) -> Vec<usize> {
    if front.len() <= room {
        return front;
    }
    let distance = crowding(&front, objectives);
    let mut order: Vec<usize> = (0..front.len()).collect();
    order.sort_by(|&a, &b| distance[b].total_cmp(&distance[a]).then(a.cmp(&b)));
    order[..room].iter().map(|&a| front[a]).collect()
}

/// (f1, f2, trial) of a trial with two finite objectives.
type Point = (f64, f64, usize);

/// How many of the latest points [`pareto_best_2d`] sorts first.
const SAMPLE: usize = 1024;

/// [`pareto_best`] for two objectives (the pool in trial order) without
/// its O(N x front) passes, and without sorting all N points. The first
/// fronts of a set sorted by (f1, f2) come from ENS-BS ([`first_fronts`]);
/// to keep that set small, the fronts of the latest `SAMPLE` points are
/// found first, and of all
/// the points only those that no member of the sample's deepest front
/// needed (the one at which the sample's fronts hold k points) dominates
/// are kept: a point that such a member dominates lies at least one
/// front deeper in the whole pool (adding points never lifts a point's
/// front), and a point's front depends only on the points that dominate
/// it, which survive too. So the survivors' first fronts are the pool's;
/// when they hold fewer than k points, all points are sorted instead.
/// The cut front is ordered as in [`pareto_best`], so the group is the
/// same (the tests check it).
pub(super) fn pareto_best_2d<'a>(
    pool: &[usize],
    k: usize,
    objectives: &impl Fn(usize) -> &'a [f64],
) -> Vec<usize> {
    if k == 0 {
        return Vec::new();
    }
    // -0 read as +0, so that the sort's order and domination agree.
    let point = |i: usize| {
        let v = objectives(i);
        (v[0] + 0.0, v[1] + 0.0, i)
    };
    let filtered = if pool.len() > 2 * SAMPLE {
        filtered_fronts(pool, k, point)
    } else {
        None
    };
    let fronts = filtered.unwrap_or_else(|| {
        let mut points: Vec<Point> = pool.iter().map(|&i| point(i)).collect();
        first_fronts(&mut points, k)
    });
    let mut chosen = Vec::with_capacity(k);
    for front in fronts {
        if chosen.len() == k {
            break;
        }
        let mut front: Vec<usize> = front.iter().map(|p| p.2).collect();
        front.sort_unstable();
        chosen.extend(least_crowded(front, k - chosen.len(), objectives));
    }
    chosen
}

/// The pool's first fronts from the survivors of the latest `SAMPLE`
/// points' fronts (see [`pareto_best_2d`]); `None` when they hold fewer
/// than k points.
fn filtered_fronts(
    pool: &[usize],
    k: usize,
    point: impl Fn(usize) -> Point,
) -> Option<Vec<Vec<Point>>> {
    let latest = &pool[pool.len() - SAMPLE..];
    let mut sample: Vec<Point> = latest.iter().map(|&i| point(i)).collect();
    let sampled = first_fronts(&mut sample, k);
    let mut count = 0;
    let depth = 1 + sampled.iter().position(|f| {
        count += f.len();
        count >= k
    })?;
    let stairs = Stairs::new(&sampled[depth - 1]);
    let mut survivors: Vec<Point> = (pool.iter())
        .map(|&i| point(i))
        .filter(|p| !stairs.dominate(p.0, p.1))
        .collect();
    let fronts = first_fronts(&mut survivors, depth);
    (fronts.iter().map(Vec::len).sum::<usize>() >= k).then_some(fronts)
}

/// The first `cap` fronts of `points` (sorted here by (f1, f2, trial)),
/// each in that order, by ENS-BS (Zhang, Tian, Cheng and Jin 2015): in
/// that order no point follows one that dominates it, a point joins the
/// first front none of whose members dominates it, and with two
/// objectives only a front's last member can (it has the least f2 of
/// those with f1 no larger), so the predicate is monotone in the front
/// and binary-searched. A point that the last front's last member
/// dominates is dropped.
fn first_fronts(points: &mut [Point], cap: usize) -> Vec<Vec<Point>> {
    points.sort_unstable_by(|a, b| {
        (a.0.total_cmp(&b.0))
            .then(a.1.total_cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    let dominates = |p: &Point, a: f64, b: f64| p.0 <= a && p.1 <= b && (p.0 < a || p.1 < b);
    let mut fronts: Vec<Vec<Point>> = Vec::new();
    for &(a, b, i) in points.iter() {
        let beaten = |f: &Vec<Point>| f.last().is_some_and(|p| dominates(p, a, b));
        if fronts.len() == cap && beaten(&fronts[cap - 1]) {
            continue;
        }
        let front = fronts.partition_point(beaten);
        if front == fronts.len() {
            if front == cap {
                continue;
            }
            fronts.push(Vec::new());
        }
        fronts[front].push((a, b, i));
    }
    fronts
}

/// One front in (f1, f2) order (f1 rising, f2 falling), to ask whether
/// any member dominates a point: the member with the largest f1 no
/// larger than the point's has the least f2 of those, so it alone need be
/// asked. Found by binary search, after a look-up that settles most
/// points at once: f1 is cut into cells, and `least[c]` is the least f2
/// of the members in cells before c, all of whose f1 are smaller than
/// that of any point in cell c (so f2 >= least[c] there is dominated),
/// while every member with f1 no larger than such a point's lies in a
/// cell up to c (so f2 < least[c + 1] is not).
struct Stairs {
    members: Vec<(f64, f64)>,
    lo: f64,
    scale: f64,
    least: Vec<f64>,
}

impl Stairs {
    fn new(front: &[Point]) -> Self {
        let members: Vec<(f64, f64)> = front.iter().map(|p| (p.0, p.1)).collect();
        let (lo, hi) = (members[0].0, members[members.len() - 1].0);
        let cells = (16 * members.len()).min(4096);
        let scale = cells as f64 / (hi - lo);
        let mut s = Stairs {
            members,
            lo,
            scale: if scale.is_finite() { scale } else { 0.0 },
            least: vec![f64::INFINITY; cells + 2],
        };
        if s.scale > 0.0 {
            let mut m = 0;
            let mut least = f64::INFINITY;
            for c in 0..=cells + 1 {
                while m < s.members.len() && s.cell(s.members[m].0) < c {
                    least = least.min(s.members[m].1);
                    m += 1;
                }
                s.least[c] = least;
            }
        }
        s
    }

    /// The cell of f1 (non-decreasing in f1; 0 below `lo`).
    fn cell(&self, f1: f64) -> usize {
        (((f1 - self.lo) * self.scale) as usize).min(self.least.len() - 2)
    }

    fn dominate(&self, a: f64, b: f64) -> bool {
        if self.scale > 0.0 {
            let c = self.cell(a);
            if self.least[c] <= b {
                return true;
            }
            if b < self.least[c + 1] {
                return false;
            }
        }
        let n = self.members.partition_point(|p| p.0 <= a);
        n > 0 && {
            let (p, q) = self.members[n - 1];
            q <= b && (p < a || q < b)
        }
    }
}

/// NSGA-II's crowding distance in a front of at least two (infinite at
/// the ends of each objective's order).
fn crowding<'a>(front: &[usize], objectives: &dyn Fn(usize) -> &'a [f64]) -> Vec<f64> {
    let m = front
        .iter()
        .map(|&i| objectives(i).len())
        .min()
        .unwrap_or(0);
    let mut distance = vec![0.0; front.len()];
    let mut order: Vec<usize> = (0..front.len()).collect();
    let last = front.len() - 1;
    for j in 0..m {
        let v = |a: usize| objectives(front[a])[j];
        order.sort_by(|&a, &b| v(a).total_cmp(&v(b)).then(a.cmp(&b)));
        let span = v(order[last]) - v(order[0]);
        distance[order[0]] = f64::INFINITY;
        distance[order[last]] = f64::INFINITY;
        for w in 1..last {
            if span > 0.0 {
                distance[order[w]] += (v(order[w + 1]) - v(order[w - 1])) / span;
            }
        }
    }
    distance
}
