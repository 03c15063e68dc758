#!/usr/bin/env bash
# Robustness to imperfect sensors (docs/guide/sensors-and-motors.md): Section IV (200 s) and
# the generated 20-robot ring (60 s) in-process, with the paper's law at its 1e-4 s step
# and the sampled-data law at a 1e-2 s control period, over a grid of `[sensing]` levels:
# position noise (m, sd per component), compass noise (rad), dropout, each alone and the
# three together ("all three": 0.02 m, 0.01 rad, 0.05); then real motors (`[actuation]`:
# a 50 ms lag, a 2 m/s^2 acceleration limit, both, both with the three sensor errors) for
# the sampled-data law, with V = 5 m/s and a proximity range of 3 m (Section IV) or 2 m
# (the ring; its densest reading must fit): a robot that needs time to stop must see
# that far. One table row per run from its summary.json (collisions, clearances, the
# filter's work, the paper's constraints, the verdict).
#
#   scripts/noise.sh [--quick] [--only sensing|motors] [--out DIR]
#
# --quick: Section IV only, 30 s (about two minutes). In full about 30 minutes on 2
# cores, most of it the ring with the paper's law under 5 cm of noise (over a million
# brakes).
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out="" quick=0 only=
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1; shift ;;
    --only)
      only="${2:?--only needs sensing or motors}"
      case "$only" in sensing|motors) ;; *) echo "noise.sh: --only takes sensing or motors, not '$only'" >&2; exit 2 ;; esac
      shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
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
[ "$only" = motors ] || for base in $bases; do
  for l in paper sampled; do
    for level in "${levels[@]}"; do
      label=${level%%|*} table=${level#*|}
      name="$base-$l-${label//[ .+:,]/_}"
      { law "$out/$base.toml" "$l"; [ -n "$table" ] && printf '\n[sensing]\n%b\nseed = 1\n' "$table"; } > "$out/$name.toml"
      inproc --scenario "$out/$name.toml" "${duration[@]}" --out "$out/$name" --run "noise-$name"
      row "$base, $l, $label" "$out/$name"
    done
  done
done
motors=(
  "lag 0.05 s||lag = 0.05"
  "2 m/s^2||max_accel = 2.0"
  "lag + 2 m/s^2||lag = 0.05\nmax_accel = 2.0"
  "lag + 2 m/s^2 + all three|position_noise = 0.02\nheading_noise = 0.01\ndropout = 0.05|lag = 0.05\nmax_accel = 2.0"
)
[ "$only" = sensing ] || for base in $bases; do
  range=3.0
  [ "$base" = ring-20 ] && range=2.0
  for level in "${motors[@]}"; do
    IFS='|' read -r label sensing actuation <<< "$level"
    name="$base-motors-${label//[ .+:,^\/]/_}"
    {
      law "$out/$base.toml" sampled | sed "s/^proximity_range = .*/proximity_range = $range/"
      [ -n "$sensing" ] && printf '\n[sensing]\n%b\nseed = 1\n' "$sensing"
      printf '\n[actuation]\n%b\nseed = 1\n' "$actuation"
    } > "$out/$name.toml"
    inproc --scenario "$out/$name.toml" "${duration[@]}" --speed-bound 5 --out "$out/$name" --run "noise-$name"
    row "$base, sampled V 5 range $range, $label" "$out/$name"
  done
done
echo "run directories: $out"
