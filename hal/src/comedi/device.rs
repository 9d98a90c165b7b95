//! An open comedi device and what it says about itself (COMEDI_DEVINFO, COMEDI_SUBDINFO,
//! COMEDI_CHANINFO, COMEDI_RANGEINFO), plus single-channel reads and writes for commissioning
//! (`rig daq-check`) and tests. The control loop does not use these: it has its prebuilt instruction
//! list ([`super::ComediRig`]).

use std::ffi::CStr;
use std::fmt;
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use super::uapi::{self, ComediInsn, ComediInsnlist, ComediKrange};
use super::ComediError;

/// What a subdevice is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubdeviceKind {
    /// Analog input.
    Ai,
    /// Analog output.
    Ao,
    /// Anything else (digital I/O, counters, ...), with comedi's type number.
    Other(u32),
}

impl SubdeviceKind {
    fn from_raw(t: u32) -> SubdeviceKind {
        match t {
            uapi::SUBD_AI => SubdeviceKind::Ai,
            uapi::SUBD_AO => SubdeviceKind::Ao,
            t => SubdeviceKind::Other(t),
        }
    }
}

impl fmt::Display for SubdeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const NAMES: [&str; 13] =
            ["unused", "AI", "AO", "DI", "DO", "DIO", "counter", "timer", "memory", "calib", "proc", "serial", "PWM"];
        match self {
            SubdeviceKind::Ai => f.write_str("AI"),
            SubdeviceKind::Ao => f.write_str("AO"),
            SubdeviceKind::Other(t) => f.write_str(NAMES.get(*t as usize).copied().unwrap_or("unknown")),
        }
    }
}

/// One entry of a range table: raw 0 is `min`, raw maxdata is `max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end, in the unit.
    pub min: f64,
    /// Upper end, in the unit.
    pub max: f64,
    /// comedi's unit number (0 V, 1 mA, 2 none).
    pub unit: u32,
    /// Scaled by an external reference (`RF_EXTERNAL`): not usable as volts.
    pub external: bool,
}

impl Range {
    fn from_krange(k: &ComediKrange) -> Range {
        Range {
            min: k.min as f64 * 1e-6,
            max: k.max as f64 * 1e-6,
            unit: k.flags & 0xff,
            external: k.flags & uapi::RF_EXTERNAL != 0,
        }
    }

    /// True for a plain volts range (what the backend can calibrate).
    pub fn is_volts(&self) -> bool {
        self.unit == uapi::UNIT_VOLT && !self.external && self.max > self.min
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let unit = match self.unit {
            uapi::UNIT_VOLT => "V",
            uapi::UNIT_MA => "mA",
            _ => "(no unit)",
        };
        write!(f, "{}..{} {unit}{}", self.min, self.max, if self.external { " x external reference" } else { "" })
    }
}

/// A subdevice as the driver describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct SubdeviceInfo {
    /// Its index on the device.
    pub index: u32,
    /// AI, AO, ...
    pub kind: SubdeviceKind,
    /// Number of channels.
    pub n_chan: u32,
    /// `SDF_*` flags.
    pub flags: u32,
    /// Largest raw value, per channel.
    pub maxdata: Vec<u32>,
    /// Range table, per channel (the same table repeated when it does not depend on the channel).
    pub ranges: Vec<Vec<Range>>,
}

impl SubdeviceInfo {
    /// True when `aref` is one the subdevice can do.
    pub fn supports_aref(&self, aref: super::Aref) -> bool {
        use super::Aref;
        let bit = match aref {
            Aref::Ground => uapi::SDF_GROUND,
            Aref::Common => uapi::SDF_COMMON,
            Aref::Diff => uapi::SDF_DIFF,
            Aref::Other => uapi::SDF_OTHER,
        };
        self.flags & bit != 0
    }

    /// The analog references it can do, for messages.
    pub fn arefs(&self) -> Vec<super::Aref> {
        use super::Aref;
        [Aref::Ground, Aref::Common, Aref::Diff, Aref::Other].into_iter().filter(|a| self.supports_aref(*a)).collect()
    }

    /// One line: "1 (AO, 8 channels, maxdata 65535, ranges 0: -10..10 V, 1: -5..5 V)".
    pub fn describe(&self) -> String {
        let mut s = format!("{} ({}, {} channels", self.index, self.kind, self.n_chan);
        if let Some(m) = self.maxdata.first() {
            let same = self.maxdata.iter().all(|x| x == m);
            s += &format!(", maxdata {m}{}", if same { "" } else { " on channel 0" });
        }
        if let Some(r) = self.ranges.first() {
            s += &format!(", ranges {}", ranges_text(r));
        }
        s + ")"
    }
}

/// "0: -10..10 V, 1: -5..5 V".
pub fn ranges_text(r: &[Range]) -> String {
    r.iter().enumerate().map(|(i, r)| format!("{i}: {r}")).collect::<Vec<_>>().join(", ")
}

/// What the device is: read once at open.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// The device node, e.g. `/dev/comedi0`.
    pub path: PathBuf,
    /// Kernel driver, e.g. `s626` or `comedi_test`.
    pub driver: String,
    /// Board name.
    pub board: String,
    /// comedi version code (major << 16 | minor << 8 | micro).
    pub version: u32,
    /// Every subdevice.
    pub subdevices: Vec<SubdeviceInfo>,
}

impl DeviceInfo {
    /// "comedi 0.7.76".
    pub fn version_text(&self) -> String {
        format!("{}.{}.{}", self.version >> 16, (self.version >> 8) & 0xff, self.version & 0xff)
    }

    /// "/dev/comedi0 (driver comedi_test, board comedi_test)".
    pub fn name(&self) -> String {
        format!("{} (driver {}, board {})", self.path.display(), self.driver, self.board)
    }
}

/// An open `/dev/comediN`.
#[derive(Debug)]
pub struct ComediDevice {
    file: File,
    info: DeviceInfo,
}

fn os_err(path: &Path, op: &str, e: nix::errno::Errno) -> ComediError {
    ComediError::new(format!("{}: {op} failed: {e} (is it a comedi device with a driver attached?)", path.display()))
}

impl ComediDevice {
    /// Open the device read-write and read its subdevices, channels, maxdata and range tables.
    pub fn open(path: &Path) -> Result<ComediDevice, ComediError> {
        let file = OpenOptions::new().read(true).write(true).open(path).map_err(|e| {
            let hint = match e.kind() {
                std::io::ErrorKind::NotFound => {
                    "no such device: load the board's comedi driver (e.g. `modprobe s626`) or fix comedi.device"
                }
                std::io::ErrorKind::PermissionDenied => {
                    "permission denied: run as a user in the device's group (udev rule, docs/daq.md) or as root"
                }
                _ => "check comedi.device",
            };
            ComediError::new(format!("{}: cannot open: {e}: {hint}", path.display()))
        })?;
        let info = query(&file, path)?;
        Ok(ComediDevice { file, info })
    }

    /// What the device is.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    pub(crate) fn into_parts(self) -> (File, DeviceInfo) {
        (self.file, self.info)
    }

    /// Read one raw sample of an input channel (one INSN_READ; for commissioning and tests).
    pub fn read_raw(&self, ch: &super::ChannelRef) -> Result<u32, ComediError> {
        let mut data = [0u32; 1];
        self.one(uapi::INSN_READ, ch, &mut data, "COMEDI_INSNLIST (INSN_READ)")?;
        Ok(data[0])
    }

    /// Write one raw value to an output channel (one INSN_WRITE; for commissioning and tests).
    pub fn write_raw(&self, ch: &super::ChannelRef, raw: u32) -> Result<(), ComediError> {
        let mut data = [raw];
        self.one(uapi::INSN_WRITE, ch, &mut data, "COMEDI_INSNLIST (INSN_WRITE)")
    }

    fn one(&self, insn: u32, ch: &super::ChannelRef, data: &mut [u32; 1], op: &str) -> Result<(), ComediError> {
        let mut insns = [ComediInsn {
            insn,
            n: 1,
            data: data.as_mut_ptr(),
            subdev: ch.subdevice,
            chanspec: ch.chanspec(),
            unused: [0; 3],
        }];
        let mut list = ComediInsnlist { n_insns: 1, insns: insns.as_mut_ptr() };
        // SAFETY: `list` points at one instruction whose data points at one u32, both alive here.
        unsafe { uapi::insnlist(self.file.as_raw_fd(), &mut list) }.map_err(|e| {
            os_err(&self.info.path, &format!("{op} on subdevice {} channel {}", ch.subdevice, ch.channel), e)
        })?;
        Ok(())
    }
}

fn query(file: &File, path: &Path) -> Result<DeviceInfo, ComediError> {
    let fd = file.as_raw_fd();
    let mut dev = uapi::ComediDevinfo::default();
    // SAFETY: `dev` is a valid, writable comedi_devinfo.
    unsafe { uapi::devinfo(fd, &mut dev) }.map_err(|e| os_err(path, "COMEDI_DEVINFO", e))?;
    let name = |b: &[std::os::raw::c_char; uapi::NAMELEN]| {
        let bytes: Vec<u8> = b.iter().map(|&c| c as u8).chain(std::iter::once(0)).collect();
        CStr::from_bytes_until_nul(&bytes).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    };
    let n = dev.n_subdevs as usize;
    let mut subds = vec![uapi::ComediSubdinfo::default(); n];
    if n > 0 {
        // SAFETY: the kernel writes n_subdevs entries; `subds` holds that many.
        unsafe { uapi::subdinfo(fd, subds.as_mut_ptr()) }.map_err(|e| os_err(path, "COMEDI_SUBDINFO", e))?;
    }
    let mut subdevices = Vec::with_capacity(n);
    for (i, s) in subds.iter().enumerate() {
        let n_chan = s.n_chan as usize;
        let mut maxdata = vec![s.maxdata; n_chan];
        let mut range_types = vec![s.range_type; n_chan];
        let per_chan_max = s.subd_flags & uapi::SDF_MAXDATA != 0;
        let per_chan_range = s.subd_flags & uapi::SDF_RANGETYPE != 0;
        if n_chan > 0 && (per_chan_max || per_chan_range) {
            let mut ci = uapi::ComediChaninfo {
                subdev: i as u32,
                maxdata_list: if per_chan_max { maxdata.as_mut_ptr() } else { std::ptr::null_mut() },
                flaglist: std::ptr::null_mut(),
                rangelist: if per_chan_range { range_types.as_mut_ptr() } else { std::ptr::null_mut() },
                unused: [0; 4],
            };
            // SAFETY: the non-null lists hold n_chan entries each, as the kernel requires.
            unsafe { uapi::chaninfo(fd, &mut ci) }
                .map_err(|e| os_err(path, &format!("COMEDI_CHANINFO of subdevice {i}"), e))?;
        }
        let mut ranges = Vec::with_capacity(n_chan);
        let mut shared: Option<Vec<Range>> = None;
        for (c, &rt) in range_types.iter().enumerate() {
            if !per_chan_range {
                if let Some(r) = &shared {
                    ranges.push(r.clone());
                    continue;
                }
            }
            let r = range_table(fd, rt, path, i, c)?;
            if !per_chan_range {
                shared = Some(r.clone());
            }
            ranges.push(r);
        }
        subdevices.push(SubdeviceInfo {
            index: i as u32,
            kind: SubdeviceKind::from_raw(s.type_),
            n_chan: s.n_chan,
            flags: s.subd_flags,
            maxdata,
            ranges,
        });
    }
    Ok(DeviceInfo {
        path: path.to_path_buf(),
        driver: name(&dev.driver_name),
        board: name(&dev.board_name),
        version: dev.version_code,
        subdevices,
    })
}

fn range_table(fd: i32, range_type: u32, path: &Path, subd: usize, chan: usize) -> Result<Vec<Range>, ComediError> {
    let len = uapi::range_length(range_type) as usize;
    if len == 0 {
        return Ok(Vec::new());
    }
    let mut k = vec![ComediKrange::default(); len];
    let mut ri = uapi::ComediRangeinfo { range_type, range_ptr: k.as_mut_ptr() };
    // SAFETY: the kernel writes RANGE_LENGTH(range_type) kranges; `k` holds that many.
    unsafe { uapi::rangeinfo(fd, &mut ri) }
        .map_err(|e| os_err(path, &format!("COMEDI_RANGEINFO of subdevice {subd} channel {chan}"), e))?;
    Ok(k.iter().map(Range::from_krange).collect())
}
