#!/usr/bin/env bash
# Robustness to imperfect sensors (docs/guide/sensors-and-motors.md): Section IV (200 s) and
# the generated 20-robot ring (60 s) in-process, with the paper's law at its 1e-4 s step
# and the sampled-data law at a 1e-2 s control period, over a grid of `[sensing]` levels:
# position noise (m, sd per component), compass noise (rad), dropout, each alone and the
# three together ("all three": 0.02 m, 0.01 rad, 0.05); then real motors (`[actuation]`:
# a 50 ms lag, a 2 m/s^2 acceleration limit, both, both with the three sensor errors, the
# lag with a proximity sensor that misses 5% of the discs) for
# the sampled-data law, with V = 5 m/s and a proximity range of 3 m (Section IV) or 2 m
# (the ring; its densest reading must fit): a robot that needs time to stop must see
# that far; and between them the funnel's limit (14) under all three sensor errors, as a
# share of the room the hard angle bounds leave, to find how wide it has to be. One
# table row per run from its summary.json (collisions, clearances, the filter's work, the
# paper's constraints, the verdict), and a figure per part (sweep-*.svg and .png in the
# output directory, from `enclose-monitor --sweep-plot`).
#
#   scripts/noise.sh [--quick] [--only sensing|funnel|motors] [--out DIR]
#
# --quick: Section IV only, 30 s (a few minutes). In full about 10 minutes on 2 cores
# after the build (9 on this machine), most of it the acceleration-limited rows (the
# filter's search) and the paper's law at its 1e-4 s step.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out="" quick=0 only=
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1; shift ;;
    --only)
      only="${2:?--only needs sensing, funnel or motors}"
      case "$only" in sensing|funnel|motors) ;; *) echo "noise.sh: --only takes sensing, funnel or motors, not '$only'" >&2; exit 2 ;; esac
      shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "noise.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" noise
inproc() { "$bin/enclose-launch" --in-process "$@" > /dev/null 2>&1; }
# law BASE LAW: BASE with the law, at a 1e-2 s period for the sampled one.
law() {
  if [ "$2" = sampled ]; then
    sed -e 's/^step = 0.0001$/step = 0.0001\ncontrol_period = 0.01/' -e 's/^law = "paper"$/law = "sampled"/' "$1"
  else
    cat "$1"
  fi
}

"$bin/enclose-world" --print-default-scenario > "$out/paper.toml"
"$bin/enclose-world" -n 20 --duration 60 --print-scenario > "$out/ring-20.toml"
bases="paper ring-20" duration=()
[ $quick = 1 ] && bases="paper" duration=(--duration 30)
levels=(
  "exact|"
  "pos 0.005|position_noise = 0.005"
  "pos 0.02|position_noise = 0.02"
  "pos 0.05|position_noise = 0.05"
  "compass 0.01|heading_noise = 0.01"
  "dropout 0.05|dropout = 0.05"
  "dropout 0.2|dropout = 0.2"
  "all three|position_noise = 0.02\nheading_noise = 0.01\ndropout = 0.05"
)
row_header
# plot FILE TITLE LABEL=DIR...: the sweep's figure (FILE.svg and .png) from its runs.
plot() {
  local file=$1 title=$2
  shift 2
  "$bin/enclose-monitor" --sweep-plot "$file" --sweep-title "$title" "${@/#/--sweep-run=}" > /dev/null || echo "noise.sh: no figure $file" >&2
}
title() { case "$1" in paper) echo "Section IV" ;; *) echo "20-robot ring" ;; esac; }
[ -n "$only" ] && [ "$only" != sensing ] || for base in $bases; do
  for l in paper sampled; do
    runs=()
    for level in "${levels[@]}"; do
      label=${level%%|*} table=${level#*|}
      name="$base-$l-${label//[ .+:,]/_}"
      { law "$out/$base.toml" "$l"; [ -n "$table" ] && printf '\n[sensing]\n%b\nseed = 1\n' "$table"; } > "$out/$name.toml"
      inproc --scenario "$out/$name.toml" "${duration[@]}" --out "$out/$name" --run "noise-$name"
      row "$base, $l, $label" "$out/$name"
      runs+=("$label=$out/$name")
    done
    plot "$out/sweep-$base-$l.svg" "$(title "$base"), $l law: sensor noise" "${runs[@]}"
  done
done
# LABEL|SENSING|ACTUATION|W: W is [safety] obstacle_speed_bound (none: the obstacles and
# the target are planned against at V like every disc).
motors=(
  "lag 0.05 s, obstacles at V||lag = 0.05|"
  "lag 0.05 s||lag = 0.05|0.7"
  "2 m/s^2||max_accel = 2.0|0.7"
  "lag + 2 m/s^2||lag = 0.05\nmax_accel = 2.0|0.7"
  "lag + 2 m/s^2 + all three|position_noise = 0.02\nheading_noise = 0.01\ndropout = 0.05|lag = 0.05\nmax_accel = 2.0|0.7"
  "lag 0.05 s + proximity dropout 0.05|proximity_dropout = 0.05|lag = 0.05|0.7"
)
# The funnel's limit (14) at "all three" of the sensor errors, sampled law: the narrowest
# funnel a robot keeps under that noise, as a share of the room the hard bounds (13)
# leave (min(alpha_des - alpha_lo, alpha_hi - alpha_des)); "paper" is the scenario's own.
[ -n "$only" ] && [ "$only" != funnel ] || for base in $bases; do
  room=$(awk -F' = ' '$1 == "angle_min" { lo = $2 } $1 == "angle_max" { hi = $2 } $1 == "desired_angle" { d = $2 }
    END { r = d - lo; if (hi - d < r) r = hi - d; print r }' "$out/$base.toml")
  runs=()
  for share in paper 0.25 0.5 0.75 0.95; do
    name="$base-funnel-${share//./_}"
    label="limit $share"
    {
      if [ $share = paper ]; then
        label="limit $(awk -F' = ' '/^\[funnel\]$/ { f = 1 } f && $1 == "limit" { printf "%.6f", $2; exit }' "$out/$base.toml") rad (paper)"
        law "$out/$base.toml" sampled
      else
        limit=$(awk -v r="$room" -v s="$share" 'BEGIN { printf "%.6f", r * s }')
        label="limit $limit rad"
        law "$out/$base.toml" sampled | sed "/^\[funnel\]$/,/^$/s/^limit = .*/limit = $limit/"
      fi
      printf '\n[sensing]\nposition_noise = 0.02\nheading_noise = 0.01\ndropout = 0.05\nseed = 1\n'
    } > "$out/$name.toml"
    inproc --scenario "$out/$name.toml" "${duration[@]}" --out "$out/$name" --run "noise-$name"
    row "$base, sampled, all three, $label" "$out/$name"
    runs+=("$label=$out/$name")
  done
  plot "$out/sweep-$base-funnel.svg" "$(title "$base"), sampled law, 0.02 m + 0.01 rad + 0.05: funnel limit" "${runs[@]}"
done
[ -n "$only" ] && [ "$only" != motors ] || for base in $bases; do
  range=3.0
  [ "$base" = ring-20 ] && range=2.0
  runs=()
  for level in "${motors[@]}"; do
    IFS='|' read -r label sensing actuation slow <<< "$level"
    name="$base-motors-${label//[ .+:,^\/]/_}"
    {
      law "$out/$base.toml" sampled | sed -e "s/^proximity_range = .*/proximity_range = $range/" \
        -e "${slow:+/^\[safety\]\$/a obstacle_speed_bound = $slow}"
      [ -n "$sensing" ] && printf '\n[sensing]\n%b\nseed = 1\n' "$sensing"
      printf '\n[actuation]\n%b\nseed = 1\n' "$actuation"
    } > "$out/$name.toml"
    inproc --scenario "$out/$name.toml" "${duration[@]}" --speed-bound 5 --out "$out/$name" --run "noise-$name"
    row "$base, sampled V 5${slow:+ W $slow} range $range, $label" "$out/$name"
    runs+=("$label${slow:+, W $slow}=$out/$name")
  done
  plot "$out/sweep-$base-motors.svg" "$(title "$base"), sampled law, V 5 m/s, range $range m: motors" "${runs[@]}"
done
echo "run directories: $out"
