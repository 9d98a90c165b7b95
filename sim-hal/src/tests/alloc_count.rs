//! `read` and `write` must not allocate: a counting allocator checks it on this thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hal::{Command, Rig};

use crate::{DamperConfig, Excitation, SensorsConfig, SimConfig, SimRig};

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|a| a.set(a.get() + 1));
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

pub(super) fn allocs() -> u64 {
    ALLOCS.with(|a| a.get())
}

#[test]
fn read_and_write_do_not_allocate() {
    let excitations = [
        Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.0 },
        Excitation::SteppedSine { amplitude_m: 2e-3, freqs_hz: vec![5.0, 8.0, 13.0], dwell_s: 0.3, ramp_s: 0.1 },
        Excitation::LinearSweep { amplitude_m: 2e-3, f_start_hz: 5.0, f_end_hz: 15.0, duration_s: 1.0, ramp_s: 0.0 },
        Excitation::Triangle { amplitude_m: 2e-3, velocity_mps: 0.05, corner_s: 0.005 },
        Excitation::None,
    ];
    for model in ["ideal", "mr", "bouc-wen"] {
        for sensors in [SensorsConfig::ideal(), SensorsConfig::realistic()] {
            for exc in &excitations {
                let mut damper = DamperConfig::from_name(model).unwrap();
                if model == "ideal" {
                    damper.set_response_time(5e-3).unwrap();
                }
                let cfg =
                    SimConfig { damper, sensors: sensors.clone(), excitation: exc.clone(), ..SimConfig::default() };
                let mut rig = SimRig::new(&cfg).unwrap();
                let before = allocs();
                for k in 0..3000u64 {
                    rig.read().unwrap();
                    let current = [0.4, 0.0, f64::NAN, 0.2][(k / 50 % 4) as usize];
                    rig.write(&Command { current, shaker: None }).unwrap();
                }
                assert_eq!(allocs(), before, "{model} {exc:?} allocated");
            }
        }
    }
}

#[test]
fn fault_injection_does_not_allocate() {
    let r = crate::RandomFaults { seed: 3, count: 200, from_s: 0.0, to_s: 1.4, max_duration_s: 0.05, kinds: vec![] };
    let cfg = SimConfig { random_faults: Some(r), ..SimConfig::default() };
    let mut rig = SimRig::new(&cfg).unwrap();
    let before = allocs();
    let mut transitions = 0;
    for _ in 0..3000u64 {
        let _ = rig.read();
        let _ = rig.write(&Command { current: 0.2, shaker: None });
        while rig.take_fault_transition().is_some() {
            transitions += 1;
        }
    }
    assert_eq!(allocs(), before, "faults allocated");
    assert!(transitions >= 300, "{transitions} transitions");
}
