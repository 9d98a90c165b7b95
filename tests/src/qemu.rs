//! Boot Debian's own kernel in QEMU (TCG) with a small initramfs, load kernel modules, run a shell
//! script and return the serial output: a way to test against kernel drivers this machine's kernel
//! lacks (comedi, SocketCAN). The recipe is docs/shared design.md's "Reaching a real kernel in tests".
//!
//! ```no_run
//! use rig_tests::qemu::QemuGuest;
//! let out = match QemuGuest::new().modules(&["comedi_test"]).script("ls /dev/comedi0").run_or_skip(60) {
//!     Some(out) => out,
//!     None => return, // printed one SKIP line
//! };
//! out.assert_passed();
//! ```
//!
//! - The kernel package is pinned by name, version and SHA-256 ([`KERNEL`], docs/testing.md): it is
//!   downloaded once (`apt-get download PKG=VERSION`, or from snapshot.debian.org when the mirror no
//!   longer has that version), checked against the pinned SHA-256 and unpacked into the cache
//!   (`$RIG_QEMU_CACHE`, else `~/.cache/rig-qemu`): vmlinux (taken out of vmlinuz, so the guest skips
//!   the decompressor) and the modules tree.
//! - [`QemuGuest::modules`] names modules by file name without `.ko`; their `depends=` (modinfo) are
//!   loaded first, each module once, with busybox insmod.
//! - [`QemuGuest::binary`] copies a host binary into `/bin` with the shared libraries `ldd` names (at
//!   their host paths), stripped of debug info: glibc test binaries run as they are.
//! - The script runs under busybox sh with /proc, /sys, /dev (devtmpfs) and /tmp mounted; its exit
//!   status decides [`GuestOutput::passed`], printed as the `RIG-QEMU-RESULT:` line.
//! - Where QEMU cannot be had (no qemu-system-x86_64 and not root with apt-get to install it, no
//!   network for the kernel), [`QemuGuest::run`] returns [`Unavailable`], which a test reports as one
//!   SKIP line. Timing inside a TCG guest means nothing: test function, not latency.

use std::collections::BTreeSet;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A Debian kernel package pinned exactly (see [`KERNEL`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelPin {
    /// Binary package name (the ABI is in it: `linux-image-6.1.0-48-amd64`).
    pub package: &'static str,
    /// Its exact Debian version.
    pub version: &'static str,
    /// SHA-256 of the .deb (`apt-cache show PKG=VERSION` lists it), hex.
    pub sha256: &'static str,
    /// SHA-1 of the same .deb, hex: the key snapshot.debian.org serves the file under (`/file/<sha1>`).
    pub sha1: &'static str,
}

impl KernelPin {
    /// The .deb's file name as Debian's pool has it.
    pub fn deb_name(&self) -> String {
        format!("{}_{}_amd64.deb", self.package, self.version.replace(':', "%3a"))
    }

    /// Where snapshot.debian.org keeps this exact file (every version ever published stays there).
    pub fn snapshot_url(&self) -> String {
        format!("https://snapshot.debian.org/file/{}", self.sha1)
    }
}

/// The kernel the guests boot: the one constant to bump (docs/testing.md says how). Debian bookworm's
/// security-updated kernel of December 2026; `apt-cache policy linux-image-amd64` names the current one.
pub const KERNEL: KernelPin = KernelPin {
    package: "linux-image-6.1.0-48-amd64",
    version: "6.1.172-1",
    sha256: "22007ac243a5de6d53cbc5b43040b1389fa10860c4952a43d2786e09798cf1f8",
    sha1: "6002e3bfb4c99b02901f7f3180b082262a163137",
};

/// The line the guest prints with the script's verdict.
pub const RESULT_PREFIX: &str = "RIG-QEMU-RESULT:";

/// Why the guest could not be run (the test should skip, saying this).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unavailable(pub String);

impl std::fmt::Display for Unavailable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// What the guest printed.
#[derive(Debug, Clone)]
pub struct GuestOutput {
    /// Everything on the serial console, CRs removed.
    pub serial: String,
    /// True when the script exited 0 and the guest printed the PASS line.
    pub passed: bool,
    /// The `RIG-QEMU-RESULT:` line, or a note that there was none (crash, timeout).
    pub result_line: String,
    /// Wall time from starting QEMU to its exit.
    pub elapsed: Duration,
    /// True when the guest was killed at the timeout.
    pub timed_out: bool,
}

impl GuestOutput {
    /// Panic with the whole serial log unless the guest passed.
    pub fn assert_passed(&self) {
        assert!(
            self.passed,
            "guest check failed: {}\n---- serial output ----\n{}\n---- end ----",
            self.result_line, self.serial
        );
    }

    /// The text between a line `BEGIN <name>` and a line `END <name>` the script printed.
    pub fn section(&self, name: &str) -> Option<String> {
        let begin = format!("BEGIN {name}\n");
        let end = format!("\nEND {name}");
        let from = self.serial.find(&begin)? + begin.len();
        let len = self.serial[from..].find(&end)?;
        Some(self.serial[from..from + len].to_string())
    }
}

/// A guest to boot: modules, files, a script. See the module docs.
#[derive(Debug, Clone)]
pub struct QemuGuest {
    modules: Vec<String>,
    files: Vec<(PathBuf, String)>,
    binaries: Vec<PathBuf>,
    script: String,
    memory_mb: u32,
}

impl Default for QemuGuest {
    fn default() -> Self {
        Self::new()
    }
}

impl QemuGuest {
    /// An empty guest (256 MB, no modules, the script `true`).
    pub fn new() -> QemuGuest {
        QemuGuest {
            modules: Vec::new(),
            files: Vec::new(),
            binaries: Vec::new(),
            script: "true".into(),
            memory_mb: 256,
        }
    }

    /// Load these modules (file names without `.ko`, e.g. `comedi_test`, `vcan`), dependencies first.
    pub fn modules(mut self, names: &[&str]) -> QemuGuest {
        self.modules.extend(names.iter().map(|s| s.to_string()));
        self
    }

    /// Copy a host binary (and the shared libraries it needs) to `/bin/<file name>`.
    pub fn binary(mut self, path: impl Into<PathBuf>) -> QemuGuest {
        self.binaries.push(path.into());
        self
    }

    /// Copy a host file to `guest_path` (absolute).
    pub fn file(mut self, host: impl Into<PathBuf>, guest_path: &str) -> QemuGuest {
        self.files.push((host.into(), guest_path.to_string()));
        self
    }

    /// The shell script to run (busybox sh); its exit status is the verdict.
    pub fn script(mut self, sh: &str) -> QemuGuest {
        self.script = sh.to_string();
        self
    }

    /// Guest memory, MB.
    pub fn memory_mb(mut self, mb: u32) -> QemuGuest {
        self.memory_mb = mb;
        self
    }

    /// Boot, run, power off. `Err` only when QEMU or the kernel cannot be had; a failing script is an
    /// `Ok` output with `passed == false`. Panics on harness errors (a broken host setup should fail).
    pub fn run(&self, timeout: Duration) -> Result<GuestOutput, Unavailable> {
        let qemu = ensure_tools()?;
        let kernel = Kernel::get()?;
        let dir = tempdir("rig-qemu");
        let initrd = dir.join("initramfs.cpio");
        self.build_initramfs(&kernel, &dir.join("root"), &initrd);
        let out = boot(&qemu, &kernel.vmlinux, &initrd, self.memory_mb, timeout);
        let _ = std::fs::remove_dir_all(&dir);
        Ok(out)
    }

    /// Whether a guest can be run here (tools present or installable, kernel cached or downloadable),
    /// without booting one.
    pub fn available() -> Result<(), Unavailable> {
        ensure_tools()?;
        Kernel::get().map(drop)
    }

    /// [`QemuGuest::run`], printing one `SKIP` line and returning `None` when QEMU cannot be had. Under
    /// CI (`CI` set, as CI services do, and not `false` / `0`) as root, where `.ci/run` has installed
    /// QEMU, a guest that cannot be had is a failure with the same message instead: the guest tests
    /// must not vanish from CI unnoticed (a moved mirror, a dead snapshot archive).
    pub fn run_or_skip(&self, timeout_s: u64) -> Option<GuestOutput> {
        match self.run(Duration::from_secs(timeout_s)) {
            Ok(o) => Some(o),
            Err(e) if required_here() => {
                panic!("QEMU guest test cannot run under CI: {e} (unset CI to let it skip)")
            }
            Err(e) => {
                println!("SKIP: QEMU guest test not run: {e}");
                None
            }
        }
    }

    fn build_initramfs(&self, kernel: &Kernel, root: &Path, out: &Path) {
        for d in ["bin", "sbin", "proc", "sys", "dev", "tmp", "lib/modules", "etc"] {
            std::fs::create_dir_all(root.join(d)).expect("creating the initramfs tree");
        }
        let busybox = which("busybox").expect("busybox was checked");
        copy(&busybox, &root.join("bin/busybox"));
        let order = kernel.load_order(&self.modules);
        for (name, path) in &order {
            copy(path, &root.join(format!("lib/modules/{name}.ko")));
        }
        let mut libs = BTreeSet::new();
        for b in &self.binaries {
            let name = b.file_name().expect("binary path has a file name").to_string_lossy().into_owned();
            let dest = root.join("bin").join(&name);
            copy(b, &dest);
            // Debug info would make the initramfs (and guest memory) huge.
            let _ = Command::new("strip").arg("--strip-debug").arg(&dest).status();
            libs.extend(shared_libs(b));
        }
        for lib in libs {
            let dest = root.join(lib.strip_prefix("/").unwrap_or(&lib));
            copy(&lib, &dest);
        }
        for (host, guest) in &self.files {
            copy(host, &root.join(guest.trim_start_matches('/')));
        }
        let modules: Vec<&str> = order.iter().map(|(n, _)| n.as_str()).collect();
        let init = format!(
            r#"#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin:/sbin HOME=/tmp
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
for m in {modules}; do
    insmod /lib/modules/$m.ko || echo "RIG-QEMU: insmod $m failed"
done
echo RIG-QEMU-BEGIN
cd /tmp
sh /test.sh
rc=$?
echo RIG-QEMU-END
if [ $rc = 0 ]; then echo "{RESULT_PREFIX} PASS"; else echo "{RESULT_PREFIX} FAIL (script exit status $rc)"; fi
poweroff -f
"#,
            modules = modules.join(" ")
        );
        write_exec(&root.join("init"), &init);
        write_exec(&root.join("test.sh"), &self.script);
        // newc cpio, uncompressed: the kernel unpacks it directly and nothing is spent on gzip.
        let file = std::fs::File::create(out).expect("creating the initramfs");
        let mut cpio = Command::new("sh")
            .arg("-c")
            .arg("find . | cpio -o -H newc --quiet")
            .current_dir(root)
            .stdout(file)
            .spawn()
            .expect("running cpio");
        assert!(cpio.wait().expect("cpio").success(), "cpio failed building {}", out.display());
    }
}

fn boot(qemu: &Path, vmlinux: &Path, initrd: &Path, memory_mb: u32, timeout: Duration) -> GuestOutput {
    let started = Instant::now();
    let mut child = Command::new(qemu)
        .args(["-accel", "tcg", "-smp", "1", "-m"])
        .arg(format!("{memory_mb}M"))
        .args(["-display", "none", "-monitor", "none", "-serial", "stdio", "-no-reboot", "-net", "none"])
        .arg("-kernel")
        .arg(vmlinux)
        .arg("-initrd")
        .arg(initrd)
        .args(["-append", "console=ttyS0 panic=-1 quiet rdinit=/init"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting qemu-system-x86_64");
    let mut stdout = child.stdout.take().expect("piped stdout");
    let reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = stdout.read_to_end(&mut buf);
        buf
    });
    let mut timed_out = false;
    loop {
        if child.try_wait().expect("waiting for qemu").is_some() {
            break;
        }
        if started.elapsed() > timeout {
            timed_out = true;
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    let serial = String::from_utf8_lossy(&reader.join().unwrap_or_default()).replace('\r', "");
    let result = serial.lines().rev().find(|l| l.starts_with(RESULT_PREFIX)).map(str::to_string);
    let passed = !timed_out && result.as_deref() == Some(&format!("{RESULT_PREFIX} PASS"));
    let result_line = match result {
        Some(r) => r,
        None if timed_out => format!("no result line: the guest was killed after {timeout:?}"),
        None => format!("no result line: the guest stopped early (qemu stderr: {})", stderr.trim()),
    };
    GuestOutput { serial, passed, result_line, elapsed: started.elapsed(), timed_out }
}

/// The Debian kernel, unpacked in the cache.
struct Kernel {
    vmlinux: PathBuf,
    modules: PathBuf,
}

impl Kernel {
    fn cache_dir() -> PathBuf {
        if let Some(d) = std::env::var_os("RIG_QEMU_CACHE") {
            return PathBuf::from(d);
        }
        match std::env::var_os("HOME") {
            Some(h) => PathBuf::from(h).join(".cache/rig-qemu"),
            None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/rig-qemu"),
        }
    }

    /// The cached kernel, downloaded and unpacked the first time.
    fn get() -> Result<Kernel, Unavailable> {
        let pin = KERNEL;
        let dir = Self::cache_dir().join(format!("{}_{}", pin.package, pin.version));
        let k = Kernel { vmlinux: dir.join("vmlinux"), modules: dir.join("modules") };
        if k.vmlinux.is_file() && k.modules.is_dir() {
            return Ok(k);
        }
        // One download at a time (tests run in parallel, in several processes).
        std::fs::create_dir_all(&dir).expect("creating the kernel cache");
        let lock = std::fs::File::create(dir.join(".lock")).expect("creating the cache lock");
        // SAFETY: flock on an open file descriptor; released when `lock` is dropped.
        unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&lock), libc::LOCK_EX) };
        if k.vmlinux.is_file() && k.modules.is_dir() {
            return Ok(k);
        }
        let work = tempdir("rig-qemu-kernel");
        // A .deb placed in the cache by hand (an offline machine) is used first.
        let offline = Self::cache_dir().join(pin.deb_name());
        let deb = fetch_pinned(
            &pin,
            &work,
            &[
                ("a .deb placed in the cache", &|w: &Path| copy_if_there(&offline, w)),
                ("apt-get download", &|w: &Path| apt_download(&pin, w)),
                ("snapshot.debian.org", &|w: &Path| http_download(&pin.snapshot_url(), &w.join(pin.deb_name()))),
            ],
        );
        let deb = match deb {
            Ok(d) => d,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&work);
                return Err(e);
            }
        };
        let root = work.join("root");
        run(Command::new("dpkg-deb").arg("-x").arg(&deb).arg(&root), "dpkg-deb -x");
        let vmlinuz = std::fs::read_dir(root.join("boot"))
            .expect("the kernel package has /boot")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("vmlinuz")))
            .expect("the kernel package has a vmlinuz");
        std::fs::create_dir_all(&dir).expect("creating the kernel cache");
        let tmp_vmlinux = dir.join("vmlinux.tmp");
        if !extract_vmlinux(&vmlinuz, &tmp_vmlinux) {
            // Booting the compressed image works too, only slower.
            copy(&vmlinuz, &tmp_vmlinux);
        }
        let lib = std::fs::read_dir(root.join("lib/modules"))
            .expect("the kernel package has /lib/modules")
            .find_map(|e| e.ok().map(|e| e.path()))
            .expect("one kernel version in /lib/modules");
        let _ = std::fs::remove_dir_all(&k.modules);
        std::fs::rename(lib.join("kernel"), &k.modules)
            .or_else(|_| run_ok(Command::new("cp").arg("-a").arg(lib.join("kernel")).arg(&k.modules)))
            .expect("moving the modules into the cache");
        std::fs::rename(&tmp_vmlinux, &k.vmlinux).expect("placing vmlinux in the cache");
        let _ = std::fs::remove_dir_all(&work);
        Ok(k)
    }

    /// `names` and their dependencies, dependencies first, each once: (name, path of the .ko).
    fn load_order(&self, names: &[String]) -> Vec<(String, PathBuf)> {
        let mut index = std::collections::HashMap::new();
        walk(&self.modules, &mut |p| {
            if let Some(n) = p.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix(".ko")) {
                index.insert(n.replace('-', "_"), p.to_path_buf());
            }
        });
        let mut order: Vec<(String, PathBuf)> = Vec::new();
        fn visit(
            name: &str,
            index: &std::collections::HashMap<String, PathBuf>,
            order: &mut Vec<(String, PathBuf)>,
            depth: usize,
        ) {
            let key = name.replace('-', "_");
            if order.iter().any(|(n, _)| *n == key) {
                return;
            }
            let path = index
                .get(&key)
                .unwrap_or_else(|| panic!("kernel module {name}.ko is not in the Debian kernel package"));
            assert!(depth < 32, "module dependency loop at {name}");
            for dep in module_depends(path) {
                visit(&dep, index, order, depth + 1);
            }
            order.push((key, path.clone()));
        }
        for n in names {
            visit(n, &index, &mut order, 0);
        }
        order
    }
}

/// A module's `depends=` from its .modinfo section (read straight from the file: no modinfo needed).
fn module_depends(ko: &Path) -> Vec<String> {
    let bytes = std::fs::read(ko).unwrap_or_default();
    let key = b"depends=";
    let Some(at) = bytes.windows(key.len()).position(|w| w == key) else { return Vec::new() };
    let rest = &bytes[at + key.len()..];
    let end = rest.iter().position(|&b| b == 0).unwrap_or(0);
    String::from_utf8_lossy(&rest[..end]).split(',').filter(|s| !s.is_empty()).map(str::to_string).collect()
}

fn walk(dir: &Path, f: &mut dyn FnMut(&Path)) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, f);
        } else {
            f(&p);
        }
    }
}

/// vmlinuz holds an xz stream after its setup code: unpack it so QEMU boots without the decompressor.
fn extract_vmlinux(vmlinuz: &Path, out: &Path) -> bool {
    let Ok(data) = std::fs::read(vmlinuz) else { return false };
    let magic = [0xfd, b'7', b'z', b'X', b'Z', 0];
    let Some(at) = data.windows(magic.len()).position(|w| w == magic) else { return false };
    let Ok(file) = std::fs::File::create(out) else { return false };
    let Ok(mut xz) = Command::new("xz").args(["-dcq", "--single-stream"]).stdin(Stdio::piped()).stdout(file).spawn()
    else {
        return false;
    };
    {
        use std::io::Write;
        let mut stdin = xz.stdin.take().expect("piped stdin");
        let _ = stdin.write_all(&data[at..]);
    }
    // xz complains about the bytes after the stream; the output is what counts.
    let _ = xz.wait();
    std::fs::read(out).is_ok_and(|b| b.starts_with(b"\x7fELF"))
}

/// A way to get the pinned .deb into a directory: its path there, or why not.
type Fetch<'a> = &'a dyn Fn(&Path) -> Result<PathBuf, String>;

/// Try each source in turn for `pin`'s .deb (into `work`); the first file whose SHA-256 is the pinned
/// one wins. A file with another checksum is reported (a corrupt or substituted download) and the
/// next source tried. `Unavailable` names every source's failure and the fixes when none gave it.
fn fetch_pinned(pin: &KernelPin, work: &Path, sources: &[(&str, Fetch)]) -> Result<PathBuf, Unavailable> {
    let mut tried = Vec::new();
    for (name, fetch) in sources {
        match fetch(work).and_then(|p| {
            let got = sha256_of(&p)?;
            if got == pin.sha256 {
                Ok(p)
            } else {
                let _ = std::fs::remove_file(&p);
                Err(format!("{} has SHA-256 {got}, not the pinned {}", p.display(), pin.sha256))
            }
        }) {
            Ok(p) => return Ok(p),
            Err(e) => tried.push(format!("{name}: {e}")),
        }
    }
    Err(Unavailable(format!(
        "the pinned kernel package {}={} cannot be had ({}); with network access it comes from the Debian mirror \
         or snapshot.debian.org; offline, place {} in {}; to move to a newer kernel bump KERNEL in \
         tests/src/qemu.rs (docs/testing.md)",
        pin.package,
        pin.version,
        tried.join("; "),
        pin.deb_name(),
        Kernel::cache_dir().display()
    )))
}

fn copy_if_there(file: &Path, work: &Path) -> Result<PathBuf, String> {
    if !file.is_file() {
        return Err(format!("no {}", file.display()));
    }
    let to = work.join(file.file_name().unwrap_or_default());
    std::fs::copy(file, &to).map_err(|e| format!("copying {}: {e}", file.display()))?;
    Ok(to)
}

/// `apt-get download PKG=VERSION` into `work` (fails once the mirror dropped that version).
fn apt_download(pin: &KernelPin, work: &Path) -> Result<PathBuf, String> {
    let spec = format!("{}={}", pin.package, pin.version);
    let out =
        Command::new("apt-get").args(["download", "-qq", &spec]).current_dir(work).output().map_err(|e| {
            format!("apt-get not found ({e}): the harness needs a Debian host or the .deb in the cache")
        })?;
    let deb = work.join(pin.deb_name());
    if deb.is_file() {
        Ok(deb)
    } else {
        let why = String::from_utf8_lossy(&out.stderr).trim().to_string();
        Err(format!(
            "`apt-get download {spec}` failed: {why} (no network, no apt-get update, or no longer on the mirror)"
        ))
    }
}

/// `url` into `to` with curl (or wget).
fn http_download(url: &str, to: &Path) -> Result<PathBuf, String> {
    let curl = Command::new("curl").args(["-fsSL", "--retry", "2", "-m", "600", "-o"]).arg(to).arg(url).output();
    let out = match curl {
        Ok(o) => o,
        Err(_) => Command::new("wget")
            .args(["-q", "-T", "600", "-O"])
            .arg(to)
            .arg(url)
            .output()
            .map_err(|e| format!("neither curl nor wget to fetch {url}: {e}"))?,
    };
    if out.status.success() && to.is_file() {
        Ok(to.to_path_buf())
    } else {
        let _ = std::fs::remove_file(to);
        Err(format!("fetching {url} failed: {}", String::from_utf8_lossy(&out.stderr).trim()))
    }
}

/// The SHA-256 of `file`, hex (coreutils' sha256sum).
fn sha256_of(file: &Path) -> Result<String, String> {
    let out = Command::new("sha256sum").arg(file).output().map_err(|e| format!("sha256sum not found: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    match text.split_whitespace().next() {
        Some(h) if out.status.success() && h.len() == 64 => Ok(h.to_string()),
        _ => Err(format!("sha256sum {} failed: {}", file.display(), String::from_utf8_lossy(&out.stderr).trim())),
    }
}

/// qemu-system-x86_64, busybox and cpio; installed with apt-get when root and missing.
fn ensure_tools() -> Result<PathBuf, Unavailable> {
    let missing = || ["qemu-system-x86_64", "busybox", "cpio"].into_iter().filter(|t| which(t).is_none()).count();
    if missing() > 0 {
        // SAFETY: geteuid has no preconditions.
        let root = unsafe { libc::geteuid() } == 0;
        if root && which("apt-get").is_some() {
            let _ = Command::new("apt-get")
                .args([
                    "install",
                    "-y",
                    "-qq",
                    "--no-install-recommends",
                    "qemu-system-x86",
                    "busybox-static",
                    "cpio",
                    "kmod",
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
        if missing() > 0 {
            return Err(Unavailable(
                "qemu-system-x86_64, busybox or cpio is missing and cannot be installed here (needs root and \
                 apt-get: apt-get install --no-install-recommends qemu-system-x86 busybox-static cpio kmod)"
                    .into(),
            ));
        }
    }
    Ok(which("qemu-system-x86_64").expect("checked"))
}

fn which(tool: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/sbin")])
        .map(|d| d.join(tool))
        .find(|p| p.is_file())
}

/// The libraries `ldd` says `bin` loads (empty for a static binary).
fn shared_libs(bin: &Path) -> Vec<PathBuf> {
    let Ok(out) = Command::new("ldd").arg(bin).output() else { return Vec::new() };
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            let path = match l.split_once("=>") {
                Some((_, r)) => r.trim().split(' ').next()?,
                None => l.split(' ').next()?,
            };
            path.starts_with('/').then(|| PathBuf::from(path))
        })
        .collect()
}

fn copy(from: &Path, to: &Path) {
    if let Some(d) = to.parent() {
        std::fs::create_dir_all(d).unwrap_or_else(|e| panic!("creating {}: {e}", d.display()));
    }
    std::fs::copy(from, to).unwrap_or_else(|e| panic!("copying {} to {}: {e}", from.display(), to.display()));
}

fn write_exec(path: &Path, text: &str) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, text).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).expect("chmod");
}

fn run(cmd: &mut Command, what: &str) {
    assert!(run_ok(cmd).is_ok(), "{what} failed");
}

fn run_ok(cmd: &mut Command) -> std::io::Result<()> {
    let st = cmd.status()?;
    if st.success() {
        Ok(())
    } else {
        Err(std::io::Error::other(format!("exit status {st}")))
    }
}

fn tempdir(prefix: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let d = std::env::temp_dir().join(format!("{prefix}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("creating {}: {e}", d.display()));
    d
}

/// The `rig` binary of this workspace for a test in this crate, built if needed (same profile and
/// target directory; `$RIG_BIN` overrides), so a guest never runs a stale binary.
pub fn rig_binary() -> PathBuf {
    if let Some(p) = std::env::var_os("RIG_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps/<test>");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--quiet", "-p", "rig-daemon", "--bin", "rig"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("running cargo build for the rig binary");
    assert!(status.success(), "cargo build -p rig-daemon --bin rig failed");
    let rig = profile_dir.join("rig");
    assert!(rig.is_file(), "{} not found after building it", rig.display());
    rig
}

/// Decode base64 (how guest tests bring binary files back over the serial console); characters
/// outside the alphabet (line breaks, padding) are skipped.
pub fn base64_decode(text: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let (mut out, mut acc, mut bits) = (Vec::new(), 0u32, 0);
    for v in text.bytes().filter_map(val) {
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    out
}

/// True under CI as root: the guest tests must run there (see [`QemuGuest::run_or_skip`]).
fn required_here() -> bool {
    let ci = std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0");
    // SAFETY: geteuid has no preconditions and cannot fail.
    ci && unsafe { libc::geteuid() } == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_pin_is_exact() {
        assert!(KERNEL.package.starts_with("linux-image-") && KERNEL.package.ends_with("-amd64"));
        assert!(KERNEL.version.chars().next().is_some_and(|c| c.is_ascii_digit()), "{}", KERNEL.version);
        for (h, n) in [(KERNEL.sha256, 64), (KERNEL.sha1, 40)] {
            assert!(h.len() == n && h.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase()), "{h}");
        }
        assert_eq!(KERNEL.deb_name(), format!("{}_{}_amd64.deb", KERNEL.package, KERNEL.version));
        assert_eq!(KERNEL.snapshot_url(), format!("https://snapshot.debian.org/file/{}", KERNEL.sha1));
    }

    /// The sources in order, a wrong checksum refused, the fallback taken, and a clear error at the end.
    #[test]
    fn the_pinned_file_comes_from_the_first_source_with_the_right_checksum() {
        let work = tempdir("rig-qemu-pin-test");
        let good = b"the pinned package";
        let pin = KernelPin {
            package: "linux-image-0.0.0-1-amd64",
            version: "0.0.0-1",
            // `printf 'the pinned package' | sha256sum`
            sha256: "c46dac78e805e7b68c362f6542c5f65d854f6d824b118d33d7a07937436a40aa",
            sha1: "0000000000000000000000000000000000000000",
        };
        let write = |bytes: &'static [u8]| {
            move |w: &Path| -> Result<PathBuf, String> {
                let p = w.join(pin.deb_name());
                std::fs::write(&p, bytes).map_err(|e| e.to_string())?;
                Ok(p)
            }
        };
        let mirror_gone = |_: &Path| -> Result<PathBuf, String> { Err("no longer on the mirror".into()) };
        let (corrupt, right) = (write(b"a substituted package"), write(good));
        let got = fetch_pinned(&pin, &work, &[("mirror", &mirror_gone), ("bad", &corrupt), ("snapshot", &right)]);
        assert_eq!(std::fs::read(got.expect("the third source has it")).unwrap(), good);
        let err = fetch_pinned(&pin, &work, &[("mirror", &mirror_gone), ("bad", &corrupt)]).unwrap_err().0;
        for part in
            ["linux-image-0.0.0-1-amd64=0.0.0-1", "mirror: no longer on the mirror", "not the pinned", "bump KERNEL"]
        {
            assert!(err.contains(part), "`{part}` not in: {err}");
        }
        let _ = std::fs::remove_dir_all(&work);
    }
}
