//! Samplers: full grid, seeded random, Latin hypercube, which draw every
//! trial up front, and the adaptive ones ([`adaptive`]: TPE, NSGA-II,
//! CMA-ES), which suggest each batch from the results of the earlier ones.
//! Deterministic for a spec and seed (xoshiro256** seeded by splitmix64;
//! no global state but a memo of replays, which only saves work).

pub mod adaptive;
pub mod cmaes;
mod cmaes_state;
pub mod gp;
mod gp_model;
pub mod memo;
pub mod nsga2;
pub mod problems;
pub mod tpe;
mod tpe_split;

use super::space::{Param, SamplerKind, StudySpec};
use std::collections::BTreeMap;

/// One trial's parameter values, by name.
pub type Params = BTreeMap<String, f64>;

/// xoshiro256** (Blackman and Vigna), seeded through splitmix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Self {
            s: [next(), next(), next(), next()],
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal deviate (Box-Muller; one of the pair is used, so
    /// the stream stays simple to reason about).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// An index in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64).floor().min((n - 1) as f64) as usize
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = (self.next_u64() % (i as u64 + 1)) as usize;
            v.swap(i, j);
        }
    }
}

/// n points of a Latin hypercube in the unit cube of d dimensions: one
/// stratum per point in every dimension, strata shuffled per dimension, a
/// uniform point inside each.
pub fn latin_hypercube(n: usize, d: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let columns: Vec<Vec<f64>> = (0..d)
        .map(|_| {
            let mut strata: Vec<usize> = (0..n).collect();
            rng.shuffle(&mut strata);
            strata
                .into_iter()
                .map(|k| (k as f64 + rng.uniform()) / n as f64)
                .collect()
        })
        .collect();
    (0..n)
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect()
}

/// Every trial of a grid, random or LHS study, in trial-number order
/// (adaptive kinds: see [`crate::study::ask`]).
pub fn draw(spec: &StudySpec) -> Vec<Params> {
    let params = spec.parameters();
    let n = spec.sampler.trials;
    let mut rng = Rng::new(spec.sampler.seed);
    let build = |us: &[f64]| -> Params {
        params
            .iter()
            .zip(us)
            .map(|((name, p), u)| (name.to_string(), p.at(*u)))
            .collect()
    };
    match spec.sampler.kind {
        SamplerKind::Random => (0..n)
            .map(|_| build(&params.iter().map(|_| rng.uniform()).collect::<Vec<_>>()))
            .collect(),
        SamplerKind::Lhs => latin_hypercube(n, params.len(), &mut rng)
            .iter()
            .map(|u| build(u))
            .collect(),
        SamplerKind::Grid => grid(&params, n),
        // Adaptive kinds draw batch by batch (crate::study::ask); drawn up
        // front they are random.
        SamplerKind::Tpe | SamplerKind::Nsga2 | SamplerKind::Cmaes | SamplerKind::Auto => (0..n)
            .map(|_| build(&params.iter().map(|_| rng.uniform()).collect::<Vec<_>>()))
            .collect(),
    }
}

/// Levels per parameter: discrete ones take all their values; continuous
/// ones share what is left of the budget equally (at least 2 each, ends
/// included). The full factorial is listed in lexicographic order and cut
/// at the budget.
fn grid(params: &[(&'static str, &Param)], budget: usize) -> Vec<Params> {
    let discrete: usize = params
        .iter()
        .filter_map(|(_, p)| p.levels())
        .product::<usize>()
        .max(1);
    let continuous = params.iter().filter(|(_, p)| p.levels().is_none()).count();
    let per_continuous = if continuous == 0 {
        1
    } else {
        ((budget as f64 / discrete as f64)
            .powf(1.0 / continuous as f64)
            .floor() as usize)
            .max(2)
    };
    let levels: Vec<Vec<f64>> = params
        .iter()
        .map(|(_, p)| match p.levels() {
            Some(l) => (0..l).map(|k| p.at((k as f64 + 0.5) / l as f64)).collect(),
            None => {
                let l = per_continuous;
                (0..l)
                    .map(|k| {
                        if let Param::Range {
                            range: [a, b], log, ..
                        } = p
                        {
                            let u = k as f64 / (l - 1) as f64;
                            if *log {
                                (a.ln() + u * (b.ln() - a.ln())).exp()
                            } else {
                                a + u * (b - a)
                            }
                        } else {
                            p.at(0.5)
                        }
                    })
                    .collect()
            }
        })
        .collect();
    let total: usize = levels.iter().map(Vec::len).product();
    (0..total.min(budget))
        .map(|mut idx| {
            let mut out = Params::new();
            for ((name, _), values) in params.iter().zip(&levels).rev() {
                out.insert(name.to_string(), values[idx % values.len()]);
                idx /= values.len();
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: &str, trials: usize, gear: &str) -> StudySpec {
        serde_json::from_str(&format!(
            r#"{{"name":"s","gear":{gear},"objectives":[{{"metric":"te_rms_um","direction":"min"}}],"sampler":{{"kind":"{kind}","trials":{trials},"seed":7}}}}"#
        ))
        .unwrap()
    }

    #[test]
    fn lhs_puts_one_point_in_every_stratum() {
        let s = spec(
            "lhs",
            20,
            r#"{"helix_deg":{"range":[10,30]},"face_width_mm":{"range":[20,40]}}"#,
        );
        let trials = draw(&s);
        assert_eq!(trials.len(), 20);
        for (name, lo, hi) in [("helix_deg", 10.0, 30.0), ("face_width_mm", 20.0, 40.0)] {
            let mut strata: Vec<usize> = trials
                .iter()
                .map(|t| (((t[name] - lo) / (hi - lo)) * 20.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..20).collect::<Vec<_>>(), "{name}");
        }
    }

    #[test]
    fn grid_cardinality_bounds_integers_and_choices() {
        let s = spec(
            "grid",
            1000,
            r#"{"grade":{"range":[4,9],"int":true},"teeth":{"choices":[24,30]},"helix_deg":{"range":[10,30]}}"#,
        );
        let trials = draw(&s);
        // 6 grades x 2 teeth x floor(1000 / 12) = 83 helix levels.
        assert_eq!(trials.len(), 6 * 2 * 83);
        assert!(trials.iter().all(|t| [24.0, 30.0].contains(&t["teeth"])));
        assert!(trials
            .iter()
            .all(|t| (4.0..=9.0).contains(&t["grade"]) && t["grade"].fract() == 0.0));
        assert!(
            trials.iter().any(|t| t["helix_deg"] == 10.0)
                && trials.iter().any(|t| t["helix_deg"] == 30.0)
        );
        let capped = draw(&spec(
            "grid",
            7,
            r#"{"grade":{"range":[4,9],"int":true},"teeth":{"choices":[24,30]}}"#,
        ));
        assert_eq!(capped.len(), 7);
    }

    #[test]
    fn random_is_seeded_and_in_bounds() {
        let s = spec(
            "random",
            50,
            r#"{"helix_deg":{"range":[10,30]},"bore_radius_mm":{"range":[6,12],"log":true}}"#,
        );
        let a = draw(&s);
        assert_eq!(a, draw(&s));
        assert!(a.iter().all(|t| (10.0..30.0).contains(&t["helix_deg"])
            && (6.0..12.0).contains(&t["bore_radius_mm"])));
        let mut other = s.clone();
        other.sampler.seed = 8;
        assert_ne!(a, draw(&other));
    }
}
