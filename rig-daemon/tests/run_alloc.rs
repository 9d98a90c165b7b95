//! The RT loop allocates nothing once running: a counting global allocator (per thread) and the
//! loop's cycle hook check it on the RT thread after a warm-up, through every path a run takes here:
//! sleeping on deadlines, the sim read/write, the cycle, the estimator settling (a safety event),
//! injected stalls (overruns, the skip, the overrun fail-safe), log pushes into the real logger's
//! channel, and the final fail-safe write. The thread is set up as the daemon's RT thread is.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use rig_daemon::config::{DaemonConfig, OnRefused, StallConfig};
use rig_daemon::log::{Logger, RunInfo};
use rig_daemon::rt::{os, run_loop, LoopConfig, Shared, StopReason};
use rig_daemon::safety::FailCause;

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

const WARM_UP: u64 = 50;
static BASELINE: AtomicU64 = AtomicU64::new(0);
static WORST: AtomicU64 = AtomicU64::new(0);
static CHECKED: AtomicU64 = AtomicU64::new(0);

/// Runs on the RT thread after every cycle: a plain function, a thread-local read, atomics.
fn hook(executed: u64) {
    let n = ALLOCS.with(|a| a.get());
    if executed == WARM_UP {
        BASELINE.store(n, Ordering::Relaxed);
    } else if executed > WARM_UP {
        WORST.fetch_max(n - BASELINE.load(Ordering::Relaxed), Ordering::Relaxed);
        CHECKED.fetch_add(1, Ordering::Relaxed);
    }
}

#[test]
fn the_rt_loop_does_not_allocate_after_warm_up() {
    let dir = std::env::temp_dir().join(format!("rig-alloc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cfg = DaemonConfig::default();
    cfg.sim.period_ns = 1_000_000;
    cfg.sim.physics_step_ns = 50_000;
    cfg.log.dir = dir.join("logs");
    cfg.overrun.startup_window_s = 0.0;
    cfg.overrun.failsafe_after_consecutive = 1;
    cfg.overrun.recover_after_s = 0.0;
    // After the estimator settles (0.75 s): an overrun, the overrun fail-safe, its recovery.
    cfg.test.stalls = vec![StallConfig { at_cycle: 900, periods: 2 }];
    // Injected faults after the warm-up: their events and the fail-safe paths run on the RT thread too.
    use sim_hal::{FaultConfig, FaultKind, FaultSignal};
    let fault =
        |at_s: f64, kind| FaultConfig { at_s, duration_s: 0.005, kind, signal: FaultSignal::XRel, magnitude: 0.0 };
    cfg.sim.faults =
        vec![fault(0.96, FaultKind::Nan), fault(1.0, FaultKind::ReadError), fault(1.08, FaultKind::WriteError)];
    // The config's current map, which the steps without i_max_a use, is the shipped damper map: its
    // inverse runs on the RT thread under the passive, R-S, N-R-S and fuzzy steps.
    cfg.cycle.current_map = controllers::CurrentMapConfig::DamperMap {
        c_max_nspm: 300.0,
        file: Some(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/maps/bed-mr.json").into()),
        map: None,
    };
    rig_daemon::config::read_current_map_file(&mut cfg.cycle.current_map, "cycle.current_map").unwrap();
    let (mut backend, mut cycle) = cfg.build().unwrap();
    // Experiment steps after the warm-up switch law, current map and excitation on the RT thread.
    let plan = rig_daemon::experiment::parse(
        "name = \"alloc\"\n\
         [[block]]\nkind = \"step\"\nname = \"a\"\nlaw = { law = \"passive\" }\nduration_s = 0.95\n\
         excitation = { kind = \"sine\", amplitude_m = 0.002, freq_hz = 9.0 }\n\
         [[block]]\nkind = \"step\"\nname = \"b\"\nlaws = [{ law = \"rakheja-sankar\" }, { law = \"nrs\" }]\n\
         i_max_a = [0.3, 0.2]\nduration_s = 0.05\n\
         excitation = { kind = \"stepped-sine\", amplitude_m = 0.002, freqs_hz = [7.0, 11.0], dwell_s = 0.1 }\n\
         [[block]]\nkind = \"step\"\nname = \"c\"\nlaw = { law = \"fuzzy\", c_max_nspm = 300.0 }\nduration_s = 0.9\n",
        "alloc plan",
        &cfg.cycle.current_map,
    )
    .unwrap();
    let mut schedule =
        rig_daemon::experiment::Schedule::new(&plan, cfg.sim.period_ns, &cfg.cycle.limits, Some(&backend)).unwrap();
    // The fuzzy step outlasts the estimator's re-settling after the injected read error at 1 s.
    assert!(schedule.start_cycle(1) > WARM_UP && schedule.end_cycle() <= 2100);
    let info = RunInfo {
        config_toml: toml::to_string(&cfg).unwrap(),
        period_ns: cfg.sim.period_ns,
        backend: "sim".into(),
        started_unix_ns: 0,
        ..Default::default()
    };
    let (logger, sink) = Logger::start(&cfg.log, info).unwrap();
    let shared = Arc::new(Shared::default());
    let loop_cfg = LoopConfig {
        max_deadlines: Some(2100),
        overrun: cfg.overrun.clone(),
        hal_stop_after: 0,
        fail_safe_a: cfg.cycle.limits.fail_safe_a,
        realtime: false,
    };
    let thread_shared = Arc::clone(&shared);
    let report = std::thread::spawn(move || {
        // As the daemon's RT thread: SCHED_FIFO and locked memory where allowed (best-effort otherwise).
        let request = os::Request {
            priority: 80,
            cpu: None,
            lock_memory: true,
            stack_prefault_bytes: 256 << 10,
            cpu_dma_latency: false,
        };
        let (setup, _guard) = os::setup(&request);
        println!("RT setup: {}", setup.line(OnRefused::BestEffort).unwrap_or_else(|| "granted".into()));
        let r =
            run_loop(&mut backend, &mut cycle, &loop_cfg, &sink, &thread_shared, Some(hook), Some(&mut schedule), None);
        assert_eq!(schedule.applied(), schedule.len(), "every step was applied");
        r
    })
    .join()
    .unwrap();
    let stats = logger.finish();
    assert_eq!(report.stopped_by, StopReason::Duration);
    // The paths below ran after the warm-up (the machine may add overruns of its own; more is fine).
    assert!(report.overruns >= 1, "the stall made an overrun");
    assert!(report.overrun_fail_safe_entries >= 1, "the overrun entered the overrun fail-safe");
    assert!(report.fail_safe_entries[FailCause::Overrun as usize] >= 1);
    assert!(report.events.safety >= 2, "safety transitions were pushed");
    assert_eq!(report.events.faults, 6, "each injected fault's start and end");
    assert!(report.hal_errors >= 10, "injected read and write errors");
    let checked = CHECKED.load(Ordering::Relaxed);
    assert!(checked + WARM_UP + 10 >= report.cycles, "the hook saw the cycles: {checked} of {}", report.cycles);
    assert_eq!(WORST.load(Ordering::Relaxed), 0, "the RT loop allocated after warm-up");
    assert!(stats.messages_written > 1000, "the real logger took the pushes: {stats:?}");
    // The fuzzy step's law ran (through the damper map), not only the fail-safe.
    let log = std::fs::read_dir(dir.join("logs")).unwrap().map(|e| e.unwrap().path()).next().unwrap();
    let log = rig_daemon::log::read_states(&log).unwrap();
    let fuzzy = log.records.iter().filter(|r| r.branch == controllers::Branch::Fuzzy && r.fail_safe.is_none()).count();
    assert!(fuzzy >= 30, "{fuzzy} cycles of the fuzzy law out of fail-safe");
    std::fs::remove_dir_all(&dir).ok();
}
