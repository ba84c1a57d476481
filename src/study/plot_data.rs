//! A spec's `plot_data`: which trials of a study keep their plot data in
//! the store (see [`super::ranking`] for which trials lead).

use serde::{Deserialize, Serialize};

/// Which trials of a study keep their plot data (trace, spectrum, peaks,
/// orders) in the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Keep {
    /// The trials that lead when they complete (the best, the Pareto
    /// front, the top k of each objective) and every trial opened; any
    /// other is recomputed, bit for bit, when it is asked for.
    #[default]
    Leading,
    /// Every completed trial.
    All,
}

/// A spec's `plot_data`: `{"keep": "leading", "top_k": 10}` by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlotData {
    #[serde(default)]
    pub keep: Keep,
    /// How many of the best trials of each objective lead, 1 to 1000.
    #[serde(default = "default_top_k")]
    #[schema(minimum = 1, maximum = 1000)]
    pub top_k: u32,
}

fn default_top_k() -> u32 {
    10
}

/// The largest `top_k` a spec may ask for.
pub const TOP_K_MAX: u32 = 1000;

impl Default for PlotData {
    fn default() -> Self {
        Self {
            keep: Keep::Leading,
            top_k: default_top_k(),
        }
    }
}

impl PlotData {
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}
