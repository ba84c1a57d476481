//! The mesh stiffness over one mesh period as the simulation reads it: M
//! samples, each the mean over its 1/M of the period (built by
//! [`super::stiffness::MeshStiffness::curve`]), looked up at any mesh phase
//! by linear interpolation between sample centres, twice a model
//! evaluation.

use crate::numeric::floor;

/// Mesh stiffness over one mesh period. Sample m is the mean over phases
/// [m/M, (m+1)/M); mesh phase 0 is the instant a tooth pair's contact line
/// enters the path of contact at the face z = 0. The phase advances by one
/// per transverse base pitch of travel, i.e. per 2 pi / z of pinion rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessCurve {
    pub slices: usize,
    samples_n_per_m: Vec<f64>,
    pub mean_n_per_m: f64,
    pub min_n_per_m: f64,
    pub max_n_per_m: f64,
}

impl StiffnessCurve {
    pub(super) fn new(slices: usize, samples: Vec<f64>) -> Self {
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let min = samples.iter().copied().fold(f64::INFINITY, f64::min);
        let max = samples.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Self {
            slices,
            samples_n_per_m: samples,
            mean_n_per_m: mean,
            min_n_per_m: min,
            max_n_per_m: max,
        }
    }

    pub fn positions(&self) -> usize {
        self.samples_n_per_m.len()
    }

    pub fn samples_n_per_m(&self) -> &[f64] {
        &self.samples_n_per_m
    }

    /// Mesh phase at the centre of sample m.
    pub fn phase_of(&self, m: usize) -> f64 {
        (m as f64 + 0.5) / self.positions() as f64
    }

    /// Peak-to-peak variation relative to the mean.
    pub fn ripple(&self) -> f64 {
        (self.max_n_per_m - self.min_n_per_m) / self.mean_n_per_m
    }

    /// Stiffness at any mesh phase (wrapped to one period), by linear
    /// interpolation between sample centres: O(1), no allocation.
    #[inline]
    pub fn stiffness_at(&self, mesh_phase: f64) -> f64 {
        let n = self.samples_n_per_m.len();
        // floor instead of rem_euclid: fmod showed in the simulation profile;
        // and floor by truncation, since x86-64's baseline has no rounding
        // instruction and f64::floor is a libm call (1.7 % of a run), as was
        // the integer division of rem_euclid by n: x lies in [-0.5, n - 0.5],
        // so its floor is -1 (the last sample) or an index. The same
        // numbers to the bit (tested).
        let x = (mesh_phase - floor(mesh_phase)) * n as f64 - 0.5;
        let xf = floor(x);
        let t = x - xf;
        let i = if xf < 0.0 {
            n - 1
        } else {
            (xf as usize).min(n - 1)
        };
        let j = if i + 1 == n { 0 } else { i + 1 };
        self.samples_n_per_m[i] * (1.0 - t) + self.samples_n_per_m[j] * t
    }
}
