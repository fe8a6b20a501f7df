//! The `sbw` front door, built inside the `tests` package so its integration tests can start
//! it (`CARGO_BIN_EXE_sbw-test`) together with the participant processes it spawns.
fn main() {
    std::process::exit(supervisor::cli::main());
}
