//! A run directory on a disk that fills up mid-run (a 600 kB tmpfs, mounted by the test:
//! CI runs as root): the run goes on to its end, every frame is checked, summary.json
//! comes out whole and names each output it could not write, and the launcher exits 4
//! (the machine's fault) at once, in-process and distributed.

use enclose_monitor::summary::Summary;
use enclose_tests::run_bounded;
use enclose_tests::swarm::launcher;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// A small tmpfs, unmounted when dropped.
struct SmallDisk {
    at: PathBuf,
    _dir: tempfile::TempDir,
}

impl SmallDisk {
    /// None when this process may not mount (not root): said, and the test does nothing.
    fn mount(size: &str) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let at = dir.path().join("disk");
        std::fs::create_dir(&at).unwrap();
        let ok = Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"]).arg(&at).status().is_ok_and(|s| s.success());
        if !ok {
            enclose_common::errln!("full_disk: cannot mount a tmpfs here (not root?): not tried");
            return None;
        }
        Some(Self { at, _dir: dir })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.at).status();
    }
}

/// `summary.json` of `dir`, typed (as `typed_summary` reads it), saying which went wrong:
/// not written at all, or written but not whole (cut short by the full disk).
fn summary(dir: &Path) -> Summary {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    enclose_monitor::summary_file::from_str(&text).expect("summary.json whole")
}

#[test]
fn a_full_disk_loses_outputs_but_not_the_summary_and_exits_4() {
    for mode in [&["--in-process"][..], &[][..]] {
        let Some(disk) = SmallDisk::mount("600k") else { return };
        let out_dir = disk.at.join("run");
        let out = run_bounded(launcher().args(mode).args(["-n", "5", "--duration", "20", "--out"]).arg(&out_dir), Duration::from_secs(300));
        assert_eq!(out.status.code(), Some(4), "{mode:?}: the machine's fault");
        let v = summary(&out_dir);
        assert_eq!(v.steps, 200_000, "{mode:?}: every step checked");
        assert_eq!(v.verdict, "pass", "{mode:?}");
        let errors: Vec<&str> = v.output_errors.iter().map(String::as_str).collect();
        assert!(errors.iter().any(|e| e.contains("record.bin") && e.contains("No space left")), "{mode:?}: {errors:?}");
        assert!(!out_dir.join(".summary-reserve").exists(), "{mode:?}: the reserve was given back");
    }
}
