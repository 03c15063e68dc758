#!/usr/bin/env bash
# Benchmark of the lockstep (docs/performance.md): prints a table and writes bench.json into the output directory.
#  0. The floor: a same-core wake-up between two processes (perf bench sched pipe, both
#     on CPU 0; a lockstep step makes n + 1 of them).
#  1. The paper's Section IV (2e6 steps) in-process and distributed (world + monitor + 5
#     agent processes): loop wall, steps/s, their ratio, both fingerprints.
#  2. Lockstep at n = 5, 20, 50, 64, 100, 256 robots (generated rings), distributed and
#     in-process: steps/s, and per step CPU seconds, context switches and syscalls.
#     Distributed: in the run's steady state (scripts/lib/steady.py): once the world has
#     made 2 000 steps (300 from n = 100), over a window of 8 wall seconds, the CPU and context
#     switches of the launcher and every process below it (/proc) and the machine's
#     syscalls (perf stat -a); the run is then interrupted. (The difference of two runs
#     of different lengths, used before, let the start-up of 256 processes swing the
#     CPU a step by a factor of 3.) In-process: the difference of two runs (10 d and
#     20 d simulated seconds) under perf stat, so start-up cancels. A distributed n above
#     the IPC cap is reported as refused, with the launcher's message.
#  3. Real time at speed 1 for n = 256 (the generated ring, sampled law, control period
#     0.05 s, 10 s), at the ring's step (1e-4 s) and at 1e-3 s with the agents on their
#     timers, and at 1e-3 s with the agents answering each reading as it arrives:
#     deadline misses, sensor-to-actuation latency in wall ms (all robots together), the
#     world's tick lateness, the verdict.
#
#   scripts/bench.sh [--out DIR] [--skip-paper] [--cpus LIST|all]
#
# --cpus goes to every launch (default: the launcher's, all cores); bench.json says which.
# About 5 minutes on 2 cores (4 with --skip-paper). Needs perf (linux-tools) for part 2's
# syscall counts and in-process counters; without it they are left empty.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out="" paper=1 cpus=all
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --skip-paper) paper=0; shift ;;
    --cpus) cpus="${2:?--cpus needs a CPU list or all}"; shift 2 ;;
    -h|--help) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" bench
perf_ok=0
perf stat -e context-switches -x, -- true > /dev/null 2>&1 && perf_ok=1

# run NAME ARGS...: one launch under perf stat (when available); its counters in NAME.perf.
run() {
  local name=$1; shift
  if [ $perf_ok = 1 ]; then
    perf stat -x, -o "$out/$name.perf" -e task-clock,context-switches,raw_syscalls:sys_enter -- \
      "$bin/enclose-launch" "$@" --cpus "$cpus" --out "$out/$name" --run "bench-$name" > "$out/$name.log" 2>&1
  else
    "$bin/enclose-launch" "$@" --cpus "$cpus" --out "$out/$name" --run "bench-$name" > "$out/$name.log" 2>&1
  fi
  echo $? > "$out/$name.status"
}

echo "== 0. wake-up floor (perf bench sched pipe on CPU 0)"
if [ $perf_ok = 1 ]; then
  taskset -c 0 perf bench sched pipe -l 200000 > "$out/floor.txt" 2>&1
fi

if [ $paper = 1 ]; then
  echo "== 1. Section IV, 2e6 steps"
  run paper-in-process --in-process
  run paper-distributed
fi

# steady NAME WARM ARGS...: a distributed run measured in its steady state (after WARM
# steps, over 8 s; NAME.steady), then interrupted.
steady() {
  local name=$1 warm=$2; shift 2
  # A status file left by an earlier run in the same --out would pass for this run's.
  rm -f "$out/$name/status"
  "$bin/enclose-launch" "$@" --cpus "$cpus" --out "$out/$name" --run "bench-$name" > "$out/$name.log" 2>&1 &
  local pid=$!
  python3 "$repo/scripts/lib/steady.py" "$out/$name/status" $pid "$warm" 8 $([ $perf_ok = 1 ] && echo perf) > "$out/$name.steady" &
  local measure=$!
  # Were bench.sh itself stopped while it measures, the run (whose duration is a bound
  # no row reaches) must not outlive it: interrupted as below. (The measurement runs in
  # the background so that a signal is taken at once, not after it.)
  trap "kill -INT $pid 2> /dev/null" EXIT
  trap "kill $measure 2> /dev/null; kill -INT $pid 2> /dev/null; exit 130" INT TERM HUP
  wait $measure
  kill -INT $pid 2> /dev/null
  # Bounded: an interrupted run stops within seconds; one that does not is killed.
  local tries=0
  while [ $tries -lt 300 ]; do
    case "$(ps -o stat= -p $pid 2> /dev/null)" in "" | Z*) break ;; esac
    sleep 0.2
    tries=$((tries + 1))
  done
  [ $tries -lt 300 ] || { echo "bench.sh: $name did not stop within 60 s of SIGINT; killing it" >&2; kill -KILL $pid; }
  wait $pid
  echo $? > "$out/$name.status"
  trap - EXIT INT TERM HUP
}

echo "== 2. lockstep by robot count (distributed: steady state; in-process: two durations, per step = their difference)"
for n in 5 20 50 64 100 256; do
  case $n in 5) d=1 ;; 20) d=0.5 ;; 50|64) d=0.2 ;; *) d=0.1 ;; esac
  # Long enough never to end before its window: the run is interrupted after it.
  steady "n$n-distributed" $((n < 100 ? 2000 : 300)) -n $n --duration 100000
  # In-process runs 10x the simulated time: short ones are all start-up and noise.
  run "n$n-in-process-1" -n $n --duration "$(awk "BEGIN{print 10 * $d}")" --in-process
  run "n$n-in-process-2" -n $n --duration "$(awk "BEGIN{print 20 * $d}")" --in-process
done

echo "== 3. real time at speed 1, n = 256, control period 0.05 s"
# The ring's default speed bound (20 m/s) and max_age (0.015 s) are for lockstep at its
# step: at a 0.05 s hold the proximity range could not see such a disc coming, and every
# reading in real time is older than 0.015 s. 5 m/s and 0.1 s fit the hold.
rt_args=(-n 256 --clock realtime,speed=1 --law sampled --control-period 0.05 --speed-bound 5 --max-age 0.1 --duration 10)
run realtime-n256 "${rt_args[@]}"
run realtime-n256-step1e-3 "${rt_args[@]}" --set step=0.001
rt_args[3]=realtime,speed=1,answer=reading
run realtime-n256-step1e-3-reading "${rt_args[@]}" --set step=0.001

python3 - "$out" "$paper" "$(nproc)" "$cpus" <<'PY'
import json, os, sys
out, paper, cores, cpus = sys.argv[1], sys.argv[2] == "1", int(sys.argv[3]), sys.argv[4]

def summary(name):
    try:
        return json.load(open(f"{out}/{name}/summary.json"))
    except Exception:
        return None

def counters(name):
    c = {}
    try:
        for line in open(f"{out}/{name}.perf"):
            f = line.strip().split(",")
            if len(f) > 2 and f[0] and f[0][0].isdigit():
                c[f[2]] = float(f[0])
    except OSError:
        pass
    return c

def refusal(name):
    try:
        status = int(open(f"{out}/{name}.status").read())
    except Exception:
        return None
    if status != 2:
        return None
    lines = [l.strip() for l in open(f"{out}/{name}.log") if l.strip()]
    return lines[-1] if lines else "exit 2"

result = {"cores": cores, "cpus": cpus, "wakeup_floor_us": None, "paper": None, "lockstep": []}
try:
    # usecs/op of a pipe round trip: two wake-ups.
    for line in open(f"{out}/floor.txt"):
        if "usecs/op" in line:
            result["wakeup_floor_us"] = float(line.split()[0]) / 2
except OSError:
    pass
if paper:
    a, b = summary("paper-in-process"), summary("paper-distributed")
    if a and b:
        ra, rb = a["steps"] / a["wall_seconds"], b["steps"] / b["wall_seconds"]
        result["paper"] = {
            "in_process": {"wall_s": a["wall_seconds"], "steps_per_s": ra, "robot_steps_per_s": ra * a["n"], "fingerprint": a["fingerprint"]},
            "distributed": {"wall_s": b["wall_seconds"], "steps_per_s": rb, "fingerprint": b["fingerprint"]},
            "ratio": b["wall_seconds"] / a["wall_seconds"],
            "same_fingerprint": a["fingerprint"] == b["fingerprint"],
        }
def collisions(s):
    """True collisions of a run, in robot-steps and robot-intervals together."""
    return sum(v for k, v in s["violations"].items() if k.startswith("collision"))

def steady(name):
    try:
        return json.load(open(f"{out}/{name}.steady"))
    except Exception:
        return {"error": f"no steady-state figures (see {out}/{name}.log)"}

for n in (5, 20, 50, 64, 100, 256):
    name = f"n{n}-distributed"
    row = {"n": n, "mode": "distributed"}
    why, st = refusal(name), steady(name)
    if why:
        row["refused"] = why
    else:
        row.update(st)
        s = summary(name)
        # A summary the launcher wrote without the monitor's checks says no collision
        # because nothing was checked: no figure then.
        if s and "error" not in st and not s["mode"].startswith("distributed (incomplete"):
            # Interrupted after its window: the run so far, checked from ground truth.
            row["collisions"] = collisions(s)
    result["lockstep"].append(row)
    one, two = f"n{n}-in-process-1", f"n{n}-in-process-2"
    row = {"n": n, "mode": "in-process"}
    s1, s2 = summary(one), summary(two)
    if s1 and s2 and s2["steps"] > s1["steps"]:
        steps = s2["steps"] - s1["steps"]
        wall = s2["wall_seconds"] - s1["wall_seconds"]
        row["steps_per_s"] = steps / wall if wall > 0 else None
        c1, c2 = counters(one), counters(two)
        per = lambda k: (c2[k] - c1[k]) / steps if k in c1 and k in c2 else None
        cpu = per("task-clock")
        row["cpu_s_per_step"] = cpu / 1e3 if cpu is not None else None
        row["context_switches_per_step"] = per("context-switches")
        row["syscalls_per_step"] = per("raw_syscalls:sys_enter")
        row["verdicts"] = [s1["verdict"], s2["verdict"]]
        row["collisions"] = collisions(s2)
    else:
        row["error"] = "no summary (see the .log files)"
    result["lockstep"].append(row)
result["realtime"] = []
for name, step in (("realtime-n256", 1e-4), ("realtime-n256-step1e-3", 1e-3), ("realtime-n256-step1e-3-reading", 1e-3)):
    rt = summary(name)
    if not (rt and rt.get("timing")):
        result["realtime"].append({"run": name, "step": step, "error": f"no timing (see {out}/{name}.log)"})
        continue
    t = rt["timing"]
    misses = sum(r["deadline_misses"] for r in t["robots"])
    periods = sum(r["periods"] for r in t["robots"])
    result["realtime"].append({
        "run": name, "n": rt["n"], "step": step, "speed": t["speed"], "control_period": t["control_period"], "answer": t.get("answer", "timer"),
        "deadline_misses": misses, "periods": periods, "miss_share": misses / periods if periods else None,
        "latency_wall_ms": t["latency_wall_ms"], "tick_lateness_ms": t["tick_lateness_ms"],
        "wall_s": rt["wall_seconds"], "verdict": rt["verdict"],
    })
json.dump(result, open(f"{out}/bench.json", "w"), indent=2)

print(f"machine: {cores} cores; processes on CPUs: {cpus}")
if result["wakeup_floor_us"]:
    print(f'wake-up floor: {result["wakeup_floor_us"]:.2f} us (same core, pipe; a lockstep step makes n + 1)')
if result["paper"]:
    p = result["paper"]
    print(f'paper run in-process: {p["in_process"]["wall_s"]:.2f} s, {p["in_process"]["steps_per_s"]:.0f} steps/s ({p["in_process"]["robot_steps_per_s"] / 1e6:.2f} M robot-steps/s)')
    print(f'paper run distributed: {p["distributed"]["wall_s"]:.2f} s, {p["distributed"]["steps_per_s"]:.0f} steps/s; {p["ratio"]:.1f}x in-process; same fingerprint: {p["same_fingerprint"]}')
fmt = lambda x, f: "-" if x is None else format(x, f)
print(f'{"n":>4} {"mode":<12} {"steps/s":>10} {"CPU us/step":>12} {"ctx sw/step":>12} {"syscalls/step":>14} {"collisions":>11}')
for r in result["lockstep"]:
    if "refused" in r or "error" in r:
        print(f'{r["n"]:>4} {r["mode"]:<12} {r.get("refused") or r.get("error")}')
    else:
        cpu = r["cpu_s_per_step"] * 1e6 if r["cpu_s_per_step"] is not None else None
        print(f'{r["n"]:>4} {r["mode"]:<12} {fmt(r["steps_per_s"], ".0f"):>10} {fmt(cpu, ".1f"):>12} {fmt(r["context_switches_per_step"], ".2f"):>12} {fmt(r["syscalls_per_step"], ".1f"):>14} {fmt(r.get("collisions"), "d"):>11}')
q = lambda x: f'p50 {x["p50"]:.2f} / p99 {x["p99"]:.2f} / max {x["max"]:.2f} ms'
for r in result["realtime"]:
    if "error" in r:
        print(f'real time n = 256, step {r["step"]} s: {r["error"]}')
        continue
    share = "-" if r["miss_share"] is None else f'{100 * r["miss_share"]:.2f}%'
    print(f'real time n = {r["n"]}, step {r["step"]} s, speed {r["speed"]}, period {r["control_period"]} s, answer={r["answer"]}: deadline misses {r["deadline_misses"]} of {r["periods"]} ({share}); '
          f'latency {q(r["latency_wall_ms"])} (wall); world tick lateness {q(r["tick_lateness_ms"])}; verdict {r["verdict"]}')
print(f"bench.json and run directories: {out}")
PY
