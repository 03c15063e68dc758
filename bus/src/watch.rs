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
    lost: bool,
    /// What the process does while the world is lost, for the log.
    meanwhile: &'static str,
}

impl WorldWatch {
    pub fn new(meanwhile: &'static str) -> Self {
        Self { last_heard: Instant::now(), last_check: Instant::now(), lost: false, meanwhile }
    }

    /// Something of step `step` came from the world.
    pub fn heard(&mut self, step: u64) {
        if self.lost {
            tracing::info!(step, silent_s = self.last_heard.elapsed().as_secs_f64(), "the world is back");
        }
        self.last_heard = Instant::now();
        self.lost = false;
    }

    /// How long the world has been silent.
    pub fn silence(&self) -> Duration {
        self.last_heard.elapsed()
    }

    /// After a silence, notices (once, logged) a world whose process is gone: after
    /// iceoryx2's dead-node clean-up its topic has no publisher (`publishers`).
    pub fn check(&mut self, node: &Node<ipc::Service>, publishers: impl Fn() -> usize) {
        if self.lost || self.silence() < LIVENESS_CHECK || self.last_check.elapsed() < LIVENESS_CHECK {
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
