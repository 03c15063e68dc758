#!/usr/bin/env bash
# Benchmark: wall time of the paper's Section IV (200 s simulated, dt = 1e-4 s, 2e6
# steps) distributed (world + monitor + 5 agent processes over iceoryx2) and in-process.
# Prints the figures; targets on a 2-core machine: distributed <= 180 s, in-process <= 5 s.
#   scripts/bench.sh [--duration SECONDS] [-n N]
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo" && cargo build --release --quiet --bins || exit 1
out=$(mktemp -d "${TMPDIR:-/tmp}/enclose-bench.XXXXXX")
wall() { grep -m1 '"wall_seconds"' "$1/summary.json" | tr -dc '0-9.'; }
steps() { grep -m1 '"steps"' "$1/summary.json" | tr -dc '0-9'; }
for mode in in-process distributed; do
  flag=""; [ $mode = in-process ] && flag=--in-process
  start=$(date +%s.%N)
  "$repo/scripts/launch_swarm.sh" "$@" $flag --out "$out/$mode" > "$out/$mode.log" 2>&1
  status=$?
  end=$(date +%s.%N)
  w=$(wall "$out/$mode"); s=$(steps "$out/$mode")
  printf '%-12s status %d  steps %s  loop wall %8.2f s  (%6.0f steps/s)  launcher total %7.2f s\n' \
    "$mode" "$status" "$s" "$w" "$(awk "BEGIN{print $s / $w}")" "$(awk "BEGIN{print $end - $start}")"
done
grep -h '"fingerprint"' "$out"/*/summary.json | sort | uniq -c | sed 's/^/fingerprints: /'
echo "run directories: $out"
