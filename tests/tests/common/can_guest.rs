//! The CAN guest tests' common run: a QEMU guest with vcan and can-raw, the `rig` binary, the test's
//! daemon config as /work/c.toml and the reference DBC, running the test's script (which prints the
//! daemon's log as an `mcap` section); on the host the log read back and the signals compiled from the
//! same config and DBC, as the guest's daemon compiled them. Each guest test uses a part of it.
#![allow(dead_code)]

use hal::can::CompiledSignal;
use hal::can::{CanConfig, CanLayout};
use rig_daemon::log::{read_states, ReadLog};
use rig_tests::qemu::{base64_decode, rig_binary, GuestOutput, QemuGuest};

/// What a guest run gave the host.
pub struct CanGuestRun {
    /// The guest's output (its sections).
    pub out: GuestOutput,
    /// The daemon's log.
    pub log: ReadLog,
    /// a_base, a_mass, x_rel as the daemon decodes them.
    pub signals: Vec<CompiledSignal>,
    /// The whole layout (the command frame's signals too).
    pub layout: CanLayout,
}

/// Run `script` in a guest with daemon config `config`; `None` (after one SKIP line) when no guest can
/// be had here. `name` keeps parallel tests' files apart. Panics when the script failed. The guest's
/// serial output is written to `$RIG_QEMU_DUMP` when set.
pub fn run(name: &str, config: &str, script: &str) -> Option<CanGuestRun> {
    let dir = std::env::temp_dir().join(format!("rig-qemu-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg_path = dir.join("c.toml");
    std::fs::write(&cfg_path, config).unwrap();
    let dbc = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/can/rig-sensor-node.dbc");
    let guest = QemuGuest::new()
        .modules(&["vcan", "can-raw"])
        .binary(rig_binary())
        .file(&cfg_path, "/work/c.toml")
        .file(&dbc, "/work/config/can/rig-sensor-node.dbc")
        .memory_mb(512)
        .script(script);
    let out = guest.run_or_skip(240)?;
    if let Some(p) = std::env::var_os("RIG_QEMU_DUMP") {
        std::fs::write(p, &out.serial).unwrap();
    }
    out.assert_passed();

    let mut can: CanConfig = toml::from_str::<toml::Table>(config).unwrap()["can"].clone().try_into().unwrap();
    can.dbc = dbc;
    let layout = CanLayout::new(&can, &hal::can::layout::load_dbc(&can.dbc).unwrap()).unwrap();
    let signals = (0..3).map(|i| layout.signal(i).unwrap().clone()).collect();
    let log_path = dir.join("daemon.mcap");
    std::fs::write(&log_path, base64_decode(&out.section("mcap").expect("mcap section"))).unwrap();
    let log = read_states(&log_path).expect("the daemon's log reads");
    let _ = std::fs::remove_dir_all(&dir);
    Some(CanGuestRun { out, log, signals, layout })
}

/// The integer columns `names` of each row of a node's CSV log (`rig sim-node --log`), in order.
pub fn int_columns(csv: &str, names: &[&str]) -> Vec<Vec<i64>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("node log header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let c: Vec<usize> = names.iter().map(|n| col(n)).collect();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            c.iter().map(|&k| f[k].parse::<i64>().unwrap_or_else(|e| panic!("{l}: {e}"))).collect()
        })
        .collect()
}
