//! Runs inside the QEMU guest of tests/tests/qemu_comedi.rs, against the kernel's comedi_test driver
//! (/dev/comedi0: AI subdevice 0 and AO subdevice 1, 8 channels each, maxdata 0xffff, +/-10 V and
//! +/-5 V; an INSN_READ of AI channel n returns what was last written to AO channel n).
//!
//! - `comedi_guest check`: the backend's functional checks; prints `ok: ...` per check, exits 1 at the
//!   first failure with `FAIL: ...`.
//! - `comedi_guest set CHAN RAW`: write raw counts to AO channel CHAN (to feed an AI channel).
//! - `comedi_guest get CHAN`: print the raw counts of AI channel CHAN.
//! - `comedi_guest plant STOPFILE`: the simulated plant (sim_hal::SimRig, thesis test bed, MR damper,
//!   ideal sensors) on the far side of the DAQ for a concurrent `rig run` (tests/qemu/comedi-loop.toml),
//!   until STOPFILE exists; prints its truth (see [`plant`]).
//! - `comedi_guest wait-change CHAN RAW`: wait until AI channel CHAN reads something other than RAW.
//! - `comedi_guest detach`: COMEDI_DEVCONFIG with no config, which detaches the driver from the device
//!   (as `comedi_config -r` does) while other processes hold it open: the device goes away under them.
//!
//! Guest wiring (AO n feeds AI n): AI 0 = load cell slot reading back the damper command (AO 0),
//! AI 1..3 = a_base, a_mass, x_rel fed from AO 1..3, AO 4 = shaker drive (read back on AI 4).

use std::alloc::{GlobalAlloc, Layout, System};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use hal::comedi::uapi::{self, ComediInsn, ComediInsnlist};
use hal::comedi::{AiSpec, AoSpec, Aref, ChannelRef, ComediDevice, ComediRig, ComediSpec, SubdeviceKind};
use hal::{Command, HalError, Rig, SignalStatus};

/// Counts allocations, so the check can prove read/write allocate nothing.
struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);
// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}
#[global_allocator]
static A: Counting = Counting;

const DEV: &str = "/dev/comedi0";
const GAIN_A_PER_V: f64 = 0.04;
const FAIL_SAFE_A: f64 = 0.1;
const SHAKER_V_PER_M: f64 = 1000.0;
const ACCEL_V_PER_MPS2: f64 = 0.1 / 9.80665;
const POT_M_PER_V: f64 = 1.0 / 33.0;

fn ch(subdevice: u32, channel: u32, range: u32) -> ChannelRef {
    ChannelRef { subdevice, channel, range, aref: Aref::Ground }
}

fn spec() -> ComediSpec {
    ComediSpec {
        device: PathBuf::from(DEV),
        period_ns: 2_000_000,
        a_base: AiSpec { chan: ch(0, 1, 0), scale: 1.0 / ACCEL_V_PER_MPS2, offset: 0.0 },
        a_mass: AiSpec { chan: ch(0, 2, 0), scale: 1.0 / ACCEL_V_PER_MPS2, offset: -0.5 / ACCEL_V_PER_MPS2 },
        // The +/-5 V range: decoding must use the range asked for, not range 0.
        x_rel: AiSpec { chan: ch(0, 3, 1), scale: POT_M_PER_V, offset: -0.1 },
        force: Some(AiSpec { chan: ch(0, 0, 0), scale: 1.0, offset: 0.0 }),
        damper: AoSpec { chan: ch(1, 0, 0), volts_per_unit: 1.0 / GAIN_A_PER_V, offset_v: 0.0 },
        shaker: Some(AoSpec { chan: ch(1, 4, 0), volts_per_unit: SHAKER_V_PER_M, offset_v: 0.0 }),
        fail_safe_a: FAIL_SAFE_A,
        i_max_a: 0.4,
    }
}

type Check = Result<(), String>;

/// A change to the good spec and the start of the error it must give.
type BadSpec = (fn(&mut ComediSpec), &'static str);

macro_rules! ensure {
    ($cond:expr, $($msg:tt)*) => {
        let ok: bool = $cond;
        if !ok {
            return Err(format!($($msg)*));
        }
    };
}

/// Raw counts for `volts` on a +/-10 V, 16-bit channel.
fn raw10(volts: f64) -> u32 {
    ((volts + 10.0) / 20.0 * 65535.0).round() as u32
}

fn device_info(dev: &ComediDevice) -> Check {
    let i = dev.info();
    ensure!(i.driver == "comedi_test" && i.board == "comedi_test", "driver/board {} / {}", i.driver, i.board);
    ensure!(i.subdevices.len() == 2, "{} subdevices", i.subdevices.len());
    for (s, kind) in i.subdevices.iter().zip([SubdeviceKind::Ai, SubdeviceKind::Ao]) {
        ensure!(s.kind == kind && s.n_chan == 8, "subdevice {}: {}", s.index, s.describe());
        ensure!(s.maxdata.iter().all(|&m| m == 0xffff), "subdevice {} maxdata {:?}", s.index, s.maxdata);
        let r = &s.ranges[0];
        ensure!(
            r.len() == 2 && r[0].min == -10.0 && r[0].max == 10.0 && r[1].min == -5.0 && r[1].max == 5.0,
            "subdevice {} ranges {:?}",
            s.index,
            r
        );
    }
    println!(
        "ok: device info: {} ({}), comedi {}",
        i.name(),
        i.subdevices.iter().map(|s| s.describe()).collect::<Vec<_>>().join("; "),
        i.version_text()
    );
    Ok(())
}

fn config_errors(dev: &ComediDevice) -> Check {
    let cases: [BadSpec; 5] = [
        (|s| s.a_base.chan.channel = 8, "comedi.a_base.channel = 8: subdevice 0 of /dev/comedi0 (driver comedi_test, board comedi_test) has channels 0..=7"),
        (|s| s.x_rel.chan.range = 2, "comedi.x_rel.range = 2: channel 3 of subdevice 0 offers ranges 0: -10..10 V, 1: -5..5 V"),
        (|s| s.damper.chan.subdevice = 0, "comedi.damper.subdevice = 0: subdevice 0 (AI, 8 channels"),
        (|s| s.a_mass.chan.subdevice = 7, "comedi.a_mass.subdevice = 7: /dev/comedi0 (driver comedi_test, board comedi_test) has no such subdevice"),
        (|s| s.i_max_a = 1.0, "comedi.damper: I_max (cycle.limits.i_max_a) = 1 A needs 25 V, outside AO range 0 -10..10 V"),
    ];
    for (edit, want) in cases {
        let mut s = spec();
        edit(&mut s);
        let e = s.check(dev.info()).err().map(|e| e.to_string()).unwrap_or_default();
        ensure!(e.starts_with(want), "config error\n  got:  {e}\n  want: {want}...");
        println!("ok: config error: {e}");
    }
    Ok(())
}

fn startup_writes_fail_safe(dev: &ComediDevice) -> Result<ComediRig, String> {
    dev.write_raw(&ch(1, 0, 0), 50_000).map_err(|e| e.to_string())?;
    let rig = ComediRig::open(&spec()).map_err(|e| e.to_string())?;
    let raw = dev.read_raw(&ch(0, 0, 0)).map_err(|e| e.to_string())?;
    let want = raw10(FAIL_SAFE_A / GAIN_A_PER_V);
    ensure!(raw.abs_diff(want) <= 1, "after open the damper AO holds {raw} counts, want the fail-safe {want}");
    println!("ok: open wrote the fail-safe current {FAIL_SAFE_A} A ({want} counts) over 50000");
    Ok(rig)
}

fn decoding(dev: &ComediDevice, rig: &mut ComediRig) -> Check {
    let lsb10 = 20.0 / 65535.0;
    let lsb5 = 10.0 / 65535.0;
    for volts in [-7.5, -1.0, 0.3, 4.0, 9.9] {
        let raws = [raw10(volts), raw10(-volts * 0.5), raw10(volts * 0.45)];
        for (i, r) in raws.iter().enumerate() {
            dev.write_raw(&ch(1, 1 + i as u32, 0), *r).map_err(|e| e.to_string())?;
        }
        rig.write(&Command { current: 0.2, shaker: None }).map_err(|e| e.to_string())?;
        let s = rig.read().map_err(|e| e.to_string())?;
        // What each input should read, from the volts on the wire (AO written on +/-10 V; x_rel decoded
        // on its +/-5 V range: raw r means -5 + 10 r / 65535 V there).
        let v = |r: u32, lo: f64, span: f64| lo + span * r as f64 / 65535.0;
        let want = [
            (s.a_base, v(raws[0], -10.0, 20.0) / ACCEL_V_PER_MPS2, lsb10 / ACCEL_V_PER_MPS2, "a_base"),
            (s.a_mass, (v(raws[1], -10.0, 20.0) - 0.5) / ACCEL_V_PER_MPS2, lsb10 / ACCEL_V_PER_MPS2, "a_mass"),
            (s.x_rel, v(raws[2], -5.0, 10.0) * POT_M_PER_V - 0.1, lsb5 * POT_M_PER_V, "x_rel"),
        ];
        for (sig, si, lsb, name) in want {
            ensure!(sig.status == SignalStatus::Fresh, "{name} at {volts} V: status {:?}", sig.status);
            ensure!(
                (sig.value - si).abs() <= lsb,
                "{name} at {volts} V: {} SI, want {si} within one LSB {lsb}",
                sig.value
            );
        }
        // The physical voltage itself, within one LSB of the intended one.
        ensure!((v(raws[0], -10.0, 20.0) - volts).abs() <= lsb10, "a_base volts");
    }
    println!("ok: a_base, a_mass (with offset), x_rel (+/-5 V range) decode to SI within one LSB at -7.5..9.9 V");
    Ok(())
}

fn command_arrives(dev: &ComediDevice, rig: &mut ComediRig) -> Check {
    for amps in [0.0, 0.05, 0.25, 0.4] {
        rig.write(&Command { current: amps, shaker: None }).map_err(|e| e.to_string())?;
        let s = rig.read().map_err(|e| e.to_string())?;
        let volts = amps / GAIN_A_PER_V;
        ensure!(
            (s.force.value - volts).abs() <= 20.0 / 65535.0,
            "{amps} A: AI 0 reads {} V, want {volts}",
            s.force.value
        );
        let raw = dev.read_raw(&ch(0, 0, 0)).map_err(|e| e.to_string())?;
        ensure!(raw.abs_diff(raw10(volts)) <= 1, "{amps} A: AO 0 holds {raw} counts, want {}", raw10(volts));
    }
    println!("ok: commanded currents 0..0.4 A arrive as I / 0.04 A/V on the damper AO (read back within one LSB)");
    rig.write(&Command { current: 0.1, shaker: Some(0.002) }).map_err(|e| e.to_string())?;
    let raw = dev.read_raw(&ch(0, 4, 0)).map_err(|e| e.to_string())?;
    ensure!(raw.abs_diff(raw10(2.0)) <= 1, "shaker 2 mm: AO 4 holds {raw}, want {}", raw10(2.0));
    rig.write(&Command { current: 0.1, shaker: None }).map_err(|e| e.to_string())?;
    let raw = dev.read_raw(&ch(0, 4, 0)).map_err(|e| e.to_string())?;
    ensure!(raw.abs_diff(raw10(2.0)) <= 1, "shaker None must leave AO 4 alone: it holds {raw}");
    println!("ok: Command::shaker 2 mm drives AO 4 at 2 V; shaker None leaves it");
    let e = rig.write(&Command { current: 1.0, shaker: None });
    ensure!(matches!(e, Err(HalError::BadCommand(_))), "1 A (25 V) must be reported, got {e:?}");
    let raw = dev.read_raw(&ch(0, 0, 0)).map_err(|e| e.to_string())?;
    ensure!(raw == 0xffff, "1 A must be clamped to +10 V (65535), AO 0 holds {raw}");
    let s = rig.read().map_err(|e| e.to_string())?;
    ensure!(s.force.status == SignalStatus::OutOfRange, "the clamped readback sits at the rail: {:?}", s.force);
    println!("ok: 1 A (25 V) is clamped to +10 V and reported: {}", e.unwrap_err());
    Ok(())
}

fn rails(dev: &ComediDevice, rig: &mut ComediRig) -> Check {
    for (raw, want) in [
        (0, SignalStatus::OutOfRange),
        (0xffff, SignalStatus::OutOfRange),
        (1, SignalStatus::Fresh),
        (0xfffe, SignalStatus::Fresh),
    ] {
        dev.write_raw(&ch(1, 1, 0), raw).map_err(|e| e.to_string())?;
        rig.write(&Command { current: 0.1, shaker: None }).map_err(|e| e.to_string())?;
        let s = rig.read().map_err(|e| e.to_string())?;
        ensure!(s.a_base.status == want, "a_base at raw {raw}: {:?}, want {want:?}", s.a_base.status);
        ensure!(!s.core_usable() || want == SignalStatus::Fresh, "raw {raw}: sample must not be usable");
    }
    println!("ok: raw 0 and maxdata are OutOfRange, 1 and maxdata-1 are Fresh");
    Ok(())
}

fn no_alloc_and_timestamps(dev: &ComediDevice, rig: &mut ComediRig) -> Check {
    dev.write_raw(&ch(1, 1, 0), raw10(1.0)).map_err(|e| e.to_string())?;
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut last = 0;
    for k in 0..2000u32 {
        let s = rig.read().map_err(|_| "read failed".to_string())?;
        ensure!(s.t_ns > last, "timestamps must increase");
        last = s.t_ns;
        rig.write(&Command { current: 0.001 * (k % 400) as f64, shaker: Some(0.0) })
            .map_err(|_| "write failed".to_string())?;
    }
    let allocs = ALLOCS.load(Ordering::Relaxed) - before;
    ensure!(allocs == 0, "2000 read/write cycles allocated {allocs} times");
    let now = now_ns();
    ensure!(now >= last && now - last < 1_000_000_000, "timestamps are CLOCK_MONOTONIC: last {last}, now {now}");
    println!("ok: 2000 read/write cycles, no allocation, CLOCK_MONOTONIC timestamps increasing");
    Ok(())
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The per-cycle cost of the control loop's COMEDI_INSNLIST (damper write + 4 reads, what
/// `ComediRig::write` issues) over 2000 calls. TCG timing is not real hardware timing.
fn insnlist_cost(rig: &mut ComediRig) -> Check {
    let mut ns: Vec<u64> = Vec::with_capacity(2000);
    for k in 0..2000u32 {
        let t0 = now_ns();
        rig.write(&Command { current: 0.0002 * (k % 2000) as f64, shaker: None }).map_err(|e| e.to_string())?;
        ns.push(now_ns() - t0);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 * 1e-3;
    println!(
        "ok: INSNLIST cost (1 AO write + 4 AI reads, 2000 calls, TCG guest): median {:.1} us, p99 {:.1} us, max {:.1} us",
        q(0.5),
        q(0.99),
        q(1.0)
    );
    Ok(())
}

fn check() -> Check {
    let dev = ComediDevice::open(std::path::Path::new(DEV)).map_err(|e| e.to_string())?;
    device_info(&dev)?;
    config_errors(&dev)?;
    let mut rig = startup_writes_fail_safe(&dev)?;
    decoding(&dev, &mut rig)?;
    command_arrives(&dev, &mut rig)?;
    rails(&dev, &mut rig)?;
    no_alloc_and_timestamps(&dev, &mut rig)?;
    insnlist_cost(&mut rig)?;
    Ok(())
}

/// One COMEDI_INSNLIST on `fd`: every write, then every read (raw counts into `reads`). comedi runs
/// an ioctl under the device's mutex, so another process's list never sees half of this one.
fn transfer(fd: i32, writes: &mut [(ChannelRef, u32)], reads: &mut [(ChannelRef, u32)]) -> Result<(), String> {
    let mut insns: Vec<ComediInsn> = Vec::with_capacity(writes.len() + reads.len());
    for (insn, list) in [(uapi::INSN_WRITE, &mut *writes), (uapi::INSN_READ, &mut *reads)] {
        for (ch, word) in list.iter_mut() {
            insns.push(ComediInsn {
                insn,
                n: 1,
                data: word,
                subdev: ch.subdevice,
                chanspec: ch.chanspec(),
                unused: [0; 3],
            });
        }
    }
    let mut list = ComediInsnlist { n_insns: insns.len() as u32, insns: insns.as_mut_ptr() };
    // SAFETY: every instruction points at one live u32 of `writes` / `reads`; `insns` outlives the call.
    let done = unsafe { uapi::insnlist(fd, &mut list) }.map_err(|e| format!("COMEDI_INSNLIST: {e}"))?;
    ensure!(done as usize == insns.len(), "COMEDI_INSNLIST did {done} of {} instructions", insns.len());
    Ok(())
}

/// Sensor update period of the plant, ns (5 daemon cycles at 200 Hz: every value is sampled).
const PLANT_STEP_NS: u64 = 25_000_000;
/// How often the plant polls the damper command, ns (5 polls per daemon cycle: every command is seen).
const POLL_NS: u64 = 1_000_000;

/// Raw counts of `volts` on +/-10 V, 16 bits, kept off the rails (a rail would be OutOfRange).
fn encode10(volts: f64) -> u32 {
    raw10(volts.clamp(-10.0, 10.0)).clamp(1, 0xfffe)
}

/// The plant for the closed loop with `rig run` (tests/qemu/comedi-loop.toml). Every [`PLANT_STEP_NS`]
/// it writes the plant's sensor values as volts (100 mV/g, 33 V/m: the config's calibrations) to AO 1..3
/// in one INSNLIST, which also reads the damper command (AO 0, read back on AI 0); in between it polls
/// AI 0 every [`POLL_NS`], applies the command (0.04 A/V) and advances the plant one step with the
/// command it read last. Prints `S step t_ns a_base a_mass x_rel raw1 raw2 raw3` (truth in SI, the raws
/// written) per step and `D t_ns raw0` whenever the damper raw changes.
fn plant(stop: &Path) -> Check {
    use std::io::Write;
    let cfg = sim_hal::SimConfig {
        sensors: sim_hal::sensors::SensorsConfig::ideal(),
        excitation: sim_hal::excitation::Excitation::Sine { amplitude_m: 0.01, freq_hz: 3.0 },
        period_ns: PLANT_STEP_NS,
        physics_step_ns: 250_000,
        ..sim_hal::SimConfig::default()
    };
    let mut sim = sim_hal::SimRig::new(&cfg).map_err(|e| e.to_string())?;
    let file = std::fs::OpenOptions::new().read(true).write(true).open(DEV).map_err(|e| e.to_string())?;
    let fd = file.as_raw_fd();
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    let mut amps = 0.0;
    let mut last_raw = None;
    let t0 = Instant::now();
    let mut step = 0u64;
    let mut next_step = 0u64;
    let mut polls = 0u64;
    loop {
        let t = t0.elapsed().as_nanos() as u64;
        let mut reads = [(ch(0, 0, 0), 0u32)];
        if t >= next_step {
            let s = sim.read().map_err(|e| e.to_string())?;
            let v = [s.a_base.value * ACCEL_V_PER_MPS2, s.a_mass.value * ACCEL_V_PER_MPS2, s.x_rel.value / POT_M_PER_V];
            let mut writes =
                [(ch(1, 1, 0), encode10(v[0])), (ch(1, 2, 0), encode10(v[1])), (ch(1, 3, 0), encode10(v[2]))];
            transfer(fd, &mut writes, &mut reads)?;
            let _ = writeln!(
                out,
                "S {step} {} {:e} {:e} {:e} {} {} {}",
                now_ns(),
                s.a_base.value,
                s.a_mass.value,
                s.x_rel.value,
                writes[0].1,
                writes[1].1,
                writes[2].1
            );
            // Advance with the command in force now; the next step's sensors show its effect.
            sim.write(&Command { current: amps, shaker: None }).map_err(|e| e.to_string())?;
            step += 1;
            next_step += PLANT_STEP_NS;
        } else {
            transfer(fd, &mut [], &mut reads)?;
        }
        polls += 1;
        let raw = reads[0].1;
        if last_raw != Some(raw) {
            last_raw = Some(raw);
            amps = (-10.0 + 20.0 * raw as f64 / 65535.0) * GAIN_A_PER_V;
            let _ = writeln!(out, "D {} {raw}", now_ns());
        }
        if polls.is_multiple_of(50) && stop.exists() {
            break;
        }
        ensure!(t < 60_000_000_000, "plant: no stop file {} after 60 s", stop.display());
        std::thread::sleep(Duration::from_nanos(POLL_NS));
    }
    let _ = writeln!(out, "plant: {step} steps, {polls} polls, {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}

/// Detach the driver from the device: COMEDI_DEVCONFIG with a NULL config (root only). Open file
/// descriptors stay valid, but every later ioctl on them fails with ENODEV.
fn detach() -> Check {
    let file = std::fs::OpenOptions::new().read(true).write(true).open(DEV).map_err(|e| e.to_string())?;
    // _IOW('d', 0, struct comedi_devconfig): 20-byte board name + 32 ints = 148 bytes.
    const COMEDI_DEVCONFIG: libc::c_ulong = (1 << 30) | (148 << 16) | (0x64 << 8);
    // SAFETY: a NULL argument is the documented "unconfigure" form of this ioctl.
    let r = unsafe { libc::ioctl(file.as_raw_fd(), COMEDI_DEVCONFIG as _, std::ptr::null_mut::<libc::c_void>()) };
    ensure!(r == 0, "COMEDI_DEVCONFIG(NULL) failed: {}", std::io::Error::last_os_error());
    println!("ok: {DEV} detached (COMEDI_DEVCONFIG with no config)");
    Ok(())
}

fn wait_change(chan: u32, raw: u32) -> Check {
    let dev = ComediDevice::open(Path::new(DEV)).map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    while dev.read_raw(&ch(0, chan, 0)).map_err(|e| e.to_string())? == raw {
        ensure!(t0.elapsed() < Duration::from_secs(30), "AI {chan} still reads {raw} after 30 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize| -> u32 {
        args.get(i).and_then(|a| a.parse().ok()).expect("usage: comedi_guest set CHAN RAW | get CHAN")
    };
    let result = match args.first().map(String::as_str) {
        Some("check") => check(),
        Some("set") => ComediDevice::open(std::path::Path::new(DEV))
            .and_then(|d| d.write_raw(&ch(1, num(1), 0), num(2)))
            .map_err(|e| e.to_string()),
        Some("get") => ComediDevice::open(std::path::Path::new(DEV))
            .and_then(|d| d.read_raw(&ch(0, num(1), 0)))
            .map(|r| println!("{r}"))
            .map_err(|e| e.to_string()),
        Some("plant") => plant(Path::new(args.get(1).map_or("/tmp/plant.stop", String::as_str))),
        Some("wait-change") => wait_change(num(1), num(2)),
        Some("detach") => detach(),
        _ => {
            Err("usage: comedi_guest check | set CHAN RAW | get CHAN | plant STOPFILE | wait-change CHAN RAW | detach"
                .into())
        }
    };
    if let Err(e) = result {
        println!("FAIL: {e}");
        std::process::exit(1);
    }
}
