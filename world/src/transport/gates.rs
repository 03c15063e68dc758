//! The world's waits at the launcher's gates: for a killed process's ports to be cleaned
//! up, for a restarted one to come back, each bounded and ended early when the launcher
//! says the process will not come.

use super::*;

/// How long a gate waits for a killed process's ports to be cleaned up.
pub(super) const CLEANUP_PATIENCE: Duration = Duration::from_secs(2);

/// How a wait at a gate ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Awaited {
    Done,
    TimedOut,
    /// The launcher said the process waited for exited: it will not come.
    Gone,
    /// A termination signal.
    Stopped,
}

impl IpcLink {
    /// Waits (bounded by `patience`, in 20 ms slices on the node) until `done` holds,
    /// handing the briefs and announcement to new subscribers meanwhile, and no longer
    /// once `gone()` says the process it is about exited.
    pub(super) fn await_condition(
        &self,
        patience: Duration,
        done: impl Fn(&Self) -> bool,
        gone: &mut dyn FnMut() -> anyhow::Result<bool>,
    ) -> anyhow::Result<Awaited> {
        let deadline = Instant::now() + patience;
        loop {
            let _ = self.node.try_cleanup_dead_nodes();
            self.hand_over_history()?;
            if done(self) {
                return Ok(Awaited::Done);
            }
            if gone()? {
                return Ok(Awaited::Gone);
            }
            if Instant::now() >= deadline {
                return Ok(Awaited::TimedOut);
            }
            if !bus::node_wait(&self.node, Duration::from_millis(20)) {
                return Ok(Awaited::Stopped);
            }
        }
    }

    /// Files every message on the command topic of the robot at `index` into `out` by the
    /// robot it names: the first per robot, replaced by a valid answer to its reading;
    /// the lockstep loop refuses (and counts) the slot if invalid and every message in
    /// `extra`.
    ///
    /// A hung robot that sent anything is waited for again from now on.
    pub(super) fn receive_commands(
        &mut self,
        index: usize,
        step: u64,
        expect: &[Option<u64>],
        out: &mut [Option<Command>],
        extra: &mut Vec<Command>,
    ) -> anyhow::Result<()> {
        let mut got = false;
        while let Some(sample) = self.robots[index].commands.receive()? {
            got = true;
            let c = *sample.payload();
            let Some((id, Some(answers))) = c.robot_id().filter(|id| id.index() < out.len()).map(|id| (id, *expect.of(id))) else {
                extra.push(c);
                continue;
            };
            match out.of_mut(id) {
                Some(kept) if kept.refusal(id, answers).is_some() && c.refusal(id, answers).is_none() => {
                    extra.push(std::mem::replace(kept, c));
                }
                Some(_) => extra.push(c),
                slot @ None => *slot = Some(c),
            }
        }
        if got && self.hung[index] {
            self.hung[index] = false;
            tracing::info!(robot = RobotId::from_index(index).get(), step, "the hung agent answers again: the world waits for it again");
        }
        Ok(())
    }

    /// Whether the robot at `index` needs nothing more this step: no reading to answer, an
    /// absent agent, or its command for the step (valid, while `patient`).
    pub(super) fn satisfied(&self, index: usize, patient: bool, expect: &[Option<u64>], out: &[Option<Command>]) -> bool {
        let Some(k) = expect[index] else { return true };
        self.absent[index]
            || self.hung[index]
            || matches!(out[index], Some(c) if c.step == k && (!patient || c.refusal(RobotId::from_index(index), k).is_none()))
    }

    pub(super) fn subscribers_of_robot(&self, robot: RobotId) -> usize {
        self.robots.of(robot).sensor_service.dynamic_config().number_of_subscribers()
    }

    pub(super) fn monitor_subscribers(&self) -> usize {
        self.frames_service.dynamic_config().number_of_subscribers()
    }
}
