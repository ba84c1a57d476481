//! Helpers shared by test binaries (and benches, by path): fixtures (temp
//! dirs, a runtime, study specs), a real server process with a tiny HTTP
//! client, and a PostgreSQL server for the shared-store tests.
pub mod fixture;
pub mod http;
pub mod pg;
pub mod synthetic;
