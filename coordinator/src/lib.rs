//! The elites coordinator: run engine, lease handling, SQLite storage, gRPC services and CLI.

pub mod storage;
