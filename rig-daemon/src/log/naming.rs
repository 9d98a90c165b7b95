//! File names `<prefix>-YYYYmmddTHHMMSSZ-NNN.mcap` (UTC), formatted here without a time-zone crate.

use std::path::{Path, PathBuf};

/// `YYYYmmddTHHMMSSZ` for a Unix time in ns (UTC, proleptic Gregorian calendar).
pub fn utc_stamp(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Year, month (1-12), day (1-31) of the day `z` days after 1970-01-01 (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // [0, 146096]
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // [0, 399]
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // [0, 365]
    let mp = (5 * doy + 2) / 153; // [0, 11], March-based
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// The path of file number `seq` started at `unix_ns`.
pub fn file_path(dir: &Path, prefix: &str, unix_ns: u64, seq: u64) -> PathBuf {
    dir.join(format!("{prefix}-{}-{seq:03}.mcap", utc_stamp(unix_ns)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        assert_eq!(utc_stamp(1_700_000_000_000_000_000), "20231114T221320Z");
        // 2000-02-29 23:59:59 (leap day of a century leap year)
        assert_eq!(utc_stamp(951_868_799_000_000_000), "20000229T235959Z");
        // 2100-03-01 00:00:00 (2100 is not a leap year)
        assert_eq!(utc_stamp(4_107_542_400_000_000_000), "21000301T000000Z");
        assert_eq!(file_path(Path::new("d"), "rig", 0, 7), PathBuf::from("d/rig-19700101T000000Z-007.mcap"));
    }

    #[test]
    fn every_day_for_four_centuries_is_consecutive() {
        let (mut py, mut pm, mut pd) = civil_from_days(-1);
        assert_eq!((py, pm, pd), (1969, 12, 31));
        for z in 0..146_097 {
            let (y, m, d) = civil_from_days(z);
            let next_day = (y, m, d) == (py, pm, pd + 1);
            let next_month = d == 1 && ((y == py && m == pm + 1) || (y == py + 1 && m == 1 && pm == 12));
            assert!(next_day || next_month, "day {z}: {y}-{m}-{d} after {py}-{pm}-{pd}");
            (py, pm, pd) = (y, m, d);
        }
    }
}
