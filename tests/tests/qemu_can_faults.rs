//! CAN fault cases over the real kernel CAN stack of a QEMU guest (the harness of tests/src/qemu.rs,
//! the setup of qemu_can.rs): one daemon run of 14 s at 50 Hz against `rig sim-node --junk` on vcan0,
//! during which the guest script
//! 1. stops the node (SIGTERM) once it has answered 150 SYNCs, and starts a new one 0.5 s later;
//! 2. sends junk all along: after each answer the node sends a wrong-DLC frame of the data message's id
//!    and two frames of unknown ids (a standard id the DBC lacks, the data id as an extended id);
//! 3. sets vcan0 down once the new node has answered 250 SYNCs (time to re-settle even in a slow guest), and up again 0.5 s later.
//!
//! Checked on the daemon's MCAP log, its run summary and the nodes' CSV logs, all returned to the host:
//! signals go Stale no later than their limit and the loop is fail-safe (bad-sample) within the limit
//! plus one cycle of the last answer; the estimator re-settles and the law drives again after the node
//! returns; every fresh sample is bit for bit a frame a node sent (the junk changed nothing) and the
//! summary counts the junk; the downed interface is a logged HAL error (ENETDOWN) with the loop
//! fail-safe, and the loop recovers by itself when the interface is up again.

use hal::SignalStatus;
use rig_daemon::safety::FailCause;

#[path = "common/can_guest.rs"]
mod can_guest;

const PERIOD_NS: u64 = 20_000_000;
/// The staleness limit here: 40 ms, not the 15 ms of qemu_can.rs. Under TCG on a busy host the time
/// from a frame's kernel receive stamp to the daemon's read of it now and then passes 15 ms; each
/// such read is a stale episode and 0.75 s of re-settling, and the scripted faults would land on a
/// loop that never got back to its law.
const STALE_NS: u64 = 40_000_000;

/// The daemon config in the guest: the one of qemu_can.rs, run for 14 s at 50 Hz with the limit above.
fn config() -> String {
    let base = include_str!("../qemu/can-guest.toml");
    let text = base
        .replace("duration_s = 3\n", "duration_s = 14\n")
        // 50 Hz, as qemu_can.rs: at 100 Hz a slow guest's node answers too late too often for the
        // estimator to re-settle between the scripted faults.
        .replace("period_ns = 10000000\n", "period_ns = 20000000\n")
        .replace("freq_hz = 8.0\n", "freq_hz = 5.0\n")
        .replace("stale_after_ns = 15000000\n", &format!("stale_after_ns = {STALE_NS}\n"));
    assert!(
        text.contains("duration_s = 14\n")
            && text.contains("period_ns = 20000000")
            && text.contains(&format!("stale_after_ns = {STALE_NS}\n")),
        "tests/qemu/can-guest.toml no longer sets duration_s = 3 and stale_after_ns = 15000000"
    );
    // The estimator's crossover at most 5 % of the rate.
    text + "\n[cycle.estimator]\ncrossover_hz = 2.5\n"
}

const SCRIPT: &str = r#"
set -e
ip link add dev vcan0 type vcan
ip link set vcan0 up
cd /work
# Wait until FILE has N lines (the node's CSV is buffered: lines appear in blocks).
lines() { n=0; while [ "$(wc -l < $1 2>/dev/null || echo 0)" -lt $2 ] && [ $n -lt 400 ]; do sleep 0.05; n=$((n+1)); done; }
rig sim-node --config c.toml --junk --log /tmp/node1.csv 2>/tmp/node1.err &
N1=$!
lines /tmp/node1.csv 1
set +e
rig run --config c.toml > /tmp/run.txt 2>&1 &
RUN=$!
lines /tmp/node1.csv 150
kill $N1; wait $N1
sleep 0.5
rig sim-node --config c.toml --junk --log /tmp/node2.csv 2>/tmp/node2.err &
N2=$!
lines /tmp/node2.csv 250
ip link set vcan0 down
sleep 0.5
ip link set vcan0 up
wait $RUN
rc=$?
kill $N2; wait $N2
cat /tmp/run.txt /tmp/node1.err /tmp/node2.err
echo "BEGIN mcap"; base64 /tmp/logs/*.mcap; echo "END mcap"
echo "BEGIN node1"; cat /tmp/node1.csv; echo "END node1"
echo "BEGIN node2"; cat /tmp/node2.csv; echo "END node2"
exit $rc
"#;

/// One answer of a node: raw values sent and the junk frames that followed it.
#[derive(Debug, Clone, Copy)]
struct Answer {
    raw: [i64; 3],
    junk: u64,
}

fn answers(csv: &str) -> Vec<Answer> {
    let rows = can_guest::int_columns(csv, &["a_base_raw", "a_mass_raw", "x_rel_raw", "junk_frames"]);
    rows.into_iter().map(|r| Answer { raw: [r[0], r[1], r[2]], junk: r[3] as u64 }).collect()
}

/// The number after `label` in `text` (e.g. "7 wrong DLC" with label " wrong DLC" -> 7).
fn count_before(text: &str, label: &str) -> u64 {
    let at = text.find(label).unwrap_or_else(|| panic!("no `{label}` in the summary:\n{text}"));
    let digits: String = text[..at].chars().rev().take_while(char::is_ascii_digit).collect();
    digits.chars().rev().collect::<String>().parse().unwrap_or_else(|_| panic!("no count before `{label}`"))
}

#[test]
fn can_faults_node_loss_junk_frames_and_interface_down() {
    let Some(run) = can_guest::run("can-faults", &config(), SCRIPT) else { return };
    let (out, log, sig) = (run.out, run.log, run.signals);
    let decode = |a: &Answer| [0, 1, 2].map(|s| sig[s].raw_to_si(a.raw[s]));

    let node1 = answers(&out.section("node1").expect("node1 section"));
    let node2 = answers(&out.section("node2").expect("node2 section"));
    let recs = &log.records;
    let timing: std::collections::HashMap<u64, _> = log.timings.iter().map(|t| (t.cycle, *t)).collect();
    // A failed read logs a default sample whose statuses say Fresh: `read_failed` tells them apart.
    let fresh = |i: usize| !recs[i].read_failed && recs[i].status[..3].iter().all(|s| *s == SignalStatus::Fresh);
    let values = |i: usize| [recs[i].a_base, recs[i].a_mass, recs[i].x_rel];
    let same = |v: [f64; 3], w: [f64; 3]| (0..3).all(|s| v[s].to_bits() == w[s].to_bits());
    assert!(recs.len() >= 500, "{} cycles logged", recs.len());

    // Junk: every fresh sample is, bit for bit, a frame a node sent, in order (node 1 then node 2).
    let sent: Vec<[f64; 3]> = node1.iter().chain(&node2).map(decode).collect();
    let mut next = 0usize;
    let mut from_node2 = None;
    let mut read_answers = Vec::new();
    for i in (0..recs.len()).filter(|&i| fresh(i)) {
        let j = (next..sent.len()).find(|&j| same(values(i), sent[j])).unwrap_or_else(|| {
            panic!("cycle {i}: logged {:?} ({:?}) is no frame a node sent after answer {next}", values(i), recs[i])
        });
        if j >= node1.len() && from_node2.is_none() {
            from_node2 = Some(i);
        }
        read_answers.push(j);
        next = j + 1;
    }
    let summary = out.serial.lines().find(|l| l.trim_start().starts_with("can ")).expect("the summary's can line");
    let (bad_dlc, unknown, ids) =
        (count_before(summary, " wrong DLC"), count_before(summary, " of unknown ids"), count_before(summary, " ids)"));
    let junk_sent: u64 = node1.iter().chain(&node2).map(|a| a.junk).sum();
    let junk_answers = node1.iter().chain(&node2).filter(|a| a.junk > 0).count() as u64;
    assert_eq!(junk_sent, 3 * junk_answers, "three junk frames after each answer");
    // Junk follows each answer; the daemon counts the junk of every answer it read (but for the
    // last two, whose junk may arrive after its last read) and never more than was sent. Answers it
    // never read (queued as vcan0 went down, or after its last cycle) take their junk with them.
    let read_junk = read_answers.iter().filter(|&&j| {
        let all: Vec<&Answer> = node1.iter().chain(&node2).collect();
        all[j].junk > 0
    });
    let read_junk = read_junk.count() as u64;
    assert!(
        bad_dlc + 2 >= read_junk && bad_dlc <= junk_answers,
        "{bad_dlc} wrong-DLC frames counted: {read_junk} answers read, {junk_answers} sent"
    );
    assert!(
        unknown + 4 >= 2 * read_junk && unknown <= 2 * junk_answers,
        "{unknown} unknown-id frames counted: {read_junk} answers read, {junk_answers} sent"
    );
    assert_eq!(ids, 2, "two unknown ids: {summary}");

    // Node loss: the last answer of node 1, then stale, fail-safe bad-sample, within the limit + 1 cycle.
    let last1 = decode(node1.last().expect("node 1 answered"));
    let i1 = (0..recs.len()).find(|&i| fresh(i) && same(values(i), last1)).expect("node 1's last answer was read");
    let i2 = from_node2.expect("node 2's answers were read");
    let t_last = recs[i1].t_ns;
    let first_bad = i1 + 1;
    assert!(i2 > first_bad + 20, "the node was away for {} cycles", i2 - first_bad);
    let woke = |i: usize| timing[&recs[i].cycle].woke_ns;
    assert_eq!(recs[first_bad].fail_safe, Some(FailCause::BadSample), "cycle after node 1's last answer");
    let detect_ns = woke(first_bad) - t_last;
    assert!(detect_ns <= STALE_NS + PERIOD_NS, "fail-safe {} ms after the last answer", detect_ns / 1_000_000);
    for (i, r) in recs.iter().enumerate().take(i2).skip(first_bad) {
        assert!(r.status[..3].iter().all(|s| *s == SignalStatus::Stale), "cycle {i}: {:?}", r.status);
        assert_eq!(r.fail_safe, Some(FailCause::BadSample), "cycle {i}");
        assert_eq!(r.current_a, 0.0, "cycle {i}: the fail-safe current");
    }
    // Fresh never means older than the limit (1 ms for the clock conversion).
    for i in (0..recs.len()).filter(|&i| fresh(i)) {
        assert!(woke(i).saturating_sub(recs[i].t_ns) <= STALE_NS + 1_000_000, "cycle {i} fresh but old");
    }
    let ev =
        |text: &str, from: u64| log.events.iter().find(|e| e.cycle >= from && e.text.contains(text)).map(|e| e.cycle);
    assert_eq!(ev("fail-safe: bad-sample", recs[first_bad].cycle), Some(recs[first_bad].cycle), "{:?}", log.events);
    // Recovery: settling, then the law.
    let settle_end = (i2..recs.len()).find(|&i| recs[i].fail_safe.is_none()).expect("the law came back after node 2");
    assert!(recs[i2..settle_end].iter().all(|r| r.fail_safe.is_some() && r.current_a == 0.0));
    assert!(
        recs[i2..settle_end].iter().any(|r| r.fail_safe == Some(FailCause::EstimatorSettling)),
        "the estimator re-settled"
    );
    let settle_s = (recs[settle_end].t_ns - recs[i2].t_ns) as f64 * 1e-9;
    assert!(settle_s >= 0.7, "re-settled in {settle_s} s (estimator.settle_s 0.75)");
    assert!(ev("fail-safe left", recs[i2].cycle).is_some());

    // Interface down: HAL errors naming it (rate-limited: the first, a repeat per second, and one at
    // the end with the counts; each record says whether its read or write failed), fail-safe
    // throughout, and recovery once it is up.
    let down = log
        .events
        .iter()
        .filter(|e| e.text.starts_with("hal error:"))
        .map(|e| (e.cycle, e.text.clone()))
        .collect::<Vec<_>>();
    let (c_down, text) = down.first().cloned().expect("HAL errors while vcan0 was down");
    assert!(c_down > recs[settle_end].cycle, "the link went down after the recovery");
    assert!(text.contains("vcan0") && text.contains("ENETDOWN"), "{text}");
    let failed = |r: &rig_daemon::record::Record| r.read_failed || r.write_failed;
    let k_down = recs.iter().position(|r| r.cycle == c_down).expect("the cycle of the first HAL error");
    assert!(failed(&recs[k_down]), "the first HAL error's record: {:?}", recs[k_down]);
    let k_up = (k_down..recs.len()).take_while(|&i| failed(&recs[i])).last().unwrap();
    let ended = log.events.iter().find(|e| e.cycle > c_down && e.text.starts_with("hal errors ended: "));
    let ended = ended.unwrap_or_else(|| panic!("no end of the HAL error episode: {:?}", log.events));
    assert_eq!(ended.cycle, recs[k_up + 1].cycle, "the episode ends with the first good cycle");
    let n = k_up - k_down + 1;
    assert!(ended.text.starts_with(&format!("hal errors ended: {n} cycles failed")), "{}", ended.text);
    assert!(down.len() <= 3, "{} HAL error events for {n} failed cycles: rate-limited", down.len());
    assert!(recs[settle_end..k_down].iter().any(|r| r.current_a > 0.0), "the law drove before the link went down");
    // The link can go down between the read and the write: then the read still had fresh samples,
    // the write failed (and the record says so), and fail-safe starts the next cycle.
    let k_safe = if recs[k_down].read_failed {
        k_down
    } else {
        assert!(recs[k_down].write_failed, "the first HAL error failed neither read nor write: {:?}", recs[k_down]);
        assert_eq!(recs[k_down + 1].external_fault, Some(FailCause::HalError), "the cycle after the failed write");
        k_down + 1
    };
    assert_eq!(recs[k_safe].fail_safe, Some(FailCause::HalError), "the cycle the interface went down");
    assert!(recs[k_safe..=k_up].iter().all(|r| r.fail_safe.is_some() && r.current_a == 0.0), "fail-safe while down");
    assert_eq!(ev("fail-safe: hal-error", c_down), Some(recs[k_safe].cycle));
    let back = (k_up + 1..recs.len()).find(|&i| fresh(i)).expect("fresh samples once vcan0 is up");
    let law = (back..recs.len()).find(|&i| recs[i].fail_safe.is_none()).expect("the law drives again after vcan0 up");
    assert!(recs[law..].iter().any(|r| r.current_a > 0.0));
    let ms = |a: usize, b: usize| (woke(b) - woke(a)) as f64 * 1e-6;
    println!(
        "CAN faults: {} cycles. Node loss: fail-safe {:.1} ms after the last answer ({} stale cycles), node 2 read \
         {:.0} ms later, law back after {settle_s:.2} s of settling. Junk: {junk_answers} answers each followed by 3 \
         junk frames; counted {bad_dlc} wrong DLC, {unknown} unknown-id frames ({ids} ids). Interface down: {} HAL \
         error events over {} failed cycles ({text}); first fresh sample {:.0} ms after the last error, law back \
         {:.0} ms after it. Guest run {:.1} s",
        recs.len(),
        detect_ns as f64 * 1e-6,
        i2 - first_bad,
        ms(i1, i2),
        down.len(),
        k_up - k_down + 1,
        ms(k_up, back),
        ms(k_up, law),
        out.elapsed.as_secs_f64()
    );
}
