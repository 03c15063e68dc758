//! A hostile (or broken) local process writes random bytes over every shared-memory file
//! of a running swarm. iceoryx2 trusts its management segments, so processes of the run
//! may crash (the world usually dies of SIGSEGV); what must hold whatever dies: the run
//! ends on its own, every death is named with its signal, summary.json says what was
//! checked and does not pass, and nothing of the run is left, processes or files.

use enclose_tests::swarm::{launcher, processes_of, wait_until_running, wait_until_step};
use enclose_tests::typed_summary;
use enclose_tests::{unique_run, Guarded};
use std::io::{Read, Write};
use std::time::Duration;

/// The run's files in /dev/shm (its one-agent claims aside).
fn shm_files(run: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("iox2_enclose_{run}.");
    let entries = std::fs::read_dir("/dev/shm").unwrap();
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .filter(|p| !p.to_string_lossy().contains("claim-robot"))
        .collect()
}

#[test]
fn random_bytes_in_the_shared_memory_end_the_run_with_a_summary_naming_the_dead_and_nothing_left() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("hostile");
    let stderr = std::fs::File::create(dir.path().join("launch.stderr")).unwrap();
    let out = dir.path().join("run");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "200", "--out"]).arg(&out).stderr(stderr));
    wait_until_running(&out);
    wait_until_step(&out, 2_000);
    let files = shm_files(&run);
    assert!(files.len() > 10, "the run's iceoryx2 files: {files:?}");
    let mut noise = vec![0u8; 4096];
    std::fs::File::open("/dev/urandom").unwrap().read_exact(&mut noise).unwrap();
    for f in &files {
        // Never created: a file the run removed meanwhile stays removed.
        if let Ok(mut file) = std::fs::OpenOptions::new().write(true).open(f) {
            let _ = file.write_all(&noise);
        }
    }
    let status = l.wait_for(Duration::from_secs(120)).expect("the launcher ends on its own");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let left: Vec<_> =
        std::fs::read_dir("/dev/shm").unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.contains(&run)).collect();
    assert!(left.is_empty(), "files of the run left: {left:?}");
    let s = typed_summary(&out);
    let said = std::fs::read_to_string(dir.path().join("launch.stderr")).unwrap();
    let deaths: Vec<_> = s.chaos_events.iter().filter(|e| matches!(e["event"].as_str(), Some("exited" | "died" | "gave-up"))).collect();
    for d in &deaths {
        let line = format!("enclose-launch: {} died: {}", d["process"].as_str().unwrap(), d["detail"].as_str().unwrap());
        assert!(said.contains(&line), "{line:?} not on stderr:\n{said}");
    }
    enclose_common::errln!("exit {status:?}, verdict {}, deaths {deaths:?}", s.verdict);
    if status.success() {
        assert_eq!(s.verdict, "pass", "exit 0 only with a pass");
        assert!(deaths.is_empty(), "{deaths:?}");
    } else {
        assert_ne!(s.verdict, "pass", "{status:?} with a pass");
    }
    // A world that died ends the run as crashed unless what was checked failed it.
    if deaths.iter().any(|d| d["process"] == "world") {
        assert!(matches!(s.verdict.as_str(), "crashed" | "fail"), "{}", s.verdict);
    }
}
