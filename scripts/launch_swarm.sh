#!/usr/bin/env bash
# Runs an enclose swarm: builds the binaries (release; honours CARGO_TARGET_DIR) and execs
# enclose-launch, which starts one world, one monitor and n agent processes over iceoryx2
# (or everything in one process with --in-process) and prints the run's summary.
#
#   scripts/launch_swarm.sh [-n N] [--scenario FILE] [--set KEY=VALUE ...] [--duration SECONDS] [--out DIR]
#                           [--in-process] [--run NAME] [--cpus LIST|all] [--mcap] [--live[=PORT]]
#                           [--chaos SPEC] [--restart POLICY] [--fallback stop|hold] [--hosts FILE]
#
# Without arguments: the paper's Section IV (5 robots, 200 s, dt = 1e-4 s), distributed.
# Run directories go under runs/ of the repository unless --out says otherwise.
# `scripts/launch_swarm.sh --help` lists every flag; the README and docs/guide/ explain them.
# Exit status: 0 when the run kept every constraint and no two discs touched, 1 when it
# did not, 2 on bad input, 4 when an output could not be written (a full disk), 130
# when interrupted, other non-zero on a failed process.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
# Build with cargo's progress on the terminal (a cold build takes minutes), only what the
# run needs: the bridge (and its Zenoh, half the cold build) only with --hosts.
. "$repo/scripts/lib/build.sh"
packages=(-p enclose-launch -p enclose-world -p enclose-agent -p enclose-monitor)
for a in "$@"; do
  case "$a" in --hosts | --hosts=*) packages+=(-p enclose-bridge) ;; esac
done
if ! build_bins "${packages[@]}"; then
  echo "launch_swarm.sh: build failed" >&2
  exit 1
fi
# Cargo puts a relative CARGO_TARGET_DIR under the directory it ran in: the repository.
target=${CARGO_TARGET_DIR:-target}
case "$target" in /*) ;; *) target="$repo/$target" ;; esac
exec "$target/release/enclose-launch" --runs "$repo/runs" "$@"
