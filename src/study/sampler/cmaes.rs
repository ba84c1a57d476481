//! CMA-ES with IPOP restarts as a batch sampler.
//!
//! The evolution strategy is the (mu/mu_W, lambda)-CMA-ES of Hansen, "The
//! CMA Evolution Strategy: A Tutorial" (2016, arXiv:1604.00772): the
//! sampling, recombination, cumulative step-size adaptation and the rank-one
//! plus rank-mu covariance update of its algorithm summary, with the default
//! strategy parameters given there (positive recombination weights only, so
//! c_m = 1 and the weights sum to one). Restarts follow IPOP, Auger and
//! Hansen, "A Restart CMA Evolution Strategy With Increasing Population
//! Size" (CEC 2005): when a run stops, the next one starts from a new mean
//! with sigma0 and a population larger by `ipop_factor`.
//!
//! Replay. A [`Sampler`] keeps no state between batches, so the CMA state
//! is a function of the history, rebuilt at every call (resumed from the
//! [`super::memo`] of the previous call's state when the history starts
//! with the trials that call consumed, which gives the same state). The first `startup` trials
//! are a Latin hypercube drawn from the seed; the initial mean is the best
//! of them (or the centre of the unit cube). The later trials, in trial
//! order, are cut into generations of the current lambda; each complete
//! generation updates m, sigma, C, p_c and p_sigma from its members' stored
//! (legal) parameters in unit-cube coordinates, y = (x - m) / sigma. The
//! trials after the last complete generation belong to the generation in
//! progress, and new suggestions are further samples of the current
//! distribution. In a batched study a member may have been drawn from an
//! earlier distribution than the one it updates, so every y has its
//! Mahalanobis length clipped at sqrt(d) + 2d/(d + 2), as Hansen (2011,
//! "Injecting external solutions into CMA-ES", arXiv:1110.4181) does for
//! injected solutions; a genuine sample is rarely touched. Randomness the
//! replay needs (the restart means) comes from `Rng::new` of the seed and
//! the restart index, never from the batch generator, which only draws the
//! new samples: the same history always replays the same state.
//!
//! Bounds. The search runs in [0, 1]^d (`Dim::to_unit`/`from_unit`; a log
//! scale is theirs). A sample outside the cube is redrawn up to
//! `RESAMPLE_TRIES` times and then clipped to it. The replay uses the point
//! as evaluated, so the update sees a clipped point where it lies.
//!
//! Integers. A unit coordinate maps through `from_unit` to the cell of its
//! integer, and the stored integer maps back to its cell centre. So that a
//! small sigma does not freeze an integer, its coordinate's standard
//! deviation sigma * sqrt(C_ii) is held at no less than `INT_MARGIN` of a
//! cell by a diagonal factor a_i >= 1 applied to samples (x = m + sigma a y),
//! in the spirit of Hamano et al., "CMA-ES with Margin" (GECCO 2022): with
//! the mean at a cell centre about one sample in 80 then falls in a
//! neighbouring cell. The factor leaves C itself unchanged.
//!
//! Constraints and failures. Within a generation, feasible trials rank by
//! objective (values[0]), then infeasible ones by total violation, then
//! failed trials (no values, or a non-finite objective or violation). The
//! mu best are recombined, except failed ones, which are never selected: the
//! weights of the selected remainder are renormalised, and a generation
//! with no value at all leaves the distribution unchanged.
//!
//! Categorical dimensions are not modelled: they are drawn uniformly at
//! random (CMA-ES is not offered for categorical spaces). Neither are
//! dimensions with a single value, which always take it.
//!
//! Restarts. A run stops when sigma times the largest sqrt eigenvalue of C
//! is below `TOL_X`, the condition number of C exceeds `MAX_CONDITION`,
//! the best rank key has not improved for 10 + ceil(30 d / lambda)
//! generations (stagnation), the values of those generations' bests and of
//! the last generation span less than `TOL_FUN` (relative), the best and the
//! ceil(0.7 lambda)-th member rank equal (flat fitness), or the numbers stop
//! being finite. Lambda is then multiplied by `ipop_factor` (up to
//! `MAX_LAMBDA`) and the mean drawn uniformly in the cube.
//!
//! Cost. A call without a memo replays every generation of the history
//! (some 300 to 400 at 10 000 trials of Hartmann-6), so each is kept
//! cheap; in a study, a call replays the generations its batch completed. B, D and
//! C^(-1/2) are recomputed lazily, as in Hansen's purecma: only once more
//! than 0.5 / (d (c_1 + c_mu)) generations have passed since the last
//! decomposition ([`lazy_gap`]: every second generation at lambda = 9 in
//! 6 dimensions, every one from lambda = 18); in between, the Mahalanobis
//! clip, p_sigma and the stop tests (the condition number among them) use
//! the last ones, as purecma's do, and the state a call ends with is
//! decomposed afresh for sampling. The decomposition is a Householder
//! reduction and implicit QR without allocations
//! ([`crate::numeric::symmetric_eigen`]).
//! Samples are m + sigma a C^(1/2) z with the symmetric root
//! C^(1/2) = B D B^T: the same distribution as the tutorial's B D z, but
//! independent of the order and signs of the eigenvectors a solver
//! returns. A generation finds its mu best and its flat-fitness member by
//! selection, sorting only the mu best.

use super::adaptive::{Observed, Sampler, Space};
use super::cmaes_state::{modelled, rank, sort_key, Model, State, Work, MAX_LAMBDA};
use super::memo::{self, Memo};
use super::Rng;

/// CMA-ES with IPOP restarts; see the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Cmaes {
    /// Seeds the startup design and the restart means.
    pub seed: u64,
    /// Space-filling (Latin hypercube) trials before CMA-ES starts.
    pub startup: usize,
    /// The first population size lambda; `None`: 4 + floor(3 ln d).
    pub popsize: Option<usize>,
    /// The initial step size in unit-cube coordinates, at every restart.
    pub sigma0: f64,
    /// The factor on lambda at each restart.
    pub ipop_factor: usize,
}

impl Default for Cmaes {
    fn default() -> Self {
        Cmaes {
            seed: 0,
            startup: 0,
            popsize: None,
            sigma0: 0.25,
            ipop_factor: 2,
        }
    }
}

/// What the seed is xor-ed with for the startup design (restart r's:
/// `cmaes_state::restart_salt`), so that each draws its own stream.
const STARTUP_SALT: u64 = 0x5354_4152_5455_5053;

/// Replay states of this process's CMA-ES studies (see [`memo`]).
static MEMO: Memo<State> = Memo::new(true);

impl Cmaes {
    fn sigma0(&self) -> f64 {
        if self.sigma0.is_finite() && self.sigma0 > 0.0 {
            self.sigma0
        } else {
            Cmaes::default().sigma0
        }
    }

    fn lambda0(&self, d: usize) -> usize {
        self.popsize
            .unwrap_or_else(|| 4 + (3.0 * (d as f64).ln()).floor() as usize)
            .clamp(2, MAX_LAMBDA)
    }

    /// The CMA state after every complete generation of the history,
    /// resumed from the [`MEMO`] when an earlier call consumed the first
    /// trials of this history (the same state either way).
    fn replay(&self, model: &Model, history: &[Observed]) -> State {
        let key = self.memo_key(model);
        let (mut state, consumed, from) = match MEMO.get(key, history) {
            Some(r) => (r.state, r.consumed, Some(r.digest)),
            None => {
                let (state, start) = self.fresh(model, history);
                (state, start, None)
            }
        };
        let mut ws = Work::default();
        let mut rest = &history[consumed..];
        while rest.len() >= state.p.lambda {
            let (members, tail) = rest.split_at(state.p.lambda);
            state.generation(model, members, &mut ws);
            if state.stop {
                state.restart(model, self.ipop_factor, self.seed, self.sigma0());
            }
            rest = tail;
        }
        // A state before the startup trials are all in would start from
        // another mean than the replay of a longer history: not kept.
        if history.len() >= self.startup {
            MEMO.put(
                key,
                history,
                history.len() - rest.len(),
                state.clone(),
                from,
            );
        }
        state.refresh();
        if state.stop {
            state.restart(model, self.ipop_factor, self.seed, self.sigma0());
            state.refresh();
        }
        state
    }

    /// The replay's key in the [`MEMO`]: everything it reads besides the
    /// history.
    fn memo_key(&self, model: &Model) -> u64 {
        memo::key(&(self, &model.dims))
    }

    /// The state before the first generation, started from the best of
    /// the startup trials, and how many trials those are.
    fn fresh(&self, model: &Model, history: &[Observed]) -> (State, usize) {
        let d = model.dims.len();
        let start = self.startup.min(history.len());
        let mut m = vec![0.5; d];
        let best = history[..start]
            .iter()
            .enumerate()
            .filter(|(_, o)| rank(o).0 < 2)
            .min_by_key(|(k, o)| sort_key(&rank(o), *k))
            .map(|(_, o)| o);
        if let Some(o) = best {
            let mut u = vec![0.5; d];
            if model.unit(&o.x, &mut u) {
                m = u;
            }
        }
        (State::new(model, self.lambda0(d), m, self.sigma0()), start)
    }

    /// The startup trials: a Latin hypercube over all dimensions, drawn
    /// from the seed alone (trial t is point t whatever the batches).
    fn design(&self, space: &Space) -> Vec<Vec<f64>> {
        let n = self.startup;
        let mut rng = Rng::new(self.seed ^ STARTUP_SALT);
        let mut points = vec![Vec::with_capacity(space.dims.len()); n];
        let mut strata: Vec<usize> = (0..n).collect();
        for dim in &space.dims {
            rng.shuffle(&mut strata);
            for (p, k) in points.iter_mut().zip(&strata) {
                let u = (*k as f64 + rng.uniform()) / n as f64;
                p.push(dim.legal(dim.from_unit(u)));
            }
        }
        points
    }
}

impl Sampler for Cmaes {
    fn suggest(
        &self,
        space: &Space,
        history: &[Observed],
        n: usize,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        let model = Model::of(space);
        let d = model.dims.len();
        let design = if history.len() < self.startup {
            self.design(space)
        } else {
            Vec::new()
        };
        let state =
            (history.len() + n > self.startup && d > 0).then(|| self.replay(&model, history));
        let (mut z, mut u) = (vec![0.0; d], vec![0.0; d]);
        (history.len()..history.len() + n)
            .map(|t| {
                if let Some(p) = design.get(t) {
                    return p.clone();
                }
                let Some(state) = &state else {
                    return space.random(rng);
                };
                state.draw(rng, &mut z, &mut u);
                let mut x: Vec<f64> = space
                    .dims
                    .iter()
                    .map(|dim| {
                        if modelled(dim) {
                            0.0
                        } else {
                            dim.legal(dim.from_unit(rng.uniform()))
                        }
                    })
                    .collect();
                for ((i, dim, _), ui) in model.dims.iter().zip(&u) {
                    x[*i] = dim.legal(dim.from_unit(*ui));
                }
                x
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::adaptive::Dim;
    use super::super::cmaes_state::INT_MARGIN;
    use super::super::problems::Problem;
    use super::*;

    /// Runs a study in batches of `batch` (each from its own generator),
    /// checking every suggestion, up to `budget` trials or until `done`.
    fn drive(
        s: &Cmaes,
        space: &Space,
        f: impl Fn(usize, &[f64]) -> Observed,
        budget: usize,
        batch: usize,
        done: impl Fn(&[Observed]) -> bool,
    ) -> Vec<Observed> {
        let mut history = Vec::new();
        for b in 0u64.. {
            if history.len() >= budget || done(&history) {
                break;
            }
            let mut rng = Rng::new(s.seed.wrapping_mul(0x9E37_79B9) ^ b);
            let k = batch.min(budget - history.len());
            let xs = s.suggest(space, &history, k, &mut rng);
            assert_eq!(xs.len(), k);
            for x in xs {
                assert!(space.contains(&x), "illegal {x:?}");
                history.push(f(history.len(), &x));
            }
        }
        history
    }

    fn seeded(seed: u64) -> Cmaes {
        Cmaes {
            seed,
            ..Cmaes::default()
        }
    }

    fn observed(x: &[f64], value: f64) -> Observed {
        Observed {
            x: x.to_vec(),
            values: Some(vec![value]),
            violation: 0.0,
            margins: Vec::new(),
        }
    }

    fn value(o: &Observed) -> f64 {
        o.values.as_ref().map_or(f64::NAN, |v| v[0])
    }

    fn best(h: &[Observed]) -> &Observed {
        h.iter()
            .filter(|o| o.feasible())
            .min_by(|a, b| value(a).total_cmp(&value(b)))
            .unwrap()
    }

    fn float(lo: f64, hi: f64, log: bool) -> Dim {
        Dim::Float { lo, hi, log }
    }

    fn unit_cube(d: usize) -> Space {
        Space {
            dims: vec![float(0.0, 1.0, false); d],
        }
    }

    /// Float, log float and integers (one of a single value), and a choice.
    fn mixed() -> Space {
        Space {
            dims: vec![
                float(1.0, 3.0, false),
                float(1e-3, 10.0, true),
                Dim::Int { lo: 4, hi: 9 },
                Dim::Int { lo: -2, hi: 2 },
                Dim::Int { lo: 3, hi: 3 },
                Dim::Choice(vec![24.0, 30.0, 36.0]),
            ],
        }
    }

    /// Towards the lower (even `corner`) or the upper corner, with failed,
    /// NaN and infeasible trials mixed in by trial number.
    fn awkward(space: &Space, corner: u64) -> impl Fn(usize, &[f64]) -> Observed + '_ {
        move |t, x| {
            let sum: f64 = space.dims.iter().zip(x).map(|(d, v)| d.to_unit(*v)).sum();
            let mut o = observed(x, if corner.is_multiple_of(2) { sum } else { -sum });
            match t % 11 {
                3 => o.values = None,
                5 => o.values = Some(vec![f64::NAN]),
                7 | 8 => o.violation = 0.1 + 0.1 * sum,
                _ => {}
            }
            o
        }
    }

    #[test]
    fn every_suggestion_is_legal() {
        let space = mixed();
        for seed in 0..16u64 {
            let s = Cmaes {
                startup: [0, 6][seed as usize % 2],
                popsize: [None, Some(3), None, Some(12)][seed as usize % 4],
                ..seeded(seed)
            };
            let batch = [1, 5, 8, 13][(seed / 2) as usize % 4];
            let history = drive(&s, &space, awkward(&space, seed), 400, batch, |_| false);
            for cut in [0, 1, 9, 40, 150, 400] {
                let xs = s.suggest(&space, &history[..cut], 17, &mut Rng::new(seed + 100));
                assert_eq!(xs.len(), 17);
                assert!(xs.iter().all(|x| space.contains(x)), "seed {seed}, {cut}");
            }
        }
        // Nothing asked, only failures, nothing modelled, nothing at all.
        let (s, mut rng) = (Cmaes::default(), Rng::new(1));
        let legal = |sp: &Space, xs: Vec<Vec<f64>>| xs.iter().all(|x| sp.contains(x));
        assert!(s.suggest(&space, &[], 0, &mut rng).is_empty());
        let failed: Vec<Observed> = (0..50)
            .map(|k| Observed {
                values: None,
                ..observed(&space.random(&mut Rng::new(k)), 0.0)
            })
            .collect();
        assert!(legal(&space, s.suggest(&space, &failed, 20, &mut rng)));
        let choices = Space {
            dims: vec![Dim::Choice(vec![1.0, 2.0])],
        };
        assert!(legal(&choices, s.suggest(&choices, &failed, 5, &mut rng)));
        let empty = Space { dims: vec![] };
        assert_eq!(
            s.suggest(&empty, &[], 3, &mut rng),
            vec![Vec::<f64>::new(); 3]
        );
    }

    #[test]
    fn identical_inputs_give_identical_outputs() {
        let space = mixed();
        let bits = |h: &[Observed]| -> Vec<u64> {
            h.iter()
                .flat_map(|o| o.x.iter().map(|v| v.to_bits()))
                .collect()
        };
        let s = Cmaes {
            startup: 4,
            ..seeded(5)
        };
        let run = |s: &Cmaes| drive(s, &space, awkward(&space, 9), 300, 8, |_| false);
        let a = run(&s);
        assert_eq!(bits(&a), bits(&run(&s)));
        assert_ne!(bits(&a), bits(&run(&seeded(6))));
        // The replay takes nothing from the batch generator: one point is
        // the first of five drawn with the same generator.
        for cut in [0, 4, 57, 300] {
            let one = s.suggest(&space, &a[..cut], 1, &mut Rng::new(3));
            let five = s.suggest(&space, &a[..cut], 5, &mut Rng::new(3));
            assert_eq!(one[0], five[0]);
            assert_eq!(five, s.suggest(&space, &a[..cut], 5, &mut Rng::new(3)));
        }
    }

    #[test]
    fn startup_is_a_latin_hypercube_and_its_best_is_the_first_mean() {
        let space = unit_cube(2);
        let s = Cmaes {
            startup: 10,
            ..seeded(2)
        };
        let f = |_: usize, x: &[f64]| observed(x, (x[0] - 0.7).powi(2) + (x[1] - 0.2).powi(2));
        let h = drive(&s, &space, f, 10, 3, |_| false);
        for i in 0..2 {
            let mut strata: Vec<usize> = h.iter().map(|o| (o.x[i] * 10.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(s.replay(&Model::of(&space), &h).m, best(&h).x);
    }

    #[test]
    fn an_ellipsoid_converges() {
        // Condition 1e3 on [0, 1]^4 from the centre: sigma shrinks, the
        // mean reaches the optimum and C takes the inverse Hessian's shape
        // (axis ratio sqrt(1000) ~ 32 between the first and last axes).
        let space = unit_cube(4);
        let c = [0.3, 0.6, 0.45, 0.7];
        let f = |_: usize, x: &[f64]| {
            observed(
                x,
                (0..4)
                    .map(|i| 10f64.powi(i as i32) * (x[i] - c[i]).powi(2))
                    .sum(),
            )
        };
        for seed in 0..4 {
            let s = seeded(seed);
            let h = drive(&s, &space, f, 1000, 8, |_| false);
            let st = s.replay(&Model::of(&space), &h);
            let err =
                st.m.iter()
                    .zip(&c)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
            let ratio = (st.c[(0, 0)] / st.c[(3, 3)]).sqrt();
            println!(
                "ellipsoid seed {seed}: sigma {:.1e}, |m - x*| {err:.1e}, axis ratio {ratio:.1}",
                st.sigma
            );
            assert_eq!(st.restarts, 0);
            assert!(st.sigma < 1e-3 * s.sigma0, "{}", st.sigma);
            assert!(err < 1e-4, "{err}");
            assert!((10.0..100.0).contains(&ratio), "{ratio}");
        }
    }

    #[test]
    fn integers_reach_their_optimum_and_keep_their_margin() {
        let int = Dim::Int { lo: 0, hi: 20 };
        let space = Space {
            dims: vec![int.clone(), int, float(0.0, 1.0, false)],
        };
        let f = |_: usize, x: &[f64]| {
            observed(
                x,
                (x[0] - 13.0).powi(2) + (x[1] - 4.0).powi(2) + (x[2] - 0.2).powi(2),
            )
        };
        for seed in 0..5 {
            let s = seeded(seed);
            let h = drive(&s, &space, f, 400, 8, |_| false);
            assert_eq!(&best(&h).x[..2], &[13.0, 4.0], "seed {seed}");
            let st = s.replay(&Model::of(&space), &h);
            for i in 0..2 {
                let sd = st.sigma * st.a[i] * st.c[(i, i)].sqrt();
                assert!(sd >= INT_MARGIN / 21.0 * (1.0 - 1e-9), "{sd}");
            }
        }
    }

    #[test]
    fn finds_the_hartmann6_optimum_with_restarts() {
        // Trials until within 1e-3 of -3.32237, in batches of 8, 10 seeds.
        const BUDGET: usize = 4000;
        let p = Problem::Hartmann6;
        let target = p.optimum() + 1e-3;
        let reached = |h: &[Observed]| h.iter().rev().take(8).any(|o| value(o) <= target);
        let mut needed: Vec<usize> = (0..10)
            .map(|seed| {
                let s = seeded(seed);
                let h = drive(&s, &p.space(), |_, x| p.evaluate(x), BUDGET, 8, reached);
                let first = h.iter().position(|o| value(o) <= target).map(|k| k + 1);
                let restarts = s.replay(&Model::of(&p.space()), &h).restarts;
                println!("hartmann6 seed {seed}: {first:?} trials, {restarts} restarts");
                first.unwrap_or(usize::MAX)
            })
            .collect();
        needed.sort();
        let hits = needed.iter().filter(|n| **n != usize::MAX).count();
        let median = (needed[4] as f64 + needed[5] as f64) / 2.0;
        println!("hartmann6: {hits}/10 within 1e-3 by {BUDGET} trials, median {median}");
        assert!(hits >= 9 && median <= 3000.0, "{needed:?}");
    }

    #[test]
    fn gramacy_approaches_its_constrained_optimum() {
        let p = Problem::Gramacy;
        let mut bests: Vec<f64> = (0..5)
            .map(|seed| {
                value(best(&drive(
                    &seeded(seed),
                    &p.space(),
                    |_, x| p.evaluate(x),
                    800,
                    8,
                    |_| false,
                )))
            })
            .collect();
        bests.sort_by(f64::total_cmp);
        println!("gramacy: best feasible after 800 trials {bests:?}");
        assert!(
            bests[2] < p.optimum() + 1e-3 && bests[0] > 0.5997,
            "{bests:?}"
        );
    }

    /// The memo changes no suggestion: along a run that restarts, each
    /// prefix's suggestions resumed from the previous prefix's state are
    /// those of a replay from the first trial.
    #[test]
    fn resumed_replays_suggest_what_fresh_ones_do() {
        let (p, s) = (Problem::Hartmann6, seeded(3));
        let space = p.space();
        let h = drive(&s, &space, |_, x| p.evaluate(x), 3000, 8, |_| false);
        let (mut resumed, mut restarts) = (0, 0);
        for k in (0..h.len()).step_by(29) {
            let warm = MEMO.get(s.memo_key(&Model::of(&space)), &h[..k]);
            resumed += usize::from(warm.is_some_and(|r| r.consumed > s.startup));
            let a = s.suggest(&space, &h[..k], 8, &mut Rng::new(k as u64));
            MEMO.clear();
            let b = s.suggest(&space, &h[..k], 8, &mut Rng::new(k as u64));
            assert_eq!(a, b, "prefix {k}");
            restarts = s.replay(&Model::of(&space), &h[..k]).restarts;
        }
        assert!(
            restarts > 0 && resumed > 50,
            "{restarts} restarts, {resumed} resumed"
        );
    }

    /// One call's cost at 10 000 trials of Hartmann-6 (a run in batches of
    /// 8), for n = 1 and n = 8: the mean over 3 rounds of 300 calls, per
    /// call and per point.
    #[test]
    #[ignore]
    fn suggestion_cost_at_10000_trials() {
        let (p, s) = (Problem::Hartmann6, seeded(3));
        let space = p.space();
        let h = drive(&s, &space, |_, x| p.evaluate(x), 10_000, 8, |_| false);
        let st = s.replay(&Model::of(&space), &h);
        println!(
            "hartmann6 at {} trials: {} generations, {} restarts, lambda {}",
            h.len(),
            st.replayed,
            st.restarts,
            st.p.lambda,
        );
        // Cold: no memo, the whole run replayed. In a study: the memo
        // holds the state after the history less the last batch of 8.
        for (label, warm) in [("cold", false), ("in a study", true)] {
            for n in [1, 8] {
                let (calls, mut sink, mut means) = (300, 0.0, Vec::new());
                for round in 0..3 {
                    let mut spent = 0.0;
                    for k in 0..calls {
                        MEMO.clear();
                        if warm {
                            s.replay(&Model::of(&space), &h[..h.len() - 8]);
                        }
                        let t = std::time::Instant::now();
                        let xs = s.suggest(&space, &h, n, &mut Rng::new(round * calls + k));
                        spent += t.elapsed().as_secs_f64();
                        sink += xs[0][0];
                    }
                    means.push(spent / calls as f64 * 1e3);
                }
                let points: Vec<f64> = means.iter().map(|m| m / n as f64).collect();
                println!(
                    "{label}, n = {n}: {means:.3?} ms a call, {points:.3?} ms a point in 3 \
                     rounds of {calls} (checksum {sink:.3})"
                );
            }
        }
    }
}
