//! Bus load of a control cycle: the length of classic CAN frames on the wire, with worst-case bit
//! stuffing, and the share of a bitrate one cycle's frames take (docs/can.md, `rig can-check`).
//!
//! A classic data frame with an 11-bit identifier and n data bytes is 44 + 8n bits from start of frame
//! to the end of frame, plus the 3-bit interframe space. Stuff bits (one after every five equal bits)
//! can fall in the 34 + 8n bits from SOF to the end of the CRC; at worst every fourth bit after the
//! first, so (Davis, Burns, Bril, Lukkien 2007, "Controller Area Network (CAN) schedulability analysis
//! revisited"):
//!
//! ```text
//! bits(n) = 47 + 8n + floor((34 + 8n - 1) / 4)      (29-bit ids: 67 + 8n + floor((54 + 8n - 1) / 4))
//! ```

use super::layout::CanLayout;

/// Length of one frame on the wire, bits: (without stuff bits, worst case), interframe space included.
pub fn frame_bits(dlc: u8, extended: bool) -> (u32, u32) {
    let n = 8 * u32::from(dlc.min(8));
    // g: the bits from SOF to the end of the CRC that stuffing can touch, less the data.
    let (g, fixed) = if extended { (54, 67) } else { (34, 47) };
    (fixed + n, fixed + n + (g + n - 1) / 4)
}

/// One frame of a control cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleFrame {
    /// DBC message name (`SYNC` for the SYNC frame).
    pub name: String,
    /// Data bytes.
    pub dlc: u8,
    /// 29-bit identifier.
    pub extended: bool,
}

impl CycleFrame {
    /// [`frame_bits`] of this frame.
    pub fn bits(&self) -> (u32, u32) {
        frame_bits(self.dlc, self.extended)
    }
}

/// The frames on the bus each cycle: every mapped sensor message (the node answers each SYNC with all
/// of them), the SYNC frame when `sync` is on (11-bit, no data), and the command frame.
pub fn cycle_frames(layout: &CanLayout, sync: bool) -> Vec<CycleFrame> {
    let mut f: Vec<CycleFrame> =
        layout.rx.iter().map(|m| CycleFrame { name: m.name.clone(), dlc: m.dlc, extended: m.extended }).collect();
    if sync {
        f.push(CycleFrame { name: "SYNC".into(), dlc: 0, extended: false });
    }
    f.push(CycleFrame { name: layout.tx.name.clone(), dlc: layout.tx.dlc, extended: layout.tx.extended });
    f
}

/// Share of the bus that `bits` per cycle take at `rate_hz` cycles per second on `bitrate` bit/s
/// (1.0 = full; above 1 the frames do not fit).
pub fn load(bits: u32, rate_hz: f64, bitrate: f64) -> f64 {
    f64::from(bits) * rate_hz / bitrate
}

/// The markdown table of docs/can.md: per frame its bits, then the load of the whole cycle at each
/// rate and bitrate, worst case (unstuffed in brackets). A test keeps the doc equal to it.
pub fn load_table(frames: &[CycleFrame], rates_hz: &[f64], bitrates: &[f64]) -> String {
    let mut out = String::from("| frame | data bytes | no stuffing | worst case |\n|---|---|---|---|\n");
    let (mut plain, mut worst) = (0, 0);
    for f in frames {
        let (p, w) = f.bits();
        (plain, worst) = (plain + p, worst + w);
        out += &format!("| {} | {} | {p} bits | {w} bits |\n", f.name, f.dlc);
    }
    out += &format!("| **one cycle** | | {plain} bits | {worst} bits |\n\n");
    out += "| loop rate |";
    for b in bitrates {
        out += &format!(" {} |", bitrate_name(*b));
    }
    out += "\n|---|";
    out += &"---|".repeat(bitrates.len());
    out += "\n";
    for &r in rates_hz {
        out += &format!("| {} |", rate_name(r));
        for &b in bitrates {
            out += &format!(" {:.2} % ({:.2} %) |", 100.0 * load(worst, r, b), 100.0 * load(plain, r, b));
        }
        out += "\n";
    }
    out
}

fn bitrate_name(b: f64) -> String {
    if b >= 1e6 {
        format!("{} Mbit/s", b / 1e6)
    } else {
        format!("{} kbit/s", b / 1e3)
    }
}

fn rate_name(r: f64) -> String {
    if r >= 1e3 {
        format!("{} kHz", r / 1e3)
    } else {
        format!("{r} Hz")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::config::CanConfig;
    use crate::can::layout::load_dbc;

    #[test]
    fn frame_lengths_of_davis_et_al() {
        // Their table: 8 data bytes, 11-bit id, 135 bits worst case (111 without stuffing).
        assert_eq!(frame_bits(8, false), (111, 135));
        assert_eq!(frame_bits(0, false), (47, 55));
        assert_eq!(frame_bits(4, false), (79, 95));
        assert_eq!(frame_bits(8, true), (131, 160));
        assert_eq!(frame_bits(0, true), (67, 80));
        // 1 kHz of 135-bit frames on 500 kbit/s: 27 %.
        assert!((load(135, 1000.0, 500e3) - 0.27).abs() < 1e-12);
    }

    /// The table in docs/can.md is this function's output for the shipped DBC and the default mapping:
    /// the doc cannot drift from the DBC.
    #[test]
    fn docs_can_md_has_the_computed_table_of_the_shipped_dbc() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        let dbc = load_dbc(std::path::Path::new(&format!("{root}/config/can/rig-sensor-node.dbc"))).unwrap();
        let layout = CanLayout::new(&CanConfig::default(), &dbc).unwrap();
        let frames = cycle_frames(&layout, true);
        let names: Vec<&str> = frames.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["SensorNode_Data", "SYNC", "Rig_Command"]);
        let table = load_table(&frames, &[500.0, 1000.0, 2000.0], &[500e3, 1e6]);
        assert!(table.contains("| **one cycle** | | 237 bits | 285 bits |"), "{table}");
        assert!(table.contains("| 2 kHz | 114.00 % (94.80 %) | 57.00 % (47.40 %) |"), "{table}");
        let doc = std::fs::read_to_string(format!("{root}/docs/can.md")).unwrap();
        assert!(doc.contains(&table), "docs/can.md lacks the computed bus-load table; paste this:\n{table}");
    }
}
