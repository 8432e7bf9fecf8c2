//! The 50 Hz single-sample paths allocate nothing per call (a counting global allocator).

#![allow(unsafe_code)] // a GlobalAlloc implementation is unsafe by definition
#![allow(clippy::unwrap_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Par, Student, StudentConfig, StudentRuntime,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn single_sample_paths() {
    let mut teacher = ActorCritic::new(ActorCriticConfig::default()).unwrap();
    let obs = vec![0.1f32; 348];
    let mut act = vec![0.0f32; 12];
    teacher.act_inference(&obs, 1, &mut act, Par::Seq).unwrap();
    let mut rt =
        StudentRuntime::new(Student::new(StudentConfig::default()).unwrap(), 1, Par::Seq).unwrap();
    let p = vec![0.1f32; 270];
    let t = vec![1.0f32; 442];
    rt.step(&p, &t, &mut act).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..50 {
        teacher.act_inference(&obs, 1, &mut act, Par::Seq).unwrap();
        rt.step(&p, &t, &mut act).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations in 50 control steps");
}

/// One test (the counter is global: tests running side by side would count each other's).
#[test]
fn single_sample_inference_allocates_nothing_per_call() {
    single_sample_paths();
    // Two threads at batch 1: the runtime's helper thread runs each step beside it.
    let mut rt = StudentRuntime::new(
        Student::new(StudentConfig::default()).unwrap(),
        1,
        Par::rayon(2),
    )
    .unwrap();
    let p = vec![0.1f32; 270];
    let t = vec![1.0f32; 442];
    let mut act = vec![0.0f32; 12];
    rt.step(&p, &t, &mut act).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..50 {
        rt.step(&p, &t, &mut act).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "allocations in 50 two-thread control steps"
    );
}
