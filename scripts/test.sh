#!/usr/bin/env bash
# The whole test suite: builds the release binaries (the end-to-end tests spawn them),
# then runs every unit, property, whole-run and multi-process test in release mode
# (the 200 s paper run against the reference takes about 5 s there).
set -euo pipefail
cd "$(dirname "$0")/.."
# The tests of agents on other hosts make network namespaces with iproute2's ip, and
# reach one through OpenSSH's sshd.
missing=()
for need in ip:iproute2 /usr/sbin/sshd:openssh-server ssh:openssh-client ssh-keygen:openssh-client; do
  command -v "${need%%:*}" > /dev/null || missing+=("${need#*:}")
done
if [ ${#missing[@]} -gt 0 ] && command -v apt-get > /dev/null; then
  # For the tests only: the package's own sshd is not started (policy-rc.d says no).
  made_policy=""
  if [ ! -e /usr/sbin/policy-rc.d ] && printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d 2> /dev/null; then
    chmod +x /usr/sbin/policy-rc.d && made_policy=1
    # Gone however this script ends (an interrupted apt-get, set -e), not only below.
    trap 'rm -f /usr/sbin/policy-rc.d' EXIT
  fi
  apt-get install -y -q "${missing[@]}" > /dev/null 2>&1 || { apt-get update -q > /dev/null && apt-get install -y -q "${missing[@]}" > /dev/null; } ||
    echo "test.sh: could not install ${missing[*]}; the tests in tests/tests/hosts.rs and ssh.rs will fail" >&2
  if [ -n "$made_policy" ]; then
    rm -f /usr/sbin/policy-rc.d
    trap - EXIT
  fi
fi
# Formatting first: it costs a second and keeps every change readable as a diff.
if cargo fmt --version > /dev/null 2>&1; then
  cargo fmt --all -- --check || { echo "test.sh: cargo fmt --all would change the files above" >&2; exit 1; }
else
  echo "test.sh: rustfmt is not installed (rustup component add rustfmt); formatting not checked" >&2
fi
# Lints of clippy's default set, every target, warnings are errors.
if cargo clippy --version > /dev/null 2>&1; then
  cargo clippy --workspace --all-targets --release -- -D warnings || { echo "test.sh: cargo clippy found the problems above" >&2; exit 1; }
else
  echo "test.sh: clippy is not installed (rustup component add clippy); lints not checked" >&2
fi
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
