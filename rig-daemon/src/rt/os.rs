//! What the RT thread asks of the OS before its loop: SCHED_FIFO, a CPU, locked memory, a pre-faulted
//! stack, /dev/cpu_dma_latency held at 0, 1 ns timer slack, and the stop signals blocked (they are
//! handled on the main thread). Each request that the OS refuses is reported, never fatal here: the caller decides with
//! `rt.on_refused`.

use std::fs::File;
use std::io::Write;

use crate::config::OnRefused;

/// What to ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// SCHED_FIFO priority, 1..=99.
    pub priority: i32,
    /// CPU to pin the calling thread to.
    pub cpu: Option<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Bytes of stack to touch.
    pub stack_prefault_bytes: usize,
    /// Hold /dev/cpu_dma_latency at 0.
    pub cpu_dma_latency: bool,
}

/// The state of /dev/cpu_dma_latency.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DmaLatency {
    /// Not asked for (`rt.cpu_dma_latency = false`).
    NotRequested,
    /// Held open with 0 written.
    Held,
    /// The file does not exist (no PM QoS in this kernel or container).
    Absent,
    /// It exists but could not be opened or written.
    Refused(String),
}

/// What the OS granted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    /// The request.
    pub request: Request,
    /// SCHED_FIFO: Ok or why it was refused.
    pub sched: Result<(), String>,
    /// CPU pinning (None: not asked for).
    pub affinity: Option<Result<(), String>>,
    /// Memory locking (None: not asked for).
    pub mlock: Option<Result<(), String>>,
    /// /dev/cpu_dma_latency.
    pub dma: DmaLatency,
}

impl Report {
    /// True when SCHED_FIFO was granted.
    pub fn realtime(&self) -> bool {
        self.sched.is_ok()
    }

    /// True when memory is locked.
    pub fn memory_locked(&self) -> bool {
        matches!(self.mlock, Some(Ok(())))
    }

    /// True when CPU pinning was asked for and granted.
    pub fn pinned(&self) -> bool {
        matches!(self.affinity, Some(Ok(())))
    }

    /// The refusals that `rt.on_refused` governs (scheduling, pinning, memory locking).
    pub fn refusals(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Err(e) = &self.sched {
            v.push(format!("real-time scheduling refused ({e})"));
        }
        if let Some(Err(e)) = &self.affinity {
            v.push(format!("CPU pinning refused ({e})"));
        }
        if let Some(Err(e)) = &self.mlock {
            v.push(format!("memory locking refused ({e})"));
        }
        v
    }

    /// True when something `rt.on_refused` governs was refused.
    pub fn refused(&self) -> bool {
        !self.refusals().is_empty()
    }

    /// The one line to print about the setup, if anything is worth saying.
    pub fn line(&self, on_refused: OnRefused) -> Option<String> {
        let dma = match &self.dma {
            DmaLatency::Absent => Some("/dev/cpu_dma_latency absent: CPU idle states not held".to_string()),
            DmaLatency::Refused(e) => Some(format!("/dev/cpu_dma_latency not held ({e})")),
            _ => None,
        };
        let refusals = self.refusals();
        if refusals.is_empty() {
            return dma.map(|d| format!("rig: {d}"));
        }
        let what = match on_refused {
            OnRefused::BestEffort => "running best-effort as rt.on_refused = \"best-effort\" says",
            OnRefused::Fail => "stopping as rt.on_refused = \"fail\" says",
        };
        let dma = dma.map_or(String::new(), |d| format!("; {d}"));
        Some(format!("rig: {}{dma}; {what}", refusals.join(", ")))
    }
}

/// Holds /dev/cpu_dma_latency open (the kernel drops the request when it is closed).
#[derive(Debug)]
pub struct DmaGuard(#[allow(dead_code)] Option<File>);

/// Apply `req` to the calling thread (and, for memory locking, the process).
pub fn setup(req: &Request) -> (Report, DmaGuard) {
    block_stop_signals();
    // Timer slack (50 us by default) delays the wake-ups of a best-effort thread; SCHED_FIFO ignores it.
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument and affects only the calling thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    let caps = effective_caps();
    let sched = set_fifo(req.priority, caps);
    let affinity = req.cpu.map(pin);
    let mlock = req.lock_memory.then(|| lock_memory(caps));
    prefault_stack(req.stack_prefault_bytes);
    let (dma, guard) = if req.cpu_dma_latency { hold_dma_latency() } else { (DmaLatency::NotRequested, None) };
    (Report { request: *req, sched, affinity, mlock, dma }, DmaGuard(guard))
}

const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;

/// The effective capability mask of this process (0 if unknown).
fn effective_caps() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| l.strip_prefix("CapEff:").and_then(|v| u64::from_str_radix(v.trim(), 16).ok()))
        })
        .unwrap_or(0)
}

fn has_cap(caps: u64, cap: u32) -> bool {
    caps & (1u64 << cap) != 0
}

fn errno_name(e: i32) -> String {
    let name = match e {
        libc::EPERM => "EPERM",
        libc::EINVAL => "EINVAL",
        libc::ENOMEM => "ENOMEM",
        libc::EAGAIN => "EAGAIN",
        libc::EACCES => "EACCES",
        libc::ENOSYS => "ENOSYS",
        libc::ENOENT => "ENOENT",
        libc::EBUSY => "EBUSY",
        _ => return format!("errno {e}"),
    };
    name.to_string()
}

/// (soft, hard) of a resource limit; `None` for RLIM_INFINITY.
fn rlimit(resource: libc::__rlimit_resource_t) -> (Option<u64>, Option<u64>) {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: `r` is a valid, writable rlimit.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
        return (Some(0), Some(0));
    }
    let f = |v: libc::rlim_t| if v == libc::RLIM_INFINITY { None } else { Some(v) };
    (f(r.rlim_cur), f(r.rlim_max))
}

fn set_fifo(priority: i32, caps: u64) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: pthread_self is always valid for the calling thread; `param` is a valid sched_param.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 {
        return Ok(());
    }
    let (soft, _) = rlimit(libc::RLIMIT_RTPRIO);
    let have = soft.map_or("unlimited".to_string(), |v| v.to_string());
    Err(match r {
        libc::EPERM if !has_cap(caps, CAP_SYS_NICE) => {
            format!("EPERM: needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {priority}; RLIMIT_RTPRIO is {have}")
        }
        libc::EPERM => "EPERM although CAP_SYS_NICE is held: the RT budget is probably limited \
                        (cgroup cpu.rt_runtime_us, container)"
            .to_string(),
        e => format!("{}: SCHED_FIFO priority {priority}", errno_name(e)),
    })
}

fn pin(cpu: usize) -> Result<(), String> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET indexes within CPU_SETSIZE (checked).
    unsafe {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(format!("CPU {cpu} is beyond CPU_SETSIZE"));
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            let e = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
            let allowed: Vec<String> = crate::config::allowed_cpus().iter().map(|c| c.to_string()).collect();
            return Err(format!("{}: CPU {cpu}; allowed CPUs: {}", errno_name(e), allowed.join(",")));
        }
    }
    Ok(())
}

fn lock_memory(caps: u64) -> Result<(), String> {
    let (soft, _) = rlimit(libc::RLIMIT_MEMLOCK);
    if !has_cap(caps, CAP_IPC_LOCK) && soft.is_some() {
        // With MCL_FUTURE and a finite limit, allocations past the limit would fail later, on any thread.
        return Err(format!(
            "needs CAP_IPC_LOCK or RLIMIT_MEMLOCK = infinity; RLIMIT_MEMLOCK is {} KiB",
            soft.unwrap_or(0) / 1024
        ));
    }
    // SAFETY: mlockall has no memory-safety preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        let e = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
        return Err(format!("mlockall: {}", errno_name(e)));
    }
    Ok(())
}

/// Touch `bytes` of the stack below the caller, in 16 KiB frames.
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    #[inline(never)]
    fn touch(frames: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        if frames > 1 {
            touch(frames - 1);
        }
        std::hint::black_box(&buf);
    }
    if bytes > 0 {
        touch(bytes.div_ceil(CHUNK));
    }
}

fn hold_dma_latency() -> (DmaLatency, Option<File>) {
    let path = "/dev/cpu_dma_latency";
    match std::fs::OpenOptions::new().write(true).open(path) {
        Ok(mut f) => match f.write_all(&0i32.to_ne_bytes()) {
            Ok(()) => (DmaLatency::Held, Some(f)),
            Err(e) => (DmaLatency::Refused(io_reason(&e)), None),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => (DmaLatency::Absent, None),
        Err(e) => (DmaLatency::Refused(io_reason(&e)), None),
    }
}

fn io_reason(e: &std::io::Error) -> String {
    e.raw_os_error().map_or_else(|| e.to_string(), errno_name)
}

/// Block SIGINT and SIGTERM on the calling thread, so their handlers run on another thread and never
/// interrupt the loop.
pub fn block_stop_signals() {
    // SAFETY: the set is initialised by sigemptyset before use; pthread_sigmask accepts a null old set.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
    }
}

/// CPU time of the calling thread, ns.
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CPU time of the whole process (user + system), ns.
pub fn process_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// VmRSS and VmHWM of this process, KiB (0 if unknown).
pub fn rss_kib() -> (u64, u64) {
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(sched: Result<(), String>, mlock: Option<Result<(), String>>, dma: DmaLatency) -> Report {
        let request =
            Request { priority: 80, cpu: None, lock_memory: true, stack_prefault_bytes: 0, cpu_dma_latency: true };
        Report { request, sched, affinity: None, mlock, dma }
    }

    #[test]
    fn one_line_for_everything_refused() {
        let r = report(Err("EPERM: x".into()), Some(Err("y".into())), DmaLatency::Refused("EACCES".into()));
        let line = r.line(OnRefused::BestEffort).unwrap();
        assert!(!line.contains('\n'));
        assert_eq!(
            line,
            "rig: real-time scheduling refused (EPERM: x), memory locking refused (y); \
             /dev/cpu_dma_latency not held (EACCES); running best-effort as rt.on_refused = \"best-effort\" says"
        );
        assert!(r.line(OnRefused::Fail).unwrap().ends_with("stopping as rt.on_refused = \"fail\" says"));
        let ok = report(Ok(()), Some(Ok(())), DmaLatency::Held);
        assert_eq!(ok.line(OnRefused::Fail), None);
        assert!(!ok.refused() && ok.realtime() && ok.memory_locked());
        let absent = report(Ok(()), None, DmaLatency::Absent);
        assert_eq!(absent.line(OnRefused::Fail).unwrap(), "rig: /dev/cpu_dma_latency absent: CPU idle states not held");
    }

    #[test]
    fn prefault_runs_and_rss_reads() {
        prefault_stack(64 * 1024);
        let (rss, hwm) = rss_kib();
        assert!(rss > 0 && hwm >= rss);
        assert!(thread_cpu_ns() > 0 && process_cpu_ns() > 0);
    }
}
