//! End-to-end tests live in the e2e directory.
