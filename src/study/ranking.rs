//! A study's ranking kept as its trials complete, so that reading the best
//! trial, the top k of each objective and the Pareto front costs the size
//! of those sets, not of the study; and which trials keep their plot data
//! (the rest are recomputed when someone opens them: a trial is a pure
//! function of its spec and parameters, see [`super::run::evaluate`]).
//!
//! The ranking holds the trials that lead: the front (the non-dominated
//! trials of the least-violating class, as [`super::pareto::pareto`]) and,
//! for each objective, the `top_k` best by (violation, value, number), as
//! [`super::pareto::best`] ranks the first. A trial offered is compared
//! with the members alone: whatever beats a member beats every trial the
//! member beats, so the members are all the history a new trial needs.
//!
//! Several writers (workers on one shared store) may each offer a trial
//! against a ranking that misses the other's: then both may enter where
//! one alone would. Membership is therefore a superset of the truth, never
//! a subset: a trial leaves only when members that beat it are present.
//! The readers ([`Ranking::best`], [`Ranking::front`], [`Ranking::top`],
//! [`Ranking::best_line`]) rank the members afresh, so a surplus member
//! changes no answer.
//!
//! The ranking also holds the steps of the best-so-far line in trial-number
//! order (the feasible trials whose first objective beats, strictly, every
//! feasible completed trial numbered before them): a trial completing out of
//! order enters when it beats the steps before it and removes the later
//! steps it beats. The line over a million trials is read from its dozen
//! steps, not from the trials.

use super::pareto::{non_dominated, objectives, violation};
pub use super::plot_data::{Keep, PlotData, TOP_K_MAX};
use super::run::Metrics;
use super::space::StudySpec;
use std::cmp::Ordering;

/// A trial of the ranking: its total constraint violation, its objective
/// vector (each to be minimised, [`objectives`]), whether it is on the
/// front and, bit j, whether it is among the top k of objective j (bit
/// [`STEP`]: a step of the best-so-far line).
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    pub number: i64,
    pub violation: f64,
    pub objectives: Vec<f64>,
    pub front: bool,
    pub leads: u64,
}

impl Member {
    /// The order of [`super::pareto::best`] on objective `j`.
    fn cmp_on(&self, other: &Member, j: usize) -> Ordering {
        self.violation
            .total_cmp(&other.violation)
            .then(self.objectives[j].total_cmp(&other.objectives[j]))
            .then(self.number.cmp(&other.number))
    }

    fn dominates(&self, other: &Member) -> bool {
        let (a, b) = (&self.objectives, &other.objectives);
        a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
    }
}

/// What one offer changed: members to write (new or with new flags) and
/// members that left (to delete).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Change {
    pub upserts: Vec<Member>,
    pub removed: Vec<i64>,
}

/// The leading trials of one study.
#[derive(Debug, Clone, PartialEq)]
pub struct Ranking {
    top_k: usize,
    objectives: usize,
    members: Vec<Member>,
    /// Whether the best-so-far line's steps are kept (a study created
    /// before they were has none to build on).
    steps: bool,
}

/// Objectives a ranking can track (one bit each in [`Member::leads`]).
pub const MAX_OBJECTIVES: usize = 63;

/// The bit of [`Member::leads`] that marks a step of the best-so-far line.
pub const STEP: u64 = 1 << 63;

impl Ranking {
    /// The ranking of a spec's study from its members, keeping the
    /// best-so-far line's steps.
    pub fn new(spec: &StudySpec, members: Vec<Member>) -> Self {
        Self::stored(spec, members, true)
    }

    /// The ranking of a spec's study from its stored members; `steps`
    /// false for a study whose members were kept before the steps were
    /// (it keeps none: steps from the trials written since would be wrong,
    /// counted from a line that misses the earlier trials).
    pub fn stored(spec: &StudySpec, members: Vec<Member>, steps: bool) -> Self {
        Self {
            top_k: spec.plot_data.top_k.max(1) as usize,
            objectives: spec.objectives.len().min(MAX_OBJECTIVES),
            members,
            steps,
        }
    }

    pub fn members(&self) -> &[Member] {
        &self.members
    }

    /// Offer a completed trial's metrics; returns whether it leads now (on
    /// the front or among a top k: whether it keeps its plot data; a step
    /// of the best-so-far line alone does not) and what changed.
    pub fn offer(&mut self, spec: &StudySpec, number: i64, metrics: &Metrics) -> (bool, Change) {
        let mut objs = objectives(spec, metrics);
        objs.truncate(self.objectives);
        let new = Member {
            number,
            // + 0.0: an empty sum is -0.0, which total_cmp ranks below the
            // 0.0 that a stored member's violation reads back as.
            violation: violation(spec, metrics) + 0.0,
            objectives: objs,
            front: false,
            leads: 0,
        };
        self.offer_member(new)
    }

    fn offer_member(&mut self, mut new: Member) -> (bool, Change) {
        let before: Vec<(bool, u64)> = self.members.iter().map(|m| (m.front, m.leads)).collect();
        // The front: the least-violating class, non-dominated within it
        // (with one objective the best alone, which the top k hold).
        let class = self
            .members
            .iter()
            .filter(|m| m.front)
            .map(|m| m.violation)
            .fold(f64::INFINITY, f64::min);
        let front_empty = !self.members.iter().any(|m| m.front);
        let two_or_more = self.objectives >= 2;
        if two_or_more && (front_empty || new.violation < class) {
            self.members.iter_mut().for_each(|m| m.front = false);
            new.front = true;
        } else if two_or_more
            && new.violation == class
            && !self.members.iter().any(|m| m.front && m.dominates(&new))
        {
            for m in self.members.iter_mut().filter(|m| m.front) {
                if new.dominates(m) {
                    m.front = false;
                }
            }
            new.front = true;
        }
        // The top k of each objective.
        for j in 0..self.objectives {
            let bit = 1u64 << j;
            let mut leaders: Vec<usize> = (0..self.members.len())
                .filter(|&i| self.members[i].leads & bit != 0)
                .collect();
            leaders.sort_by(|&a, &b| self.members[a].cmp_on(&self.members[b], j));
            if leaders.len() < self.top_k {
                new.leads |= bit;
            } else if let Some(&worst) = leaders.get(self.top_k - 1) {
                if new.cmp_on(&self.members[worst], j) == Ordering::Less {
                    new.leads |= bit;
                    // The k-th leaves (and any surplus beyond it).
                    for &i in &leaders[self.top_k - 1..] {
                        self.members[i].leads &= !bit;
                    }
                }
            }
        }
        // The best-so-far line: a feasible trial whose first objective
        // beats every step numbered before it is a step; the later steps it
        // beats, or ties, are not any more. (The least value before it
        // among the flagged is the least among all completed trials before
        // it, which a true step holds, surplus or not.)
        let leads = new.front || new.leads != 0;
        if let Some(&v) = new
            .objectives
            .first()
            .filter(|v| v.is_finite() && self.steps)
        {
            if new.violation == 0.0 {
                let least_before = self
                    .members
                    .iter()
                    .filter(|m| m.leads & STEP != 0 && m.number < new.number)
                    .map(|m| m.objectives[0])
                    .fold(f64::INFINITY, f64::min);
                if v < least_before {
                    new.leads |= STEP;
                    for m in self.members.iter_mut() {
                        if m.leads & STEP != 0 && m.number > new.number && m.objectives[0] >= v {
                            m.leads &= !STEP;
                        }
                    }
                }
            }
        }
        let entered = new.front || new.leads != 0;
        let mut change = Change::default();
        for (m, (front, leads)) in self.members.iter().zip(&before) {
            if m.front != *front || m.leads != *leads {
                if m.front || m.leads != 0 {
                    change.upserts.push(m.clone());
                } else {
                    change.removed.push(m.number);
                }
            }
        }
        self.members.retain(|m| m.front || m.leads != 0);
        if entered {
            change.upserts.push(new.clone());
            self.members.push(new);
        }
        (leads, change)
    }

    /// The best trial on the first objective (feasible first, then by
    /// violation; ties by number), as [`super::pareto::best`].
    pub fn best(&self) -> Option<i64> {
        self.top(0).first().copied()
    }

    /// The top k of objective `j`, best first.
    pub fn top(&self, j: usize) -> Vec<i64> {
        let bit = 1u64 << j.min(MAX_OBJECTIVES - 1);
        let mut leaders: Vec<&Member> =
            self.members.iter().filter(|m| m.leads & bit != 0).collect();
        leaders.sort_by(|a, b| a.cmp_on(b, j));
        leaders.truncate(self.top_k);
        leaders.iter().map(|m| m.number).collect()
    }

    /// The steps of the best-so-far line of the first objective: (trial
    /// number, its value in the metric's own sign) for each completed
    /// feasible trial that beats every completed trial numbered before it,
    /// in number order; between steps the line holds the last step's
    /// value. `None` for a ranking that keeps no steps.
    pub fn best_line(&self, spec: &StudySpec) -> Option<Vec<(i64, f64)>> {
        if !self.steps {
            return None;
        }
        let mut flagged: Vec<&Member> = self
            .members
            .iter()
            .filter(|m| m.leads & STEP != 0)
            .collect();
        flagged.sort_by_key(|m| m.number);
        let sign = match spec.objectives.first().map(|o| o.direction) {
            Some(super::space::Direction::Max) => -1.0,
            _ => 1.0,
        };
        let mut best = f64::INFINITY;
        let mut steps = Vec::new();
        for m in flagged {
            if m.objectives[0] < best {
                best = m.objectives[0];
                steps.push((m.number, sign * best));
            }
        }
        Some(steps)
    }

    /// The Pareto front (trial numbers, ascending), as
    /// [`super::pareto::pareto`]; with one objective, the best alone (as
    /// study summaries give it).
    pub fn front(&self) -> Vec<i64> {
        if self.objectives < 2 {
            return self.best().into_iter().collect();
        }
        let flagged: Vec<&Member> = self.members.iter().filter(|m| m.front).collect();
        let class = flagged
            .iter()
            .map(|m| m.violation)
            .fold(f64::INFINITY, f64::min);
        let pool: Vec<&Member> = flagged
            .into_iter()
            .filter(|m| m.violation == class)
            .collect();
        let points: Vec<Vec<f64>> = pool.iter().map(|m| m.objectives.clone()).collect();
        let mut front: Vec<i64> = non_dominated(&points)
            .into_iter()
            .map(|i| pool[i].number)
            .collect();
        front.sort_unstable();
        front
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::pareto;
    use crate::study::sampler::Rng;

    fn spec(objectives: &str, constraints: &str, top_k: u32) -> StudySpec {
        serde_json::from_str(&format!(
            r#"{{"name":"r","objectives":{objectives},"constraints":{constraints},
                "sampler":{{"kind":"random","trials":1}},"plot_data":{{"top_k":{top_k}}}}}"#
        ))
        .unwrap()
    }

    /// Metrics on a coarse grid (ties and exact duplicates happen).
    fn draw(rng: &mut Rng) -> Metrics {
        let mut m = Metrics::new();
        m.insert("te_rms_um".into(), (rng.uniform() * 12.0).floor());
        m.insert("mesh_line_um".into(), (rng.uniform() * 12.0).floor());
        m.insert("ms".into(), 1.0 + (rng.uniform() * 8.0).floor() * 0.1);
        m
    }

    /// Offered one at a time, the ranking answers what the whole-study
    /// ranking answers after every trial: best, front and each top k.
    #[test]
    fn incremental_ranking_is_the_whole_study_ranking() {
        let two = r#"[{"metric":"te_rms_um","direction":"min"},{"metric":"mesh_line_um","direction":"max"}]"#;
        let one = r#"[{"metric":"te_rms_um","direction":"min"}]"#;
        // ms <= 1.35 holds for about 4 of 9 draws; <= 1.05 for 1 in 9, so
        // the first trials are often all infeasible.
        for (objectives, constraints, k) in [
            (two, "[]", 3),
            (two, r#"[{"metric":"ms","max":1.05}]"#, 5),
            (one, r#"[{"metric":"ms","max":1.35}]"#, 1),
            (one, "[]", 4),
        ] {
            let spec = spec(objectives, constraints, k);
            let mut rng = Rng::new(11);
            let mut ranking = Ranking::new(&spec, Vec::new());
            let mut all: Vec<(i64, Metrics)> = Vec::new();
            let mut kept = 0;
            for number in 0..400 {
                let m = draw(&mut rng);
                let (entered, _) = ranking.offer(&spec, number, &m);
                kept += entered as usize;
                // Read back as the store does (SQLite keeps no -0.0).
                let stored = ranking
                    .members()
                    .iter()
                    .map(|m| Member {
                        violation: m.violation.abs(),
                        ..m.clone()
                    })
                    .collect();
                ranking = Ranking::new(&spec, stored);
                all.push((number, m));
                assert_eq!(ranking.best(), pareto::best(&spec, &all), "trial {number}");
                let front = if spec.objectives.len() >= 2 {
                    pareto::pareto(&spec, &all)
                } else {
                    pareto::best(&spec, &all).into_iter().collect()
                };
                assert_eq!(ranking.front(), front, "trial {number}");
                for j in 0..spec.objectives.len() {
                    let mut sorted = all.clone();
                    sorted.sort_by(|(na, a), (nb, b)| {
                        pareto::violation(&spec, a)
                            .total_cmp(&pareto::violation(&spec, b))
                            .then(
                                pareto::objectives(&spec, a)[j]
                                    .total_cmp(&pareto::objectives(&spec, b)[j]),
                            )
                            .then(na.cmp(nb))
                    });
                    let top: Vec<i64> = sorted.iter().take(k as usize).map(|(n, _)| *n).collect();
                    assert_eq!(ranking.top(j), top, "objective {j}, trial {number}");
                }
            }
            // Only leaders stay: the members are the front, the top k and
            // the best-so-far line's steps.
            let mut leading: Vec<i64> = ranking.front();
            leading.extend(ranking.best_line(&spec).unwrap().iter().map(|s| s.0));
            for j in 0..spec.objectives.len() {
                leading.extend(ranking.top(j));
            }
            leading.sort_unstable();
            leading.dedup();
            let mut members: Vec<i64> = ranking.members().iter().map(|m| m.number).collect();
            members.sort_unstable();
            assert_eq!(members, leading);
            // Of 400 random trials far fewer than all ever led.
            assert!(kept < 200, "{kept} of 400 entered");
        }
    }

    /// What the store does with an offer's change: its rows applied to the
    /// shared members.
    fn apply(shared: &mut Ranking, change: Change) {
        shared
            .members
            .retain(|x| !change.removed.contains(&x.number));
        for u in change.upserts {
            match shared.members.iter_mut().find(|x| x.number == u.number) {
                Some(x) => *x = u,
                None => shared.members.push(u),
            }
        }
    }

    /// The best-so-far line of the completed trials, by reading all of them
    /// in number order.
    fn line_of(spec: &StudySpec, done: &[(i64, Metrics)]) -> Vec<(i64, f64)> {
        let mut sorted: Vec<&(i64, Metrics)> = done.iter().collect();
        sorted.sort_by_key(|(n, _)| *n);
        let minimise = spec.objectives[0].direction == crate::study::space::Direction::Min;
        let mut best: Option<f64> = None;
        let mut steps = Vec::new();
        for (n, m) in sorted {
            let Some(&v) = m.get(&spec.objectives[0].metric) else {
                continue;
            };
            if v.is_finite()
                && pareto::violation(spec, m) == 0.0
                && best.is_none_or(|b| if minimise { v < b } else { v > b })
            {
                best = Some(v);
                steps.push((*n, v));
            }
        }
        steps
    }

    /// Trials completing in any order, some offered by a stale writer: the
    /// line read from the ranking's steps is the line of all completed
    /// trials in number order, after every trial.
    #[test]
    fn best_line_is_the_line_of_all_completed_trials() {
        let min2 = r#"[{"metric":"te_rms_um","direction":"min"},{"metric":"mesh_line_um","direction":"min"}]"#;
        let max1 = r#"[{"metric":"mesh_line_um","direction":"max"}]"#;
        for (objectives, constraints, seed) in [
            (min2, "[]", 1),
            (min2, r#"[{"metric":"ms","max":1.35}]"#, 2),
            (max1, r#"[{"metric":"ms","min":1.2}]"#, 3),
        ] {
            let spec = spec(objectives, constraints, 2);
            let mut rng = Rng::new(seed);
            let n = 300;
            let drawn: Vec<Metrics> = (0..n).map(|_| draw(&mut rng)).collect();
            // Completion order: numbers shuffled within windows of 40, as
            // parallel workers finish them, and a few NaN results.
            let mut order: Vec<i64> = (0..n as i64).collect();
            for chunk in order.chunks_mut(40) {
                for i in (1..chunk.len()).rev() {
                    let j = (rng.uniform() * (i + 1) as f64) as usize;
                    chunk.swap(i, j.min(i));
                }
            }
            let mut shared = Ranking::new(&spec, Vec::new());
            let mut done: Vec<(i64, Metrics)> = Vec::new();
            let mut steps_seen = 0;
            for (k, &number) in order.iter().enumerate() {
                let mut m = drawn[number as usize].clone();
                if number % 37 == 5 {
                    m.insert(spec.objectives[0].metric.clone(), f64::NAN);
                }
                let mut view = shared.clone();
                if k % 4 == 3 {
                    // A stale writer: the last two offers are not in its view.
                    let recent: Vec<i64> = order[k.saturating_sub(2)..k].to_vec();
                    view.members.retain(|x| !recent.contains(&x.number));
                }
                let (_, change) = view.offer(&spec, number, &m);
                apply(&mut shared, change);
                done.push((number, m));
                let line = shared.best_line(&spec).unwrap();
                assert_eq!(line, line_of(&spec, &done), "after trial {number} ({k}th)");
                steps_seen = steps_seen.max(line.len());
            }
            // The line has steps to check, and at most one for each of the
            // 12 values `draw` gives the first objective (steps improve
            // strictly).
            assert!((2..=12).contains(&steps_seen), "{steps_seen} steps");
        }
    }

    /// A trial that is only a step of the line is kept as a member but
    /// keeps no plot data; a ranking without steps keeps none.
    #[test]
    fn a_step_alone_keeps_no_plot_data_and_old_studies_keep_no_steps() {
        let spec = spec(r#"[{"metric":"te_rms_um","direction":"min"}]"#, "[]", 1);
        let te = |v: f64| {
            let mut m = Metrics::new();
            m.insert("te_rms_um".into(), v);
            m
        };
        let mut ranking = Ranking::new(&spec, Vec::new());
        assert!(ranking.offer(&spec, 10, &te(1.0)).0);
        // Trial 5 finishes later, worse than 10 but before it by number.
        let (leads, change) = ranking.offer(&spec, 5, &te(2.0));
        assert!(!leads, "a step alone keeps no plot data");
        assert_eq!(change.upserts.len(), 1);
        assert_eq!(change.upserts[0].leads, STEP);
        assert_eq!(ranking.best_line(&spec).unwrap(), vec![(5, 2.0), (10, 1.0)]);
        // Trial 7 beats 5: 5 stays the first step, 7 the second; 10 is
        // still better than both.
        assert!(!ranking.offer(&spec, 7, &te(1.5)).0);
        assert_eq!(
            ranking.best_line(&spec).unwrap(),
            vec![(5, 2.0), (7, 1.5), (10, 1.0)]
        );
        // Trial 6 ties 5: no step (strictly better only).
        ranking.offer(&spec, 6, &te(2.0));
        assert_eq!(ranking.best_line(&spec).unwrap().len(), 3);
        // Trial 3 at 1.2 removes 5 and 7 (it beats them, before them).
        ranking.offer(&spec, 3, &te(1.2));
        assert_eq!(ranking.best_line(&spec).unwrap(), vec![(3, 1.2), (10, 1.0)]);
        assert!(ranking
            .members()
            .iter()
            .all(|m| m.number != 5 && m.number != 7));

        let mut old = Ranking::stored(&spec, Vec::new(), false);
        for (n, v) in [(4, 3.0), (2, 2.0), (9, 1.0)] {
            old.offer(&spec, n, &te(v));
        }
        assert_eq!(old.best_line(&spec), None);
        assert!(old.members().iter().all(|m| m.leads & STEP == 0));
    }

    /// Two writers that each miss the other's trial keep a surplus, never
    /// a loss: merged, the answers are the whole study's.
    #[test]
    fn a_stale_writer_leaves_a_surplus_and_the_same_answers() {
        let spec = spec(
            r#"[{"metric":"te_rms_um","direction":"min"},{"metric":"mesh_line_um","direction":"min"}]"#,
            "[]",
            2,
        );
        let mut rng = Rng::new(5);
        let mut all = Vec::new();
        let mut shared = Ranking::new(&spec, Vec::new());
        for number in 0..200 {
            let m = draw(&mut rng);
            // Every third trial is offered against the ranking as it was
            // two trials ago (another writer's two are not in it).
            let mut view = shared.clone();
            if number % 3 == 0 && number >= 2 {
                view.members.retain(|m| m.number < number - 2);
            }
            let (_, change) = view.offer(&spec, number, &m);
            apply(&mut shared, change);
            all.push((number, m));
            assert_eq!(
                shared.front(),
                pareto::pareto(&spec, &all),
                "trial {number}"
            );
            assert_eq!(shared.best(), pareto::best(&spec, &all), "trial {number}");
        }
    }
}
