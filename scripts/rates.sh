#!/usr/bin/env bash
# Control rates (docs/design.md, "Control rates"): Section IV (200 s) and the generated 20-robot ring
# (60 s) in-process at control periods of 1e-4, 1e-3, 1e-2 and 3e-2 s (step 1e-4 s), with
# the paper's law and the sampled-data law; the smallest funnel limit each law holds at
# 1e-2 s; and Section IV distributed at 1e-3 s against its in-process fingerprint.
#
#   scripts/rates.sh [--out DIR]
#
# One table row per run from its summary.json; about 8 minutes on 2 cores.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "rates.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
. "$repo/scripts/lib/prelude.sh" rates
inproc() { "$bin/enclose-launch" --in-process "$@" > /dev/null 2>&1; }

row_header
for base in paper ring-20; do
  # Section IV (the default) or the generated 20-robot ring of 60 s.
  scenario=(); [ "$base" = ring-20 ] && scenario=(-n 20 --duration 60)
  for law in paper sampled; do
    for cp in 0.0001 0.001 0.01 0.03; do
      name="$base-$law-$cp"
      inproc "${scenario[@]}" --set control_period="$cp" --set gains.law="$law" --out "$out/$name" --run "rates-${name//./}"
      row "$base, $law, $cp s" "$out/$name"
    done
  done
done

# The smallest funnel limit that holds at 1e-2 s: no (14) violation after the first 10 s.
for law in paper sampled; do
  for limit in 0.18 0.1 0.05 0.02 0.01 0.005 0.002 0.001 0.0005 0.0002 0.0001 0.00001 0.000001; do
    name="limit-$law-$limit"
    inproc --set control_period=0.01 --set gains.law="$law" --set funnel.limit="$limit" --out "$out/$name" --run "rates-${name//./}"
    [ $? = 2 ] && continue # a limit validation refuses: no row
    row "Section IV, $law, 1e-2 s, limit $limit" "$out/$name"
  done
done

start=$(date +%s.%N)
"$repo/scripts/launch_swarm.sh" --set control_period=0.001 --out "$out/distributed" > "$out/distributed.log" 2>&1
end=$(date +%s.%N)
row "Section IV distributed, paper, 1e-3 s" "$out/distributed"
echo "  distributed at 1e-3 s: $(awk "BEGIN{printf \"%.1f\", $end - $start}") s of wall time in all; fingerprint $(fingerprint "$out/distributed")"
echo "  in-process  at 1e-3 s: fingerprint $(fingerprint "$out/paper-paper-0.001")"
echo "run directories: $out"
