//! The swing-up runs inside the 2 kHz loop: its `update` must not allocate.

use rt_loop::controller::Controller;
use rt_loop::design::swingup::{SwingUp, SwingUpParams};
use rt_loop::sensors::Measurement;
use rt_loop::RigParams;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the test's own thread: the harness allocates on others.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn update_does_not_allocate_while_swinging_or_balancing() {
    let rig = RigParams::default();
    let k = [-67.28, -38.36, 95.88, 13.12, 60.94];
    let mut c = SwingUp::new(k, SwingUpParams::default(), &rig);
    let dt = rig.dt();
    let (mut swung, mut caught, mut finite) = (false, false, true);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    ARMED.with(|a| a.set(true));
    // A rod swinging up through the catch region and back: both branches run.
    for i in 0..20_000 {
        let t = i as f64 * dt;
        let m = Measurement {
            x: 0.05 * (3.0 * t).sin(),
            theta: std::f64::consts::PI * (1.0 - (0.7 * t).cos()) * 0.5 * 1.9,
            limit_switch: false,
        };
        let out = c.update(t, &m, 0.0);
        caught |= c.caught();
        swung |= !c.caught();
        finite &= out.force_n.is_finite();
    }
    ARMED.with(|a| a.set(false));
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(finite, "a command was not finite");
    assert!(
        swung && caught,
        "both modes must run: swung {swung}, caught {caught}"
    );
    assert_eq!(
        after - before,
        0,
        "update allocated {} times",
        after - before
    );
}
