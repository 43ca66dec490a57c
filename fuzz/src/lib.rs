//! Fuzz targets for every parser and decoder, on the stable toolchain: a mutation fuzzer
//! ([`mutate`]) started from the corpora in `fuzz/corpus/` (trimmed from the repository's
//! fixtures), each case run under `catch_unwind`, and the largest single allocation an input
//! asked for recorded by a tracking allocator. An abort (an allocation the system refuses)
//! ends the process, so it fails the run as a panic does.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod message;
pub mod mutate;
pub mod targets;

pub use targets::{Outcome, Target, TARGETS};

/// The largest allocation requested since the last reset (bytes).
static LARGEST: AtomicUsize = AtomicUsize::new(0);

struct Tracking;

// SAFETY: every call is forwarded to the system allocator unchanged; only sizes are read.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Tracking = Tracking;

/// Accepted mutants kept as further starting points.
const POOL_MAX: usize = 512;

/// What a run found.
#[derive(Debug, Default)]
pub struct Report {
    pub target: &'static str,
    pub cases: u64,
    pub accepted: u64,
    pub rejected: u64,
    /// The panics' messages with their inputs (the first ten).
    pub panics: Vec<(String, Vec<u8>)>,
    pub panic_count: u64,
    /// The largest single allocation one input asked for (bytes).
    pub largest_allocation: usize,
    pub seconds: f64,
}

thread_local! {
    static LAST_PANIC: RefCell<String> = const { RefCell::new(String::new()) };
}

/// `cases` inputs for `t`: first the corpus as it is, then mutants of it and of the accepted
/// mutants. `progress` is called every 10 000 cases.
pub fn run(t: &Target, cases: u64, seed: u64, mut progress: impl FnMut(u64)) -> Report {
    let seeds = (t.seeds)();
    let mut pool = seeds.clone();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut r = Report {
        target: t.name,
        ..Report::default()
    };
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        LAST_PANIC.with(|p| *p.borrow_mut() = info.to_string());
    }));
    let start = Instant::now();
    for i in 0..cases {
        let input = match seeds.get(i as usize) {
            Some(s) => s.clone(),
            None if pool.is_empty() => Vec::new(),
            None => {
                let base = &pool[rng.random_range(0..pool.len())];
                let other = &pool[rng.random_range(0..pool.len())];
                mutate::mutate(&mut rng, base, other)
            }
        };
        LARGEST.store(0, Ordering::Relaxed);
        match catch_unwind(AssertUnwindSafe(|| (t.run)(&input))) {
            Ok(Outcome::Accepted) => {
                r.accepted += 1;
                if pool.len() < POOL_MAX {
                    pool.push(input);
                } else if seeds.len() < POOL_MAX {
                    let k = rng.random_range(seeds.len()..POOL_MAX);
                    pool[k] = input;
                }
            }
            Ok(Outcome::Rejected) => r.rejected += 1,
            Err(_) => {
                r.panic_count += 1;
                if r.panics.len() < 10 {
                    r.panics
                        .push((LAST_PANIC.with(|p| p.borrow().clone()), input));
                }
            }
        }
        r.largest_allocation = r.largest_allocation.max(LARGEST.load(Ordering::Relaxed));
        r.cases += 1;
        if (i + 1) % 10_000 == 0 {
            progress(i + 1);
        }
    }
    r.seconds = start.elapsed().as_secs_f64();
    std::panic::set_hook(hook);
    r
}
