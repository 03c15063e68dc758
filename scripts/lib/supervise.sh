# Supervision and chaos for scripts/launch_swarm.sh (sourced; uses its variables:
# bin, out, run, robots, pin, pids, world_pid, monitor_pid).
#
# --chaos SPEC  comma-separated, times in simulated seconds:
#   kill-every=S   kill (SIGKILL) one process every S seconds
#   down=S         restart it S seconds after the kill (default 2); for the world these
#                  are wall seconds, since simulated time stands still while it is down
#   seed=N         seed of the victim choice (default 1)
#   until=S        no kill at or after S seconds (default: down seconds before the end),
#                  to watch the swarm settle after the last fault
#   target=T       agents (a random robot, default), monitor, world, agent-I (that
#                  robot), or any (a random agent, the world or the monitor)
# A killed world is restarted with --resume: it goes on from its latest snapshot.
# --restart POLICY  no (default) | on-failure[,max=N][,backoff=S]  (backoff in wall seconds)
#   restarts an agent, the monitor or the world (with --resume) that exits non-zero or
#   dies by a signal it was not sent by the chaos schedule.
# Every kill and restart is appended to $out/chaos.jsonl; the monitor copies them into
# summary.json ("chaos_events").

chaos_every="" chaos_down=2 chaos_seed=1 chaos_target=agents chaos_until=""
restart_policy=no restart_max=5 restart_backoff=1
declare -A agent_pid=() restarts=() given_up=() exit_status=()
sleeper=""   # PID of a backoff sleep in progress

spec_error() { echo "launch_swarm.sh: $1" >&2; exit 2; }

number() { [[ "$2" =~ ^[0-9]+([.][0-9]+)?$ ]] || spec_error "$1 needs a number of seconds, got '$2'"; }

parse_chaos() {
  local item key value
  IFS=',' read -ra items <<< "$1"
  for item in "${items[@]}"; do
    key=${item%%=*}; value=${item#*=}
    case "$key" in
      kill-every) number kill-every "${value%s}"; chaos_every=${value%s} ;;
      down) number down "${value%s}"; chaos_down=${value%s} ;;
      until) number until "${value%s}"; chaos_until=${value%s} ;;
      seed) [[ "$value" =~ ^[0-9]+$ ]] || spec_error "seed must be a whole number, got '$value'"; chaos_seed=$value ;;
      target)
        [[ "$value" =~ ^(agents|monitor|world|any|agent-[1-9][0-9]*)$ ]] ||
          spec_error "--chaos target must be agents, monitor, world, any or agent-I, got '$value'"
        chaos_target=$value ;;
      *) spec_error "unknown --chaos item '$item' (kill-every=S,down=S,seed=N,target=T,until=S)" ;;
    esac
  done
  [ -n "$chaos_every" ] || spec_error "--chaos needs kill-every=S"
}

# check_chaos_target N: a target=agent-I names one of the scenario's N robots.
check_chaos_target() {
  case "$chaos_target" in
    agent-*) [ "${chaos_target#agent-}" -le "$1" ] ||
      spec_error "--chaos target=$chaos_target: the scenario has $1 robots (agent-1 to agent-$1)" ;;
  esac
}

parse_restart() {
  local item key value
  IFS=',' read -ra items <<< "$1"
  case "${items[0]}" in
    no) restart_policy=no; return ;;
    on-failure) restart_policy=on-failure ;;
    *) spec_error "--restart must be 'no' or 'on-failure[,max=N][,backoff=S]', got '$1'" ;;
  esac
  for item in "${items[@]:1}"; do
    key=${item%%=*}; value=${item#*=}
    case "$key" in
      max) [[ "$value" =~ ^[0-9]+$ ]] || spec_error "--restart max must be a whole number"; restart_max=$value ;;
      backoff) number backoff "${value%s}"; restart_backoff=${value%s} ;;
      *) spec_error "unknown --restart item '$item'" ;;
    esac
  done
}

# log_event KIND PROCESS DETAIL: one JSON line with the simulated and wall time.
log_event() {
  printf '{"event":"%s","process":"%s","t":%s,"wall":%s,"detail":"%s"}\n' \
    "$1" "$2" "$(sim_time)" "$(date +%s.%N)" "$3" >> "$out/chaos.jsonl"
}

# The world's status file: "<step> <simulated time> running|finished".
sim_time() { local s t r; if read -r s t r 2>/dev/null < "$out/status"; then echo "${t:-0}"; else echo 0; fi; }
run_finished() { local s t r; read -r s t r 2>/dev/null < "$out/status" && [ "$r" = finished ]; }

at_or_after() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a >= b) }'; }

start_agent() {
  "${pin[@]}" "$bin/enclose-agent" --robot "$1" --run "$run" --run-dir "$out" 2>>"$out/logs/agent-$1.stderr" &
  agent_pid[$1]=$!; pids+=($!)
}

# child_running PID: PID is one of the run's processes, not yet reaped, and alive (a
# reaped PID may have been reused by another process).
child_running() {
  local p
  for p in "${pids[@]}"; do [ "$p" = "$1" ] && { kill -0 "$1" 2>/dev/null; return; }; done
  return 1
}

# reap PID: waits for a process known to have ended, keeps its exit status in
# exit_status[PID] and drops it from pids (so no later signal can reach a reused PID).
reap() {
  local pid=$1 status keep=() p
  wait "$pid" 2>/dev/null; status=$?
  exit_status[$pid]=$status
  for p in "${pids[@]}"; do [ "$p" != "$pid" ] && keep+=("$p"); done
  pids=("${keep[@]}")
  return "$status"
}

# The scenario's duration (simulated seconds), from the scenario file of the run.
run_duration() { awk -F' *= *' '$1 == "duration" { print $2; exit }' "$out/scenario.toml"; }

# start_world [--resume]
start_world() {
  "${pin[@]}" "$bin/enclose-world" "${world_args[@]}" "$@" &
  world_pid=$!; pids+=($world_pid)
}

start_monitor() {
  "${pin[@]}" "$bin/enclose-monitor" --run "$run" --run-dir "$out" 2>>"$out/logs/monitor.stderr" &
  monitor_pid=$!; pids+=($monitor_pid)
}

# pick_victim: sets down_name to the process the chaos schedule kills next. (Not a
# $(...) function: a subshell reseeds RANDOM and the seed would not reproduce the run.)
pick_victim() {
  local pick
  case "$chaos_target" in
    agents) down_name="agent-$(( RANDOM % robots + 1 ))" ;;
    any)
      pick=$(( RANDOM % (robots + 2) ))
      case $pick in 0) down_name=world ;; 1) down_name=monitor ;; *) down_name="agent-$(( pick - 1 ))" ;; esac ;;
    *) down_name=$chaos_target ;;
  esac
}

pid_of() {
  case "$1" in
    world) echo "$world_pid" ;;
    monitor) echo "$monitor_pid" ;;
    *) echo "${agent_pid[${1#agent-}]}" ;;
  esac
}

restart_process() {
  case "$1" in
    # A world that died before writing its first snapshot starts the run afresh.
    world) if [ -f "$out/world-snapshot.bin" ]; then start_world --resume; else start_world; fi ;;
    monitor) start_monitor ;;
    *) start_agent "${1#agent-}" ;;
  esac
}

now() { date +%s.%N; }

# supervise: runs until the world ends the run (its exit status goes into world_status),
# applying the chaos schedule and the restart policy.
supervise() {
  local next_kill="$chaos_every" down_name="" back_at="" back_wall="" name pid status t last_kill
  RANDOM=$chaos_seed
  world_status=""
  # No kill the victim could not come back from before the run ends, nor after until=S.
  last_kill=$(awk -v d="$(run_duration)" -v b="$chaos_down" -v u="$chaos_until" \
    'BEGIN { l = d - b; if (u != "" && u + 0 < l) l = u; printf "%.6f", l }')
  while [ -z "$world_status" ]; do
    t=$(sim_time)
    if [ -n "$chaos_every" ] && [ -z "$down_name" ] && at_or_after "$t" "$next_kill" && ! run_finished; then
      if at_or_after "$t" "$last_kill"; then
        next_kill=1e300
        continue
      fi
      pick_victim
      if [ -n "${given_up[$down_name]:-}" ]; then
        # It exited and is not restarted: its PID may belong to another process by now.
        log_event skip "$down_name" "not running (exited, not restarted); no kill"
        down_name=""
        next_kill=$(awk -v a="$next_kill" -v b="$chaos_every" 'BEGIN { print a + b }')
        continue
      fi
      pid=$(pid_of "$down_name")
      if child_running "$pid"; then kill -KILL "$pid" 2>/dev/null; reap "$pid"; fi
      log_event kill "$down_name" "SIGKILL by the chaos schedule"
      back_at=$(awk -v a="$t" -v b="$chaos_down" 'BEGIN { print a + b }')
      back_wall=$(awk -v a="$(now)" -v b="$chaos_down" 'BEGIN { printf "%.6f", a + b }')
      next_kill=$(awk -v a="$next_kill" -v b="$chaos_every" 'BEGIN { print a + b }')
    fi
    if [ -n "$down_name" ] && { { [ "$down_name" = world ] && at_or_after "$(now)" "$back_wall"; } ||
                                { [ "$down_name" != world ] && at_or_after "$t" "$back_at"; }; }; then
      restart_process "$down_name"; log_event restart "$down_name" "chaos schedule"
      down_name=""
    fi
    for name in world monitor $(for i in "${!agent_pid[@]}"; do echo "agent-$i"; done); do
      [ "$name" = "$down_name" ] && continue
      [ -n "${given_up[$name]:-}" ] && continue
      pid=$(pid_of "$name")
      kill -0 "$pid" 2>/dev/null && continue
      reap "$pid"; status=$?
      if [ "$name" = world ] && { [ "$status" = 0 ] || [ "$restart_policy" != on-failure ]; }; then
        world_status=$status; break
      fi
      # An agent's 0 is the end of the run; anything else without a policy is recorded.
      [ "$status" = 0 ] && { given_up[$name]=1; continue; }
      if [ "$restart_policy" != on-failure ]; then
        log_event exited "$name" "exit status $status; not restarted (--restart no)"
        given_up[$name]=1
        continue
      fi
      restarts[$name]=$(( ${restarts[$name]:-0} + 1 ))
      if [ "${restarts[$name]}" -gt "$restart_max" ]; then
        log_event gave-up "$name" "exit status $status; restart limit $restart_max reached"
        given_up[$name]=1
        [ "$name" = world ] && { world_status=$status; break; }
        continue
      fi
      # In the background, so that a Ctrl-C during the backoff is handled at once.
      sleep "$restart_backoff" & sleeper=$!
      wait "$sleeper"; sleeper=""
      restart_process "$name"; log_event restart "$name" "exit status $status (restart ${restarts[$name]} of $restart_max)"
    done
    sleep 0.02
  done
}
