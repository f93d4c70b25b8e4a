//! The real-time loop does not allocate: with a counting global allocator, a whole
//! closed-loop run on the simulated rig (commands in, samples and events out)
//! happens without a single allocation anywhere in the process, once the run was
//! built by the owner. (One test in this file: nothing else runs meanwhile.)

#[path = "it/common/mod.rs"]
mod common;

use common::*;
use rt_loop::daq::SimDaq;
use rt_loop::effects::Effects;
use rt_loop::rt::{LoopConfig, RigEvent, RigHandle, RunSpec, StopReason, SupervisorConfig};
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
    // A heartbeat every 200 periods (0.1 s): the first one says the loop has done
    // its setup (logs, pages faulted in) and is in its periodic work.
    let cfg = LoopConfig {
        heartbeat_periods: 200,
        ..test_loop()
    };
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), cfg).unwrap();
    let (exp, _) = from_data("gantry_square_p6.json", 1.0);
    let mut samples = Vec::with_capacity(4096);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "no heartbeat from the loop");
        if let Some(RigEvent::Heartbeat { .. }) = rig.poll_event() {
            break;
        }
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
