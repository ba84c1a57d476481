//! feedopt: design of CNC feed drives in which a vector-controlled AC servo
//! motor drives a carriage through a reducer and a helical rack and pinion.
//!
//! The module map, from the bottom up; every arrow points down, and no two
//! modules import each other:
//!
//! - the physics, pure and with no I/O: [`numeric`], [`range`],
//!   [`budget`] and [`switch`] (helpers every layer may use), [`gear`], [`motor`],
//!   [`drive`], [`analysis`], [`tuning`]. They never import the study
//!   engine, the store, the edges, tokio or sqlx.
//! - [`study`]: the engine (specs and their one validation, samplers,
//!   evaluation of a trial, ranking, grade comparisons, the study and trial
//!   states), on the physics only.
//! - [`store`]: persistence of the study engine's types in SQLite or
//!   PostgreSQL (sqlx).
//! - [`report`]: serialisable reports with stable keys, built from the
//!   engine's results and the store's rows, for both edges.
//! - [`worker`]: the execution loop (claim, evaluate on rayon, write), the
//!   local runner and the reaper.
//! - [`server`]: the HTTP edge (axum): the JSON API and the dashboard.
//!
//! The command line is the other edge; it lives with the binary
//! (`src/cli`, used by `src/main.rs` only), so nothing here can import it.

pub mod analysis;
pub mod budget;
pub mod drive;
pub mod gear;
pub mod motor;
pub mod numeric;
pub mod range;
pub mod report;
pub mod server;
pub mod store;
pub mod study;
pub mod switch;
pub mod tuning;
pub mod worker;
