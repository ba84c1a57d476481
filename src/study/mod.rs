//! Design studies over gear and controller spaces: the spec and its
//! validation ([`space`]), the scenario every edge checks the same way
//! ([`scenario`]), the controller space and the one conversion to a tuning
//! target ([`controller`]), samplers ([`sampler`]) and the ask/tell core
//! of adaptive studies ([`ask`]), the evaluation of
//! trials in parallel ([`run`]), ranking ([`pareto`]), grade comparison
//! ([`grades`]) and manufacturing options by yield ([`manufacturing`]), speed sweeps and their crossings ([`sweep`]) and the
//! states of studies and trials ([`state`]). Pure:
//! persistence is the store's (see [`crate::store`]).

pub mod ask;
pub mod controller;
pub mod grades;
pub mod manufacturing;
pub mod order_amplitudes;
pub mod param;
pub mod pareto;
pub mod plot_data;
pub mod ranking;
pub mod run;
pub mod sampler;
pub mod scenario;
pub mod space;
pub mod state;
pub mod sweep;

pub use ask::sample;
pub use controller::{ControllerSpace, TuneSpec};
pub use run::{
    evaluate, evaluate_all, evaluate_profiled, evaluate_within, Artifacts, Metrics, Outcome, Phases,
};
pub use sampler::Params;
pub use scenario::ScenarioSpec;
pub use space::{SpecError, StudySpec};
pub use state::{StudyState, TrialState};
