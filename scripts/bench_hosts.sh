#!/usr/bin/env bash
# Benchmark (docs/guide/hosts.md, "Cost"): the cost of a lockstep step with agents on another host. Makes
# two network namespaces joined by a veth pair (hosts A and B, 10.231.0.1 and .2; needs
# root and iproute2; the pair of tests/tests/hosts.rs, through enclose-two-hosts), runs the paper scenario with every agent on A, then with the
# agents of --remote on B behind enclose-bridge (Zenoh over TCP on the veth), each at
# two durations so that start-up cancels, and prints steps/s and the wall time a step;
# then a real-time run of each (speed 2, sampled law, 0.01 s period, 8 s) and its
# deadline misses. The namespaces are deleted on any exit.
#
#   scripts/bench_hosts.sh [--out DIR] [--remote LIST]   (LIST as 3-5, the default, or 5)
#
# About a minute on 2 cores.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out="" remote="3-5"
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --remote) remote="${2:?--remote needs a robot list}"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench_hosts.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[[ "$remote" =~ ^[1-5](-[1-5])?$ ]] || { echo "bench_hosts.sh: --remote takes a robot of 1-5 or a range such as 3-5, got '$remote'" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "bench_hosts.sh: needs root (it makes network namespaces)" >&2; exit 2; }
command -v ip > /dev/null || { echo "bench_hosts.sh: needs iproute2's ip" >&2; exit 2; }
. "$repo/scripts/lib/prelude.sh" bench-hosts
# The two hosts, made as the tests make them (enclose-two-hosts, from tests/src/netns.rs):
# held until this script's end closes the coprocess's input; the trap covers a kill.
coproc HOSTS { "$bin/enclose-two-hosts"; }
# (A copy of its output's descriptor: bash unsets HOSTS as soon as the coprocess exits.)
exec {hosts_out}<&"${HOSTS[0]}"
read -r a b <&"$hosts_out" || { echo "bench_hosts.sh: making the namespaces failed" >&2; exit 1; }
trap 'ip netns del "$a" 2> /dev/null; ip netns del "$b" 2> /dev/null' EXIT
trap 'exit 130' INT TERM
sed 's#0\.0\.0\.0#10.231.0.1#' "$repo/config/zenoh/world-host.json5" > "$out/zenoh-a.json5"
sed 's#WORLD-HOST#10.231.0.1#' "$repo/config/zenoh/agent-host.json5" > "$out/zenoh-b.json5"
robots=$(python3 -c "import sys; a, _, b = sys.argv[1].partition('-'); print(list(range(int(a), int(b or a) + 1)))" "$remote")
cat > "$out/hosts.toml" <<TOML
[world]
zenoh = "zenoh-a.json5"

[[host]]
name = "b"
robots = $robots
exec = ["ip", "netns", "exec", "$b"]
ipc_domain = "b"
zenoh = "zenoh-b.json5"
TOML

run() { # NAME ARGS...
  local name=$1; shift
  ip netns exec "$a" "$bin/enclose-launch" "$@" --out "$out/$name" --run "bench-hosts-$name-$$" > "$out/$name.log" 2>&1
  echo $? > "$out/$name.status"
}
echo "== lockstep, paper scenario, robots $robots on host B"
for d in 1 2; do
  run "one-host-$d" --duration $d
  run "split-$d" --duration $d --hosts "$out/hosts.toml"
done
echo "== real time, speed 2, sampled law, control period 0.01 s, 8 s"
rt=(--clock realtime,speed=2 --law sampled --control-period 0.01 --duration 8)
run one-host-rt "${rt[@]}"
run split-rt "${rt[@]}" --hosts "$out/hosts.toml"
python3 - "$out" "$robots" <<'PY'
import json, sys
out, robots = sys.argv[1], sys.argv[2]
def s(name):
    try:
        return json.load(open(f"{out}/{name}/summary.json"))
    except Exception:
        sys.exit(f"bench_hosts.sh: {name} wrote no summary (see {out}/{name}.log)")
rows = {}
for kind in ("one-host", "split"):
    a, b = s(f"{kind}-1"), s(f"{kind}-2")
    steps, wall = b["steps"] - a["steps"], b["wall_seconds"] - a["wall_seconds"]
    rows[kind] = {"steps_per_s": steps / wall, "us_per_step": wall / steps * 1e6, "fingerprints": [a["fingerprint"], b["fingerprint"]], "verdicts": [a["verdict"], b["verdict"]]}
same = rows["one-host"]["fingerprints"] == rows["split"]["fingerprints"]
result = {"remote_robots": json.loads(robots), "rows": rows, "bridge_us_per_step": rows["split"]["us_per_step"] - rows["one-host"]["us_per_step"], "same_fingerprints": same}
json.dump(result, open(f"{out}/bench-hosts.json", "w"), indent=1)
print(f"{'':<10} {'steps/s':>9} {'us/step':>9}  verdicts")
for k, r in rows.items():
    print(f"{k:<10} {r['steps_per_s']:>9.0f} {r['us_per_step']:>9.1f}  {' '.join(r['verdicts'])}")
print(f"the bridge adds {result['bridge_us_per_step']:.0f} us a step ({len(result['remote_robots'])} agents across); same fingerprints: {same}")
for kind in ("one-host", "split"):
    t = s(f"{kind}-rt")
    robots_t = t["timing"]["robots"]
    misses = {r["robot"]: r["deadline_misses"] for r in robots_t}
    periods = sum(r["periods"] for r in robots_t)
    wall = {r["robot"]: r["latency_wall_ms"]["p50"] for r in robots_t}
    result[f"{kind}_realtime"] = {"deadline_misses": misses, "periods": periods, "verdict": t["verdict"], "latency_wall_ms_p50": wall}
    print(f"real time {kind:<8}: deadline misses {sum(misses.values())} of {periods} robot-periods ({100 * sum(misses.values()) / max(periods, 1):.1f}%), by robot {misses}; wall latency p50 by robot (ms) {({k: round(v, 2) for k, v in wall.items()})}; verdict {t['verdict']}")
json.dump(result, open(f"{out}/bench-hosts.json", "w"), indent=1)
print(f"written: {out}/bench-hosts.json")
PY
