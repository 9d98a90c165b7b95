//! `rig can-check`: commissioning a CAN rig. Listens (sending SYNC each period when configured, never a
//! command) for a while, then prints every mapped signal's rate, age and last decoded value, what is
//! missing and why, error frames, unknown identifiers and the SYNC-to-answer latency.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use clap::Args;
use hal::can::{busload, CanRig, RIG_SIGNALS};
use hal::{Rig, SignalStatus};

use crate::config::DaemonConfig;

/// `rig can-check` options.
#[derive(Debug, Args)]
pub struct CanCheckArgs {
    /// Daemon config with `[can]`.
    #[arg(long)]
    pub config: PathBuf,
    /// Listen this long, s.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Use this interface instead of can.interface.
    #[arg(long)]
    pub interface: Option<String>,
}

/// What one rig signal looked like over the check.
#[derive(Debug, Clone, Copy, Default)]
struct SignalSeen {
    fresh: u64,
    stale: u64,
    out_of_range: u64,
    last: Option<f64>,
    min: f64,
    max: f64,
}

/// Run the check; Err when a mapped signal never arrived (exit 2 with the report printed first).
pub fn run(a: &CanCheckArgs) -> anyhow::Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
        anyhow::bail!("--seconds {}: must be in (0, 3600]", a.seconds);
    }
    let mut cfg = DaemonConfig::load(&a.config)?;
    if let Some(i) = &a.interface {
        cfg.can.interface = i.clone();
    }
    let file = a.config.display().to_string();
    let mut rig = CanRig::new(&cfg.can).map_err(|e| anyhow!("{file}: {e}"))?;
    rig.open().map_err(|e| anyhow!("opening {}: {e}", cfg.can.interface))?;
    let period = Duration::from_nanos(cfg.can.period_ns);
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(a.seconds);
    let mut seen = [SignalSeen::default(); 4];
    let mut errors: Vec<String> = Vec::new();
    let mut reads = 0u64;
    let mut next = start;
    while Instant::now() < end {
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        reads += 1;
        match rig.read() {
            Ok(s) => {
                for (i, sig) in [s.a_base, s.a_mass, s.x_rel, s.force].into_iter().enumerate() {
                    let w = &mut seen[i];
                    match sig.status {
                        SignalStatus::Fresh => w.fresh += 1,
                        SignalStatus::Stale => w.stale += 1,
                        SignalStatus::OutOfRange => w.out_of_range += 1,
                        SignalStatus::Missing => continue,
                    }
                    if w.last.is_none() {
                        (w.min, w.max) = (sig.value, sig.value);
                    }
                    w.last = Some(sig.value);
                    w.min = w.min.min(sig.value);
                    w.max = w.max.max(sig.value);
                }
            }
            Err(e) => {
                if errors.len() < 20 {
                    errors.push(format!("{:.3} s: {e}", start.elapsed().as_secs_f64()));
                }
            }
        }
        if let Err(e) = rig.send_sync() {
            if errors.len() < 20 {
                errors.push(format!("{:.3} s: {e}", start.elapsed().as_secs_f64()));
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let (text, missing) = report(&rig, &seen, reads, elapsed, &errors);
    print!("{text}");
    if !missing.is_empty() {
        anyhow::bail!("{} never arrived on {} (see above)", missing.join(", "), cfg.can.interface);
    }
    Ok(())
}

fn report(rig: &CanRig, seen: &[SignalSeen; 4], reads: u64, elapsed: f64, errors: &[String]) -> (String, Vec<String>) {
    let rx = rig.receiver();
    let layout = rx.layout();
    let now = hal::can::rig::realtime_ns();
    let cfg = rig.config();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "can-check on {}: {reads} reads in {elapsed:.2} s ({}), period {} ns",
        rig.interface(),
        if cfg.sync { format!("SYNC {:#x} each period", cfg.sync_id) } else { "no SYNC".into() },
        cfg.period_ns
    );
    let frames = busload::cycle_frames(layout, cfg.sync);
    let bits: u32 = frames.iter().map(|f| f.bits().1).sum();
    let rate = 1e9 / cfg.period_ns as f64;
    let _ = writeln!(
        out,
        "expected bus load of a run at {rate:.0} Hz ({}: {bits} bits per cycle, worst-case stuffing): {:.1} % of \
         500 kbit/s, {:.1} % of 1 Mbit/s",
        frames.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(" + "),
        100.0 * busload::load(bits, rate, 500e3),
        100.0 * busload::load(bits, rate, 1e6)
    );
    let _ = writeln!(out, "\nmessages:");
    for (m, st) in layout.rx.iter().zip(rx.states()) {
        let rate = match (st.first_rx_ns, st.rx_ns) {
            (Some(a), Some(b)) if b > a && st.frames > 1 => (st.frames - 1) as f64 / ((b - a) as f64 * 1e-9),
            _ => 0.0,
        };
        let age =
            st.rx_ns.map_or("never".to_string(), |t| format!("{:.3} ms ago", now.saturating_sub(t) as f64 * 1e-6));
        let _ = writeln!(
            out,
            "  {:<20} id {:#05x}{}: {:>7} frames, {rate:>8.1} Hz, last {age}; {} wrong DLC, {} repeated counter, {} counter gaps",
            m.name,
            m.id,
            if m.extended { " (ext)" } else { "" },
            st.frames,
            st.bad_dlc,
            st.repeated_counter,
            st.counter_gaps
        );
    }
    let _ = writeln!(out, "\nsignals:");
    let mut missing = Vec::new();
    for (i, name) in RIG_SIGNALS.iter().enumerate() {
        let Some((mi, ti, limit)) = layout.slots[i] else {
            let _ = writeln!(out, "  {name:<7} not mapped");
            continue;
        };
        let c = &layout.rx[mi].targets[ti].1;
        let w = &seen[i];
        let what = format!("{}.{}", layout.rx[mi].name, c.name);
        match w.last {
            None => {
                missing.push(name.to_string());
                let _ = writeln!(
                    out,
                    "  {name:<7} {what:<28} MISSING: no {} frame (id {:#x}) arrived; check the node is powered, on this \
                     bus, at this bitrate, and that the DBC id matches",
                    layout.rx[mi].name, layout.rx[mi].id
                );
            }
            Some(v) => {
                let _ = writeln!(
                    out,
                    "  {name:<7} {what:<28} last {v:>12.6e} (min {:.6e}, max {:.6e}), resolution {:.3e}; fresh {} / stale {} \
                     / out of range {} of {reads} reads (limit {} ns)",
                    w.min,
                    w.max,
                    c.resolution_si(),
                    w.fresh,
                    w.stale,
                    w.out_of_range,
                    limit
                );
            }
        }
    }
    let l = rx.latency();
    if l.count > 0 {
        let _ = writeln!(
            out,
            "\nSYNC to first answer: {} samples, min {:.1} us, mean {:.1} us, max {:.1} us",
            l.count,
            l.min_ns as f64 * 1e-3,
            l.mean_ns() * 1e-3,
            l.max_ns as f64 * 1e-3
        );
    }
    let unknown: Vec<String> = rx
        .unknown_ids()
        .map(|(id, ext, n)| {
            let name = layout.all_messages.iter().find(|m| m.0 == id && m.1 == ext).map(|m| m.2.as_str());
            format!("{id:#x}{} {} ({n} frames)", if ext { "x" } else { "" }, name.unwrap_or("(not in the DBC)"))
        })
        .collect();
    if !unknown.is_empty() {
        let _ = writeln!(out, "\nunmapped ids seen: {}", unknown.join(", "));
    }
    let k = rig.counters();
    let _ = writeln!(
        out,
        "\nerror frames {} (bus-off {}), refused transmits {}, frames without timestamp {}",
        k.error_frames, k.bus_off, k.tx_refused, k.no_timestamp
    );
    for e in errors {
        let _ = writeln!(out, "  {e}");
    }
    (out, missing)
}
