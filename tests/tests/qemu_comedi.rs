//! The comedi backend and the real `rig` daemon closed loop through a real kernel driver: Debian's kernel
//! in QEMU with comedi_test loaded (AO channel n loops back to AI channel n). Skips with one line where
//! QEMU cannot be had; fails with the guest's serial log when a check inside it fails.
//!
//! Inside the guest: `comedi_guest check` (src/bin/comedi_guest.rs: device info, config errors naming
//! the channel, fail-safe at open, SI decoding within one LSB on both ranges, command -> AO -> AI,
//! shaker drive, clamping reported, rails as OutOfRange, no allocation, the INSNLIST's cost), `rig
//! daq-check`, and four `rig run`s: one with a saturated accelerometer (the loop must hold the fail-safe
//! current throughout and log why), one with plausible inputs (the command must arrive on the read-back
//! channel one cycle later), one closed loop with the simulated plant in a second process (`comedi_guest
//! plant`, tests/qemu/comedi-loop.toml; see [`closed_loop_with_the_plant`] for the matching), and one
//! where the driver is detached under the running daemon ([`device_gone`]). The logs come out of the
//! guest base64-encoded on the serial console and are read here with the daemon's own reader.

use std::path::Path;

use rig_daemon::log::{read_states, ReadLog};
use rig_tests::qemu::{base64_decode, rig_binary, GuestOutput, QemuGuest};

const CONFIG: &str = "/cfg/comedi-test.toml";
const LOOP_CONFIG: &str = "/cfg/comedi-loop.toml";
/// The config's damper gain and fail-safe current.
const GAIN_A_PER_V: f64 = 0.04;
const FAIL_SAFE_A: f64 = 0.05;

fn raw10(volts: f64) -> u32 {
    ((volts + 10.0) / 20.0 * 65535.0).round() as u32
}

const SCRIPT: &str = r#"
set -e
comedi_guest check
echo BEGIN daq-check
rig daq-check --config /cfg/comedi-test.toml
echo END daq-check

# Run 1: the base accelerometer sits at the +10 V rail; garbage on the damper output before start.
comedi_guest set 1 65535
comedi_guest set 2 32768
comedi_guest set 3 33000
comedi_guest set 0 60000
rig run --config /cfg/comedi-test.toml --duration 1 --summary-json /tmp/sat.json > /tmp/sat.txt 2>&1 || { cat /tmp/sat.txt; exit 1; }
echo BEGIN sat-summary
cat /tmp/sat.json
echo END sat-summary
echo BEGIN sat-damper
comedi_guest get 0
echo END sat-damper
echo BEGIN sat-log
base64 /tmp/logs/*.mcap
echo END sat-log
rm -r /tmp/logs

# Run 2: plausible constant inputs (1 V, -0.5 V, 0.2 V); the estimator settles and the law drives.
comedi_guest set 1 36044
comedi_guest set 2 31130
comedi_guest set 3 33423
rig run --config /cfg/comedi-test.toml --duration 1.5 --summary-json /tmp/run.json > /tmp/run.txt 2>&1 || { cat /tmp/run.txt; exit 1; }
echo BEGIN run-damper
comedi_guest get 0
echo END run-damper
echo BEGIN run-log
base64 /tmp/logs/*.mcap
echo END run-log
rm -r /tmp/logs

# Run 3: closed loop with the simulated plant in a second process (tests/qemu/comedi-loop.toml).
comedi_guest plant /tmp/plant.stop > /tmp/plant.txt &
plant=$!
sleep 0.3
rig run --config /cfg/comedi-loop.toml --duration 2 > /tmp/loop.txt 2>&1 || { cat /tmp/loop.txt; exit 1; }
touch /tmp/plant.stop
wait $plant || { cat /tmp/plant.txt; exit 1; }
echo BEGIN plant
cat /tmp/plant.txt
echo END plant
echo BEGIN loop-log
base64 /tmp/logs/*.mcap
echo END loop-log
rm -r /tmp/logs

# Run 4 (last: the device is gone afterwards): the driver is detached under the running daemon.
comedi_guest set 0 0
rig run --config /cfg/comedi-loop.toml --duration 10 --summary-json /tmp/gone.json > /tmp/gone.txt 2>&1 &
daemon=$!
comedi_guest wait-change 0 0
sleep 0.5
echo BEGIN rmmod
rmmod comedi_test 2>&1 && echo "rmmod succeeded"
echo END rmmod
comedi_guest detach
rc=0
wait $daemon || rc=$?
echo BEGIN gone-exit
echo $rc
echo END gone-exit
echo BEGIN gone-out
cat /tmp/gone.txt
echo END gone-out
echo BEGIN gone-summary
cat /tmp/gone.json
echo END gone-summary
echo BEGIN gone-log
base64 /tmp/logs/*.mcap
echo END gone-log
"#;

fn section(out: &GuestOutput, name: &str) -> String {
    out.section(name).unwrap_or_else(|| panic!("no section {name} in the guest output:\n{}", out.serial))
}

/// Decode a base64 section and read it as an MCAP log.
fn log_of(out: &GuestOutput, name: &str) -> ReadLog {
    let text: String = section(out, name).split_whitespace().collect();
    let bytes = base64_decode(&text);
    let path = std::env::temp_dir().join(format!("rig-qemu-{}-{name}.mcap", std::process::id()));
    std::fs::write(&path, bytes).expect("writing the guest's log");
    let log = read_states(&path).unwrap_or_else(|e| panic!("reading the guest's {name}: {e}"));
    let _ = std::fs::remove_file(&path);
    log
}

fn raw_in(out: &GuestOutput, name: &str) -> u32 {
    section(out, name).trim().parse().unwrap_or_else(|e| panic!("section {name}: {e}"))
}

#[test]
fn comedi_backend_and_daemon_closed_loop_through_comedi_test() {
    let guest = QemuGuest::new()
        .memory_mb(512)
        .modules(&["comedi_test"])
        .binary(env!("CARGO_BIN_EXE_comedi_guest"))
        .file(Path::new(env!("CARGO_MANIFEST_DIR")).join("qemu/comedi-test.toml"), CONFIG)
        .file(Path::new(env!("CARGO_MANIFEST_DIR")).join("qemu/comedi-loop.toml"), LOOP_CONFIG)
        .script(SCRIPT);
    // Only build the daemon when the guest can run at all.
    let guest = match QemuGuest::available() {
        Err(e) => {
            println!("SKIP: QEMU guest test not run: {e}");
            return;
        }
        Ok(_) => guest.binary(rig_binary()),
    };
    let Some(out) = guest.run_or_skip(240) else { return };
    out.assert_passed();
    println!("guest ran in {:.1} s", out.elapsed.as_secs_f64());
    for l in out.serial.lines().filter(|l| l.starts_with("ok: ")) {
        println!("guest {l}");
    }

    // rig daq-check: the device, every input with raw and SI values, the damper's volts.
    let dc = section(&out, "daq-check");
    for want in [
        "device /dev/comedi0 (driver comedi_test, board comedi_test)",
        "subdevice 0 (AI, 8 channels, maxdata 65535, ranges 0: -10..10 V, 1: -5..5 V)",
        "subdevice 1 (AO, 8 channels, maxdata 65535",
        "comedi.a_base  AI 0/1 range 0 (-10..10 V) aref ground: raw",
        "comedi.force   AI 0/0",
        "comedi.damper  AO 1/0 range 0 (-10..10 V), 65536 counts",
        "fail-safe 0.05 A -> +1.250 V, I_max 0.4 A -> +10.000 V",
        "ok: /dev/comedi0 matches [comedi]",
    ] {
        assert!(dc.contains(want), "daq-check output lacks {want:?}:\n{dc}");
    }

    // Run 1: a saturated accelerometer holds the loop in fail-safe (bad sample) and says so.
    let sat: serde_json::Value = serde_json::from_str(&section(&out, "sat-summary")).expect("summary JSON");
    assert_eq!(sat["backend"], "comedi", "{sat}");
    assert!(sat["cycles"].as_u64().unwrap() >= 100, "{sat}");
    assert_eq!(sat["final_write_ok"], true, "{sat}");
    assert_eq!(sat["last_command_a"].as_f64(), Some(FAIL_SAFE_A), "{sat}");
    assert!(sat["fail_safe_transitions"]["bad-sample"].as_u64().unwrap_or(0) >= 1, "{sat}");
    let log = log_of(&out, "sat-log");
    assert!(!log.records.is_empty());
    for r in &log.records {
        assert_eq!(r.status[0], hal::SignalStatus::OutOfRange, "cycle {}: a_base at the rail", r.cycle);
        assert_eq!(r.current_a, FAIL_SAFE_A, "cycle {}: fail-safe current", r.cycle);
        assert_eq!(r.fail_safe, Some(rig_daemon::safety::FailCause::BadSample), "cycle {}", r.cycle);
    }
    assert!(
        log.events.iter().any(|e| e.text.contains("bad-sample")),
        "the log must say why: {:?}",
        log.events.iter().map(|e| &e.text).collect::<Vec<_>>()
    );
    let fs_raw = raw10(FAIL_SAFE_A / GAIN_A_PER_V);
    assert!(raw_in(&out, "sat-damper").abs_diff(fs_raw) <= 1, "after run 1 the damper AO holds the fail-safe");

    // Run 2: inputs decode as wired, the law drives, and each command arrives on the read-back channel
    // (the load-cell slot, 1 N/V) in the next cycle's sample: one INSNLIST writes it, then reads.
    let log = log_of(&out, "run-log");
    let n = log.records.len();
    assert!(n >= 100, "{n} records");
    let lsb = 20.0 / 65535.0;
    let a_per_v = 0.1 / 9.80665;
    let mut driven = 0;
    for w in log.records.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!((a.a_base * a_per_v - 1.0).abs() < 2.0 * lsb, "a_base {} m/s^2 is not 1 V", a.a_base);
        assert!((a.a_mass * a_per_v + 0.5).abs() < 2.0 * lsb, "a_mass {} m/s^2 is not -0.5 V", a.a_mass);
        assert!((a.x_rel * 33.0 - 0.2).abs() < 2.0 * lsb, "x_rel {} m is not 0.2 V", a.x_rel);
        if b.cycle == a.cycle + 1 {
            let volts = a.current_a / GAIN_A_PER_V;
            assert!(
                (b.force - volts).abs() <= lsb,
                "cycle {}: commanded {} A ({volts} V), read back {} V",
                a.cycle,
                a.current_a,
                b.force
            );
        }
        driven += usize::from(a.fail_safe.is_none());
    }
    assert!(driven > 0, "the estimator settled and the law drove some cycles");
    assert!(raw_in(&out, "run-damper").abs_diff(fs_raw) <= 1, "after run 2 the damper AO holds the fail-safe");

    closed_loop_with_the_plant(&out);
    device_gone(&out);
}

/// One `S` line of `comedi_guest plant`: the truth in SI and the raws written to AO 1..3.
struct Step {
    truth: [f64; 3],
    raw: [u32; 3],
}

/// `daemon` (consecutive repeats collapsed) must appear as one contiguous run of `helper` (repeats
/// collapsed too): every value in between was seen, none skipped, none invented.
fn contiguous<T: PartialEq + std::fmt::Debug>(what: &str, daemon: &[T], helper: &[T]) {
    let collapse = |v: &[T]| -> Vec<usize> { (0..v.len()).filter(|&i| i == 0 || v[i] != v[i - 1]).collect() };
    let (d, h) = (collapse(daemon), collapse(helper));
    assert!(!d.is_empty(), "{what}: nothing logged");
    let fits = |s: usize| s + d.len() <= h.len() && d.iter().zip(&h[s..]).all(|(&a, &b)| daemon[a] == helper[b]);
    let start = (0..h.len()).find(|&s| fits(s)).unwrap_or_else(|| {
        let first_bad = (0..h.len())
            .filter(|&s| helper[h[s]] == daemon[d[0]])
            .map(|s| d.iter().zip(&h[s..]).take_while(|(&a, &b)| daemon[a] == helper[b]).count())
            .max();
        panic!(
            "{what}: the daemon's {} distinct values are not one contiguous run of the helper's {} \
             (longest matching prefix {first_bad:?}; daemon starts {:?})",
            d.len(),
            h.len(),
            &daemon[d[0]]
        )
    });
    println!("{what}: {} distinct values, all matched in order (helper {}..{})", d.len(), start, start + d.len());
}

/// Run 3: the daemon against the simulated plant in a second process, not synchronised with it.
///
/// Matching: each INSNLIST runs under the device's mutex, so a daemon sample is one whole helper step
/// (the three raws it wrote together) and a helper poll sees one whole daemon write. The helper holds
/// each step for 25 ms (5 daemon cycles) and polls the command every 1 ms (5 polls per cycle), so with
/// consecutive repeats collapsed both sides see the same sequence: the daemon's sensor sequence (raws
/// recovered from its logged SI values) is a contiguous run of the helper's steps, and the daemon's
/// logged commands (as raws) a contiguous run of what the helper polled. Values then match within one
/// LSB: sensors against the plant's truth, currents against what the helper recovered.
fn closed_loop_with_the_plant(out: &GuestOutput) {
    let text = section(out, "plant");
    let mut steps = Vec::new();
    let mut polled = Vec::new();
    for l in text.lines() {
        let f: Vec<&str> = l.split_whitespace().collect();
        match f.first() {
            Some(&"S") => steps.push(Step {
                truth: [3, 4, 5].map(|i| f[i].parse().expect("truth")),
                raw: [6, 7, 8].map(|i| f[i].parse().expect("raw")),
            }),
            Some(&"D") => polled.push(f[2].parse::<u32>().expect("raw")),
            _ => {}
        }
    }
    let log = log_of(out, "loop-log");
    assert!(log.records.len() >= 200, "{} records", log.records.len());
    assert!(steps.len() >= 40, "{} plant steps", steps.len());
    let accel_v = 0.1 / 9.80665;
    let (lsb_v, volts_of) = (20.0 / 65535.0, |raw: u32| -10.0 + 20.0 * raw as f64 / 65535.0);
    let raw_of = |v: f64| raw10(v);
    // Sensors: the daemon's SI back to raws (its calibration inverted), matched against the steps.
    let seen: Vec<[u32; 3]> = log
        .records
        .iter()
        .map(|r| {
            assert!(
                !r.read_failed && r.status[..3].iter().all(|s| *s == hal::SignalStatus::Fresh),
                "cycle {}",
                r.cycle
            );
            [raw_of(r.a_base * accel_v), raw_of(r.a_mass * accel_v), raw_of(r.x_rel * 33.0)]
        })
        .collect();
    let written: Vec<[u32; 3]> = steps.iter().map(|s| s.raw).collect();
    contiguous("sensors (a_base, a_mass, x_rel raws)", &seen, &written);
    let lsb_si = [lsb_v / accel_v, lsb_v / accel_v, lsb_v / 33.0];
    for (r, raw) in log.records.iter().zip(&seen) {
        let step = steps.iter().find(|s| s.raw == *raw).expect("matched above");
        for (i, v) in [r.a_base, r.a_mass, r.x_rel].into_iter().enumerate() {
            let err = (v - step.truth[i]).abs();
            assert!(
                err <= lsb_si[i],
                "cycle {} signal {i}: read {v}, plant truth {}, {err} > 1 LSB",
                r.cycle,
                step.truth[i]
            );
        }
    }
    // Currents: each logged command as the raw the damper AO holds, matched against the helper's polls.
    let commanded: Vec<u32> = log.records.iter().map(|r| raw10(r.current_a / GAIN_A_PER_V)).collect();
    contiguous("damper commands (raws)", &commanded, &polled);
    for r in &log.records {
        let raw = raw10(r.current_a / GAIN_A_PER_V);
        let recovered = polled
            .iter()
            .map(|&p| volts_of(p) * GAIN_A_PER_V)
            .find(|a| (a - r.current_a).abs() <= 0.5 * lsb_v * GAIN_A_PER_V);
        assert!(
            recovered.is_some(),
            "cycle {}: {} A (raw {raw}) not recovered by the helper within one LSB",
            r.cycle,
            r.current_a
        );
    }
    let driven = log.records.iter().filter(|r| r.fail_safe.is_none()).count();
    assert!(driven > 0, "the estimator settled and the law drove some cycles");
}

/// Run 4: the module cannot be unloaded while the device is open (rmmod is refused), but
/// COMEDI_DEVCONFIG detaches the driver under the running daemon: every INSNLIST then fails with
/// ENODEV, the loop holds the fail-safe (`hal-error`), logs why, and the HAL error policy stops it.
fn device_gone(out: &GuestOutput) {
    let rmmod = section(out, "rmmod");
    assert!(rmmod.contains("can't unload module 'comedi_test'"), "rmmod must be refused while open: {rmmod}");
    assert_eq!(section(out, "gone-exit").trim(), "5", "exit 5 (HAL error policy):\n{}", section(out, "gone-out"));
    let sum: serde_json::Value = serde_json::from_str(&section(out, "gone-summary")).expect("summary JSON");
    assert_eq!(sum["stopped_by"], "hal error policy", "{sum}");
    assert_eq!(sum["final_write_ok"], false, "the device is gone: the last write cannot succeed ({sum})");
    let log = log_of(out, "gone-log");
    let first = log.records.iter().position(|r| r.read_failed).expect("some cycle's read failed");
    assert!(first > 0, "the daemon ran before the device went away");
    for r in &log.records[first..] {
        assert_eq!(r.fail_safe, Some(rig_daemon::safety::FailCause::HalError), "cycle {}", r.cycle);
        assert_eq!(r.current_a, FAIL_SAFE_A, "cycle {}: fail-safe current", r.cycle);
    }
    let texts: Vec<&str> = log.events.iter().map(|e| e.text.as_str()).collect();
    for want in [
        "hal error: COMEDI_INSNLIST failed: errno 19 (No such device)",
        "hal error policy: stopping after 40 consecutive failed cycles",
    ] {
        assert!(texts.iter().any(|t| t.contains(want)), "the log must say {want:?}: {texts:?}");
    }
}
