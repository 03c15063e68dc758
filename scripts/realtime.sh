#!/usr/bin/env bash
# Real time and link faults (docs/guide/realtime.md): Section IV with the
# sampled-data law at a 1e-2 s control period, the target and obstacles declared no
# faster than 1 m/s (safety.obstacle_speed_bound; they move at most 0.6 m/s),
#  1. --clock realtime,speed=4 on a perfect link, and with --link delay=5,jitter=2
#     and --max-age 0.03 (about 50 s wall each): violations, collisions, latency,
#     deadline misses, the world's tick lateness;
#  2. lockstep in-process with --link delay=5,jitter=2 and delay=10,jitter=3 (--max-age
#     0.03), the first again distributed (the same fingerprint) and again in-process
#     (the same run: the link is seeded); and delay=10,jitter=3 at the scenario's own
#     max_age of 0.015 s, where nearly every reading is stale.
#
#   scripts/realtime.sh [--out DIR]
#
# About 3 minutes on 2 cores. Keep the machine otherwise idle: a real-time run shares
# the CPUs with whatever else runs.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "realtime.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" realtime
law=(--control-period 0.01 --law sampled --set safety.obstacle_speed_bound=1)
linked=(--max-age 0.03)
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
f, o = s["safety"], s["fallbacks"]
print(f'    safety filter: changed {f["filter_steps"]}, braked {f["brake_steps"]}; stale readings {f.get("stale_reading_steps", 0)} (braked {f.get("stale_steps", 0)}); world brakes {o["world_stop_steps"]} robot-steps in {len(o["outages"])} outages')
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
one realtime-link "${law[@]}" "${linked[@]}" --clock realtime,speed=4 --link delay=5,jitter=2
echo "== 2. lockstep over a faulty link"
row_header
one lockstep-link "${law[@]}" "${linked[@]}" --in-process --link delay=5,jitter=2
one lockstep-link-again "${law[@]}" "${linked[@]}" --in-process --link delay=5,jitter=2
one lockstep-link-distributed "${law[@]}" "${linked[@]}" --link delay=5,jitter=2
one lockstep-link-10ms "${law[@]}" "${linked[@]}" --in-process --link delay=10,jitter=3
one lockstep-link-10ms-stale "${law[@]}" --in-process --link delay=10,jitter=3
echo "run directories: $out"
