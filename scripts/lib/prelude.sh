# Shared set-up of the figure scripts (rates.sh, safety.sh, timing.sh, realtime.sh):
# builds the release binaries and sets $bin (their directory, honouring CARGO_TARGET_DIR,
# relative too) and $out (the run directories: the given one, or a fresh temporary one
# named after the script). Source it after parsing arguments, with $repo, $out set:
#   . "$repo/scripts/lib/prelude.sh" NAME
cd "$repo" && cargo build --release --quiet --bins || exit 1
target=${CARGO_TARGET_DIR:-target}
case "$target" in /*) ;; *) target="$repo/$target" ;; esac
bin="$target/release"
out=${out:-$(mktemp -d "${TMPDIR:-/tmp}/enclose-$1.XXXXXX")}
mkdir -p "$out" || exit 1
