//! Noticing a lost world (killed, restarting from its snapshot) and its return, for the
//! processes that only hear from it: agents and monitor.

use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Silence after which the world's presence is checked.
const LIVENESS_CHECK: Duration = Duration::from_millis(500);

/// What a peer of the world knows of the world's presence.
pub struct WorldWatch {
    last_heard: Instant,
    last_check: Instant,
    /// Whether anything came from the world yet.
    heard_once: bool,
    lost: bool,
    /// What the process does while the world is lost, for the log.
    meanwhile: &'static str,
}

impl WorldWatch {
    pub fn new(meanwhile: &'static str) -> Self {
        Self { last_heard: Instant::now(), last_check: Instant::now(), heard_once: false, lost: false, meanwhile }
    }

    /// Something of step `step` came from the world.
    pub fn heard(&mut self, step: u64) {
        if self.lost {
            tracing::info!(step, silent_s = self.last_heard.elapsed().as_secs_f64(), "the world is back");
        }
        self.last_heard = Instant::now();
        self.heard_once = true;
        self.lost = false;
    }

    /// How long the world has been silent.
    pub fn silence(&self) -> Duration {
        self.last_heard.elapsed()
    }

    /// After a silence, notices (once, logged) a world whose process is gone: after
    /// iceoryx2's dead-node clean-up its topic has no publisher (`publishers`). Not before
    /// the world was first heard: while a run starts, 256 peers each cleaning up every
    /// 500 ms (a scan of every node of the run) kept two cores busy and the world's
    /// start-up past its 30 s timeouts.
    pub fn check(&mut self, node: &Node<ipc::Service>, publishers: impl Fn() -> usize) {
        if !self.heard_once || self.lost || self.silence() < LIVENESS_CHECK || self.last_check.elapsed() < LIVENESS_CHECK {
            return;
        }
        self.last_check = Instant::now();
        let _ = node.try_cleanup_dead_nodes();
        if publishers() == 0 {
            self.lost = true;
            tracing::warn!(meanwhile = self.meanwhile, "world lost: waiting for it to come back");
        }
    }
}
