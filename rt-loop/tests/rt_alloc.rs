//! The real-time loop does not allocate: with a counting global allocator, a whole
//! closed-loop run on the simulated rig (commands in, samples and events out)
//! happens without a single allocation anywhere in the process, once the run was
//! built by the owner. (One test in this file: nothing else runs meanwhile.)

#[path = "it/common/mod.rs"]
mod common;

use common::*;
use rt_loop::daq::SimDaq;
use rt_loop::effects::Effects;
use rt_loop::rt::{RigEvent, RigHandle, RunSpec, StopReason, SupervisorConfig};
use rt_loop::RigParams;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_run_allocates_nothing_on_the_real_time_thread() {
    let daq = SimDaq::new(RigParams::default(), Effects::default());
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap();
    let (exp, _) = from_data("gantry_square_p6.json", 1.0);
    let mut samples = Vec::with_capacity(4096);
    let t_spawn = Instant::now();
    let deadline = t_spawn + Duration::from_secs(10);
    // Let the loop settle (its setup logs and faults in pages).
    while t_spawn.elapsed() < Duration::from_millis(100) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let id = rig
        .start(RunSpec {
            experiment: exp,
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    // From here on, the owner's side only sleeps, feeds, drains into spare
    // capacity and polls: it does not allocate either.
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let finished = loop {
        assert!(Instant::now() < deadline, "no end");
        rig.feed_watchdog();
        rig.drain_samples(&mut samples);
        let mut end = None;
        while let Some(e) = rig.poll_event() {
            if let RigEvent::Finished { run_id, reason, .. } = e {
                if run_id == id {
                    end = Some(reason);
                }
            }
        }
        if let Some(r) = end {
            break r;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let during = ALLOCATIONS.load(Ordering::SeqCst) - before;
    rig.drain_samples(&mut samples);
    assert_eq!(finished, StopReason::Completed);
    assert_eq!(samples.len(), 2001);
    assert_eq!(during, 0, "{during} allocations during the run");
    rig.shutdown();
}
