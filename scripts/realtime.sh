#!/usr/bin/env bash
# Real time and link faults (docs/guide/realtime.md): Section IV with the
# sampled-data law at a 1e-2 s control period,
#  1. --clock realtime,speed=4 on a perfect link, and with --link delay=5,jitter=2
#     (about 50 s wall each): violations, collisions, latency, deadline misses, the
#     world's tick lateness;
#  2. lockstep in-process with --link delay=5,jitter=2 and delay=10,jitter=3, and the
#     first again distributed (the same fingerprint) and again in-process (the same
#     run: the link is seeded).
#
#   scripts/realtime.sh [--out DIR]
#
# About 2.5 minutes on 2 cores. Keep the machine otherwise idle: a real-time run shares
# the CPUs with whatever else runs.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "realtime.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" realtime
law=(--control-period 0.01 --law sampled)
timing() {
  python3 - "$1" <<'PY'
import json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
t, l = s.get("timing"), s.get("link")
if t:
    r = t["robots"]
    misses, periods = sum(x["deadline_misses"] for x in r), sum(x["periods"] for x in r)
    q = lambda d: f'p50 {d["p50"]:.2f} / p99 {d["p99"]:.2f} / max {d["max"]:.2f}'
    print(f'    latency (simulated ms) {q(t["latency_ms"])}; deadline misses {misses} of {periods} ({100 * misses / max(periods, 1):.1f}%); tick lateness (wall ms) {q(t["tick_lateness_ms"])}')
if l:
    p = lambda d: f'{d["sent"]} sent, {d["lost"]} lost, delay mean {d["delay_ms_mean"]:.2f} / max {d["delay_ms_max"]:.2f} ms'
    print(f'    link: readings {p(l["readings"])}; commands {p(l["commands"])}')
print(f'    fingerprint {s["fingerprint"][:16]}')
PY
}
one() { # name, run args...
  local name=$1; shift
  "$bin/enclose-launch" "$@" --out "$out/$name" --run "rt-$name" > "$out/$name.log" 2>&1
  row "$name" "$out/$name"
  timing "$out/$name"
}

echo "== 1. real time, speed 4"
row_header
one realtime "${law[@]}" --clock realtime,speed=4
one realtime-link "${law[@]}" --clock realtime,speed=4 --link delay=5,jitter=2
echo "== 2. lockstep over a faulty link"
row_header
one lockstep-link "${law[@]}" --in-process --link delay=5,jitter=2
one lockstep-link-again "${law[@]}" --in-process --link delay=5,jitter=2
one lockstep-link-distributed "${law[@]}" --link delay=5,jitter=2
one lockstep-link-10ms "${law[@]}" --in-process --link delay=10,jitter=3
echo "run directories: $out"
