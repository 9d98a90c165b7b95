//! A CAN interface deleted and created again under a running daemon, over the real kernel CAN stack
//! of a QEMU guest (the harness of tests/src/qemu.rs, the setup of qemu_can.rs). One daemon run of
//! 10 s at 50 Hz against `rig sim-node` on vcan0, during which the guest script deletes vcan0 once the
//! node has answered 200 SYNCs (the node exits: its socket died too), creates it again 1 s later and
//! starts a new node.
//!
//! Checked on the daemon's MCAP log and summary and the nodes' CSV logs: the law drove before; from the
//! first failed cycle the loop is fail-safe at 0 A with every read failing (the rate-limited HAL error
//! names the gone interface); exactly one `hal reopened` event once vcan0 is back; then fresh samples,
//! bit for bit the new node's frames matched by their counters, and the law drives again.

use hal::SignalStatus;
use rig_daemon::record::Record;

#[path = "common/can_guest.rs"]
mod can_guest;

/// The daemon config in the guest: the one of qemu_can_faults.rs (50 Hz, 40 ms staleness), for 10 s.
fn config() -> String {
    let text = include_str!("../qemu/can-guest.toml")
        .replace("duration_s = 3\n", "duration_s = 10\n")
        .replace("period_ns = 10000000\n", "period_ns = 20000000\n")
        .replace("freq_hz = 8.0\n", "freq_hz = 5.0\n")
        .replace("stale_after_ns = 15000000\n", "stale_after_ns = 40000000\n");
    assert!(
        text.contains("duration_s = 10\n") && text.contains("period_ns = 20000000") && text.contains("= 40000000\n"),
        "tests/qemu/can-guest.toml changed"
    );
    text + "\n[cycle.estimator]\ncrossover_hz = 2.5\n"
}

const SCRIPT: &str = r#"
set -e
ip link add dev vcan0 type vcan
ip link set vcan0 up
cd /work
lines() { n=0; while [ "$(wc -l < $1 2>/dev/null || echo 0)" -lt $2 ] && [ $n -lt 400 ]; do sleep 0.05; n=$((n+1)); done; }
rig sim-node --config c.toml --log /tmp/node1.csv 2>/tmp/node1.err &
N1=$!
lines /tmp/node1.csv 1
set +e
rig run --config c.toml > /tmp/run.txt 2>&1 &
RUN=$!
lines /tmp/node1.csv 200
ip link del vcan0
echo "vcan0 deleted"
sleep 1
ip link add dev vcan0 type vcan
ip link set vcan0 up
echo "vcan0 created again"
kill $N1 2>/dev/null; wait $N1
rig sim-node --config c.toml --log /tmp/node2.csv 2>/tmp/node2.err &
N2=$!
wait $RUN
rc=$?
kill $N2; wait $N2
cat /tmp/run.txt /tmp/node1.err /tmp/node2.err
echo "BEGIN mcap"; base64 /tmp/logs/*.mcap; echo "END mcap"
echo "BEGIN node2"; cat /tmp/node2.csv; echo "END node2"
exit $rc
"#;

/// (counter, raw a_base, a_mass, x_rel) of each answer in a node's CSV log.
fn answers(csv: &str) -> Vec<(i64, [i64; 3])> {
    let rows = can_guest::int_columns(csv, &["counter", "a_base_raw", "a_mass_raw", "x_rel_raw"]);
    rows.into_iter().map(|r| (r[0], [r[1], r[2], r[3]])).collect()
}

#[test]
fn can_interface_deleted_and_created_again_is_reopened() {
    let Some(run) = can_guest::run("can-reopen", &config(), SCRIPT) else { return };
    let (out, log, sig) = (run.out, run.log, run.signals);
    let node2 = answers(&out.section("node2").expect("node2 section"));
    let recs = &log.records;
    assert!(recs.len() >= 350, "{} cycles logged", recs.len());
    let fresh = |r: &Record| !r.read_failed && r.status[..3].iter().all(|s| *s == SignalStatus::Fresh);
    let failed = |r: &Record| r.read_failed || r.write_failed;
    let at = |cycle: u64| recs.iter().position(|r| r.cycle == cycle).expect("a logged cycle");
    let timing: std::collections::HashMap<u64, u64> = log.timings.iter().map(|t| (t.cycle, t.woke_ns)).collect();
    let ms = |a: usize, b: usize| (timing[&recs[b].cycle] - timing[&recs[a].cycle]) as f64 * 1e-6;

    // Gone: the first failed cycle, after the law drove; fail-safe at 0 A until the reopen.
    let k_gone = recs.iter().position(failed).expect("HAL errors once vcan0 was deleted");
    assert!(recs[..k_gone].iter().any(|r| r.fail_safe.is_none() && r.current_a > 0.0), "the law drove before");
    let gone_events: Vec<_> = log.events.iter().filter(|e| e.text.starts_with("hal error:")).collect();
    let first = gone_events.first().expect("a HAL error event");
    assert_eq!(first.cycle, recs[k_gone].cycle, "the first failed cycle logs its error");
    // `ip link del` sets the interface down before it unregisters it: a cycle in between sees ENETDOWN.
    assert!(
        first.text.contains("vcan0") && (first.text.contains("gone") || first.text.contains("down")),
        "{}",
        first.text
    );
    let reopened: Vec<_> = log.events.iter().filter(|e| e.text.starts_with("hal reopened: vcan0")).collect();
    assert_eq!(reopened.len(), 1, "one reopen event: {:?}", log.events);
    let k_back = at(reopened[0].cycle);
    let gone_text = gone_events.iter().find(|e| e.cycle < reopened[0].cycle && e.text.contains("is gone"));
    let gone_text = gone_text.unwrap_or_else(|| panic!("no `is gone` HAL error before the reopen: {:?}", log.events));
    assert!(gone_text.text.contains("ENODEV/ENXIO"), "{}", gone_text.text);
    // The write can fail first (vcan0 deleted between the read and the write): fail-safe the next cycle.
    let k_safe = if recs[k_gone].read_failed { k_gone } else { k_gone + 1 };
    for (i, r) in recs.iter().enumerate().take(k_back).skip(k_safe) {
        assert!(r.read_failed, "cycle {i}: the read fails while vcan0 is gone: {r:?}");
        assert!(r.fail_safe.is_some() && r.current_a == 0.0, "cycle {i}: fail-safe while gone: {r:?}");
    }
    let gone_s = ms(k_gone, k_back) * 1e-3;
    assert!(gone_s >= 0.9, "gone for only {gone_s} s of the script's 1 s");
    // Rate-limited: the first of each error (down, gone) and one repeat per second.
    let during = gone_events.iter().filter(|e| e.cycle < recs[k_back].cycle).count();
    assert!(during <= 3 + gone_s as usize, "{during} HAL error events in {gone_s} s gone");
    let gone_ms: u64 =
        reopened[0].text.split(" after ").nth(1).and_then(|t| t.split(" ms").next()).unwrap().parse().unwrap();
    assert!(gone_ms as f64 >= 900.0 && (gone_ms as f64) < gone_s * 1000.0 + 500.0, "{}", reopened[0].text);

    // Back: fresh samples from the new node (matched by counter, bit for bit), and the law.
    let k_fresh = (k_back..recs.len()).find(|&i| fresh(&recs[i])).expect("fresh samples after the reopen");
    let mut next = 0;
    for (i, r) in recs.iter().enumerate().skip(k_fresh).filter(|(_, r)| fresh(r)) {
        let c = r.frame_counter.expect("a fresh sample has its counter");
        let j = (next..node2.len()).find(|&j| node2[j].0 == c).unwrap_or_else(|| panic!("cycle {i}: counter {c}"));
        let want = [0, 1, 2].map(|s| sig[s].raw_to_si(node2[j].1[s]).to_bits());
        assert_eq!([r.a_base, r.a_mass, r.x_rel].map(f64::to_bits), want, "cycle {i}: answer {j} of node 2");
        next = j + 1;
    }
    let k_law = (k_fresh..recs.len()).find(|&i| recs[i].fail_safe.is_none()).expect("the law drives again");
    assert!(recs[k_law..].iter().any(|r| r.current_a > 0.0), "current after the reopen");
    let summary = out.serial.lines().find(|l| l.trim_start().starts_with("can ")).expect("the summary's can line");
    assert!(summary.contains("interface gone 1 times, reopened 1"), "{summary}");
    println!(
        "CAN reopen: {} cycles; vcan0 gone {gone_s:.2} s by the daemon's cycles ({during} HAL error events, the \
         first: {}), {}; \
         first fresh sample {:.0} ms after the reopen, law back {:.0} ms after it; guest run {:.1} s",
        recs.len(),
        first.text,
        reopened[0].text,
        ms(k_back, k_fresh),
        ms(k_back, k_law),
        out.elapsed.as_secs_f64()
    );
}
