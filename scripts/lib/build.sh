# build_bins [CARGO FLAGS...]: the workspace's release binaries, as the test suite builds
# them; `-p PACKAGE ...` among the flags builds only those. A build of fewer packages
# resolves the shared dependencies' features as the whole workspace's does because every
# member depends on workspace-hack/ (made by cargo-hakari, docs/design.md says how to
# renew it): without it, the two builds would each recompile what the other built.
#
# Without the variables cargo sets for a program it runs (a test that runs a script has
# them): ring's build script reruns when CARGO_PKG_NAME, CARGO_MANIFEST_DIR or OUT_DIR
# differ from its last build's, and so a script run from a test recompiled ring, rustls
# and Zenoh (2 min 45 s here). CARGO_TARGET_DIR, the user's, stays.
build_bins() {
  (
    cd "$repo" || exit 1
    for v in $(compgen -e); do
      case "$v" in
        CARGO_PKG_* | CARGO_MANIFEST_* | CARGO_CRATE_NAME | CARGO_BIN_NAME | CARGO_BIN_EXE_* | CARGO_PRIMARY_PACKAGE | CARGO_TARGET_TMPDIR | OUT_DIR) unset "$v" ;;
      esac
    done
    case " $* " in
      *" -p "* | *" --package "*) cargo build --release --bins "$@" ;;
      *) cargo build --release --workspace --bins "$@" ;;
    esac
  )
}
