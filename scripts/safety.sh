#!/usr/bin/env bash
# The safety layer's figures (docs/safety-layer.md): one table row per run, from
# each run's summary.json.
#
#   scripts/safety.sh [--quick] [--only SECTIONS] [--out DIR]
#
# Sections (all by default; --only takes a comma-separated list):
#   paper   Section IV in-process with the filter on and off (same fingerprint?)
#   rings   the generated rings -n 5, 20, 50, 100, 256 in-process, lockstep, perfect link
#   steps   Section IV in-process at steps 2e-4, 5e-4, 1e-3 and 1e-2 s
#   link    rings of 20, 100 and 256, sampled law at 0.05 s, in-process under
#           --link delay=10,jitter=3 / loss=0.02 / loss=0.2 (--speed-bound 5
#           --max-age 0.06) and delay=50,jitter=30 (--speed-bound 4 --max-age 0.17)
#   realtime rings of 20, 50 and 100 in real time at speed 1, distributed, sampled law
#           at 0.05 s (--speed-bound 5 --max-age 0.1)
#   bodies  small and fast obstacles, an obstacle aliased by the control period, a
#           12 m/s obstacle through a robot between two 0.5 s steps, robots with small
#           input limits near the target; settings validation refuses are shown as such
#   chaos   Section IV distributed under --chaos kill-every=10s,down=2s,seed=7 with
#           --fallback stop and hold, and kill-every = down (a return and a kill at one
#           gate step) with 20 robots
# --quick shortens every run for a look in a few minutes. Exit status 1 if any run that
# validation accepted with the filter on had a contact of any kind.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
quick=0 out="" only="paper,rings,steps,link,realtime,bodies,chaos"
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1; shift ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --only) only="${2:?--only needs a list of sections}"; shift 2 ;;
    -h|--help) sed -n '2,25p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "safety.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" safety
ring_duration=60 chaos_duration=200 paper_duration=200 link_duration=30 rt_duration=20 body_duration=30
[ $quick = 1 ] && ring_duration=5 chaos_duration=30 paper_duration=20 link_duration=5 rt_duration=5 body_duration=16
on() { case ",$only," in *",$1,"*) return 0 ;; *) return 1 ;; esac; }

row_header
world() { "$bin/enclose-launch" --in-process "$@" > /dev/null 2>&1; }
# refused NAME ARGS...: a setting validation must refuse (exit 2), and its reason.
refused() {
  local name=$1; shift
  local err rc
  err=$("$bin/enclose-launch" --in-process "$@" 2>&1 > /dev/null); rc=$?
  if [ $rc = 2 ]; then
    printf '%-34s refused: %s\n' "$name" "$(printf '%s\n' "$err" | grep -o 'field `[^`]*`' | cut -d'`' -f2 | sort -u | paste -sd, -)"
    printf '%s\n' "$err" | grep -m3 'field `' | sed 's/^ */    /' | cut -c1-220
  else
    printf '%-34s NOT refused (exit %s)\n' "$name" "$rc"; echo "$name" >> "$out/not-refused"
  fi
}
# Run directories whose contacts do not count (the filter was off on purpose).
unfiltered="paper-off tunnel-off"

"$bin/enclose-world" --print-default-scenario > "$out/paper.toml"
unfilter=(--set safety.enabled=false)
if on paper; then
  world --scenario "$out/paper.toml" --duration "$paper_duration" --out "$out/paper" --run safety-paper
  row "Section IV, filter on" "$out/paper"
  world --scenario "$out/paper.toml" "${unfilter[@]}" --duration "$paper_duration" --out "$out/paper-off" --run safety-paper-off
  row "Section IV, filter off" "$out/paper-off"
  on_=$(fingerprint "$out/paper") off_=$(fingerprint "$out/paper-off")
  if [ -n "$on_" ] && [ "$on_" = "$off_" ]; then echo "  fingerprint with the filter on and off: $on_ (equal)"; else echo "  fingerprints differ: on $on_, off $off_"; fi
fi

if on rings; then
  for n in 5 20 50 100 256; do
    world -n "$n" --duration "$ring_duration" --out "$out/ring-$n" --run "safety-ring-$n"
    row "-n $n, ${ring_duration} s" "$out/ring-$n"
  done
fi

if on steps; then
  for step in 0.0002 0.0005 0.001 0.01; do
    world --scenario "$out/paper.toml" --set step="$step" --duration "$paper_duration" --out "$out/step-$step" --run "safety-step-${step/./}"
    row "Section IV, step $step s" "$out/step-$step"
  done
fi

if on link; then
  sampled=(--law sampled --control-period 0.05)
  for n in 20 100 256; do
    for spec in delay=10,jitter=3 loss=0.02 loss=0.2 delay=50,jitter=30; do
      bound=(--speed-bound 5 --max-age 0.06)
      [ "$spec" = delay=50,jitter=30 ] && bound=(--speed-bound 4 --max-age 0.17)
      d="$out/link-$n-${spec//[=,.]/_}"
      world -n "$n" "${sampled[@]}" "${bound[@]}" --link "$spec" --duration "$link_duration" --out "$d" --run "safety-link-$n"
      row "-n $n, --link $spec" "$d"
    done
  done
fi

if on realtime; then
  for n in 20 50 100; do
    d="$out/realtime-$n"
    "$bin/enclose-launch" -n "$n" --clock realtime,speed=1 --law sampled --control-period 0.05 --speed-bound 5 --max-age 0.1 \
      --duration "$rt_duration" --out "$d" --run "safety-rt-$n" > "$d.log" 2>&1
    row "-n $n, real time, speed 1" "$d"
  done
fi

if on bodies; then
  coarse=(--law sampled --control-period 0.1 --speed-bound 5)
  # A disc of 0.1 m at 1.2 m/s across the ring (4 m right of the target, keeping pace).
  { cat "$out/paper.toml"; printf '\n[[obstacles]]\nradius = 0.1\n[obstacles.motion]\nkind = "constant_velocity"\nposition = [9.0, 20.0]\nvelocity = [0.2, -1.2]\n'; } > "$out/small-fast.toml"
  world --scenario "$out/small-fast.toml" "${coarse[@]}" --duration "$body_duration" --out "$out/small-fast" --run safety-small-fast
  row "small fast obstacle, period 0.1 s" "$out/small-fast"
  # A disc whose velocity swings once per hold: sampled at the control period it looks
  # as if it drifted at 1 m/s, while it moves at up to 3.4 m/s (18.3 m/s: refused).
  aliased() { printf '\n[[obstacles]]\nradius = 0.3\n[obstacles.motion]\nkind = "sinusoidal_velocity"\nposition = [8.0, 19.0]\nmean_velocity = [0.2, -1.0]\namplitude = [%s, 0.0]\nangular_frequency = 62.83185307179586\nphase = 0.0\n' "$1"; }
  { cat "$out/paper.toml"; aliased 3.0; } > "$out/aliased.toml"
  world --scenario "$out/aliased.toml" "${coarse[@]}" --duration "$body_duration" --out "$out/aliased" --run safety-aliased
  row "aliased obstacle (3.4 m/s)" "$out/aliased"
  { cat "$out/paper.toml"; aliased 18.0; } > "$out/aliased-fast.toml"
  refused "aliased obstacle (18.3 m/s)" --scenario "$out/aliased-fast.toml" "${coarse[@]}"
  # Tunnelling: 0.5 s steps, a 12 m/s disc across robot 1's place between the steps at
  # 2 and 2.5 s, 3 m clear of it at both.
  { cat "$out/paper.toml"; printf '\n[[obstacles]]\nradius = 0.6\n[obstacles.motion]\nkind = "constant_velocity"\nposition = [-17.8, 7.0]\nvelocity = [12.0, 0.0]\n'; } > "$out/tunnel.toml"
  tunnel=(--scenario "$out/tunnel.toml" --set step=0.5 --set 'robots.*.max_speed=0.3')
  refused "tunnelling, step 0.5 s, filter on" "${tunnel[@]}" --speed-bound 12
  world "${tunnel[@]}" "${unfilter[@]}" --duration 5 --out "$out/tunnel-off" --run safety-tunnel
  row "tunnelling, step 0.5 s, filter off" "$out/tunnel-off"
  # Robots slower than the target, which carries them into its disc; and limits above it.
  refused "robots at 0.1 m/s near the target" --scenario "$out/paper.toml" --set 'robots.*.max_speed=0.1' --set 'robots.*.max_turn_rate=0.5'
  world --scenario "$out/paper.toml" --set 'robots.*.max_speed=1.0' --set 'robots.*.max_turn_rate=5.0' --speed-bound 1.5 --duration "$body_duration" --out "$out/limited" --run safety-limited
  row "robots at 1 m/s near the target" "$out/limited"
fi

if on chaos; then
  for fallback in stop hold; do
    "$repo/scripts/launch_swarm.sh" --duration "$chaos_duration" --chaos kill-every=10s,down=2s,seed=7 --fallback "$fallback" \
      --out "$out/chaos-$fallback" > "$out/chaos-$fallback.log" 2>&1
    row "chaos, --fallback $fallback" "$out/chaos-$fallback"
  done
  "$repo/scripts/launch_swarm.sh" -n 20 --duration "$link_duration" --chaos kill-every=2s,down=2s,seed=3 \
    --out "$out/chaos-same-gate" > "$out/chaos-same-gate.log" 2>&1
  row "-n 20, chaos kill-every = down" "$out/chaos-same-gate"
fi

echo "run directories: $out"
# Every contact of the runs with the filter on: columns 2-5 of their rows.
collided=0
for d in "$out"/*/; do
  case " $unfiltered " in *" $(basename "$d") "*) continue ;; esac
  [ -e "$d/summary.json" ] || continue
  # A row that is not a whole row (an unreadable summary) is a failure, not 0 contacts.
  n=$("$bin/enclose-monitor" --row "$d" | awk -F'\t' 'NF == 19 && $2 $3 $4 $5 ~ /^[0-9]+$/ {print $2 + $3 + $4 + $5}')
  [ -n "$n" ] || { echo "safety.sh: $d: its summary cannot be read" >&2; n=1; }
  collided=$((collided + n))
done
status=0
[ "$collided" = 0 ] || { echo "safety.sh: $collided robot-steps (and robot-intervals between steps) of true collisions" >&2; status=1; }
[ -e "$out/not-refused" ] && { echo "safety.sh: settings validation should refuse were run: $(tr '\n' ' ' < "$out/not-refused")" >&2; status=1; }
exit $status
