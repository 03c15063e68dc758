#!/usr/bin/env bash
# Runs an enclose swarm: one world, one monitor and n agent processes over iceoryx2
# (or everything in one process with --in-process), then prints the run's summary.
#
#   scripts/launch_swarm.sh [-n N] [--scenario FILE] [--duration SECONDS] [--out DIR]
#                           [--in-process] [--run NAME] [--cpus LIST|all]
#                           [--chaos SPEC] [--restart POLICY] [--fallback stop|hold]
#
# Without arguments: the paper's Section IV (5 robots, 200 s, dt = 1e-4 s), distributed.
# --cpus: CPUs the processes share (taskset list, default 0). On this 2-core VM a
# cross-core wake-up costs ~40 us, so the lockstep runs 2-3x faster on one core.
# --chaos kill-every=10s,down=2s,seed=7[,target=agents|monitor|world|any|agent-I][,until=S]
# kills and restarts processes on a schedule in simulated seconds (a killed world
# resumes from its snapshot); --restart on-failure,max=5,backoff=1s restarts processes
# that die unexpectedly (see scripts/lib/supervise.sh).
# Exit status: 0 when the run kept every constraint of the paper, 1 when it did not,
# 2 on bad input, other non-zero on a failed process.
set -uo pipefail

usage() { sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; }

repo=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=lib/supervise.sh
source "$repo/scripts/lib/supervise.sh"
n="" scenario="" duration="" out="" in_process=0 run="" cpus=0 world_extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    -n) n="${2:?-n needs a number}"; shift 2 ;;
    --scenario) scenario="${2:?--scenario needs a file}"; shift 2 ;;
    --duration) duration="${2:?--duration needs seconds}"; shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --run) run="${2:?--run needs a name}"; shift 2 ;;
    --in-process) in_process=1; shift ;;
    --cpus) cpus="${2:?--cpus needs a CPU list or 'all'}"; shift 2 ;;
    --fallback) world_extra+=(--fallback "${2:?--fallback needs stop or hold}"); shift 2 ;;
    --chaos) parse_chaos "${2:?--chaos needs a spec}"; shift 2 ;;
    --restart) parse_restart "${2:?--restart needs a policy}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "launch_swarm.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
if [ -n "$n" ] && ! [[ "$n" =~ ^[0-9]+$ ]]; then
  echo "launch_swarm.sh: -n must be a whole number, got '$n'" >&2; exit 2
fi
if [ $in_process = 1 ] && { [ -n "$chaos_every" ] || [ "$restart_policy" != no ]; }; then
  echo "launch_swarm.sh: --chaos and --restart need the distributed mode (not --in-process)" >&2; exit 2
fi
if [ -n "$scenario" ] && [ ! -f "$scenario" ]; then
  echo "launch_swarm.sh: scenario file '$scenario' does not exist" >&2; exit 2
fi

bin="$repo/target/release"
pin=()
if [ "$cpus" != all ] && command -v taskset >/dev/null 2>&1; then
  pin=(taskset -c "$cpus")
fi
if ! (cd "$repo" && cargo build --release --quiet --bins); then
  echo "launch_swarm.sh: build failed" >&2; exit 1
fi

stamp=$(date +%Y%m%d-%H%M%S)
run=${run:-enclose-$stamp-$$}
out=${out:-$repo/runs/$stamp-$run}
mkdir -p "$out/logs" || exit 1
out=$(cd "$out" && pwd)
# A reused --out directory: what a previous run left would steer this one (the chaos
# schedule reads status; a restarted world resumes from the snapshot).
rm -f "$out/status" "$out/chaos.jsonl" "$out/world-snapshot.bin"

world_args=(--run "$run" --run-dir "$out" --progress "${world_extra[@]}")
[ -n "$scenario" ] && world_args+=(--scenario "$scenario")
[ -n "$n" ] && [ -z "$scenario" ] && world_args+=(-n "$n")
[ -n "$duration" ] && world_args+=(--duration "$duration")

# Validate (and learn n) before starting anything: bad input stops here with status 2.
mode_flag=(); [ $in_process = 1 ] && mode_flag=(--in-process)
if ! "$bin/enclose-world" "${world_args[@]}" "${mode_flag[@]}" --print-scenario > "$out/scenario.toml"; then
  exit 2
fi
robots=$(grep -c '^\[\[robots\]\]' "$out/scenario.toml")
check_chaos_target "$robots"

pids=()
# wait_gone TENTHS PID...: waits up to TENTHS tenths of a second for every PID to exit.
wait_gone() {
  local tenths=$1 pid alive; shift
  for _ in $(seq "$tenths"); do
    alive=0
    for pid in "$@"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && return 0
    sleep 0.1
  done
  return 1
}
stop_all() {
  # Escalate: SIGTERM (each process ends its wait and writes what it has), then SIGKILL
  # after ${1:-2} s; reap everything so no zombie keeps an iceoryx2 node alive.
  local pid
  [ ${#pids[@]} = 0 ] && return
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null; done
  wait_gone "$(( ${1:-2} * 10 ))" "${pids[@]}"
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null; done
  pids=()
}
# Once every process of the run is gone: remove what iceoryx2 leaves behind for the
# run's file prefix (a 16-byte management segment even after a clean exit).
remove_leftovers() {
  rm -f /dev/shm/iox2_enclose_"${run}"_* 2>/dev/null
  find /tmp/iceoryx2 -name "iox2_enclose_${run}_*" -delete 2>/dev/null
}
interrupted() {
  echo >&2; echo "launch_swarm.sh: interrupted, stopping every process" >&2
  [ -n "$sleeper" ] && kill "$sleeper" 2>/dev/null
  # The world first: it ends the run, so the monitor writes a summary of what was done.
  # (Not a world the chaos schedule killed and reaped: its PID may be reused.)
  if [ -n "${world_pid:-}" ] && child_running "$world_pid"; then
    kill -TERM "$world_pid" 2>/dev/null
    wait_gone 30 "$world_pid" ${monitor_pid:-}
  fi
  stop_all 1
  remove_leftovers
  echo "run directory (partial): $out" >&2
  exit 130
}
trap interrupted INT TERM

if [ $in_process = 1 ]; then
  "$bin/enclose-world" "${world_args[@]}" --in-process &
  world_pid=$!; pids+=($world_pid)
  wait "${pids[0]}"; status=$?
  pids=()
else
  start_monitor
  for i in $(seq 1 "$robots"); do start_agent "$i"; done
  start_world
  supervise
  status=$world_status
  # The world ended the run: the monitor finishes its outputs, the agents exit on the
  # world's end event. Give them a bounded time, then escalate.
  if [ -n "${exit_status[$monitor_pid]:-}" ]; then
    monitor_status=${exit_status[$monitor_pid]}   # reaped by the supervisor already
  elif wait_gone 600 "$monitor_pid"; then
    reap "$monitor_pid"; monitor_status=$?
  else
    echo "launch_swarm.sh: the monitor did not finish within 60 s" >&2; monitor_status=1
  fi
  wait_gone 50 "${pids[@]}"
  stop_all
  [ $status = 0 ] && status=$monitor_status
fi
trap - INT TERM
remove_leftovers

echo
echo "run directory: $out"
if [ -f "$out/summary.json" ]; then
  "$bin/enclose-monitor" --show "$out"; verdict=$?
  [ $status = 0 ] && status=$verdict
else
  echo "no summary.json was written (status $status); see $out/logs/" >&2
  [ $status = 0 ] && status=1
fi
exit $status
