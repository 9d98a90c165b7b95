#!/usr/bin/env bash
# Soak run (issue 8): the daemon in real time on the sim backend with a seeded random fault schedule,
# for SOAK_S seconds (default 1800). Samples the process's RSS every 10 s, then checks the log: every
# injected fault has its start and end event. Prints the figures docs/performance.md records.
#   bench/soak.sh [seconds]        (run from the repository root; builds the release binary)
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
cat >> "$OUT/soak.toml" <<TOML

# The random fault schedule.
[sim.random_faults]
seed = 2026
count = $COUNT
from_s = 5.0
to_s = $(( SOAK_S - 5 )).0
max_duration_s = 0.5
kinds = []
TOML
"$RIG" check-config "$OUT/soak.toml"
"$RIG" run --config "$OUT/soak.toml" --duration "$SOAK_S" --summary-json "$OUT/summary.json" > "$OUT/summary.txt" 2>&1 &
PID=$!
echo "t_s rss_kib" > "$OUT/rss.txt"
T0=$(date +%s)
while kill -0 $PID 2>/dev/null; do
    RSS=$(awk '/VmRSS/ {print $2}' /proc/$PID/status 2>/dev/null || true)
    [ -n "$RSS" ] && echo "$(( $(date +%s) - T0 )) $RSS" >> "$OUT/rss.txt"
    sleep 10
done
wait $PID || echo "rig run exited with $?"
cat "$OUT/summary.txt"
LOG=$(ls "$OUT"/logs/*.mcap | head -1)
"$RIG" export "$LOG" --csv "$OUT/events.csv" --topics events >/dev/null
starts=$(grep -c 'injected fault [0-9]* starts' "$OUT/events.csv" || true)
ends=$(grep -c 'injected fault [0-9]* ends' "$OUT/events.csv" || true)
echo "faults scheduled: $COUNT; start events: $starts; end events: $ends"
# The first sample (t = 0) is taken before the daemon has set up: start from the one at 10 s.
echo "RSS (KiB) at 10 s / max / last: $(awk 'NR==3{f=$2} NR>2{if($2>m)m=$2; l=$2} END{print f, m, l}' "$OUT/rss.txt")"
"$RIG" replay "$LOG" | tail -4
