//! Helpers shared by test binaries (and benches, by path).
pub mod http;
pub mod pg;
