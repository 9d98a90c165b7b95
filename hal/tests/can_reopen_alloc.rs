//! Looking for a vanished CAN interface again runs on the RT thread (`CanRig::read`, every 200 ms
//! while it is gone): the attempt that finds no interface must not allocate. `open` takes the same
//! path (`bind_socket`); here, on any host, the interface does not exist. (Binding a new socket
//! once it is back needs AF_CAN: tests/tests/qemu_can_reopen.rs runs that in a guest.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use hal::can::{CanConfig, CanRig};
use hal::HalError;

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn an_attempt_that_finds_no_interface_allocates_nothing() {
    let cfg = CanConfig {
        interface: "rignone7".into(),
        dbc: concat!(env!("CARGO_MANIFEST_DIR"), "/../config/can/rig-sensor-node.dbc").into(),
        ..CanConfig::default()
    };
    let mut rig = CanRig::new(&cfg).unwrap();
    let first = rig.open().unwrap_err();
    assert!(matches!(first, HalError::Device { device: "rignone7", .. }), "{first}");
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..100 {
        assert_eq!(rig.open().unwrap_err(), first);
    }
    // One test in this binary: nothing else allocates meanwhile.
    assert_eq!(ALLOCS.load(Ordering::Relaxed) - before, 0, "allocations in 100 failed attempts");
    assert!(!rig.is_open());
}
