//! `sbw`: the front door (thin wrapper over the supervisor library).
fn main() {}
