//! In-process mode: the same world loop, agent controllers and monitor in one process,
//! with no IPC (the monitor on a thread of its own). The determinism yardstick for the
//! distributed run. Each agent is built from its robot's brief, exactly as a distributed
//! agent is.

use crate::monitor_thread::MonitorThread;
use enclose_agent::Controller;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};
use enclose_monitor::summary::Summary;
use enclose_monitor::Monitor;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::{Frame, RunReport};
use enclose_world::lockstep::{Flow, Link};

/// Agents and monitor called directly.
pub struct InProcessLink {
    agents: Vec<Controller>,
    /// Each agent's answer to the readings of the current step.
    answers: Vec<Command>,
    monitor: Option<MonitorThread>,
    summary: Option<Summary>,
}

impl InProcessLink {
    /// The agents of `scenario` and `monitor`, started on its thread.
    pub fn new(scenario: &Scenario, monitor: Monitor) -> anyhow::Result<Self> {
        let agents = RobotId::all(scenario.robot_count()).map(|id| Controller::new(&scenario.brief("in-process", id))).collect();
        let monitor = MonitorThread::start(monitor).map_err(|e| anyhow::anyhow!("starting the monitor's thread: {e}"))?;
        Ok(Self { agents, answers: Vec::new(), monitor: Some(monitor), summary: None })
    }

    /// The monitor's summary, once the run finished.
    pub fn summary(&self) -> Option<&Summary> {
        self.summary.as_ref()
    }
}

impl Link for InProcessLink {
    fn send_readings(&mut self, readings: &[SensorReading]) -> anyhow::Result<Flow> {
        // Each agent answers at once: the readings are not copied.
        self.answers.clear();
        for reading in readings {
            let Some(id) = reading.robot_id().filter(|id| id.index() < self.agents.len()) else {
                anyhow::bail!("the world sensed for robot {} of {}", reading.robot, self.agents.len());
            };
            let o = self.agents.of_mut(id).step(reading);
            self.answers.push(o.command(id, reading.step, 0));
        }
        Ok(Flow::Continue)
    }

    fn collect_commands(&mut self, step: u64, _expect: &[Option<u64>], out: &mut [Option<Command>], _extra: &mut Vec<Command>) -> anyhow::Result<Flow> {
        // Ctrl-C or SIGTERM: stop, and the monitor writes the summary so far.
        if step.is_multiple_of(1024) && enclose_bus::termination_requested() {
            return Ok(Flow::Stop);
        }
        // Answers of this process's own agents: each names a robot of the run.
        for (id, answer) in self.answers.iter().filter_map(|a| Some((a.robot_id()?, a))) {
            *out.of_mut(id) = Some(*answer);
        }
        Ok(Flow::Continue)
    }

    fn send_frame(&mut self, frame: &Frame) -> anyhow::Result<Flow> {
        if let Some(m) = self.monitor.as_mut() {
            m.observe(frame)?;
        }
        Ok(Flow::Continue)
    }

    fn finish(&mut self, report: &RunReport) -> anyhow::Result<()> {
        if let Some(m) = self.monitor.take() {
            self.summary = Some(m.finish(report)?);
        }
        Ok(())
    }
}
