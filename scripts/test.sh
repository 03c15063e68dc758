#!/usr/bin/env bash
# The whole test suite: builds the release binaries (the end-to-end tests spawn them),
# then runs every unit, property, whole-run and multi-process test in release mode
# (the 200 s paper run against the reference takes about 5 s there).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
