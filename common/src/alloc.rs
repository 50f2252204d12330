//! The processes' global allocator: it counts every allocation the loop
//! thread makes after start-up, so a test proves through the real binaries
//! that the loop never touches the system heap.
//!
//! iceoryx2 0.10 itself allocates one small `Rc` per loaned sample
//! (`ChunkMutSharedState::new`, called by every `loan_uninit`). On an armed
//! thread such small blocks come from a fixed pool in static memory that
//! `mlockall` pins and set-up prefaults: a lock-free bitmap, O(1), no
//! malloc, no syscall, no page fault. Anything the pool cannot serve falls
//! through to malloc and is counted as a heap allocation, which the tests
//! require to be zero.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, UnsafeCell};
use std::sync::atomic::{AtomicU64, Ordering};

pub struct CountingAllocator;

const BLOCK: usize = 128;
const WORDS: usize = 8;
const BLOCKS: usize = WORDS * 64;

#[repr(C, align(128))]
struct Pool(UnsafeCell<[[u8; BLOCK]; BLOCKS]>);

// SAFETY: blocks are handed out exclusively through the atomic bitmap.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool(UnsafeCell::new([[0; BLOCK]; BLOCKS]));
static USED: [AtomicU64; WORDS] = [const { AtomicU64::new(0) }; WORDS];
static HEAP: AtomicU64 = AtomicU64::new(0);
static POOLED: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

#[inline]
fn armed() -> bool {
    ARMED.try_with(|a| a.get()).unwrap_or(false)
}

fn pool_base() -> usize {
    POOL.0.get() as usize
}

#[inline]
fn in_pool(ptr: *mut u8) -> bool {
    let p = ptr as usize;
    p >= pool_base() && p < pool_base() + BLOCK * BLOCKS
}

fn pool_alloc() -> Option<*mut u8> {
    for (w, word) in USED.iter().enumerate() {
        let mut cur = word.load(Ordering::Relaxed);
        while cur != u64::MAX {
            let bit = (!cur).trailing_zeros() as usize;
            match word.compare_exchange_weak(
                cur,
                cur | (1 << bit),
                Ordering::Acquire,
                Ordering::Relaxed,
            ) {
                Ok(_) => return Some((pool_base() + (w * 64 + bit) * BLOCK) as *mut u8),
                Err(now) => cur = now,
            }
        }
    }
    None
}

fn pool_free(ptr: *mut u8) {
    let i = (ptr as usize - pool_base()) / BLOCK;
    USED[i / 64].fetch_and(!(1 << (i % 64)), Ordering::Release);
}

#[inline]
unsafe fn alloc_impl(layout: Layout, zeroed: bool) -> *mut u8 {
    if armed() {
        if layout.size() <= BLOCK && layout.align() <= BLOCK {
            if let Some(p) = pool_alloc() {
                POOLED.fetch_add(1, Ordering::Relaxed);
                if zeroed {
                    // SAFETY: p points to BLOCK writable bytes we own.
                    unsafe { std::ptr::write_bytes(p, 0, layout.size()) };
                }
                return p;
            }
        }
        HEAP.fetch_add(1, Ordering::Relaxed);
    }
    // SAFETY: forwarded unchanged.
    unsafe {
        if zeroed {
            System.alloc_zeroed(layout)
        } else {
            System.alloc(layout)
        }
    }
}

// SAFETY: every block is either from the system allocator or an exclusive
// pool block of BLOCK bytes aligned to BLOCK.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's layout, as GlobalAlloc::alloc demands.
        unsafe { alloc_impl(layout, false) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as alloc.
        unsafe { alloc_impl(layout, true) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if in_pool(ptr) {
            pool_free(ptr);
        } else {
            // SAFETY: not a pool block, so the system allocator gave it with this layout.
            unsafe { System.dealloc(ptr, layout) }
        }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if in_pool(ptr) {
            // SAFETY: new layout is valid (same align, caller-checked size).
            let new = unsafe {
                alloc_impl(
                    Layout::from_size_align_unchecked(new_size, layout.align()),
                    false,
                )
            };
            if !new.is_null() {
                // SAFETY: both blocks hold at least the copied length and are distinct.
                unsafe { std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size)) };
                pool_free(ptr);
            }
            return new;
        }
        if armed() {
            HEAP.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: not a pool block, so the system allocator gave it with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Start counting the calling thread's allocations (and serving small ones
/// from the pool).
pub fn arm() {
    ARMED.with(|a| a.set(true));
}

/// Stop counting (before best-effort work such as writing reports).
pub fn disarm() {
    ARMED.with(|a| a.set(false));
}

/// System-heap allocations made by armed threads: must stay 0.
#[inline]
pub fn count() -> u64 {
    HEAP.load(Ordering::Relaxed)
}

/// Small blocks served from the pool (iceoryx2's per-loan Rc).
#[inline]
pub fn pooled() -> u64 {
    POOLED.load(Ordering::Relaxed)
}

/// Touch every pool page so the loop never faults on it.
pub fn prefault_pool() {
    let base = pool_base() as *mut u8;
    for off in (0..BLOCK * BLOCKS).step_by(4096) {
        // SAFETY: in-bounds; the pool is unused at set-up, the write is harmless.
        unsafe { std::ptr::write_volatile(base.add(off), 0) };
    }
}
