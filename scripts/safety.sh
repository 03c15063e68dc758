#!/usr/bin/env bash
# The safety layer's figures (README, "The safety layer"): every run of issue 7 at full
# length, one table row each, from each run's summary.json.
#
#   scripts/safety.sh [--quick] [--out DIR]
#
# Rows: Section IV in-process with the filter on and off (same fingerprint?); the
# generated rings -n 5, 20, 50, 100, 256 in-process for 60 s; Section IV in-process at
# steps 2e-4, 5e-4, 1e-3 and 1e-2 s; Section IV distributed under
# --chaos kill-every=10s,down=2s,seed=7 with --fallback stop and hold. --quick shortens
# every run (rings 5 s, the rest 20-30 s) for a look in a minute or two; the full set takes
# about 6 minutes on 2 cores. Exit status 1 if any run had a true collision.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
quick=0 out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1; shift ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "safety.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" safety
ring_duration=60 chaos_duration=200 paper_duration=200
[ $quick = 1 ] && ring_duration=5 chaos_duration=30 paper_duration=20

# row NAME DIR: one line of the table from DIR/summary.json.
row() { python3 "$repo/scripts/lib/summary_row.py" "$1" "$2"; }
python3 "$repo/scripts/lib/summary_row.py" --header
world() { "$bin/enclose-launch" --in-process "$@" > /dev/null 2>&1; }

"$bin/enclose-world" --print-default-scenario > "$out/paper.toml"
sed 's/^enabled = true$/enabled = false/' "$out/paper.toml" > "$out/paper-unfiltered.toml"
world --scenario "$out/paper.toml" --duration "$paper_duration" --out "$out/paper" --run safety-paper
row "Section IV, filter on" "$out/paper"
world --scenario "$out/paper-unfiltered.toml" --duration "$paper_duration" --out "$out/paper-off" --run safety-paper-off
row "Section IV, filter off" "$out/paper-off"
on=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["fingerprint"])' "$out/paper/summary.json" 2>/dev/null)
off=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["fingerprint"])' "$out/paper-off/summary.json" 2>/dev/null)
if [ -n "$on" ] && [ "$on" = "$off" ]; then echo "  fingerprint with the filter on and off: $on (equal)"; else echo "  fingerprints differ: on $on, off $off"; fi

for n in 5 20 50 100 256; do
  world -n "$n" --duration "$ring_duration" --out "$out/ring-$n" --run "safety-ring-$n"
  row "-n $n, ${ring_duration} s" "$out/ring-$n"
done

for step in 0.0002 0.0005 0.001 0.01; do
  sed "s/^step = 0.0001$/step = $step/" "$out/paper.toml" > "$out/step-$step.toml"
  world --scenario "$out/step-$step.toml" --duration "$paper_duration" --out "$out/step-$step" --run "safety-step-${step/./}"
  row "Section IV, step $step s" "$out/step-$step"
done

for fallback in stop hold; do
  "$repo/scripts/launch_swarm.sh" --duration "$chaos_duration" --chaos kill-every=10s,down=2s,seed=7 --fallback "$fallback" \
    --out "$out/chaos-$fallback" > "$out/chaos-$fallback.log" 2>&1
  row "chaos, --fallback $fallback" "$out/chaos-$fallback"
done

echo "run directories: $out"
collided=$(python3 - "$out" <<'EOF'
import json, glob, sys
n = 0
for p in glob.glob(sys.argv[1] + "/*/summary.json"):
    if p.endswith("paper-off/summary.json"):
        continue
    v = json.load(open(p))["violations"]
    n += v["collision_robots"] + v["collision_obstacles"] + v.get("collision_target", 0) + v.get("collision_between_steps", 0)
print(n)
EOF
)
[ "$collided" = 0 ] || { echo "safety.sh: $collided robot-steps (and robot-intervals between steps) of true collisions" >&2; exit 1; }
