//! Fuzz target: any bytes read as any bus sample decode safely (CRC, E2E verdict, enum
//! `TryFrom`), single-bit corruptions are detected, and consumers never panic.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| sbw_fuzz::sample_bytes(data));
