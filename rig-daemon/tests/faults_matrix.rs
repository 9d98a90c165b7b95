//! docs/faults.md, one test per row that the sim rig's fault schedule can drive: the real binary runs
//! a plan with `[[sim.faults]]`, and the log is checked cycle by cycle: the command never exceeds
//! I_max, equals the fail-safe current while the fault lasts (when the fault is one the loop must
//! catch), the loop returns to the law once the estimator has re-settled, no NaN reaches a law or the
//! command, and the log shows the fault and the fail-safe transition as events.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rig_daemon::log::{read_states, ReadLog};
use rig_daemon::safety::FailCause;

const FAIL_SAFE_A: f64 = 0.1;
const I_MAX_A: f64 = 0.4;
const PERIOD_S: f64 = 5e-4;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The MR test bed, realistic sensors, R-S under a 9 Hz sine for `seconds`, fail-safe 0.1 A.
fn setup(dir: &Path, seconds: f64, extra: &str) -> (PathBuf, PathBuf) {
    let cfg = format!(
        "[backend]\nkind = \"sim\"\n[sim]\nseed = 3\n[sim.excitation]\nkind = \"none\"\n\
         [cycle.limits]\ni_max_a = {I_MAX_A}\nfail_safe_a = {FAIL_SAFE_A}\n[rt]\non_refused = \"best-effort\"\n\
         [log]\ndir = \"{}\"\n{extra}",
        dir.join("logs").display()
    );
    let plan = format!(
        "name = \"faults\"\n[[block]]\nkind = \"step\"\nname = \"rs\"\n\
         excitation = {{ kind = \"sine\", amplitude_m = 0.002, freq_hz = 9.0 }}\n\
         law = {{ law = \"rakheja-sankar\", beta = 0.0 }}\nduration_s = {seconds}\n"
    );
    let (c, p) = (dir.join("rig.toml"), dir.join("plan.toml"));
    std::fs::write(&c, cfg).unwrap();
    std::fs::write(&p, plan).unwrap();
    (c, p)
}

fn sim(dir: &Path, seconds: f64, extra: &str) -> ReadLog {
    let (c, p) = setup(dir, seconds, extra);
    let o = rig(&["sim", "--quiet", "--experiment", p.to_str().unwrap(), "--config", c.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let file = std::fs::read_dir(dir.join("logs")).unwrap().next().unwrap().unwrap().path();
    read_states(file).unwrap()
}

fn cycle(s: f64) -> u64 {
    (s / PERIOD_S).round() as u64
}

/// Checks every row shares: the command within [0, I_max] and finite, nothing non-finite in what the
/// law saw or decided.
fn always(log: &ReadLog) {
    for r in &log.records {
        assert!(
            r.current_a.is_finite() && (0.0..=I_MAX_A).contains(&r.current_a),
            "cycle {}: {}",
            r.cycle,
            r.current_a
        );
        assert!(r.fraction.is_finite() && r.requested_a.is_finite(), "cycle {}: NaN reached the law", r.cycle);
        let s = &r.states;
        assert!(s.x_rel.is_finite() && s.v_rel.is_finite() && s.v_mass.is_finite(), "cycle {}: {s:?}", r.cycle);
    }
}

/// Cycles [from, to) are in fail-safe for `cause` at exactly the fail-safe current; the loop is back on
/// the law (no fail-safe) within the estimator's settling time after `to`, plus `slack_s`.
fn fail_safe_over(log: &ReadLog, from: u64, to: u64, cause: FailCause, slack_s: f64) {
    for r in log.records.iter().filter(|r| (from..to).contains(&r.cycle)) {
        assert_eq!(r.fail_safe, Some(cause), "cycle {} in the fault", r.cycle);
        assert_eq!(r.current_a, FAIL_SAFE_A, "cycle {}: the fail-safe current within one cycle", r.cycle);
    }
    let back = to + cycle(0.75 + slack_s);
    let r = &log.records[back as usize];
    assert_eq!(r.fail_safe, None, "cycle {back}: back on the law after re-settling");
    for r in log.records.iter().filter(|r| (to..back).contains(&r.cycle)) {
        assert!(r.fail_safe.is_none() || r.current_a == FAIL_SAFE_A, "cycle {}", r.cycle);
    }
}

fn events(log: &ReadLog, needle: &str) -> usize {
    log.events.iter().filter(|e| e.text.contains(needle)).count()
}

#[test]
fn stale_missing_nan_infinite_and_railed_signals_go_fail_safe_within_one_cycle() {
    let dir = temp_dir("sensors");
    let faults = "[[sim.faults]]\nat_s = 2.0\nduration_s = 0.2\nkind = \"dropout\"\nsignal = \"x-rel\"\n\
                  [[sim.faults]]\nat_s = 4.0\nkind = \"nan\"\nsignal = \"a-mass\"\n\
                  [[sim.faults]]\nat_s = 6.0\nduration_s = 0.05\nkind = \"infinite\"\nsignal = \"a-base\"\n\
                  [[sim.faults]]\nat_s = 8.0\nduration_s = 0.1\nkind = \"rail\"\nsignal = \"x-rel\"\n";
    let log = sim(&dir, 10.0, faults);
    always(&log);
    fail_safe_over(&log, cycle(2.0), cycle(2.2), FailCause::BadSample, 0.01);
    fail_safe_over(&log, cycle(4.0), cycle(4.0) + 1, FailCause::BadSample, 0.01);
    fail_safe_over(&log, cycle(6.0), cycle(6.05), FailCause::BadSample, 0.01);
    fail_safe_over(&log, cycle(8.0), cycle(8.1), FailCause::BadSample, 0.01);
    // Just before each fault the law was in charge.
    for s in [2.0, 4.0, 6.0, 8.0] {
        assert_eq!(log.records[cycle(s) as usize - 1].fail_safe, None, "before {s} s");
    }
    assert_eq!(events(&log, "injected fault"), 8, "a start and an end per fault");
    assert_eq!(events(&log, "injected fault 0 starts: dropout on x-rel"), 1);
    assert!(events(&log, "fail-safe: bad-sample") >= 4);
    assert!(events(&log, "fail-safe: estimator-settling") >= 4, "re-settling after each");
    assert!(log.config_toml().is_some_and(|c| c.contains("dropout")), "the schedule is in the logged config");
}

#[test]
fn spikes_are_rejected_when_configured_and_bounded_otherwise() {
    let faults =
        "[[sim.faults]]\nat_s = 3.0\nduration_s = 0.01\nkind = \"spike\"\nsignal = \"a-mass\"\nmagnitude = 60.0\n";
    let checked = "[cycle.plausibility]\naccel_abs_max_mps2 = 50.0\naccel_step_max_mps2 = 20.0\n";
    let log = sim(&temp_dir("spike-checked"), 5.0, &format!("{faults}{checked}"));
    always(&log);
    fail_safe_over(&log, cycle(3.0), cycle(3.01), FailCause::Implausible, 0.01);
    assert!(events(&log, "fail-safe: implausible") >= 1);
    let o = rig(&["replay", log.path.to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("bit-identical"), "{}", text(&o));
    let log = sim(&temp_dir("spike-open"), 5.0, faults);
    always(&log);
    let during: Vec<_> = log.records.iter().filter(|r| (cycle(3.0)..cycle(3.01)).contains(&r.cycle)).collect();
    assert!(during.iter().all(|r| r.fail_safe.is_none()), "without limits a spike is not a fault");
    assert_eq!(
        events(&log, "fail-safe"),
        events(&log, "fail-safe: estimator-settling") + events(&log, "fail-safe left")
    );
}

#[test]
fn hal_read_and_write_errors_go_fail_safe_and_the_policy_stops_with_exit_5() {
    let dir = temp_dir("hal");
    let faults = "[[sim.faults]]\nat_s = 2.0\nduration_s = 0.1\nkind = \"read-error\"\n\
                  [[sim.faults]]\nat_s = 4.0\nduration_s = 0.1\nkind = \"write-error\"\n";
    let log = sim(&dir, 5.0, faults);
    always(&log);
    fail_safe_over(&log, cycle(2.0), cycle(2.1), FailCause::HalError, 0.01);
    assert!(log.records.iter().filter(|r| (cycle(2.0)..cycle(2.1)).contains(&r.cycle)).all(|r| r.read_failed));
    // One event per episode (a repeat a second later, none within 0.1 s), and one at its end with the
    // counts; the records have every failed cycle.
    assert_eq!(events(&log, "hal error: injected fault: read error"), 1);
    assert_eq!(events(&log, "hal error: injected fault: write error"), 1);
    let n = cycle(0.1);
    let ended = format!("hal errors ended: {n} cycles failed, {n} errors ({} identical repeats not logged", n - 1);
    assert_eq!(events(&log, &ended), 2, "{:?}", log.events);
    // A failed write: fail-safe from the next cycle until a write succeeds; the samples were good, so
    // no re-settling is needed after it.
    let (w0, w1) = (cycle(4.0) + 1, cycle(4.1) + 1);
    for r in log.records.iter().filter(|r| (w0..w1).contains(&r.cycle)) {
        assert_eq!((r.external_fault, r.current_a), (Some(FailCause::HalError), FAIL_SAFE_A), "cycle {}", r.cycle);
    }
    assert_eq!(log.records[w1 as usize].fail_safe, None, "back on the law at once");
    assert_eq!(log.records[w0 as usize - 1].fail_safe, None);
    // The record says which commands never reached the amplifier: exactly the failed writes.
    let failed: Vec<u64> = log.records.iter().filter(|r| r.write_failed).map(|r| r.cycle).collect();
    assert_eq!(failed, (w0 - 1..w1 - 1).collect::<Vec<_>>(), "write_failed marks the cycles whose write failed");
    // Replay re-runs the failed reads and the forced fail-safe exactly.
    let o = rig(&["replay", log.path.to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("bit-identical"), "{}", text(&o));

    // In real time: 1 s of read errors against a policy of 50 cycles stops the run with exit 5.
    let dir = temp_dir("hal-stop");
    let (c, p) = setup(&dir, 5.0, "[hal]\nstop_after_consecutive_errors = 50\n[[sim.faults]]\nat_s = 1.5\nduration_s = 1.0\nkind = \"read-error\"\n");
    let o = rig(&["run", "--experiment", p.to_str().unwrap(), "--config", c.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(5), "{}", text(&o));
    assert!(text(&o).contains("hal error policy"), "{}", text(&o));
    let file = std::fs::read_dir(dir.join("logs")).unwrap().next().unwrap().unwrap().path();
    let log = read_states(file).unwrap();
    always(&log);
    assert_eq!(events(&log, "hal error policy: stopping after 50 consecutive failed cycles"), 1);
    let last = log.records.last().unwrap();
    assert!(last.cycle >= cycle(1.5) + 49 && last.cycle < cycle(1.5) + 200, "stopped at {}", last.cycle);
    assert_eq!(last.current_a, FAIL_SAFE_A);
}

#[test]
fn drift_stuck_and_delay_stay_bounded_and_are_logged() {
    let faults = "[[sim.faults]]\nat_s = 2.0\nduration_s = 1.0\nkind = \"drift\"\nsignal = \"x-rel\"\nmagnitude = 0.002\n\
                  [[sim.faults]]\nat_s = 4.0\nduration_s = 0.3\nkind = \"stuck\"\nsignal = \"a-mass\"\n\
                  [[sim.faults]]\nat_s = 5.0\nduration_s = 0.5\nkind = \"delay\"\nsignal = \"all\"\nmagnitude = 0.004\n";
    let log = sim(&temp_dir("slow"), 6.0, faults);
    always(&log);
    assert_eq!(events(&log, "injected fault"), 6);
    for s in ["drift on x-rel", "stuck on a-mass", "delay on all"] {
        assert_eq!(events(&log, s), 2, "{s}");
    }
}

#[test]
fn a_stuck_sensor_is_caught_by_the_stuck_detector_when_configured() {
    let faults = "[[sim.faults]]\nat_s = 3.0\nduration_s = 0.3\nkind = \"stuck\"\nsignal = \"a-mass\"\n";
    let checked = "[cycle.plausibility]\nstuck_max_samples = 20\n";
    let log = sim(&temp_dir("stuck"), 5.0, &format!("{faults}{checked}"));
    always(&log);
    // The fault repeats the value of the cycle before it: the 20th repeat is 19 cycles into the fault.
    let (c0, c1) = (cycle(3.0), cycle(3.3));
    for r in log.records.iter().filter(|r| (c0..c0 + 19).contains(&r.cycle)) {
        assert_eq!(r.fail_safe, None, "cycle {}: not yet stuck long enough", r.cycle);
    }
    fail_safe_over(&log, c0 + 19, c1, FailCause::Implausible, 0.01);
    assert!(events(&log, "fail-safe: implausible") >= 1);
    let o = rig(&["replay", log.path.to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("bit-identical"), "{}", text(&o));
}
