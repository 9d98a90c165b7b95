//! The daemon with the SocketCAN backend against `rig sim-node` on vcan0, closed loop over the real
//! kernel CAN stack of a QEMU guest (Debian's kernel: can-dev, vcan, can, can-raw). The loop runs at
//! 50 Hz (a config value: TCG timing means nothing) for 8 s of a 5 Hz sine excitation. The checks are on
//! function, exactly:
//! - every fresh sample the daemon logged is, bit for bit, the DBC decoding of the frame the node sent
//!   with the counter the daemon logged for it (frames in order, at most as new as the SYNC that cycle
//!   answered), and within half a resolution step of the value the node encoded;
//! - every fresh cycle has its SYNC-to-answer latency logged: above 0, below the period, and (median)
//!   within 2 ms of the latency the node measured for the same answer;
//! - every command the daemon logged arrived at the node, raw value equal to its DBC encoding, one
//!   command frame before each SYNC;
//! - both latency distributions are printed;
//! - a stale core signal happens only after an overrun of the daemon, when the daemon read sooner
//!   after its SYNC than the node took to answer it, or when it woke so late that the answer was
//!   older than the staleness limit.

use std::collections::HashMap;

use hal::SignalStatus;

#[path = "common/can_guest.rs"]
mod can_guest;

/// The daemon config in the guest (shared with qemu_can_faults.rs).
const BASE: &str = include_str!("../qemu/can-guest.toml");
/// The control period here (50 Hz).
const PERIOD_NS: u64 = 20_000_000;
/// The staleness limit here.
const STALE_NS: u64 = 30_000_000;

/// The shared guest config at 50 Hz for 8 s: at 100 Hz the emulated node's answer now and then came
/// after the daemon's next read (each a stale sample and 0.75 s of re-settling), so that in a slow
/// guest the law hardly ran. The rate is a config value; the checks do not depend on it.
fn config() -> String {
    let text = BASE
        .replace("period_ns = 10000000\n", "period_ns = 20000000\n")
        .replace("stale_after_ns = 15000000\n", "stale_after_ns = 30000000\n")
        .replace("duration_s = 3\n", "duration_s = 8\n")
        // Below a quarter of the 25 Hz Nyquist frequency.
        .replace("freq_hz = 8.0\n", "freq_hz = 5.0\n")
        // The estimator's crossover at most 5 % of the rate.
        + "\n[cycle.estimator]\ncrossover_hz = 2.5\n";
    assert!(
        text.contains("period_ns = 20000000") && text.contains("duration_s = 8\n") && text.contains("freq_hz = 5.0"),
        "can-guest.toml changed"
    );
    text
}

const SCRIPT: &str = r#"
set -e
ip link add dev vcan0 type vcan
ip link set vcan0 up
cd /work
rig check-config c.toml
# Commissioning first, against a node of its own: rig can-check on the real socket.
rig sim-node --config c.toml --log /tmp/check-node.csv &
CN=$!
sleep 0.5
rig can-check --config c.toml --seconds 1 > /tmp/check.txt 2>&1
kill $CN; wait $CN || true
echo "BEGIN check"; cat /tmp/check.txt; echo "END check"
rig sim-node --config c.toml --log /tmp/node.csv &
NODE=$!
n=0; while [ ! -s /tmp/node.csv ] && [ $n -lt 200 ]; do sleep 0.1; n=$((n+1)); done
set +e
rig run --config c.toml > /tmp/run.txt 2>&1
rc=$?
kill $NODE; wait $NODE
cat /tmp/run.txt
echo "BEGIN mcap"; base64 /tmp/logs/*.mcap; echo "END mcap"
echo "BEGIN node"; cat /tmp/node.csv; echo "END node"
exit $rc
"#;

/// One answer of the node (a row of its --log CSV).
#[derive(Debug)]
struct NodeRow {
    seq: u64,
    counter: u64,
    latency_ns: u64,
    raw: [i64; 3],
    si: [f64; 3],
    cmd_frames: u64,
    current_raw: i64,
}

fn node_rows(csv: &str) -> Vec<NodeRow> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("node log header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let c = [
        col("seq"),
        col("counter"),
        col("latency_ns"),
        col("a_base_raw"),
        col("a_mass_raw"),
        col("x_rel_raw"),
        col("a_base_si"),
        col("a_mass_si"),
        col("x_rel_si"),
        col("cmd_frames"),
        col("current_raw"),
    ];
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let i = |k: usize| f[c[k]].parse::<i64>().unwrap_or_else(|e| panic!("{l}: {e}"));
            let x = |k: usize| f[c[k]].parse::<f64>().unwrap_or_else(|e| panic!("{l}: {e}"));
            NodeRow {
                seq: i(0) as u64,
                counter: i(1) as u64,
                latency_ns: i(2) as u64,
                raw: [i(3), i(4), i(5)],
                si: [x(6), x(7), x(8)],
                cmd_frames: i(9) as u64,
                current_raw: i(10),
            }
        })
        .collect()
}

#[test]
fn daemon_and_sim_node_close_the_loop_over_vcan() {
    let Some(run) = can_guest::run("can", &config(), SCRIPT) else { return };
    let (out, log, sig, layout) = (run.out, run.log, run.signals, run.layout);

    // rig can-check saw every mapped signal and printed the bus load the host computes from the same
    // layout (hal::can::busload) for the config's rate.
    let check = out.section("check").expect("check section");
    println!("{check}");
    let can_sync = toml::from_str::<toml::Table>(&config()).unwrap()["can"]["sync"].as_bool().unwrap_or(true);
    let frames = hal::can::busload::cycle_frames(&layout, can_sync);
    let bits: u32 = frames.iter().map(|f| f.bits().1).sum();
    assert!(check.contains(&format!("{bits} bits per cycle")), "expected {bits} bits per cycle in:\n{check}");
    assert!(check.contains("expected bus load of a run at 50 Hz"), "{check}");
    let data_line = check.lines().find(|l| l.trim_start().starts_with("SensorNode_Data")).expect("the sensor message");
    let frames_seen: u64 =
        data_line.split("frames").next().unwrap().split_whitespace().last().unwrap().parse().unwrap();
    assert!(frames_seen >= 10, "can-check saw {frames_seen} sensor frames in 1 s at 50 Hz: {data_line}");

    let node = node_rows(&out.section("node").expect("node section"));
    let recs = &log.records;
    assert!(recs.len() >= 250, "{} cycles logged", recs.len());
    assert!(node.len() >= recs.len(), "{} answers for {} cycles", node.len(), recs.len());
    for (k, r) in node.iter().enumerate() {
        assert_eq!((r.seq, r.counter), (k as u64, k as u64 % 256), "answers in order with a rolling counter");
    }

    // Sensor values, matched by the frame counter the daemon logged: each fresh sample is, bit for bit,
    // the DBC decoding of the node's answer with that counter (the first one after the answer matched
    // before: counters wrap at 256), never newer than the SYNC that cycle answered, and within half a
    // resolution step of the value the node encoded. Its SYNC-to-answer latency is logged and sane.
    let mut next = 0usize;
    let (mut fresh, mut behind) = (0usize, 0usize);
    let mut latency = Vec::new();
    let mut diff = Vec::new();
    let timing: HashMap<u64, _> = log.timings.iter().map(|t| (t.cycle, *t)).collect();
    for (i, r) in recs.iter().enumerate() {
        if !r.status[..3].iter().all(|s| *s == SignalStatus::Fresh) {
            continue;
        }
        let c = r.frame_counter.unwrap_or_else(|| panic!("cycle {i}: fresh sample without a frame counter: {r:?}"));
        let j = (next..=i.min(node.len() - 1)).find(|&j| node[j].counter as i64 == c).unwrap_or_else(|| {
            panic!("cycle {i} (record {}): counter {c} is no answer the node sent since answer {next}", r.cycle)
        });
        let logged = [r.a_base, r.a_mass, r.x_rel];
        for s in 0..3 {
            let want = sig[s].raw_to_si(node[j].raw[s]);
            assert_eq!(
                logged[s].to_bits(),
                want.to_bits(),
                "cycle {i}, signal {s}: answer {j} (counter {c}) sent {want}"
            );
            let err = (logged[s] - node[j].si[s]).abs();
            assert!(err <= sig[s].resolution_si() / 2.0 * (1.0 + 1e-9), "signal {s} of answer {j}: error {err}");
        }
        let l = r.sync_latency_ns.unwrap_or_else(|| panic!("cycle {i}: fresh sample, SYNC on, no latency logged"));
        // From the last SYNC before the answer: less than a period, unless deadlines were skipped.
        let skipped = i > 0 && timing[&r.cycle].cycle > timing[&recs[i - 1].cycle].cycle + 1;
        assert!(l > 0 && (l < PERIOD_NS || skipped), "cycle {i}: SYNC-to-answer latency {l} ns");
        latency.push(l);
        diff.push(l as i64 - node[j].latency_ns as i64);
        fresh += 1;
        behind += usize::from(j < i);
        next = j + 1;
    }
    assert!(fresh * 10 >= recs.len() * 9, "only {fresh} of {} cycles had fresh samples", recs.len());
    // The daemon's latency (its SYNC's send time to the answer's kernel receive time) and the node's
    // (the SYNC's kernel receive time to the answer sent) differ by a system call or two on vcan: a
    // different SYNC, or another clock, would show as a period or more.
    let median = |v: &mut Vec<i64>| {
        v.sort_unstable();
        v[v.len() / 2]
    };
    let mid_diff = median(&mut diff);
    assert!(mid_diff.abs() < 2_000_000, "median daemon - node latency {mid_diff} ns");
    latency.sort_unstable();

    // Commands: the one written in cycle i arrived before SYNC i + 1, as its DBC encoding.
    let cur = &layout.tx.current;
    for (i, r) in recs.iter().enumerate().take(node.len() - 1) {
        let a = &node[i + 1];
        assert_eq!(a.cmd_frames, 1, "answer {}: one command frame before each SYNC", i + 1);
        assert_eq!(a.current_raw, cur.codec.to_raw(r.current_a / cur.scale), "command of cycle {i}: {} A", r.current_a);
    }
    // The law ran: out of fail-safe for a quarter of the run at least (settling and the slow guest's
    // stale samples take the rest), and then N-R-S with beta 0 drives current about half the time.
    let active = recs.iter().filter(|r| r.current_a > 0.0).count();
    let driving = recs.iter().filter(|r| r.fail_safe.is_none()).count();
    assert!(driving * 4 >= recs.len(), "out of fail-safe in only {driving} of {} cycles", recs.len());
    assert!(active * 4 >= driving, "the law commanded current in only {active} of {driving} cycles");

    // Stale signals: only after an overrun, read sooner after the SYNC than the node answered, or
    // woken so late (TCG wake latency) that the answer was older than the limit when read.
    let first_fresh = recs.iter().position(|r| r.status[0] == SignalStatus::Fresh).unwrap_or(0);
    let (mut after_overrun, mut node_slower, mut aged) = (0, 0, 0);
    for i in first_fresh.max(1)..recs.len() {
        if recs[i].status[..3].iter().all(|s| *s == SignalStatus::Fresh) {
            continue;
        }
        let (prev, cur_t) = (timing[&recs[i - 1].cycle], timing[&recs[i].cycle]);
        if cur_t.cycle > prev.cycle + 1 {
            after_overrun += 1;
        } else if cur_t.woke_ns.saturating_sub(prev.end_ns) < node.get(i).map_or(u64::MAX, |a| a.latency_ns) {
            node_slower += 1;
        } else if cur_t.woke_ns.saturating_sub(recs[i].t_ns) > STALE_NS {
            // t_ns is the newest x_rel frame's receive time; the read came after the wake.
            aged += 1;
        } else {
            panic!(
                "cycle {} is stale ({:?}) without an overrun: read {} us after its SYNC, the node answered in {} us",
                cur_t.cycle,
                recs[i].status,
                cur_t.woke_ns.saturating_sub(prev.end_ns) / 1000,
                node.get(i).map_or(0, |a| a.latency_ns / 1000)
            );
        }
    }
    let lat: Vec<u64> = node.iter().map(|a| a.latency_ns).collect();
    let mut sorted = lat.clone();
    sorted.sort_unstable();
    let pct = |v: &[u64], p: usize| v[(v.len() - 1) * p / 100] / 1000;
    println!(
        "CAN closed loop: {} cycles, {fresh} fresh ({behind} one or more answers behind), {} node answers; stale: {after_overrun} \
         after an overrun, {node_slower} read before the node answered, {aged} read when the answer was older than the \
         limit; SYNC-to-answer latency in the node: min {} us, \
         median {} us, max {} us; logged by the daemon (fresh cycles): min {} us, median {} us, p90 {} us, max {} us, \
         median daemon - node {} us; {active} cycles with current; guest run {:.1} s",
        recs.len(),
        node.len(),
        pct(&sorted, 0),
        pct(&sorted, 50),
        pct(&sorted, 100),
        pct(&latency, 0),
        pct(&latency, 50),
        pct(&latency, 90),
        pct(&latency, 100),
        mid_diff / 1000,
        out.elapsed.as_secs_f64()
    );
}
