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
use controllers::LawKind;
use crossbeam_channel::Sender;

use super::protocol::{self, refusal, reply, Request, MAX_LINE};
use super::ControlConfig;
use crate::events::{Event, EventKind, LogMsg};
use crate::log::LogSink;
use crate::rt::{state, Shared};
use crate::safety::FailCause;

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

struct Ctx {
    shared: Arc<Shared>,
    mailbox: Sender<LawKind>,
    sink: LogSink,
    law: Mutex<LawKind>,
    allowed: Vec<String>,
    clients: AtomicUsize,
}

impl Server {
    /// Bind the socket (replacing a stale one, refusing a live one), set its mode and group, and
    /// start serving. `law` is the law in force at start.
    pub fn start(
        cfg: &ControlConfig,
        shared: Arc<Shared>,
        mailbox: Sender<LawKind>,
        sink: LogSink,
        law: LawKind,
    ) -> anyhow::Result<Server> {
        let path = cfg.socket.clone();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("control socket: creating {}", dir.display()))?;
        }
        if path.exists() {
            if UnixStream::connect(&path).is_ok() {
                bail!("control socket {}: another daemon is listening on it; stop it first", path.display());
            }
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
            law: Mutex::new(law),
            allowed: cfg.allowed_laws.clone(),
            clients: AtomicUsize::new(0),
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

fn accept_loop(listener: UnixListener, ctx: Arc<Ctx>, done: Arc<AtomicUsize>) {
    while done.load(Ordering::Relaxed) == 0 {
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
    match req {
        Request::Status {} => reply(true, status(ctx)),
        Request::SetLaw { law } => set_law(ctx, uid, law, "set-law"),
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
    if ctx.mailbox.try_send(law).is_err() {
        operator_event(ctx, uid, op, false);
        return refusal(format!("{op}: the loop has not taken the previous changes yet (or is not running); retry"));
    }
    *ctx.law.lock().unwrap_or_else(|e| e.into_inner()) = law;
    operator_event(ctx, uid, op, true);
    reply(true, serde_json::json!({ "law": law, "applies": "at the next cycle boundary" }))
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
    })
}
