//! The elites coordinator: run engine, lease handling, SQLite storage, gRPC services and CLI.

pub mod analyze;
pub mod blocking;
pub mod cli;
pub mod config;
pub mod driver;
pub mod embedded;
pub mod engine;
pub mod generation;
pub mod heartbeat;
pub mod learner;
pub mod log_limit;
pub mod report;
pub mod rollout;
pub mod service;
pub mod session;
pub mod setup;
pub mod status;
pub mod storage;
pub mod study;
pub mod untrusted;
pub mod wire_limits;
