# Shared set-up of the figure scripts (rates.sh, safety.sh, noise.sh, timing.sh, realtime.sh):
# builds the release binaries and sets $bin (their directory, honouring CARGO_TARGET_DIR,
# relative too) and $out (the run directories: the given one, or a fresh temporary one
# named after the script). Source it after parsing arguments, with $repo, $out set:
#   . "$repo/scripts/lib/prelude.sh" NAME
. "$repo/scripts/lib/build.sh"
build_bins --quiet || exit 1
cd "$repo" || exit 1
target=${CARGO_TARGET_DIR:-target}
case "$target" in /*) ;; *) target="$repo/$target" ;; esac
bin="$target/release"
out=${out:-$(mktemp -d "${TMPDIR:-/tmp}/enclose-$1.XXXXXX")}
mkdir -p "$out" || exit 1
# row NAME DIR: one line of a table of runs (enclose-monitor --row, columns padded);
# row_header: the names of its columns; fingerprint DIR: the run's fingerprint.
row() { "$bin/enclose-monitor" --row "$2" --row-name "$1" --row-format aligned; }
row_header() { "$bin/enclose-monitor" --row-header --row-format aligned; }
fingerprint() { "$bin/enclose-monitor" --row "$1" | cut -f19; }
