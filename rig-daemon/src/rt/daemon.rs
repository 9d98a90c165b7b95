//! `rig run`: the process around the RT loop.
//!
//! 1. Load and build the config (backend and cycle); install SIGTERM/SIGINT flags (signal-hook).
//! 2. Spawn the RT thread; it applies `[rt]` ([`os::setup`]) and reports what the OS granted. The main
//!    thread prints one line about any refusal and, with `rt.on_refused = "fail"`, stops (exit 4)
//!    before a log file is opened or a cycle runs.
//! 3. Start the logger and hand its sink to the RT thread, which then runs [`run_loop`].
//! 4. The main thread supervises: sd_notify READY=1 after the first cycle, WATCHDOG=1 while the cycle
//!    counter advances and the policy has not stopped the loop, STATUS= once a second, STOPPING=1 on
//!    stop. All of it is a no-op without NOTIFY_SOCKET.
//! 5. Join the RT thread (it wrote the fail-safe current last), finish the logger, print the summary.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context as _};
use hal::Rig;
use sd_notify::NotifyState;

use super::os::{self, Report};
use super::{run_loop, state, LoopConfig, LoopReport, Shared, StopReason};
use crate::config::{DaemonConfig, OnRefused};
use crate::log::{LogSink, LogStats, Logger, RunInfo};
use crate::summary::{Context, LogSummary, Resources, Summary};

/// Exit codes of `rig run` (docs/deploy.md).
pub mod exit {
    /// Stopped by a signal or after `rt.duration_s`.
    pub const OK: i32 = 0;
    /// Something failed at run time (the RT thread panicked, the summary could not be written).
    pub const FAILURE: i32 = 1;
    /// The config is invalid or a file could not be read or created (also usage errors).
    pub const CONFIG: i32 = 2;
    /// The overrun policy stopped the run (`overrun.stop_after_total`).
    pub const OVERRUN_STOP: i32 = 3;
    /// Real-time setup was refused and `rt.on_refused = "fail"`.
    pub const RT_REFUSED: i32 = 4;
    /// The HAL kept failing: `hal.stop_after_consecutive_errors` cycles in a row.
    pub const HAL_STOP: i32 = 5;
}

/// What `rig run` was asked to do.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The daemon config.
    pub config: PathBuf,
    /// Overrides `rt.duration_s`.
    pub duration_s: Option<f64>,
    /// Write the summary as JSON here.
    pub summary_json: Option<PathBuf>,
    /// Run this experiment plan (its length replaces `rt.duration_s` unless `duration_s` is given).
    pub experiment: Option<PathBuf>,
}

/// A finished run.
#[derive(Debug)]
pub struct Outcome {
    /// The exit code the process should return.
    pub exit_code: i32,
    /// The summary (None when the loop never ran).
    pub summary: Option<Summary>,
}

/// Run the daemon; errors are config or start-up problems (exit code 2).
pub fn run(opts: &RunOptions) -> anyhow::Result<Outcome> {
    let mut cfg = DaemonConfig::load(&opts.config)?;
    if let Some(d) = opts.duration_s {
        cfg.rt.duration_s = d;
    }
    let (mut backend, mut cycle) = cfg.build().map_err(|e| anyhow!("{}: {e}", opts.config.display()))?;
    if cfg.control.enabled {
        crate::control::server::refuse_live_socket(&cfg.control.socket)?;
    }
    let plan = match &opts.experiment {
        Some(p) => Some(crate::experiment::load(p, &cfg.cycle.current_map)?),
        None => None,
    };
    let mut schedule = match &plan {
        Some((spec, _)) => {
            Some(crate::experiment::Schedule::new(spec, backend.period_ns(), &cfg.cycle.limits, Some(&backend))?)
        }
        None => None,
    };
    backend.open().map_err(|e| anyhow!("opening the {} backend: {e}", backend.kind()))?;
    let period_ns = backend.period_ns();
    let backend_kind = backend.kind().to_string();

    let shared = Arc::new(Shared::default());
    for (sig, n) in [(signal_hook::consts::SIGTERM, 15usize), (signal_hook::consts::SIGINT, 2)] {
        signal_hook::flag::register_usize(sig, Arc::clone(&shared.stop), n).context("installing signal handlers")?;
    }

    let req = os::Request {
        priority: cfg.rt.priority as i32,
        cpu: cfg.rt.cpu,
        lock_memory: cfg.rt.lock_memory,
        stack_prefault_bytes: cfg.rt.stack_prefault_bytes,
        cpu_dma_latency: cfg.rt.cpu_dma_latency,
    };
    let on_refused = cfg.rt.on_refused;
    let mut max_deadlines =
        (cfg.rt.duration_s > 0.0).then(|| ((cfg.rt.duration_s * 1e9) / period_ns as f64).ceil().max(1.0) as u64);
    if let Some(s) = &schedule {
        // The plan's length, unless --duration asks for less.
        let end = s.end_cycle();
        max_deadlines = Some(match opts.duration_s {
            Some(_) => max_deadlines.map_or(end, |d| d.min(end)),
            None => end,
        });
    }
    let mut loop_cfg = LoopConfig {
        max_deadlines,
        overrun: cfg.overrun.clone(),
        hal_stop_after: cfg.hal.stop_after_consecutive_errors,
        fail_safe_a: cfg.cycle.limits.fail_safe_a,
        realtime: false,
    };
    let (setup_tx, setup_rx) = crossbeam_channel::bounded::<Report>(1);
    // Operator requests: validated and built by the control thread, taken by the RT loop with try_recv.
    let (mail_tx, mail_rx) = super::mailbox::mailbox(8);
    let initial_law = *cycle.law().kind();
    let plans = crate::control::server::PlanContext {
        period_ns,
        limits: cfg.cycle.limits,
        current_map: cfg.cycle.current_map.clone(),
        preparer: backend.excitation_preparer(),
    };
    let (go_tx, go_rx) = crossbeam_channel::bounded::<Option<LogSink>>(1);
    let thread_shared = Arc::clone(&shared);
    let stack = (cfg.rt.stack_prefault_bytes + (256 << 10)).max(512 << 10);
    let handle = std::thread::Builder::new()
        .name("rig-rt".into())
        .stack_size(stack)
        .spawn(move || -> Option<LoopReport> {
            let (report, dma_guard) = os::setup(&req);
            loop_cfg.realtime = report.realtime();
            if setup_tx.send(report).is_err() {
                return None;
            }
            // The main thread says go (with the log sink) or stop (None).
            let sink = go_rx.recv().ok().flatten()?;
            let r = run_loop(
                &mut backend,
                &mut cycle,
                &loop_cfg,
                &sink,
                &thread_shared,
                None,
                schedule.as_mut(),
                Some(&mail_rx),
            );
            drop(dma_guard);
            Some(r)
        })
        .context("spawning the RT thread")?;

    let setup = match setup_rx.recv() {
        Ok(r) => r,
        Err(_) => {
            let _ = handle.join();
            return Err(anyhow!("the RT thread died during setup"));
        }
    };
    if let Some(line) = setup.line(on_refused) {
        eprintln!("{line}");
    }
    if setup.refused() && on_refused == OnRefused::Fail {
        let _ = go_tx.send(None);
        let _ = handle.join();
        return Ok(Outcome { exit_code: exit::RT_REFUSED, summary: None });
    }

    let config_toml = toml::to_string(&cfg)
        .or_else(|_| std::fs::read_to_string(&opts.config))
        .unwrap_or_else(|e| format!("# config could not be serialised: {e}"));
    let started_unix_ns = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let (logger, sink) = if cfg.log.enabled {
        let (experiment_json, experiment_toml) = match &plan {
            Some((spec, text)) => (serde_json::to_string(spec).context("serialising the plan")?, text.clone()),
            None => (String::new(), String::new()),
        };
        let info = RunInfo {
            config_toml,
            period_ns,
            backend: backend_kind.clone(),
            started_unix_ns,
            experiment_json,
            experiment_toml,
        };
        match Logger::start(&cfg.log, info) {
            Ok((l, s)) => (Some(l), s),
            Err(e) => {
                let _ = go_tx.send(None);
                let _ = handle.join();
                return Err(anyhow!("starting the logger: {e}"));
            }
        }
    } else {
        (None, LogSink::disabled())
    };
    let control = if cfg.control.enabled {
        let parts = crate::control::server::ServerParts {
            shared: Arc::clone(&shared),
            mailbox: mail_tx,
            sink: sink.clone(),
            log: logger.as_ref().map_or_else(crate::log::LogHandle::disabled, Logger::handle),
            law: initial_law,
            plans,
        };
        match crate::control::server::Server::start(&cfg.control, parts) {
            Ok(s) => Some(s),
            Err(e) => {
                let _ = go_tx.send(None);
                let _ = handle.join();
                return Err(e);
            }
        }
    } else {
        None
    };
    let started = Instant::now();
    let _ = go_tx.send(Some(sink.clone()));

    let rss_start = supervise(&shared, &handle);
    let report = match handle.join() {
        Ok(Some(r)) => r,
        Ok(None) | Err(_) => {
            notify(&[NotifyState::Stopping]);
            if let Some(l) = logger {
                l.finish();
            }
            eprintln!("rig: the RT thread failed; the fail-safe current may not have been written");
            return Ok(Outcome { exit_code: exit::FAILURE, summary: None });
        }
    };
    notify(&[NotifyState::Stopping]);
    drop(control);
    let stats = logger.map(Logger::finish);
    let (rss_end, rss_peak) = os::rss_kib();
    let real_s = started.elapsed().as_secs_f64();
    let process_cpu_s = os::process_cpu_ns() as f64 * 1e-9;
    let exit_code = match report.stopped_by {
        StopReason::OverrunPolicy => exit::OVERRUN_STOP,
        StopReason::HalErrors => exit::HAL_STOP,
        _ => exit::OK,
    };
    let summary = Summary::new(
        &report,
        Context {
            config: opts.config.clone(),
            backend: backend_kind,
            fail_safe_a: cfg.cycle.limits.fail_safe_a,
            exit_code,
            setup,
            log: log_summary(cfg.log.enabled, stats.as_ref(), report.sink_dropped),
            resources: Resources {
                rss_start_kib: rss_start,
                rss_end_kib: rss_end,
                rss_peak_kib: rss_peak,
                process_cpu_s,
                rt_thread_cpu_s: report.thread_cpu_ns as f64 * 1e-9,
                cpu_percent: if real_s > 0.0 { 100.0 * process_cpu_s / real_s } else { 0.0 },
            },
        },
    );
    print!("{}", summary.text());
    if let Some(path) = &opts.summary_json {
        write_json(path, &summary)?;
    }
    Ok(Outcome { exit_code, summary: Some(summary) })
}

fn log_summary(enabled: bool, stats: Option<&LogStats>, sink_dropped: u64) -> LogSummary {
    match stats {
        Some(s) => LogSummary {
            enabled,
            files: s.files.clone(),
            mcap: s.files.last().cloned(),
            messages_written: s.messages_written,
            bytes_written: s.bytes_written,
            dropped: s.dropped.max(sink_dropped),
            write_errors: s.write_errors,
            lost_after_error: s.lost_after_error,
            rotations: s.rotations,
            unrecorded: s.unrecorded,
        },
        None => LogSummary { enabled, dropped: sink_dropped, ..Default::default() },
    }
}

fn write_json(path: &Path, summary: &Summary) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

fn notify(states: &[NotifyState]) {
    // Without NOTIFY_SOCKET this does nothing; a failing socket must not stop the rig.
    let _ = sd_notify::notify(false, states);
}

/// Watch the RT thread until it ends; returns VmRSS (KiB) sampled after the first cycle.
fn supervise(shared: &Shared, handle: &std::thread::JoinHandle<Option<LoopReport>>) -> u64 {
    let mut usec = 0u64;
    let watchdog = sd_notify::watchdog_enabled(false, &mut usec).then(|| Duration::from_micros(usec / 2));
    let tick = watchdog
        .map_or(Duration::from_millis(20), |w| (w / 4).clamp(Duration::from_millis(1), Duration::from_millis(20)));
    let mut ready = false;
    let mut rss_start = 0;
    let mut stopping = false;
    let mut last_ping = Instant::now();
    let mut last_ping_progress = u64::MAX;
    let mut last_status = Instant::now();
    while !handle.is_finished() {
        let progress = shared.progress.load(Ordering::Relaxed);
        let st = shared.state.load(Ordering::Relaxed);
        if !ready && shared.executed.load(Ordering::Relaxed) > 0 {
            ready = true;
            rss_start = os::rss_kib().0;
            notify(&[NotifyState::Ready, NotifyState::Status("running")]);
        }
        if let Some(every) = watchdog {
            // Fed only while the loop is healthy: cycles advancing and not stopped by the policy.
            if ready && last_ping.elapsed() >= every {
                if progress != last_ping_progress && st != state::STOPPED_BY_POLICY && !stopping {
                    notify(&[NotifyState::Watchdog]);
                }
                last_ping_progress = progress;
                last_ping = Instant::now();
            }
        }
        if !stopping
            && (shared.stop.load(Ordering::Relaxed) != 0 || st == state::STOPPED_BY_POLICY || st == state::DONE)
        {
            stopping = true;
            notify(&[NotifyState::Stopping]);
        }
        if ready && last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            let status = format!(
                "cycle {}, {} overruns{}",
                progress,
                shared.overruns.load(Ordering::Relaxed),
                if st == state::OVERRUN_FAIL_SAFE { ", overrun fail-safe" } else { "" }
            );
            notify(&[NotifyState::Status(&status)]);
        }
        std::thread::sleep(tick);
    }
    if rss_start == 0 {
        rss_start = os::rss_kib().0;
    }
    rss_start
}
