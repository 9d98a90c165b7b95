//! The comedi user API as the kernel defines it in `include/uapi/linux/comedi.h`: the structs this
//! backend passes to ioctl, the constants it uses and the ioctl numbers. Written from the header (layout
//! tests below pin every size and offset on x86_64), so no libcomedi is needed.

#![allow(missing_docs)] // The names mirror the header's; its comments are the documentation.

use std::os::raw::{c_char, c_int, c_uint};

/// `COMEDI_NAMELEN`: driver and board name buffers.
pub const NAMELEN: usize = 20;

/// `INSN_MASK_READ` / `INSN_MASK_WRITE` and the two instructions the backend issues.
pub const INSN_MASK_WRITE: c_uint = 0x0800_0000;
pub const INSN_MASK_READ: c_uint = 0x0400_0000;
pub const INSN_READ: c_uint = INSN_MASK_READ;
pub const INSN_WRITE: c_uint = 1 | INSN_MASK_WRITE;

/// Subdevice types (`enum comedi_subdevice_type`).
pub const SUBD_UNUSED: c_uint = 0;
pub const SUBD_AI: c_uint = 1;
pub const SUBD_AO: c_uint = 2;

/// Subdevice flags (`SDF_*`).
pub const SDF_MAXDATA: c_uint = 0x0010;
pub const SDF_RANGETYPE: c_uint = 0x0040;
pub const SDF_READABLE: c_uint = 0x0001_0000;
pub const SDF_WRITABLE: c_uint = 0x0002_0000;
pub const SDF_GROUND: c_uint = 0x0010_0000;
pub const SDF_COMMON: c_uint = 0x0020_0000;
pub const SDF_DIFF: c_uint = 0x0040_0000;
pub const SDF_OTHER: c_uint = 0x0080_0000;

/// Range flags: the unit in bits 7:0, `RF_EXTERNAL` for ranges scaled by an external reference.
pub const UNIT_VOLT: c_uint = 0;
pub const UNIT_MA: c_uint = 1;
pub const RF_EXTERNAL: c_uint = 0x100;

/// `CR_PACK(chan, rng, aref)`.
pub const fn cr_pack(chan: c_uint, range: c_uint, aref: c_uint) -> c_uint {
    ((aref & 0x3) << 24) | ((range & 0xff) << 16) | (chan & 0xffff)
}

/// `RANGE_LENGTH(range_type)`: ranges in a range table.
pub const fn range_length(range_type: c_uint) -> c_uint {
    range_type & 0xffff
}

/// `struct comedi_insn`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ComediInsn {
    pub insn: c_uint,
    pub n: c_uint,
    pub data: *mut c_uint,
    pub subdev: c_uint,
    pub chanspec: c_uint,
    pub unused: [c_uint; 3],
}

/// `struct comedi_insnlist`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ComediInsnlist {
    pub n_insns: c_uint,
    pub insns: *mut ComediInsn,
}

/// `struct comedi_chaninfo`.
#[repr(C)]
#[derive(Debug)]
pub struct ComediChaninfo {
    pub subdev: c_uint,
    pub maxdata_list: *mut c_uint,
    pub flaglist: *mut c_uint,
    pub rangelist: *mut c_uint,
    pub unused: [c_uint; 4],
}

/// `struct comedi_rangeinfo`.
#[repr(C)]
#[derive(Debug)]
pub struct ComediRangeinfo {
    pub range_type: c_uint,
    pub range_ptr: *mut ComediKrange,
}

/// `struct comedi_krange`: min and max in millionths of the unit.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct ComediKrange {
    pub min: c_int,
    pub max: c_int,
    pub flags: c_uint,
}

/// `struct comedi_subdinfo`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct ComediSubdinfo {
    pub type_: c_uint,
    pub n_chan: c_uint,
    pub subd_flags: c_uint,
    pub timer_type: c_uint,
    pub len_chanlist: c_uint,
    pub maxdata: c_uint,
    pub flags: c_uint,
    pub range_type: c_uint,
    pub settling_time_0: c_uint,
    pub insn_bits_support: c_uint,
    pub unused: [c_uint; 8],
}

/// `struct comedi_devinfo`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ComediDevinfo {
    pub version_code: c_uint,
    pub n_subdevs: c_uint,
    pub driver_name: [c_char; NAMELEN],
    pub board_name: [c_char; NAMELEN],
    pub read_subdevice: c_int,
    pub write_subdevice: c_int,
    pub unused: [c_int; 30],
}

impl Default for ComediDevinfo {
    fn default() -> Self {
        Self {
            version_code: 0,
            n_subdevs: 0,
            driver_name: [0; NAMELEN],
            board_name: [0; NAMELEN],
            read_subdevice: -1,
            write_subdevice: -1,
            unused: [0; 30],
        }
    }
}

// The header's ioctls: `CIO` is 'd'. All of these are _IOR in the header (even INSNLIST, whose
// instructions the kernel also writes back into), so they take a `*mut`.
nix::ioctl_read!(devinfo, b'd', 1, ComediDevinfo);
nix::ioctl_read!(subdinfo, b'd', 2, ComediSubdinfo);
nix::ioctl_read!(chaninfo, b'd', 3, ComediChaninfo);
nix::ioctl_read!(rangeinfo, b'd', 8, ComediRangeinfo);
nix::ioctl_read!(insnlist, b'd', 11, ComediInsnlist);

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use std::mem::{offset_of, size_of};

    use super::*;

    #[test]
    fn layouts_match_the_kernel_header_on_x86_64() {
        assert_eq!(size_of::<ComediInsn>(), 40);
        assert_eq!(offset_of!(ComediInsn, n), 4);
        assert_eq!(offset_of!(ComediInsn, data), 8);
        assert_eq!(offset_of!(ComediInsn, subdev), 16);
        assert_eq!(offset_of!(ComediInsn, chanspec), 20);
        assert_eq!(offset_of!(ComediInsn, unused), 24);
        assert_eq!(size_of::<ComediInsnlist>(), 16);
        assert_eq!(offset_of!(ComediInsnlist, insns), 8);
        assert_eq!(size_of::<ComediChaninfo>(), 48);
        assert_eq!(offset_of!(ComediChaninfo, maxdata_list), 8);
        assert_eq!(offset_of!(ComediChaninfo, flaglist), 16);
        assert_eq!(offset_of!(ComediChaninfo, rangelist), 24);
        assert_eq!(offset_of!(ComediChaninfo, unused), 32);
        assert_eq!(size_of::<ComediRangeinfo>(), 16);
        assert_eq!(offset_of!(ComediRangeinfo, range_ptr), 8);
        assert_eq!(size_of::<ComediKrange>(), 12);
        assert_eq!(offset_of!(ComediKrange, flags), 8);
        assert_eq!(size_of::<ComediSubdinfo>(), 72);
        assert_eq!(offset_of!(ComediSubdinfo, range_type), 28);
        assert_eq!(offset_of!(ComediSubdinfo, insn_bits_support), 36);
        assert_eq!(size_of::<ComediDevinfo>(), 176);
        assert_eq!(offset_of!(ComediDevinfo, driver_name), 8);
        assert_eq!(offset_of!(ComediDevinfo, board_name), 28);
        assert_eq!(offset_of!(ComediDevinfo, read_subdevice), 48);
        assert_eq!(offset_of!(ComediDevinfo, unused), 56);
    }

    #[test]
    fn ioctl_numbers_match_the_header() {
        // _IOR('d', nr, T) = (2 << 30) | (sizeof T << 16) | ('d' << 8) | nr on x86_64.
        let ior = |nr: u64, size: usize| (2u64 << 30) | ((size as u64) << 16) | (0x64 << 8) | nr;
        assert_eq!(nix::request_code_read!(b'd', 1, size_of::<ComediDevinfo>()) as u64, ior(1, 176));
        assert_eq!(nix::request_code_read!(b'd', 11, size_of::<ComediInsnlist>()) as u64, 0x8010_640b);
        assert_eq!(nix::request_code_read!(b'd', 8, size_of::<ComediRangeinfo>()) as u64, ior(8, 16));
    }

    #[test]
    fn chanspec_packs_like_cr_pack() {
        assert_eq!(cr_pack(3, 1, 2), (2 << 24) | (1 << 16) | 3);
        assert_eq!(range_length(0x0100_0002), 2);
    }
}
