//! `Driver::step` must not allocate, for any kind (a real-time cycle cannot afford the
//! allocator). A counting global allocator with a thread-local counter, so the harness's other
//! threads are not counted.

mod common;

use common::{all_kinds, run_loop, write_csv};
use driver::Driver;

#[global_allocator]
static GLOBAL: support::alloc_count::CountingAllocator = support::alloc_count::CountingAllocator;

fn allocs() -> u64 {
    support::alloc_count::allocations()
}

#[test]
fn step_never_allocates_for_any_kind() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path());
    let kinds = all_kinds(&csv);
    let mut drivers: Vec<Driver> = kinds
        .iter()
        .map(|c| Driver::new(c, 25.0, 1).unwrap())
        .collect();
    // The counter works (this test is able to fail).
    let before = allocs();
    let v: Vec<u8> = Vec::with_capacity(16);
    assert!(allocs() > before);
    drop(v);
    for (d, cfg) in drivers.iter_mut().zip(&kinds) {
        let before = allocs();
        let mut sum = 0.0;
        run_loop(d, 5000, |c| sum += c.driver_torque_nm);
        assert_eq!(allocs() - before, 0, "{:?} allocated in step", cfg.kind);
        assert!(sum.is_finite());
    }
}
