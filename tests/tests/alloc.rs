//! The per-sample code of plant and controller makes zero heap allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use rrr_tests::fixtures::default_config;
use rrr_tests::ClosedLoop;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the thread under test counts: the harness's own threads allocate.
    static ARMED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if ARMED.with(|a| a.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn plant_and_controller_steps_allocate_nothing() {
    let cfg = default_config();
    let mut lp = ClosedLoop::new(&cfg).unwrap();
    // Warm up once outside the count, as the processes do before mlockall.
    lp.tick();
    // The counter must see an allocation on this thread.
    ARMED.with(|a| a.set(true));
    let probe = ALLOCATIONS.load(Ordering::SeqCst);
    drop(std::hint::black_box(vec![1u8; 16]));
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > probe, "the counting allocator counts nothing");
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut checksum = 0.0;
    for k in 1..cfg.samples() {
        let s = if k % 50 == 0 {
            let k = lp.plant.k();
            let c = lp.controller.step_without_sample(k);
            lp.plant.step(&c.tau);
            c.tau[0]
        } else {
            lp.tick().applied[0]
        };
        checksum += s;
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    ARMED.with(|a| a.set(false));
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "{} allocations in {} cycles", after - before, cfg.samples() - 1);
}
