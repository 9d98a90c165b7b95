//! `rig sim-node`: the simulated bed ([`SimRig`]) as a CAN sensor node speaking the configured DBC.
//!
//! It keeps the last command frame it received (damper current; the shaker drive is logged, the sim's
//! base motion is its own `[sim.excitation]`) and, on each SYNC (or each command frame with `sync`
//! off), advances the plant one control period holding that command and answers with its sensor
//! frames, counter incremented. The first SYNC is answered without advancing, so answer k is the
//! sample at t = k T: the lockstep runner's timeline over a real CAN stack.
//!
//! With `--log FILE` every answer is one CSV line (docs/can.md): what was sent (raw and SI), the
//! command it followed and the SYNC-to-answer latency, so a test can check the daemon end to end.
//!
//! `--junk` (a test aid) follows every answer with frames a receiver must ignore: the first sensor
//! message's id with another DLC, an identifier the DBC does not have, and the first sensor message's
//! id as an extended identifier. An interface going down (ENETDOWN) is waited out, not fatal: the node
//! stands for a device on the far side of the bus, which does not see the daemon's interface go down.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{anyhow, Context};
use clap::Args;
use hal::can::{CanLayout, RIG_SIGNALS};
use hal::{Command, Rig};
use sim_hal::SimRig;
use socketcan::{
    CanDataFrame, CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame, Id, Socket, SocketOptions, StandardId,
};

use crate::config::DaemonConfig;

/// `rig sim-node` options.
#[derive(Debug, Args)]
pub struct SimNodeArgs {
    /// Daemon config: `[can]` (interface, DBC, mapping) and `[sim]` (the bed; its period is can.period_ns).
    #[arg(long)]
    pub config: PathBuf,
    /// Use this interface instead of can.interface.
    #[arg(long)]
    pub interface: Option<String>,
    /// Write one CSV line per answer here.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Test aid: after each answer send a wrong-DLC frame and two frames of unknown ids (module docs).
    #[arg(long)]
    pub junk: bool,
}

fn id(id: u32, extended: bool) -> Option<Id> {
    if extended {
        ExtendedId::new(id).map(Id::Extended)
    } else {
        StandardId::new(id as u16).map(Id::Standard)
    }
}

fn ns(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The CSV header of `--log`.
pub fn log_header(layout: &CanLayout) -> String {
    let mut h = String::from("seq,counter,t_ns,trigger_rx_ns,sent_ns,latency_ns");
    for (i, name) in RIG_SIGNALS.iter().enumerate() {
        if layout.signal(i).is_some() {
            h += &format!(",{name}_raw,{name}_si");
        }
    }
    h + ",cmd_frames,current_raw,current_a,shaker_raw,junk_frames"
}

/// The frames `--junk` sends after each answer: (id, data), all of them to be ignored by a receiver.
fn junk_frames(layout: &CanLayout) -> Vec<CanDataFrame> {
    let Some(m) = layout.rx.first() else { return Vec::new() };
    let bad_dlc = if m.dlc == 0 { 1 } else { m.dlc as usize - 1 };
    let in_dbc = |i: u32| layout.all_messages.iter().any(|a| a.0 == i && !a.1) || i == layout.tx.id;
    let unknown = (0x700..0x7FF).rev().find(|&i| !in_dbc(i)).unwrap_or(0x7FF);
    let mut out = Vec::new();
    if let Some(i) = id(m.id, m.extended) {
        out.extend(CanDataFrame::new(i, &[0x55; 8][..bad_dlc]));
    }
    out.extend(id(unknown, false).and_then(|i| CanDataFrame::new(i, &[0xAA; 8])));
    if !m.extended {
        out.extend(id(m.id, true).and_then(|i| CanDataFrame::new(i, &[0x55; 8][..m.dlc as usize])));
    }
    out
}

fn is_netdown(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::ENETDOWN)
}

/// Run the node until the duration ends or a signal comes.
pub fn run(a: &SimNodeArgs) -> anyhow::Result<()> {
    let mut cfg = DaemonConfig::load(&a.config)?;
    if let Some(i) = &a.interface {
        cfg.can.interface = i.clone();
    }
    let file = a.config.display().to_string();
    let dbc = hal::can::layout::load_dbc(&cfg.can.dbc).map_err(|e| anyhow!("{file}: {e}"))?;
    let layout = CanLayout::new(&cfg.can, &dbc).map_err(|e| anyhow!("{file}: {e}"))?;
    let mut rig = SimRig::new(&super::node_sim_config(&cfg)).map_err(|e| anyhow!("{file}: {}", super::sim_error(e)))?;
    let iface = cfg.can.interface.clone();
    let sock = CanSocket::open(&iface)
        .with_context(|| format!("opening CAN interface {iface} (does it exist and is it up?)"))?;
    sock.set_recv_timestamp(true).context("enabling SO_TIMESTAMPNS")?;
    sock.set_read_timeout(Duration::from_millis(100)).context("setting the read timeout")?;
    let stop = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register_usize(sig, Arc::clone(&stop), sig as usize)
            .context("installing signal handlers")?;
    }
    let mut log = match &a.log {
        Some(p) => {
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(p).with_context(|| format!("creating the node log {}", p.display()))?,
            );
            writeln!(w, "{}", log_header(&layout))?;
            // The header on disk says the node is listening (tests wait for it).
            w.flush()?;
            Some(w)
        }
        None => None,
    };
    let tx_ids: Vec<Option<Id>> = layout.rx.iter().map(|m| id(m.id, m.extended)).collect();
    let cmd = &layout.tx;
    let sync_id = cfg.can.sync.then_some(cfg.can.sync_id);
    let junk = if a.junk { junk_frames(&layout) } else { Vec::new() };
    let mut down = false;
    let deadline = a.duration.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    eprintln!(
        "rig sim-node: on {iface}, answering {} with {} (period {} ns)",
        if sync_id.is_some() { format!("SYNC {:#x}", cfg.can.sync_id) } else { format!("command frame {}", cmd.name) },
        layout.rx.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "),
        cfg.can.period_ns
    );
    let mut held = Command::default();
    let mut cmd_raw: (i64, Option<i64>) = (0, None);
    let mut cmd_frames = 0u64;
    let mut seq = 0u64;
    while stop.load(Ordering::Relaxed) == 0 && deadline.is_none_or(|d| Instant::now() < d) {
        let (frame, ts) = match sock.read_frame_with_timestamps() {
            Ok(f) => f,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => continue,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) if is_netdown(&e) => {
                if !std::mem::replace(&mut down, true) {
                    eprintln!("rig sim-node: {iface} is down; waiting for it");
                }
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
            Err(e) => return Err(anyhow!("reading from {iface}: {e}")),
        };
        if std::mem::replace(&mut down, false) {
            eprintln!("rig sim-node: {iface} is up again");
        }
        let CanFrame::Data(f) = frame else { continue };
        let rx_ns = ts.socket.map_or_else(|| ns(SystemTime::now()), ns);
        let (fid, ext) = (f.raw_id(), f.is_extended());
        let mut trigger = false;
        if fid == cmd.id && ext == cmd.extended && f.data().len() >= cmd.dlc as usize {
            let mut d = [0u8; 8];
            d[..f.data().len().min(8)].copy_from_slice(&f.data()[..f.data().len().min(8)]);
            let raw = cmd.current.codec.raw(&d);
            held.current = cmd.current.raw_to_si(raw);
            let shaker = cmd.shaker.as_ref().map(|s| s.codec.raw(&d));
            held.shaker = cmd.shaker.as_ref().zip(shaker).map(|(s, r)| s.raw_to_si(r));
            cmd_raw = (raw, shaker);
            cmd_frames += 1;
            trigger = sync_id.is_none();
        } else if !ext && Some(fid) == sync_id {
            trigger = true;
        }
        if !trigger {
            continue;
        }
        // The first SYNC samples t = 0; every later one first advances the plant by one period.
        if seq > 0 || sync_id.is_none() {
            rig.write(&Command { current: held.current, shaker: None }).map_err(|e| anyhow!("sim: {e}"))?;
        }
        let s = rig.read().map_err(|e| anyhow!("sim: {e}"))?;
        let values = [s.a_base.value, s.a_mass.value, s.x_rel.value, s.force.value];
        let mut raws = [0i64; 4];
        let mut lost = false;
        for (mi, m) in layout.rx.iter().enumerate() {
            let mut d = [0u8; 8];
            for (i, sig) in &m.targets {
                raws[*i] = sig.encode_si(values[*i], &mut d);
            }
            if let Some(c) = &m.counter {
                c.codec.put_raw((seq % (1u64 << c.codec.size().min(62))) as i64, &mut d);
            }
            let Some(tid) = tx_ids[mi] else { continue };
            let out = CanDataFrame::new(tid, &d[..m.dlc as usize]).ok_or_else(|| anyhow!("frame {}", m.name))?;
            match sock.write_frame(&out) {
                Ok(()) => {}
                // Went down between the SYNC and the answer: the answer is lost, the node waits.
                Err(e) if is_netdown(&e) => lost = true,
                Err(e) => return Err(anyhow!("sending {} on {iface}: {e}", m.name)),
            }
        }
        let mut junk_sent = 0u32;
        for f in junk.iter().filter(|_| !lost) {
            match sock.write_frame(f) {
                Ok(()) => junk_sent += 1,
                Err(e) if is_netdown(&e) => {}
                Err(e) => return Err(anyhow!("sending a --junk frame on {iface}: {e}")),
            }
        }
        if lost {
            cmd_frames = 0;
            seq += 1;
            continue;
        }
        let sent = ns(SystemTime::now());
        if let Some(w) = log.as_mut() {
            let counter =
                layout.rx.first().and_then(|m| m.counter.as_ref()).map(|c| seq % (1u64 << c.codec.size().min(62)));
            let mut line = format!(
                "{seq},{},{},{rx_ns},{sent},{}",
                counter.map_or(String::new(), |c| c.to_string()),
                rig.time_ns(),
                sent.saturating_sub(rx_ns)
            );
            for (i, v) in values.iter().enumerate() {
                if layout.signal(i).is_some() {
                    line += &format!(",{},{v:e}", raws[i]);
                }
            }
            line += &format!(
                ",{cmd_frames},{},{:e},{},{junk_sent}",
                cmd_raw.0,
                held.current,
                cmd_raw.1.map_or(String::new(), |r| r.to_string())
            );
            writeln!(w, "{line}")?;
        }
        cmd_frames = 0;
        seq += 1;
    }
    if let Some(mut w) = log {
        w.flush()?;
    }
    eprintln!("rig sim-node: {seq} answers sent");
    Ok(())
}
