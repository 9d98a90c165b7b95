//! The control socket's server thread: accepts clients on a Unix domain socket, validates their
//! requests off the RT thread, and hands accepted law changes to the RT loop through a bounded
//! lock-free mailbox (the loop `try_recv`s it at each cycle boundary). A client that says nothing,
//! sends a huge line or vanishes costs only its own thread.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _};
use controllers::current_map::{CurrentMap, CurrentMapConfig};
use controllers::{Law, LawKind};
use sim_hal::{Excitation, SimRig};

use super::protocol::{self, refusal, reply, Request, MAX_LINE};
use super::ControlConfig;
use crate::events::{Event, EventKind, LogMsg};
use crate::experiment::{Home, Schedule};
use crate::log::{LogHandle, LogSink};
use crate::rt::mailbox::{MailboxSender, RtRequest};
use crate::rt::{experiment, state, Shared};
use crate::safety::{FailCause, LimitsConfig};
use crate::summary::Percentiles;

/// Most clients served at once; more are told so and closed.
const MAX_CLIENTS: usize = 16;
/// A client silent this long is dropped.
const IDLE: Duration = Duration::from_secs(60);

/// The running server; dropping it (after the loop stopped) removes the socket.
pub struct Server {
    path: PathBuf,
    thread: Option<JoinHandle<()>>,
    done: Arc<AtomicUsize>,
}

/// What the control thread needs to build a plan for the running loop (off the RT thread).
pub struct PlanContext {
    /// Control period, ns.
    pub period_ns: u64,
    /// The config's limits (a plan's maps may not pass I_max).
    pub limits: LimitsConfig,
    /// The config's current map (steps without one use it; a plan returns to it).
    pub current_map: CurrentMapConfig,
    /// What prepares excitations and the excitation running now
    /// ([`crate::backend::Backend::excitation_preparer`]); None: the backend has no generator.
    pub preparer: Option<(SimRig, Excitation)>,
}

/// What the server is given.
pub struct ServerParts {
    /// The loop's shared state.
    pub shared: Arc<Shared>,
    /// The RT loop's mailbox.
    pub mailbox: MailboxSender,
    /// For operator events.
    pub sink: LogSink,
    /// Recording and experiment files.
    pub log: LogHandle,
    /// The law in force at start.
    pub law: LawKind,
    /// For start-experiment.
    pub plans: PlanContext,
}

struct Ctx {
    shared: Arc<Shared>,
    mailbox: MailboxSender,
    sink: LogSink,
    log: LogHandle,
    law: Mutex<LawKind>,
    allowed: Vec<String>,
    clients: AtomicUsize,
    plans: PlanContext,
    /// Name of the plan started from the socket (for status).
    experiment: Mutex<String>,
}

/// An error when a daemon is listening on `path` (its socket is live): checked by `rig run` before it
/// opens anything, so a second daemon on the same socket leaves no log file behind, and again when the
/// socket is bound.
pub fn refuse_live_socket(path: &Path) -> anyhow::Result<()> {
    if path.exists() && UnixStream::connect(path).is_ok() {
        bail!("control socket {}: another daemon is listening on it; stop it first", path.display());
    }
    Ok(())
}

impl Server {
    /// Bind the socket (replacing a stale one, refusing a live one), set its mode and group, and
    /// start serving. `law` is the law in force at start.
    pub fn start(cfg: &ControlConfig, parts: ServerParts) -> anyhow::Result<Server> {
        let ServerParts { shared, mailbox, sink, log, law, plans } = parts;
        let path = cfg.socket.clone();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("control socket: creating {}", dir.display()))?;
        }
        if path.exists() {
            refuse_live_socket(&path)?;
            std::fs::remove_file(&path)
                .with_context(|| format!("control socket {}: removing the stale socket", path.display()))?;
        }
        let listener =
            UnixListener::bind(&path).with_context(|| format!("control socket {}: cannot bind", path.display()))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(cfg.mode()?))
            .with_context(|| format!("control socket {}: setting its mode", path.display()))?;
        if let Some(g) = &cfg.group {
            chgrp(&path, g)?;
        }
        listener.set_nonblocking(true).context("control socket: non-blocking")?;
        let ctx = Arc::new(Ctx {
            shared,
            mailbox,
            sink,
            log,
            law: Mutex::new(law),
            allowed: cfg.allowed_laws.clone(),
            clients: AtomicUsize::new(0),
            plans,
            experiment: Mutex::new(String::new()),
        });
        let done = Arc::new(AtomicUsize::new(0));
        let stop = Arc::clone(&done);
        let thread = std::thread::Builder::new()
            .name("rig-control".into())
            .spawn(move || accept_loop(listener, ctx, stop))
            .context("spawning the control thread")?;
        Ok(Server { path, thread: Some(thread), done })
    }

    /// The socket's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.done.store(1, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

fn chgrp(path: &Path, group: &str) -> anyhow::Result<()> {
    let name = std::ffi::CString::new(group).map_err(|_| anyhow!("control.group {group:?}: not a group name"))?;
    // SAFETY: getgrnam reads a NUL-terminated string and returns a pointer into static storage or null.
    let gr = unsafe { libc::getgrnam(name.as_ptr()) };
    if gr.is_null() {
        bail!("control.group = {group:?}: no such group (create it, e.g. with systemd/rig.sysusers)");
    }
    // SAFETY: gr is a valid pointer returned by getgrnam just above.
    let gid = unsafe { (*gr).gr_gid };
    std::os::unix::fs::chown(path, None, Some(gid))
        .with_context(|| format!("control socket {}: giving it to group {group}", path.display()))
}

/// Free the plans the loop handed back (it must not free them itself).
fn drain_retired(ctx: &Ctx) {
    while let Ok(plan) = ctx.mailbox.retired.try_recv() {
        drop(plan);
    }
}

fn accept_loop(listener: UnixListener, ctx: Arc<Ctx>, done: Arc<AtomicUsize>) {
    while done.load(Ordering::Relaxed) == 0 {
        drain_retired(&ctx);
        match listener.accept() {
            Ok((stream, _)) => {
                if ctx.clients.fetch_add(1, Ordering::SeqCst) >= MAX_CLIENTS {
                    ctx.clients.fetch_sub(1, Ordering::SeqCst);
                    let mut s = stream;
                    let _ = writeln!(s, "{}", refusal(format!("busy: {MAX_CLIENTS} clients connected; try again")));
                    continue;
                }
                let c = Arc::clone(&ctx);
                let spawned = std::thread::Builder::new().name("rig-control-client".into()).spawn(move || {
                    let _ = serve(stream, &c);
                    c.clients.fetch_sub(1, Ordering::SeqCst);
                });
                if spawned.is_err() {
                    ctx.clients.fetch_sub(1, Ordering::SeqCst);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(20)),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

fn peer_uid(s: &UnixStream) -> u32 {
    use std::os::fd::AsRawFd;
    let mut cred = libc::ucred { pid: 0, uid: u32::MAX, gid: u32::MAX };
    let mut len = std::mem::size_of::<libc::ucred>() as libc::socklen_t;
    // SAFETY: SO_PEERCRED fills a ucred of the size passed; both point to live locals.
    let r = unsafe {
        libc::getsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_PEERCRED,
            (&mut cred as *mut libc::ucred).cast(),
            &mut len,
        )
    };
    if r == 0 {
        cred.uid
    } else {
        u32::MAX
    }
}

fn serve(stream: UnixStream, ctx: &Ctx) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(IDLE))?;
    let uid = peer_uid(&stream);
    let mut out = stream.try_clone()?;
    let mut reader = BufReader::new(stream);
    let mut line = Vec::new();
    loop {
        line.clear();
        // Read at most MAX_LINE + 1 bytes of one line: a longer one is refused without buffering it.
        let n = (&mut reader).take(MAX_LINE as u64 + 1).read_until(b'\n', &mut line)?;
        if n == 0 {
            return Ok(());
        }
        if line.len() > MAX_LINE {
            operator_event(ctx, uid, "oversize request", false);
            writeln!(out, "{}", refusal(format!("request longer than {MAX_LINE} bytes; closing")))?;
            return Ok(());
        }
        let text = String::from_utf8_lossy(&line);
        if text.trim().is_empty() {
            continue;
        }
        let answer = handle(ctx, uid, &text);
        writeln!(out, "{answer}")?;
    }
}

fn operator_event(ctx: &Ctx, uid: u32, op: &'static str, accepted: bool) {
    let cycle = ctx.shared.progress.load(Ordering::Relaxed);
    ctx.sink.push(LogMsg::Event(Event { cycle, t_ns: 0, kind: EventKind::Operator { uid, op, accepted } }));
}

/// Validate and carry out one request; the reply line.
fn handle(ctx: &Ctx, uid: u32, line: &str) -> String {
    let req = match protocol::parse(line) {
        Ok(r) => r,
        Err(e) => {
            operator_event(ctx, uid, "malformed request", false);
            return refusal(e);
        }
    };
    drain_retired(ctx);
    match req {
        Request::Status {} => reply(true, status(ctx)),
        Request::SetLaw { .. } | Request::SetParam { .. } if experiment_running(ctx) => {
            operator_event(ctx, uid, "law change during an experiment", false);
            refusal("an experiment is running and sets the law; stop-experiment first")
        }
        Request::SetLaw { law } => set_law(ctx, uid, law, "set-law"),
        Request::StartExperiment { plan_toml, name } => {
            let name = name.unwrap_or_else(|| "plan".into());
            match start_experiment(ctx, &plan_toml, &name) {
                Ok(v) => {
                    operator_event(ctx, uid, "start-experiment", true);
                    reply(true, v)
                }
                Err(e) => {
                    operator_event(ctx, uid, "start-experiment", false);
                    refusal(format!("start-experiment {name}: {e}"))
                }
            }
        }
        Request::StopExperiment {} => match ctx.shared.experiment.load(Ordering::Relaxed) {
            experiment::SOCKET => match ctx.mailbox.requests.try_send(RtRequest::StopExperiment) {
                Ok(()) => {
                    operator_event(ctx, uid, "stop-experiment", true);
                    reply(true, serde_json::json!({ "stopping": true, "applies": "at the next cycle boundary" }))
                }
                Err(_) => {
                    operator_event(ctx, uid, "stop-experiment", false);
                    refusal("stop-experiment: the loop has not taken the previous requests yet; retry")
                }
            },
            experiment::RUN_PLAN => {
                operator_event(ctx, uid, "stop-experiment", false);
                refusal("stop-experiment: the run's own plan (rig run --experiment) ends the run; use shutdown")
            }
            _ => {
                operator_event(ctx, uid, "stop-experiment", false);
                refusal("stop-experiment: no experiment is running")
            }
        },
        Request::StartRecording {} | Request::StopRecording {} => {
            let on = matches!(req, Request::StartRecording {});
            let op = if on { "start-recording" } else { "stop-recording" };
            // Stopping: the request goes into the file it closes (after it, nothing is written).
            if !on {
                operator_event(ctx, uid, op, true);
            }
            match ctx.log.set_recording(on) {
                Ok(file) => {
                    if on {
                        operator_event(ctx, uid, op, true);
                    }
                    reply(true, serde_json::json!({ "recording": on, "log_file": file }))
                }
                Err(e) => {
                    operator_event(ctx, uid, op, false);
                    refusal(format!("{op}: {e}"))
                }
            }
        }
        Request::SetParam { name, value } => {
            let current = *ctx.law.lock().unwrap_or_else(|e| e.into_inner());
            match current.with_param(&name, value) {
                Ok(law) => set_law(ctx, uid, law, "set-param"),
                Err(e) => {
                    operator_event(ctx, uid, "set-param", false);
                    refusal(format!("set-param {name} = {value}: {e}"))
                }
            }
        }
        Request::FailSafe {} => {
            ctx.shared.operator_fail_safe.store(true, Ordering::Relaxed);
            operator_event(ctx, uid, "fail-safe", true);
            reply(true, serde_json::json!({ "operator_fail_safe": true }))
        }
        Request::ClearFailSafe {} => {
            ctx.shared.operator_fail_safe.store(false, Ordering::Relaxed);
            operator_event(ctx, uid, "clear-fail-safe", true);
            reply(true, serde_json::json!({ "operator_fail_safe": false }))
        }
        Request::Shutdown {} => {
            operator_event(ctx, uid, "shutdown", true);
            ctx.shared.stop.store(15, Ordering::Relaxed);
            reply(true, serde_json::json!({ "stopping": true }))
        }
    }
}

fn set_law(ctx: &Ctx, uid: u32, law: LawKind, op: &'static str) -> String {
    if let Err(e) = law.validate() {
        operator_event(ctx, uid, op, false);
        return refusal(format!("{op}: {e}"));
    }
    if !ctx.allowed.is_empty() && !ctx.allowed.iter().any(|a| a == law.name()) {
        operator_event(ctx, uid, op, false);
        return refusal(format!(
            "{op}: law {} is not allowed on this rig (control.allowed_laws = {:?})",
            law.name(),
            ctx.allowed
        ));
    }
    if ctx.mailbox.requests.try_send(RtRequest::SetLaw(law)).is_err() {
        operator_event(ctx, uid, op, false);
        return refusal(format!("{op}: the loop has not taken the previous changes yet (or is not running); retry"));
    }
    *ctx.law.lock().unwrap_or_else(|e| e.into_inner()) = law;
    operator_event(ctx, uid, op, true);
    reply(true, serde_json::json!({ "law": law, "applies": "at the next cycle boundary" }))
}

fn experiment_running(ctx: &Ctx) -> bool {
    ctx.shared.experiment.load(Ordering::Relaxed) != experiment::NONE
}

/// Check and build the plan, give it a log file, hand it to the loop.
fn start_experiment(ctx: &Ctx, text: &str, name: &str) -> anyhow::Result<serde_json::Value> {
    if experiment_running(ctx) {
        bail!("an experiment is already running; stop-experiment first");
    }
    let p = &ctx.plans;
    let plan = crate::experiment::parse(text, name, &p.current_map)?;
    if plan.steps.is_empty() {
        bail!("the plan has no steps");
    }
    for step in &plan.steps {
        let law = step.law.name();
        if !ctx.allowed.is_empty() && !ctx.allowed.iter().any(|a| a == law) {
            bail!(
                "step {} (\"{}\") uses law {law}, not allowed on this rig (control.allowed_laws = {:?})",
                step.index,
                step.label,
                ctx.allowed
            );
        }
        if step.excitation.is_some() && p.preparer.is_none() {
            bail!(
                "step {} (\"{}\") sets an excitation, but this backend has no excitation generator; drive the \
                 shaker from its own controller or leave the excitation out",
                step.index,
                step.label
            );
        }
    }
    let prepare = p.preparer.as_ref().map(|(rig, _)| move |e: &Excitation| rig.prepare_excitation(e.clone()));
    let prep_ref = prepare.as_ref().map(|f| f as &dyn Fn(&Excitation) -> Result<_, _>);
    let law = *ctx.law.lock().unwrap_or_else(|e| e.into_inner());
    let home_exc = match (&p.preparer, &prepare) {
        (Some((_, e)), Some(f)) => Some(f(e).map_err(|e| anyhow!("preparing the excitation to return to: {e}"))?),
        _ => None,
    };
    let home = Home::new(
        Law::new(law).map_err(|e| anyhow!("the law in force: {e}"))?,
        CurrentMap::new(&p.current_map).map_err(|e| anyhow!("the config's current map: {e}"))?,
        home_exc,
    );
    let schedule = Schedule::with_preparer(&plan, p.period_ns, &p.limits, prep_ref)?.with_home(home);
    let steps = schedule.len();
    let duration_s = plan.duration_s();
    let json = serde_json::to_string(&plan).context("serialising the plan")?;
    let file = ctx.log.begin_experiment(json, text.to_string()).ok().flatten();
    ctx.mailbox
        .requests
        .try_send(RtRequest::StartExperiment(Box::new(schedule)))
        .map_err(|_| anyhow!("the loop has not taken the previous requests yet (or is not running); retry"))?;
    *ctx.experiment.lock().unwrap_or_else(|e| e.into_inner()) = name.to_string();
    Ok(serde_json::json!({
        "experiment": name,
        "steps": steps,
        "duration_s": duration_s,
        "log_file": file,
        "applies": "at the next cycle boundary",
    }))
}

fn status(ctx: &Ctx) -> serde_json::Value {
    let s = &ctx.shared;
    let st = match s.state.load(Ordering::Relaxed) {
        state::SETUP => "setup",
        state::RUNNING => "running",
        state::OVERRUN_FAIL_SAFE => "overrun-fail-safe",
        state::STOPPED_BY_POLICY => "stopped-by-policy",
        _ => "done",
    };
    let cause = match s.fail_safe_cause.load(Ordering::Relaxed) {
        0 => None,
        c => FailCause::from_u8(c).map(|c| c.name()),
    };
    let law = *ctx.law.lock().unwrap_or_else(|e| e.into_inner());
    let hists = ctx.log.histograms().filter(|(l, _)| l.count() > 0);
    serde_json::json!({
        "state": st,
        "cycle": s.progress.load(Ordering::Relaxed),
        "executed": s.executed.load(Ordering::Relaxed),
        "overruns": s.overruns.load(Ordering::Relaxed),
        "law_id": s.law_id.load(Ordering::Relaxed),
        "law": law,
        "current_a": f64::from_bits(s.current_bits.load(Ordering::Relaxed)),
        "fail_safe": cause,
        "operator_fail_safe": s.operator_fail_safe.load(Ordering::Relaxed),
        "log_dropped": ctx.sink.dropped(),
        "recording": ctx.log.recording(),
        "log_file": ctx.log.current_file(),
        "log_unrecorded": ctx.log.unrecorded(),
        "experiment": match s.experiment.load(Ordering::Relaxed) {
            experiment::NONE => serde_json::Value::Null,
            e => serde_json::json!({
                "source": if e == experiment::SOCKET { "socket" } else { "run" },
                "name": if e == experiment::SOCKET {
                    ctx.experiment.lock().unwrap_or_else(|e| e.into_inner()).clone()
                } else {
                    String::new()
                },
                "step": s.experiment_step.load(Ordering::Relaxed),
                "steps": s.experiment_steps.load(Ordering::Relaxed),
            }),
        },
        "latency_us": hists.as_ref().map(|(l, _)| Percentiles::of(l)),
        "exec_us": hists.as_ref().map(|(_, e)| Percentiles::of(e)),
    })
}
