//! Fuzz target: the scenario loader (text plus `--set` overrides) never panics, names file
//! and key in one line per problem, and what it accepts loads again unchanged.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| sbw_fuzz::scenario_text(data));
