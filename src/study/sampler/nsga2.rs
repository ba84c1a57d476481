//! NSGA-II (Deb, Pratap, Agarwal and Meyarivan 2002, "A fast and elitist
//! multiobjective genetic algorithm: NSGA-II") as a batch sampler:
//! binary tournaments on front rank and crowding distance, simulated
//! binary crossover (SBX; Deb and Agrawal 1995) and polynomial mutation
//! (Deb and Goyal 1996), both in their bounded forms and in the unit cube
//! of [`Dim::to_unit`] (so log scales and integers come through the unit
//! map), and elitist survival under constrained domination.
//!
//! The sampler keeps no state: every batch replays the run from the
//! history (or resumes a memo of an earlier call's replay, to the same
//! parents). The history, in trial order, is cut into generations of
//! `population` trials. Generation 0, the first `population` trials, is
//! space-filling (a Latin hypercube per batch, rotated by the history's
//! length) and becomes the parent population P_0. Each later complete
//! generation g + 1 is merged with P_g, and P_{g+1} is the best
//! `population` of the union: whole fronts of the constrained
//! non-dominated sort while they fit, then the least crowded of the
//! front that does not. The trials after the last complete generation
//! belong to the generation in progress; the new points are more of its
//! offspring, bred from the last parent population (a batch that runs
//! past the generation's end simply spills into the next one, which the
//! replay will cut where it belongs). Batches need not align with
//! generations, and the result depends on the history and the batch's
//! generator alone. A failed trial, or one with a non-finite objective
//! or violation, is dominated by every other.
//!
//! A call replays about history / `population` generations, unless the
//! [`super::memo`] holds the parents after a prefix of the history (a
//! study's previous call), when it replays only the generations since;
//! so each selection must be cheap; it never looks at more than the 2 x
//! `population` trials of P_g and generation g + 1. The history is read
//! once into a flat table; the parents are kept in an order in which no
//! trial follows one that dominates it (feasible ones by their objectives
//! lexicographically, then infeasible ones by violation, then failed
//! ones; -0 read as +0, which domination does not tell apart), so each
//! new generation is sorted and merged in; the fronts come from the
//! efficient non-dominated sort with binary search (ENS-BS; Zhang, Tian,
//! Cheng and Jin 2015), where, with at most two objectives, only a
//! front's last member can dominate a later trial, so a trial costs
//! O(log fronts) comparisons; and crowding distances are computed only
//! for the front that is cut, and once at the end for the parents.
//! The fronts are those of [`super::adaptive::fronts`], which the tests
//! check.
//!
//! With at most two objectives, where the constant factors decide
//! (10 000 trials of ZDT1 are 200 generations to replay at every call),
//! each trial is also a [`Pair`], its class and two numbers, so that the
//! domination test is one expression without branches, and a front is
//! found by counting the fronts whose last member beats the trial; the
//! order is compared by an integer prefix of its key before the full key,
//! and a generation is sorted as packed integers, then put right by an
//! insertion sort; the buffers live across generations. None of this
//! changes a suggestion: the same fronts, the same order, the same
//! parents (`measure_suggestion_cost` prints the cost).

use super::adaptive::{Dim, Observed, Sampler, Space};
use super::memo::{self, Memo};
use super::Rng;
use std::cmp::Ordering;

/// NSGA-II's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Nsga2 {
    /// Parents kept and trials per generation (at least 2).
    pub population: usize,
    /// Probability that a pair of parents is crossed (else copied).
    pub crossover_prob: f64,
    /// SBX distribution index: larger keeps children nearer the parents.
    pub eta_crossover: f64,
    /// Polynomial mutation's distribution index.
    pub eta_mutation: f64,
    /// Probability that a coordinate mutates; `None`: 1 / dimensions.
    pub mutation_prob: Option<f64>,
}

impl Default for Nsga2 {
    fn default() -> Self {
        Nsga2 {
            population: 50,
            crossover_prob: 0.9,
            eta_crossover: 20.0,
            eta_mutation: 20.0,
            mutation_prob: None,
        }
    }
}

impl Sampler for Nsga2 {
    fn suggest(
        &self,
        space: &Space,
        history: &[Observed],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        if n == 0 {
            return Vec::new();
        }
        let points = match self.parents(history) {
            None => latin_hypercube(space, history.len(), n, rng),
            Some(parents) => self.offspring(space, history, &parents, n, rng),
        };
        points.iter().map(|x| space.legal(x)).collect()
    }
}

/// Parent populations of this process's NSGA-II studies, by population
/// size and consumed trials' outcomes (see [`memo`]): the replay's
/// selection reads only objectives and violations, and the parents are
/// trial indices whose coordinates the offspring read from the history.
static MEMO: Memo<Vec<Member>> = Memo::new(false);

/// A member of a parent population: its trial (index into the history),
/// its front's rank and its crowding distance in that front.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Member {
    trial: usize,
    rank: usize,
    crowding: f64,
}

impl Nsga2 {
    /// The replay's key in the [`MEMO`]: its parents depend on the
    /// population size alone (besides the history's outcomes).
    fn memo_key(&self) -> u64 {
        memo::key(&(self.population.max(2), "nsga2 parents"))
    }

    /// The current parent population by the replay (see the module's
    /// comment); `None` while generation 0 is incomplete.
    fn parents(&self, history: &[Observed]) -> Option<Vec<Member>> {
        let pop = self.population.max(2);
        if history.len() < pop {
            return None;
        }
        let table = Table::new(history);
        // P_0 is the selection from generation 0 alone (it keeps all);
        // or the parents after the generations an earlier call replayed.
        let key = self.memo_key();
        let (mut parents, first, from) = match MEMO.get(key, history) {
            Some(r) => (r.state, r.consumed, Some(r.digest)),
            None => (Vec::with_capacity(pop), 0, None),
        };
        let mut next = Vec::with_capacity(pop);
        let mut scratch = Scratch::default();
        for start in (first..=history.len() - pop).step_by(pop) {
            table.merge(&parents, start..start + pop, &mut scratch);
            let Scratch {
                pool, ranks, last, ..
            } = &mut scratch;
            table.rank_into(pool, ranks, last);
            table.select(pop, &mut scratch, &mut next);
            std::mem::swap(&mut parents, &mut next);
        }
        let consumed = history.len() / pop * pop;
        MEMO.put(key, history, consumed, parents.clone(), from);
        table.crowd_parents(&mut parents);
        Some(parents)
    }

    /// `n` children of `parents`: tournaments, SBX, polynomial mutation.
    fn offspring(
        &self,
        space: &Space,
        history: &[Observed],
        parents: &[Member],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        let dims = &space.dims;
        let pm = self.mutation_prob.unwrap_or(1.0 / dims.len().max(1) as f64);
        // A parent's coordinates in the unit cube (0.5 for any unreadable).
        let unit = |t: usize| -> Vec<f64> {
            let x = &history[t].x;
            (dims.iter().enumerate())
                .map(|(j, d)| x.get(j).map(|&v| d.to_unit(v)).filter(|u| u.is_finite()))
                .map(|u| u.unwrap_or(0.5))
                .collect()
        };
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let mut a = unit(tournament(parents, rng));
            let mut b = unit(tournament(parents, rng));
            if rng.uniform() < self.crossover_prob {
                for (j, d) in dims.iter().enumerate() {
                    if rng.uniform() < 0.5 {
                        continue;
                    }
                    if d.is_categorical() {
                        // Uniform crossover: each child takes either
                        // parent's category with probability 1/2.
                        std::mem::swap(&mut a[j], &mut b[j]);
                    } else {
                        (a[j], b[j]) = sbx(a[j], b[j], self.eta_crossover, rng);
                    }
                }
            }
            for mut child in [a, b] {
                for (j, d) in dims.iter().enumerate() {
                    if rng.uniform() < pm {
                        child[j] = match d {
                            Dim::Choice(_) => rng.uniform(), // a random category
                            _ => polynomial(child[j], self.eta_mutation, rng),
                        };
                    }
                }
                if out.len() < n {
                    let x: Vec<f64> = dims
                        .iter()
                        .zip(&child)
                        .map(|(d, u)| d.from_unit(*u))
                        .collect();
                    out.push(x);
                }
            }
        }
        out
    }
}

/// The better of two random parents (lower rank, then larger crowding).
fn tournament(parents: &[Member], rng: &mut Rng) -> usize {
    let a = parents[rng.below(parents.len())];
    let b = parents[rng.below(parents.len())];
    if b.rank < a.rank || (b.rank == a.rank && b.crowding > a.crowding) {
        b.trial
    } else {
        a.trial
    }
}

/// Bounded SBX of two coordinates in [0, 1] (Deb and Agrawal 1995, in the
/// form of Deb's NSGA-II code): each child's spread factor is drawn from
/// the polynomial distribution truncated to the bounds; the children are
/// swapped with probability 1/2.
fn sbx(x1: f64, x2: f64, eta: f64, rng: &mut Rng) -> (f64, f64) {
    let (lo, hi) = if x1 <= x2 { (x1, x2) } else { (x2, x1) };
    let gap = hi - lo;
    if gap < 1e-14 {
        return (x1, x2);
    }
    let u = rng.uniform();
    let e = 1.0 / (eta + 1.0);
    let spread = |beta: f64| {
        let alpha = 2.0 - beta.powf(-(eta + 1.0));
        if u <= 1.0 / alpha {
            (u * alpha).powf(e)
        } else {
            (1.0 / (2.0 - u * alpha)).powf(e)
        }
    };
    let c1 = 0.5 * (lo + hi - spread(1.0 + 2.0 * lo / gap) * gap);
    let c2 = 0.5 * (lo + hi + spread(1.0 + 2.0 * (1.0 - hi) / gap) * gap);
    let (c1, c2) = (c1.clamp(0.0, 1.0), c2.clamp(0.0, 1.0));
    if rng.uniform() < 0.5 {
        (c2, c1)
    } else {
        (c1, c2)
    }
}

/// Bounded polynomial mutation of a coordinate in [0, 1] (Deb and Goyal
/// 1996; the form of Deb's code, whose perturbation never leaves the
/// bounds).
fn polynomial(y: f64, eta: f64, rng: &mut Rng) -> f64 {
    let u = rng.uniform();
    let e = 1.0 / (eta + 1.0);
    let delta = if u < 0.5 {
        (2.0 * u + (1.0 - 2.0 * u) * (1.0 - y).powf(eta + 1.0)).powf(e) - 1.0
    } else {
        1.0 - (2.0 * (1.0 - u) + 2.0 * (u - 0.5) * y.powf(eta + 1.0)).powf(e)
    };
    (y + delta).clamp(0.0, 1.0)
}

/// `n` points, one in each of n strata of every dimension (strata
/// shuffled per dimension), rotated modulo 1 by an amount that changes
/// with `offset` so that successive batches differ even from one stream.
fn latin_hypercube(space: &Space, offset: usize, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let columns: Vec<Vec<f64>> = space
        .dims
        .iter()
        .enumerate()
        .map(|(j, d)| {
            let shift = (offset as f64 * (j as f64 + 1.0) * std::f64::consts::SQRT_2).fract();
            let mut strata: Vec<usize> = (0..n).collect();
            rng.shuffle(&mut strata);
            strata
                .into_iter()
                .map(|k| d.from_unit(((k as f64 + rng.uniform()) / n as f64 + shift).fract()))
                .collect()
        })
        .collect();
    (0..n)
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect()
}

/// The history as the replay reads it, flat and contiguous: per trial a
/// class (0 feasible, 1 infeasible, 2 failed, or with a non-finite
/// objective or violation), its violation and its `m` objectives (0 when
/// failed; -0 read as +0, so that the order of [`Table::precedes`], which
/// tells them apart, agrees with domination, which does not). With at
/// most two objectives, one [`Row`] a trial, in one allocation (a few
/// large ones per call would each be handed back to the system and fault
/// in again at the next, which measured a third of the table's cost);
/// with more, a class, a violation and `m` objectives in three arrays.
struct Table {
    m: usize,
    rows: Vec<Row>,
    class: Vec<u8>,
    violation: Vec<f64>,
    values: Vec<f64>,
}

/// A trial with at most two objectives: its [`Pair`], its objectives (a
/// missing second one 0) and the prefix of its key: the class and the
/// top 62 bits of the first number's (see [`Table::key`]), which, where
/// two prefixes differ, orders the trials in one integer comparison.
#[derive(Debug, Clone, Copy)]
struct Row {
    pair: Pair,
    objectives: [f64; 2],
    prefix: u64,
}

/// The front a trial joins, given each front's last member: the number
/// of them that beat it (they form a prefix). Most trials of a pool join
/// one of its first fronts, so the first few are scanned, which the
/// branch predictor follows well; past them, a binary search.
#[inline]
fn front_of(last: &[Pair], x: &Pair) -> usize {
    const SCANNED: usize = 8;
    for (f, q) in last.iter().take(SCANNED).enumerate() {
        if !q.beats(x) {
            return f;
        }
    }
    if last.len() <= SCANNED {
        return last.len();
    }
    SCANNED + last[SCANNED..].partition_point(|q| q.beats(x))
}

/// The bits of x, in an order that is x's IEEE total order.
fn ordered(x: f64) -> u64 {
    let bits = x.to_bits();
    if bits >> 63 == 1 {
        !bits
    } else {
        bits | 1 << 63
    }
}

/// The buffers of a replay, reused from generation to generation.
#[derive(Default)]
struct Scratch {
    packed: Vec<u64>,
    new: Vec<usize>,
    pool: Vec<usize>,
    ranks: Vec<usize>,
    last: Vec<Pair>,
    crowding: Vec<f64>,
    kept: Vec<bool>,
    counts: Vec<usize>,
    cut: Vec<usize>,
}

/// A trial's class and two numbers, so that one test without branches
/// is [`Table::beats`] for a trial that precedes another: a feasible
/// trial's objectives (a missing second one 0), an infeasible one's
/// violation and 0, a failed one's 0 and 0.
#[derive(Debug, Clone, Copy)]
struct Pair {
    class: u8,
    a: f64,
    b: f64,
}

impl Pair {
    /// Whether this trial, which precedes x, beats it: a better class, or
    /// the same and (a, b) Pareto-better, which for an infeasible pair is
    /// the smaller violation and for failed ones never holds.
    #[inline(always)]
    fn beats(&self, x: &Pair) -> bool {
        let better = (self.a <= x.a) & (self.b <= x.b) & ((self.a < x.a) | (self.b < x.b));
        (self.class < x.class) | ((self.class == x.class) & better)
    }
}

impl Table {
    /// `m` is the number of objectives of the first usable trial; a trial
    /// with another number counts as failed.
    fn new(history: &[Observed]) -> Self {
        let finite = |v: &Vec<f64>| v.iter().all(|x| x.is_finite());
        let m = history
            .iter()
            .find_map(|o| o.values.as_ref().filter(|v| finite(v)))
            .map_or(0, Vec::len);
        let (n, two) = (history.len(), m <= 2);
        let mut t = Table {
            m,
            rows: Vec::with_capacity(if two { n } else { 0 }),
            class: Vec::with_capacity(if two { 0 } else { n }),
            violation: Vec::with_capacity(if two { 0 } else { n }),
            values: Vec::with_capacity(if two { 0 } else { n * m }),
        };
        for o in history {
            let usable = match &o.values {
                Some(v) if v.len() == m && finite(v) && o.violation.is_finite() => Some(v),
                _ => None,
            };
            let (class, violation) = match usable {
                Some(_) => (u8::from(o.violation > 0.0), o.violation.max(0.0)),
                None => (2, 0.0),
            };
            if two {
                let mut objectives = [0.0; 2];
                for (o, v) in objectives.iter_mut().zip(usable.into_iter().flatten()) {
                    *o = v + 0.0;
                }
                let (a, b) = match class {
                    0 => (objectives[0], objectives[1]),
                    1 => (violation, 0.0),
                    _ => (0.0, 0.0),
                };
                t.rows.push(Row {
                    pair: Pair { class, a, b },
                    objectives,
                    prefix: u64::from(class) << 62 | ordered(a) >> 2,
                });
            } else {
                t.class.push(class);
                t.violation.push(violation);
                match usable {
                    Some(v) => t.values.extend(v.iter().map(|x| x + 0.0)),
                    None => t.values.extend(std::iter::repeat_n(0.0, m)),
                }
            }
        }
        t
    }

    fn two(&self) -> bool {
        !self.rows.is_empty()
    }

    fn class(&self, trial: usize) -> u8 {
        if self.two() {
            self.rows[trial].pair.class
        } else {
            self.class[trial]
        }
    }

    fn pair(&self, trial: usize) -> Pair {
        self.rows[trial].pair
    }

    fn prefix(&self, trial: usize) -> u64 {
        self.rows[trial].prefix
    }

    /// With at most two objectives, the key whose order is that of
    /// [`Table::precedes`]: the class, then the pair's numbers in IEEE
    /// total order (a feasible trial's objectives, an infeasible one's
    /// violation), then the trial.
    #[inline]
    fn key(&self, trial: usize) -> (u8, u64, u64, usize) {
        let p = &self.rows[trial].pair;
        (p.class, ordered(p.a), ordered(p.b), trial)
    }

    fn value(&self, trial: usize, j: usize) -> f64 {
        if self.two() {
            self.rows[trial].objectives[j]
        } else {
            self.values[trial * self.m + j]
        }
    }

    /// A total order in which no trial comes after one that constrained-
    /// dominates it: feasible trials by their objectives
    /// lexicographically, then infeasible ones by violation, then failed
    /// ones; ties by trial.
    #[inline]
    fn precedes(&self, a: usize, b: usize) -> Ordering {
        if self.two() {
            let by_prefix = self.prefix(a).cmp(&self.prefix(b));
            return by_prefix.then_with(|| self.key(a).cmp(&self.key(b)));
        }
        let same_class = || match self.class[a] {
            0 => (0..self.m)
                .map(|j| self.value(a, j).total_cmp(&self.value(b, j)))
                .find(|o| o.is_ne())
                .unwrap_or(Ordering::Equal),
            1 => self.violation[a].total_cmp(&self.violation[b]),
            _ => Ordering::Equal,
        };
        let by_class = self.class[a].cmp(&self.class[b]);
        by_class.then_with(same_class).then(a.cmp(&b))
    }

    /// The parents' trials (in the order of [`Table::precedes`]) and the
    /// new generation's, merged in that order, into `s.pool`.
    fn merge(&self, parents: &[Member], generation: std::ops::Range<usize>, s: &mut Scratch) {
        self.sort_generation(generation, s);
        let new = &s.new;
        s.pool.clear();
        let (mut i, mut j) = (0, 0);
        // Either side is taken by a comparison, not a branch.
        while i < parents.len() && j < new.len() {
            let (a, b) = (parents[i].trial, new[j]);
            let first = if self.two() {
                let (pa, pb) = (self.prefix(a), self.prefix(b));
                pa < pb || (pa == pb && self.key(a) < self.key(b))
            } else {
                self.precedes(a, b).is_lt()
            };
            s.pool.push(if first { a } else { b });
            i += usize::from(first);
            j += usize::from(!first);
        }
        for p in &parents[i..] {
            s.pool.push(p.trial);
        }
        s.pool.extend_from_slice(&new[j..]);
    }

    /// The generation's trials in the order of [`Table::precedes`], into
    /// `s.new`. With at most two objectives, by a sort of single integers
    /// first: the prefix with its low bits replaced by the trial's place in
    /// the generation, an order that the full key's refines; an insertion
    /// sort by the full key then puts right the few trials whose packed
    /// keys differ only in that place (the others are in order already, so
    /// it takes linear time).
    fn sort_generation(&self, generation: std::ops::Range<usize>, s: &mut Scratch) {
        s.new.clear();
        let start = generation.start;
        let place_bits = usize::BITS - generation.len().leading_zeros();
        if !self.two() || place_bits > 24 {
            s.new.extend(generation);
            s.new.sort_unstable_by(|&a, &b| self.precedes(a, b));
            return;
        }
        s.packed.clear();
        for t in generation {
            // The prefix's low bits give way to the place.
            let packed = (self.prefix(t) >> place_bits) << place_bits | (t - start) as u64;
            s.packed.push(packed);
        }
        s.packed.sort_unstable();
        let mask = (1u64 << place_bits) - 1;
        for &packed in &s.packed {
            s.new.push(start + (packed & mask) as usize);
        }
        // Only trials whose packed keys agree but for the place can be out
        // of order, and they are adjacent.
        for i in 1..s.new.len() {
            let mut j = i;
            while j > 0
                && s.packed[j] >> place_bits == s.packed[j - 1] >> place_bits
                && self.key(s.new[j]) < self.key(s.new[j - 1])
            {
                s.new.swap(j, j - 1);
                s.packed.swap(j, j - 1);
                j -= 1;
            }
        }
    }

    /// Whether trial q, which precedes trial x, constrained-dominates it,
    /// as [`super::adaptive::constrained_dominates`] would say (the sort's
    /// test checks it): as q precedes x, a different class is a better
    /// one, which wins; in the same class, a smaller violation wins, or no
    /// objective worse and one better.
    fn beats(&self, q: usize, x: usize) -> bool {
        match (self.class[q], self.class[x]) {
            (a, b) if a != b => true,
            (0, _) => {
                let m = self.m;
                let (vq, vx) = (
                    &self.values[q * m..q * m + m],
                    &self.values[x * m..x * m + m],
                );
                let mut better = false;
                for (a, b) in vq.iter().zip(vx) {
                    if a > b {
                        return false;
                    }
                    better |= a < b;
                }
                better
            }
            (1, _) => self.violation[q] < self.violation[x],
            _ => false,
        }
    }

    /// Into `out`, the best `keep` of `s.pool` (trial indices in the order
    /// of [`Table::precedes`], their fronts in `s.ranks`), in that order:
    /// whole fronts while they fit, then the members of the front that
    /// does not with the largest crowding distances (ties to the earlier).
    /// Only that front's distances are needed here; the others' are left
    /// NaN, for [`Table::crowd_parents`] to fill in once at the end.
    fn select(&self, keep: usize, s: &mut Scratch, out: &mut Vec<Member>) {
        let Scratch {
            pool,
            ranks,
            crowding,
            kept,
            counts,
            cut,
            ..
        } = s;
        let fronts = ranks.iter().max().map_or(0, |r| r + 1);
        counts.clear();
        counts.resize(fronts, 0);
        ranks.iter().for_each(|&r| counts[r] += 1);
        // Whole fronts while they fit; `cut` is the first that does not.
        let (mut taken, mut cut_front) = (0, fronts);
        for (k, &size) in counts.iter().enumerate() {
            if taken + size > keep {
                cut_front = k;
                break;
            }
            taken += size;
        }
        crowding.clear();
        crowding.resize(pool.len(), f64::NAN);
        kept.clear();
        kept.resize(pool.len(), false);
        let room = keep - taken;
        if cut_front < fronts && room > 0 {
            cut.clear();
            cut.extend((0..pool.len()).filter(|&i| ranks[i] == cut_front));
            self.crowd(pool, cut, crowding);
            cut.select_nth_unstable_by(room - 1, |&a, &b| {
                crowding[b].total_cmp(&crowding[a]).then(a.cmp(&b))
            });
            cut[..room].iter().for_each(|&i| kept[i] = true);
        }
        out.clear();
        for (i, &rank) in ranks.iter().enumerate() {
            if rank < cut_front || kept[i] {
                out.push(Member {
                    trial: pool[i],
                    rank,
                    crowding: crowding[i],
                });
            }
        }
    }

    /// Fills in the crowding distances [`Table::select`] left NaN, front
    /// by front.
    fn crowd_parents(&self, parents: &mut [Member]) {
        let trials: Vec<usize> = parents.iter().map(|p| p.trial).collect();
        let mut distance: Vec<f64> = parents.iter().map(|p| p.crowding).collect();
        let mut by_front: Vec<usize> = (0..parents.len())
            .filter(|&i| distance[i].is_nan())
            .collect();
        by_front.sort_by_key(|&i| parents[i].rank);
        for front in by_front.chunk_by(|&a, &b| parents[a].rank == parents[b].rank) {
            self.crowd(&trials, front, &mut distance);
        }
        parents
            .iter_mut()
            .zip(distance)
            .for_each(|(p, d)| p.crowding = d);
    }

    /// The front of each trial of `sorted` (in the order of
    /// [`Table::precedes`]) under constrained domination: the fronts of
    /// [`super::adaptive::fronts`], by ENS-BS (see the module's comment).
    /// In that order, a trial joins the first front none of whose members
    /// dominates it; that predicate is monotone in the front's index, so
    /// it is binary-searched. With at most two objectives only a front's
    /// last member can dominate a later trial, so it stands for the front.
    /// (The replay calls [`Table::rank_into`]; the tests call this.)
    #[cfg(test)]
    fn rank(&self, sorted: &[usize]) -> Vec<usize> {
        let mut ranks = Vec::with_capacity(sorted.len());
        self.rank_into(sorted, &mut ranks, &mut Vec::new());
        ranks
    }

    /// [`Table::rank`] into `ranks`, with `last` as a buffer.
    fn rank_into(&self, sorted: &[usize], ranks: &mut Vec<usize>, last: &mut Vec<Pair>) {
        ranks.clear();
        if self.m <= 2 {
            return self.rank_pairs(sorted, ranks, last);
        }
        let all = self.m > 2;
        let mut last: Vec<usize> = Vec::new(); // each front's last member
        let mut members: Vec<Vec<usize>> = Vec::new(); // all, when m > 2
        for &t in sorted {
            let beaten = |k: usize| {
                if all {
                    members[k].iter().rev().any(|&q| self.beats(q, t))
                } else {
                    self.beats(last[k], t)
                }
            };
            let (mut lo, mut hi) = (0, last.len());
            while lo < hi {
                let mid = (lo + hi) / 2;
                if beaten(mid) {
                    lo = mid + 1;
                } else {
                    hi = mid;
                }
            }
            if lo == last.len() {
                last.push(t);
                if all {
                    members.push(Vec::new());
                }
            }
            last[lo] = t;
            if all {
                members[lo].push(t);
            }
            ranks.push(lo);
        }
    }

    /// [`Table::rank`] with at most two objectives, without branches in
    /// the test: each front is its last member's [`Pair`], and a trial's
    /// front is the number of fronts whose last member beats it (the
    /// predicate is monotone; [`front_of`]).
    fn rank_pairs(&self, sorted: &[usize], ranks: &mut Vec<usize>, last: &mut Vec<Pair>) {
        last.clear();
        for &t in sorted {
            let x = self.pair(t);
            let front = front_of(last, &x);
            if front == last.len() {
                last.push(x);
            }
            last[front] = x;
            ranks.push(front);
        }
    }

    /// Sets the crowding distances (Deb et al. 2002) of one front, given
    /// as positions in `pool`, in `distance` at those positions: per
    /// objective, the normalised gap between each member's neighbours,
    /// infinite at the two ends; 0 for failed trials, which have no
    /// values. Each objective's sort starts from the last one's order
    /// reversed: a front in the order of [`Table::precedes`] is sorted by
    /// its first objective, and with two objectives that reversed is
    /// sorted by the second, so both sorts take linear time.
    fn crowd(&self, pool: &[usize], front: &[usize], distance: &mut [f64]) {
        let k = front.len();
        front.iter().for_each(|&i| distance[i] = 0.0);
        if k == 0 || self.class(pool[front[0]]) == 2 {
            return;
        }
        let mut idx = front.to_vec();
        for j in 0..self.m {
            let v = |i: usize| self.value(pool[i], j);
            if j > 0 {
                idx.reverse();
            }
            // Mostly in order already (see above); the sort would leave
            // such a slice as it is, so it is skipped.
            if !idx.windows(2).all(|w| v(w[0]).total_cmp(&v(w[1])).is_le()) {
                idx.sort_unstable_by(|&a, &b| v(a).total_cmp(&v(b)));
            }
            let (first, last) = (idx[0], idx[k - 1]);
            distance[first] = f64::INFINITY;
            distance[last] = f64::INFINITY;
            let range = v(last) - v(first);
            if range > 0.0 {
                for w in idx.windows(3) {
                    distance[w[1]] += (v(w[2]) - v(w[0])) / range;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::adaptive::fronts;
    use super::super::problems::{hypervolume_2d, Problem, ZDT_REFERENCE};
    use super::*;

    /// Runs `problem` for up to `trials` trials in batches of 8, each with
    /// its own generator as in the study engine, stopping early once
    /// `done` holds (asked every 100 trials).
    fn drive(
        problem: Problem,
        trials: usize,
        seed: u64,
        done: impl Fn(&[Observed]) -> bool,
    ) -> Vec<Observed> {
        let (space, s) = (problem.space(), Nsga2::default());
        let mut history = Vec::with_capacity(trials);
        for b in 0u64.. {
            if history.len() >= trials || (history.len() % 100 == 0 && done(&history)) {
                break;
            }
            let mut rng = Rng::new(seed ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let n = 8.min(trials - history.len()).min(100 - history.len() % 100);
            for x in s.suggest(&space, &history, n, &mut rng) {
                history.push(problem.evaluate(&x));
            }
        }
        history
    }

    /// The hypervolume of the feasible points, as a fraction of the true
    /// front's.
    fn hv_fraction(problem: Problem, history: &[Observed]) -> f64 {
        let points: Vec<[f64; 2]> = (history.iter().filter(|o| o.feasible()))
            .filter_map(|o| o.values.as_ref().map(|v| [v[0], v[1]]))
            .collect();
        hypervolume_2d(&points, ZDT_REFERENCE) / problem.optimum()
    }

    /// The fronts of [`Table::rank`], as indices, each in increasing order.
    fn ranked(points: &[Observed]) -> Vec<Vec<usize>> {
        let table = Table::new(points);
        let mut sorted: Vec<usize> = (0..points.len()).collect();
        sorted.sort_by(|&a, &b| table.precedes(a, b));
        let mut out: Vec<Vec<usize>> = Vec::new();
        for (&t, r) in sorted.iter().zip(table.rank(&sorted)) {
            out.resize(out.len().max(r + 1), Vec::new());
            out[r].push(t);
        }
        out.iter_mut().for_each(|f| f.sort_unstable());
        out
    }

    fn point(values: &[f64], violation: f64) -> Observed {
        let values = Some(values.to_vec());
        Observed {
            x: vec![],
            values,
            violation,
            margins: Vec::new(),
        }
    }

    /// Two objectives on a mixed space, with failures, non-finite values
    /// and constraint violations among them.
    fn evaluate_mixed(i: usize, x: &[f64]) -> Observed {
        let f1 = x[0] * x[0] + x[1].ln().abs() + (x[2] - 6.0).abs();
        let f2 = (x[0] - 1.0).powi(2) + (x[3] - 30.0).abs() / 6.0;
        let values = match i % 11 {
            3 => None,
            7 => Some(vec![f64::NAN, f2]),
            _ => Some(vec![f1, f2]),
        };
        Observed {
            x: x.to_vec(),
            values,
            violation: (x[0] - 2.0).max(0.0),
            margins: Vec::new(),
        }
    }

    #[test]
    fn every_suggestion_is_legal_over_a_mixed_space() {
        let space = Space {
            dims: vec![
                Dim::Float {
                    lo: -2.0,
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
                Dim::Int { lo: -1, hi: -1 },
            ],
        };
        for population in [2, 5, 50] {
            let s = Nsga2 {
                population,
                ..Nsga2::default()
            };
            for seed in 0..12u64 {
                let (mut history, mut rng) = (Vec::new(), Rng::new(seed));
                while history.len() < 260 {
                    let n = [1, 8, 13][rng.below(3)];
                    let batch = s.suggest(&space, &history, n, &mut rng);
                    assert_eq!(batch.len(), n);
                    for x in batch {
                        assert!(
                            space.contains(&x),
                            "{x:?} after {} (seed {seed})",
                            history.len()
                        );
                        history.push(evaluate_mixed(history.len(), &x));
                    }
                }
            }
        }
        // Malformed entries (short x, NaNs, a wrong count of objectives).
        let mut history: Vec<Observed> = (0..120)
            .map(|i| evaluate_mixed(i, &space.random(&mut Rng::new(i as u64))))
            .collect();
        history[5].x = vec![f64::NAN; 2];
        history[9].values = Some(vec![1.0]);
        history[60].violation = f64::NAN;
        let out = Nsga2::default().suggest(&space, &history, 40, &mut Rng::new(1));
        assert!(out.len() == 40 && out.iter().all(|x| space.contains(x)));
        assert!(Nsga2::default()
            .suggest(&space, &history, 0, &mut Rng::new(1))
            .is_empty());
    }

    #[test]
    fn identical_inputs_give_identical_outputs() {
        let bits = |h: &[Observed]| -> Vec<u64> {
            h.iter()
                .flat_map(|o| o.x.iter().map(|v| v.to_bits()))
                .collect()
        };
        let a = drive(Problem::Zdt1, 700, 3, |_| false);
        assert_eq!(bits(&a), bits(&drive(Problem::Zdt1, 700, 3, |_| false)));
        assert_ne!(bits(&a), bits(&drive(Problem::Zdt1, 700, 4, |_| false)));
        let (space, s) = (Problem::Zdt1.space(), Nsga2::default());
        let once = s.suggest(&space, &a[..613], 8, &mut Rng::new(9));
        let again = s.suggest(&space, &a[..613], 8, &mut Rng::new(9));
        assert_eq!(format!("{once:?}"), format!("{again:?}"));
    }

    #[test]
    fn the_sort_gives_the_fronts_of_the_reference_sort() {
        let mut rng = Rng::new(11);
        for case in 0..300 {
            let m = 1 + case % 3;
            let points: Vec<Observed> = (0..1 + rng.below(60))
                .map(|_| {
                    // Coarse values, so that ties are common, and zeros
                    // of either sign.
                    let mut coarse = |_| match rng.below(6) {
                        0 if rng.uniform() < 0.5 => -0.0,
                        k => k as f64,
                    };
                    let v: Vec<f64> = (0..m).map(&mut coarse).collect();
                    let violation = if rng.uniform() < 0.3 {
                        rng.below(3) as f64 + 1.0
                    } else {
                        0.0
                    };
                    let failed = rng.uniform() < 0.1;
                    Observed {
                        values: (!failed).then_some(v),
                        ..point(&[], violation)
                    }
                })
                .collect();
            let refs: Vec<&Observed> = points.iter().collect();
            assert_eq!(ranked(&points), fronts(&refs), "case {case}");
        }
    }

    #[test]
    fn crowding_is_infinite_at_the_ends_and_one_objective_works() {
        let pts = [[0.0, 4.0], [1.0, 3.0], [3.0, 1.0], [4.0, 0.0]].map(|v| point(&v, 0.0));
        let mut d = [0.0; 4];
        Table::new(&pts).crowd(&[0, 1, 2, 3], &[0, 1, 2, 3], &mut d);
        assert_eq!((d[0], d[3]), (f64::INFINITY, f64::INFINITY));
        assert!(
            (d[1] - 1.5).abs() < 1e-12 && (d[2] - 1.5).abs() < 1e-12,
            "{d:?}"
        );
        // One objective: fronts are ranks by value.
        let one = [2.0, 1.0, 2.0, 0.5].map(|v| point(&[v], 0.0));
        assert_eq!(ranked(&one), vec![vec![3], vec![1], vec![0, 2]]);
        let h = drive(Problem::Branin, 1500, 1, |_| false);
        let best = (h.iter().filter_map(|o| o.values.as_ref().map(|v| v[0])))
            .fold(f64::INFINITY, f64::min);
        assert!(best < Problem::Branin.optimum() * 1.01, "{best}");
    }

    /// Budget: over seeds 1-6 `measure_zdt_budgets` reached 95 % at
    /// 5 800-7 100 trials (median 6 600); 9 000 leaves a quarter's margin.
    #[test]
    fn zdt1_reaches_95_percent_of_the_true_hypervolume_in_9000_trials() {
        for seed in 1..=3 {
            let f = hv_fraction(Problem::Zdt1, &drive(Problem::Zdt1, 9_000, seed, |_| false));
            assert!(f >= 0.95, "seed {seed}: {f:.4}");
        }
    }

    /// Budget: over seeds 1-6 the final population's best was within
    /// 0.43 % of the optimum after 1 000 trials (1.1 % after 600).
    #[test]
    fn constrained_domination_finds_the_gramacy_optimum_in_1000_trials() {
        for seed in 1..=3 {
            let h = drive(Problem::Gramacy, 1_000, seed, |_| false);
            let parents = Nsga2::default().parents(&h).unwrap_or_default();
            let best = parents.iter().filter(|m| m.rank == 0).map(|m| &h[m.trial]);
            for o in best {
                let v = o.values.as_ref().map_or(f64::NAN, |v| v[0]);
                assert!(
                    o.feasible() && (v / 0.5998 - 1.0).abs() < 0.01,
                    "seed {seed}: {o:?}"
                );
            }
        }
    }

    /// The trials after which the hypervolume first reaches 95 % of the
    /// true front's (checked every 100), per seed.
    #[test]
    #[ignore]
    fn measure_zdt_budgets() {
        for problem in [Problem::Zdt1, Problem::Zdt2] {
            let reached = |h: &[Observed]| hv_fraction(problem, h) >= 0.95;
            let mut at: Vec<usize> = (1..=6)
                .map(|seed| drive(problem, 60_000, seed, reached).len())
                .collect();
            println!("{problem:?}: 95 % hypervolume after {at:?} trials");
            at.sort();
            println!("{problem:?}: median {}", (at[2] + at[3]) / 2);
        }
    }

    /// The best of the final population on Gramacy's problem after a few
    /// budgets, per seed.
    #[test]
    #[ignore]
    fn measure_gramacy() {
        for seed in 1..=6 {
            let h = drive(Problem::Gramacy, 3_000, seed, |_| false);
            let best: Vec<String> = [400, 600, 800, 1_000, 1_500, 3_000]
                .map(|t| {
                    let parents = Nsga2::default().parents(&h[..t]).unwrap_or_default();
                    let o = &h[parents[0].trial];
                    format!("{t}: {:?} {}", o.values, o.feasible())
                })
                .to_vec();
            println!("seed {seed}: {}", best.join(", "));
        }
    }

    /// The memo changes no suggestion: each prefix's offspring resumed
    /// from the previous prefix's parents are those of a replay from the
    /// first trial.
    #[test]
    fn resumed_replays_suggest_what_fresh_ones_do() {
        let h = drive(Problem::Zdt1, 2000, 5, |_| false);
        let (space, s) = (Problem::Zdt1.space(), Nsga2::default());
        let mut resumed = 0;
        for k in (0..h.len()).step_by(23) {
            let warm = MEMO.get(s.memo_key(), &h[..k]);
            resumed += usize::from(warm.is_some_and(|r| r.consumed > s.population));
            let a = s.suggest(&space, &h[..k], 8, &mut Rng::new(k as u64));
            MEMO.clear();
            let b = s.suggest(&space, &h[..k], 8, &mut Rng::new(k as u64));
            assert_eq!(a, b, "prefix {k}");
        }
        assert!(resumed > 50, "{resumed} resumed");
    }

    /// One suggestion's cost with 10 000 finished trials (ZDT1: 30
    /// dimensions, 2 objectives, 200 generations to replay), for calls with
    /// n = 1 and n = 8: the mean over calls, and the median, which a loaded
    /// machine disturbs less, per call and per point.
    #[test]
    #[ignore]
    fn measure_suggestion_cost() {
        let h = drive(Problem::Zdt1, 10_000, 5, |_| false);
        let (space, s) = (Problem::Zdt1.space(), Nsga2::default());
        let t = std::time::Instant::now();
        let mut sink = 0u64;
        for _ in 0..100 {
            sink ^= memo::digest(std::hint::black_box(&h));
        }
        println!(
            "digest of 10 000 trials: {:.0} us ({sink})",
            t.elapsed().as_secs_f64() * 1e4
        );
        let t = std::time::Instant::now();
        for _ in 0..100 {
            std::hint::black_box(Table::new(std::hint::black_box(&h)));
        }
        println!(
            "table of 10 000 trials: {:.0} us",
            t.elapsed().as_secs_f64() * 1e4
        );
        // Cold: no memo, the whole run replayed. In a study: the memo
        // holds the parents from the history less the last batch of 8
        // (here one generation short, the dearer case).
        for (label, warm) in [("cold", false), ("in a study", true)] {
            for n in [1, 8] {
                let mut us: Vec<f64> = (0..300)
                    .map(|c| {
                        MEMO.clear();
                        if warm {
                            std::hint::black_box(s.parents(&h[..h.len() - 8]));
                        }
                        let start = std::time::Instant::now();
                        std::hint::black_box(s.suggest(&space, &h, n, &mut Rng::new(c)));
                        start.elapsed().as_secs_f64() * 1e6
                    })
                    .collect();
                let mean = us.iter().sum::<f64>() / us.len() as f64;
                us.sort_by(f64::total_cmp);
                let median = us[us.len() / 2];
                let per_point = median / n as f64;
                println!(
                    "ZDT1, 10 000 trials, {label}, n = {n}: mean {mean:.0} us, median \
                     {median:.0} us a call, {per_point:.0} us a point"
                );
            }
        }
    }
}
