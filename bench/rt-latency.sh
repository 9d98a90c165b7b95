#!/usr/bin/env bash
# Wake-up latency of the rig daemon against cyclictest, in the same run, at the same priority and period.
#
#   bench/rt-latency.sh [-p PRIO] [-i INTERVAL_US] [-D SECONDS] [-a CPU] [-r RIG_BINARY]
#
# 1. cyclictest -m -p PRIO -i INTERVAL_US -D SECONDS -q (Debian package rt-tests), with a 1 us histogram;
# 2. rig run on the sim backend (config/default.toml's test bed) for SECONDS at the same priority and period;
# then both latency distributions (p50, p99, p99.9, max) and their ratios, the daemon's execution time
# p99.9, log drops, VmRSS sampled every 2 s over the run, and CPU use. Needs root (or CAP_SYS_NICE and
# CAP_IPC_LOCK) for meaningful figures; python3 for the arithmetic. See docs/deploy.md and
# docs/performance.md for what the numbers mean on a VM.
set -euo pipefail
cd "$(dirname "$0")/.."

prio=80
interval_us=500
duration=60
cpu=""
rig=""
while getopts "p:i:D:a:r:h" opt; do
    case "$opt" in
        p) prio="$OPTARG" ;;
        i) interval_us="$OPTARG" ;;
        D) duration="$OPTARG" ;;
        a) cpu="$OPTARG" ;;
        r) rig="$OPTARG" ;;
        *) sed -n '2,12p' "$0"; exit 2 ;;
    esac
done

command -v cyclictest >/dev/null || { echo "cyclictest not found: apt-get install rt-tests" >&2; exit 1; }
command -v python3 >/dev/null || { echo "python3 not found" >&2; exit 1; }
if [ -z "$rig" ]; then
    cargo build --release -q -p rig-daemon
    rig=target/release/rig
fi

work=$(mktemp -d /tmp/rig-rt-latency.XXXXXX)
trap 'rm -rf "$work"' EXIT
hist_max_us=100000

echo "== cyclictest -m -p $prio -i $interval_us -D $duration -q ${cpu:+-a $cpu} (${duration} s)"
cyclictest -m -p "$prio" -i "$interval_us" -D "$duration" -q ${cpu:+-a "$cpu"} \
    -h "$hist_max_us" --histfile="$work/cyclictest.hist" >"$work/cyclictest.out" 2>&1 || {
    cat "$work/cyclictest.out" >&2
    exit 1
}

period_ns=$((interval_us * 1000))
cat >"$work/rig.toml" <<EOF
[sim]
period_ns = $period_ns
physics_step_ns = $((period_ns / 10))
[sim.excitation]
kind = "log-sweep"
amplitude_m = 0.002
f_start_hz = 5.0
f_end_hz = 15.0
duration_s = $duration
ramp_s = 0.5
[cycle.law]
law = "nrs"
beta = 0.0
gamma = 0.7
[rt]
priority = $prio
${cpu:+cpu = $cpu}
duration_s = $duration
[log]
dir = "$work/logs"
EOF

echo "== rig run (sim backend, $((1000000 / interval_us)) Hz, priority $prio, ${duration} s)"
"$rig" run --config "$work/rig.toml" --summary-json "$work/summary.json" >"$work/rig.out" 2>"$work/rig.err" &
pid=$!
: >"$work/rss"
sleep 1 # let it exec and start its loop before the first sample
while kill -0 "$pid" 2>/dev/null; do
    awk '/^VmRSS:/ { print $2 }' "/proc/$pid/status" 2>/dev/null >>"$work/rss" || true
    sleep 2
done
wait "$pid" || { cat "$work/rig.err" >&2; exit 1; }
cat "$work/rig.err" >&2

python3 - "$work" <<'EOF'
import json, sys
work = sys.argv[1]
hist, overflow, ct_max = [], 0, None
for line in open(f"{work}/cyclictest.hist"):
    if line.startswith("# Histogram Overflows:"):
        overflow = int(line.split(":")[1].split()[0])
    elif line.startswith("# Max Latencies:"):
        ct_max = int(line.split(":")[1].split()[0])
    elif line.strip() and not line.startswith("#"):
        us, count = line.split()[:2]
        hist.append((int(us), int(count)))
total = sum(c for _, c in hist) + overflow
def q(p):
    rank, seen = p * total, 0
    for us, c in hist:
        seen += c
        if seen >= rank:
            return float(us)
    return float(ct_max)
ct = {"p50": q(0.5), "p99": q(0.99), "p99.9": q(0.999), "max": float(ct_max)}
s = json.load(open(f"{work}/summary.json"))
lat = s["latency_us"]
rig = {"p50": lat["p50"], "p99": lat["p99"], "p99.9": lat["p999"], "max": lat["max"]}
rss = [int(x) for x in open(f"{work}/rss").read().split()]
print(f"\ncyclictest: {total} samples; rig: {lat['count']} cycles, {s['overruns']} overruns, "
      f"{s['missed_deadlines']} deadlines missed ({'SCHED_FIFO' if s['realtime']['sched_fifo'] else 'best-effort'})")
print(f"{'latency, us':<14}{'cyclictest':>12}{'rig':>12}{'rig / ct':>10}")
for k in ["p50", "p99", "p99.9", "max"]:
    ratio = rig[k] / ct[k] if ct[k] > 0 else float("nan")
    print(f"{k:<14}{ct[k]:>12.1f}{rig[k]:>12.1f}{ratio:>10.2f}")
e = s["exec_us"]
print(f"\nrig exec time: p50 {e['p50']:.1f} us, p99 {e['p99']:.1f} us, p99.9 {e['p999']:.1f} us, max {e['max']:.1f} us")
print(f"log: {s['log']['messages_written']} messages, {s['log']['bytes_written'] / 1e6:.1f} MB, {s['log']['dropped']} dropped")
r = s["resources"]
if rss:
    print(f"VmRSS (every 2 s from 1 s): start {rss[0]} KiB, end {rss[-1]} KiB, min {min(rss)}, max {max(rss)} ({len(rss)} samples)")
print(f"CPU: {r['process_cpu_s']:.2f} s over {s['real_s']:.1f} s = {r['cpu_percent']:.1f} % of one core "
      f"(RT thread {r['rt_thread_cpu_s']:.2f} s)")
EOF
