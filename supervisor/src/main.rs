//! `sbw`: the front door (thin wrapper over the supervisor library; see `supervisor::cli`).
fn main() {
    std::process::exit(supervisor::cli::main());
}
