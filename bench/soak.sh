#!/usr/bin/env bash
# Soak run (issue 8): the daemon in real time on the sim backend with a seeded random fault schedule,
# for SOAK_S seconds (default 1800), with a client poking the control socket all along (status every
# second, a law switch every 30 s, a burst of 1000 requests every 5 min). Samples the process's RSS
# every 10 s, then checks the log: every injected fault has its start and end event, every law
# switch is in it, replay is bit-identical. Prints the figures docs/performance.md records.
#   bench/soak.sh [seconds]        (run from the repository root; builds the release binary)
#   SOAK_CPU=1 bench/soak.sh 1800  pins the daemon (all its threads, and the client) to that core and its
#                                  RT thread there too (rt.cpu): the rest of the machine's work stays off it
#                                  when started under `taskset -c <other cores>`.
set -euo pipefail
SOAK_S=${1:-1800}
OUT=${SOAK_OUT:-out/soak}
COUNT=$(( SOAK_S / 9 ))          # about one fault every 9 s
rm -rf "$OUT" && mkdir -p "$OUT"
cargo build --release -q -p rig-daemon
RIG=target/release/rig
# default.toml's two durations (the log sweep's and the run's) both become the soak's length.
sed -e "s|dir = \"out/logs\"|dir = \"$OUT/logs\"|" -e "s|^duration_s = 30.0|duration_s = $SOAK_S|" \
    config/default.toml > "$OUT/soak.toml"
PIN=()
if [ -n "${SOAK_CPU:-}" ]; then
    sed -i "s|^# cpu = 1 .*|cpu = $SOAK_CPU|" "$OUT/soak.toml"
    grep -q "^cpu = $SOAK_CPU" "$OUT/soak.toml" || { echo "soak: could not set rt.cpu in $OUT/soak.toml" >&2; exit 1; }
    PIN=(taskset -c "$SOAK_CPU")
fi
cat >> "$OUT/soak.toml" <<TOML

# The random fault schedule.
[sim.random_faults]
seed = 2026
count = $COUNT
from_s = 5.0
to_s = $(( SOAK_S - 5 )).0
max_duration_s = 0.5
kinds = []

[control]
enabled = true
socket = "$OUT/control.sock"
TOML
"$RIG" check-config "$OUT/soak.toml"
"${PIN[@]}" "$RIG" run --config "$OUT/soak.toml" --duration "$SOAK_S" --summary-json "$OUT/summary.json" > "$OUT/summary.txt" 2>&1 &
PID=$!
# The control-socket client: its own process, counting what it was answered.
(
    while [ ! -S "$OUT/control.sock" ] && kill -0 $PID 2>/dev/null; do sleep 0.2; done
    n=0; ok=0; refused=0; unreachable=0; laws=(nrs rakheja-sankar)
    while kill -0 $PID 2>/dev/null; do
        n=$((n + 1))
        if [ $((n % 30)) -eq 0 ]; then args=(set-law "${laws[$(( (n / 30) % 2 ))]}"); else args=(status); fi
        rc=0; "${PIN[@]}" "$RIG" ctl --socket "$OUT/control.sock" "${args[@]}" > /dev/null 2>&1 || rc=$?
        case $rc in 0) ok=$((ok + 1));; 1) refused=$((refused + 1));; *) unreachable=$((unreachable + 1));; esac
        if [ $((n % 300)) -eq 0 ]; then
            for _ in $(seq 1000); do echo '{"cmd":"status"}'; done |
                python3 -c 'import json,socket,sys; s=socket.socket(socket.AF_UNIX); s.connect(sys.argv[1]); s.sendall(sys.stdin.buffer.read()); s.shutdown(socket.SHUT_WR); print(sum(1 for l in s.makefile() if json.loads(l).get("ok")))' \
                    "$OUT/control.sock" >> "$OUT/bursts.txt" 2>&1 || true
        fi
        sleep 1
    done
    echo "control client: $n requests, $ok ok, $refused refused, $unreachable unreachable (the last at the stop); bursts answered: $(paste -sd' ' "$OUT/bursts.txt" 2>/dev/null)" > "$OUT/client.txt"
) &
CLIENT=$!
echo "t_s rss_kib" > "$OUT/rss.txt"
T0=$(date +%s)
while kill -0 $PID 2>/dev/null; do
    RSS=$(awk '/VmRSS/ {print $2}' /proc/$PID/status 2>/dev/null || true)
    [ -n "$RSS" ] && echo "$(( $(date +%s) - T0 )) $RSS" >> "$OUT/rss.txt"
    sleep 10
done
wait $PID || echo "rig run exited with $?"
wait $CLIENT || true
cat "$OUT/summary.txt"
cat "$OUT/client.txt" || echo "control client: no report"
LOG=$(ls "$OUT"/logs/*.mcap | head -1)
"$RIG" export "$LOG" --csv "$OUT/events.csv" --topics events >/dev/null
starts=$(grep -c 'injected fault [0-9]* starts' "$OUT/events.csv" || true)
ends=$(grep -c 'injected fault [0-9]* ends' "$OUT/events.csv" || true)
echo "faults scheduled: $COUNT; start events: $starts; end events: $ends"
echo "law switches logged: $(grep -c 'law changed' "$OUT/events.csv" || true); operator events: $(grep -c 'operator uid' "$OUT/events.csv" || true)"
# The first sample (t = 0) is taken before the daemon has set up: start from the one at 10 s.
echo "RSS (KiB) at 10 s / max / last: $(awk 'NR==3{f=$2} NR>2{if($2>m)m=$2; l=$2} END{print f, m, l}' "$OUT/rss.txt")"
"$RIG" replay "$LOG" | tail -4
