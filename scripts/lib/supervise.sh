# Supervision and chaos for scripts/launch_swarm.sh (sourced; uses its variables:
# bin, out, run, robots, pin, pids, world_pid, monitor_pid).
#
# --chaos SPEC  comma-separated, times in simulated seconds:
#   kill-every=S   kill (SIGKILL) one process every S seconds
#   down=S         restart it S seconds after the kill (default 2)
#   seed=N         seed of the victim choice (default 1)
#   target=T       agents (a random robot, default), monitor, or agent-I (that robot)
# --restart POLICY  no (default) | on-failure[,max=N][,backoff=S]  (backoff in wall seconds)
#   restarts an agent or the monitor that exits non-zero or dies by a signal it was not
#   sent by the chaos schedule.
# Every kill and restart is appended to $out/chaos.jsonl; the monitor copies them into
# summary.json ("chaos_events").

chaos_every="" chaos_down=2 chaos_seed=1 chaos_target=agents
restart_policy=no restart_max=5 restart_backoff=1
declare -A agent_pid=() restarts=() given_up=()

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
      seed) [[ "$value" =~ ^[0-9]+$ ]] || spec_error "seed must be a whole number, got '$value'"; chaos_seed=$value ;;
      target)
        case "$value" in
          agents|monitor|agent-[0-9]*) chaos_target=$value ;;
          world) spec_error "--chaos target=world: killing the world is not supported yet (no snapshot/resume)" ;;
          *) spec_error "--chaos target must be agents, monitor or agent-I, got '$value'" ;;
        esac ;;
      *) spec_error "unknown --chaos item '$item' (kill-every=S,down=S,seed=N,target=T)" ;;
    esac
  done
  [ -n "$chaos_every" ] || spec_error "--chaos needs kill-every=S"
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

sim_time() { local s t; if read -r s t 2>/dev/null < "$out/status"; then echo "${t:-0}"; else echo 0; fi; }

at_or_after() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a >= b) }'; }

start_agent() {
  "${pin[@]}" "$bin/enclose-agent" --robot "$1" --run "$run" --run-dir "$out" 2>>"$out/logs/agent-$1.stderr" &
  agent_pid[$1]=$!; pids+=($!)
}

start_monitor() {
  "${pin[@]}" "$bin/enclose-monitor" --run "$run" --run-dir "$out" 2>>"$out/logs/monitor.stderr" &
  monitor_pid=$!; pids+=($monitor_pid)
}

# victim: the process name the chaos schedule kills next.
victim() {
  case "$chaos_target" in
    agents) echo "agent-$(( RANDOM % robots + 1 ))" ;;
    *) echo "$chaos_target" ;;
  esac
}

pid_of() { if [ "$1" = monitor ]; then echo "$monitor_pid"; else echo "${agent_pid[${1#agent-}]}"; fi; }

restart_process() { if [ "$1" = monitor ]; then start_monitor; else start_agent "${1#agent-}"; fi; }

# supervise: runs until the world exits, applying the chaos schedule and restart policy.
supervise() {
  local next_kill="$chaos_every" down_name="" back_at="" name pid status
  RANDOM=$chaos_seed
  while kill -0 "$world_pid" 2>/dev/null; do
    local t; t=$(sim_time)
    if [ -n "$chaos_every" ] && [ -z "$down_name" ] && at_or_after "$t" "$next_kill"; then
      down_name=$(victim); pid=$(pid_of "$down_name")
      kill -KILL "$pid" 2>/dev/null; wait "$pid" 2>/dev/null
      log_event kill "$down_name" "SIGKILL by the chaos schedule"
      back_at=$(awk -v a="$t" -v b="$chaos_down" 'BEGIN { print a + b }')
      next_kill=$(awk -v a="$next_kill" -v b="$chaos_every" 'BEGIN { print a + b }')
    fi
    if [ -n "$down_name" ] && at_or_after "$t" "$back_at"; then
      restart_process "$down_name"; log_event restart "$down_name" "chaos schedule"
      down_name=""
    fi
    if [ "$restart_policy" = on-failure ]; then
      for name in monitor $(for i in "${!agent_pid[@]}"; do echo "agent-$i"; done); do
        [ "$name" = "$down_name" ] && continue
        [ -n "${given_up[$name]:-}" ] && continue
        pid=$(pid_of "$name")
        kill -0 "$pid" 2>/dev/null && continue
        wait "$pid" 2>/dev/null; status=$?
        [ "$status" = 0 ] && continue
        restarts[$name]=$(( ${restarts[$name]:-0} + 1 ))
        if [ "${restarts[$name]}" -gt "$restart_max" ]; then
          log_event gave-up "$name" "exit status $status; restart limit $restart_max reached"
          given_up[$name]=1
          continue
        fi
        sleep "$restart_backoff"
        restart_process "$name"; log_event restart "$name" "exit status $status (restart ${restarts[$name]} of $restart_max)"
      done
    fi
    sleep 0.02
  done
}
