//! # support: test support of sbw-cosim (a dev-dependency only)
//!
//! Helpers that only tests need. Its own crate so that none of it is part of the bus contract
//! in `bus-types` or reaches a library or binary: the crates that use it take it under
//! `[dev-dependencies]` only, and it is never published.
//!
//! - [`alloc_count`]: a counting global allocator with a thread-local counter, for the tests
//!   that check that the step functions and participant nodes do not allocate per cycle.

pub mod alloc_count;
