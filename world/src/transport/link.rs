//! [`Link`] over iceoryx2: readings out, commands in (lockstep and real time), frames to
//! the monitor with back-pressure, the end report.

use super::gates::{Awaited, CLEANUP_PATIENCE};
use super::*;

impl Link for IpcLink {
    fn send_readings(&mut self, readings: &[SensorReading]) -> anyhow::Result<Flow> {
        for r in readings {
            let Some(ports) = r.robot_id().and_then(|id| self.robots.get(id.index())) else {
                anyhow::bail!("a reading for robot {} of a run of {} robots", r.robot, self.robots.len());
            };
            let mut r = *r;
            r.published_ns = enclose_common::logging::wall_ns();
            ports.sensor.send_copy(r)?;
            ports.wake.notify_with_custom_event_id(EventId::new(event::DATA))?;
        }
        Ok(Flow::Continue)
    }

    fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow> {
        // Checked every step, not only in waits: with every agent absent no step waits.
        if bus::termination_requested() {
            return Ok(Flow::Stop);
        }
        let started = Instant::now();
        let deadline = started + self.timeouts.command.unwrap_or(self.timeouts.hung);
        if step.is_multiple_of(ANNOUNCE_EVERY) {
            // Hands the briefs and announcement (history) to peers that joined late.
            self.hand_over_history()?;
        }
        self.notice_rejoined(step);
        let n = self.robots.len();
        let mut next_check = started + LIVENESS_CHECK;
        // Robots before the cursor need nothing more this step: the world looks at one
        // robot's topic at a time, so a step costs O(n) however the agents' answers
        // interleave (answered robots only become more, absent ones too).
        let mut cursor = 0;
        loop {
            // An invalid command for this step counts as the robot's answer only once
            // LIVENESS_CHECK has passed, so that a foreign message does not pre-empt the
            // agent's own, nor a broken agent cost more than that per step.
            let patient = Instant::now() < started + LIVENESS_CHECK;
            while cursor < n {
                self.receive_commands(cursor, step, expect, out, extra)?;
                if !self.satisfied(cursor, patient, expect, out) {
                    break;
                }
                cursor += 1;
            }
            if cursor == n {
                return Ok(Flow::Continue);
            }
            let now = Instant::now();
            if now >= next_check || now >= deadline {
                // Everything that came, so that only robots without an answer are missing.
                for i in cursor..n {
                    self.receive_commands(i, step, expect, out, extra)?;
                }
                if now >= deadline {
                    if self.timeouts.command.is_none() {
                        self.notice_hung(step, expect, out);
                    }
                    return Ok(Flow::Continue);
                }
                self.notice_gone(step, expect, out);
                next_check = now + LIVENESS_CHECK;
                continue;
            }
            let waited_for = &self.robots[cursor].commands;
            if bus::spin_until(bus::SPIN, || waited_for.has_samples().unwrap_or(true)) {
                continue;
            }
            if Self::wait_on(&self.commands_ready, (deadline - now).min(LIVENESS_CHECK))? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
    }

    fn poll_commands(&mut self, out: &mut Vec<Command>) -> anyhow::Result<Flow> {
        if bus::termination_requested() {
            return Ok(Flow::Stop);
        }
        self.polls += 1;
        if self.polls.is_multiple_of(ANNOUNCE_EVERY) {
            // Hands the briefs and announcement (history) to agents that (re)joined.
            self.hand_over_history()?;
        }
        for r in &self.robots {
            while let Some(sample) = r.commands.receive()? {
                out.push(*sample.payload());
            }
        }
        Ok(Flow::Continue)
    }

    fn drain_monitor(&mut self, step: u64) -> anyhow::Result<Flow> {
        let Some(last) = step.checked_sub(1) else { return Ok(Flow::Continue) };
        if self.monitor_absent {
            return Ok(Flow::Continue);
        }
        let deadline = Instant::now() + self.timeouts.monitor;
        let mut checked = None;
        loop {
            while let Some(s) = self.checked.receive()? {
                checked = Some(*s.payload());
            }
            if checked.is_some_and(|c| c >= last) {
                return Ok(Flow::Continue);
            }
            let _ = self.node.try_cleanup_dead_nodes();
            if self.monitor_subscribers() == 0 || Instant::now() >= deadline {
                tracing::warn!(step, checked, "the monitor did not confirm every frame before the gate");
                return Ok(Flow::Continue);
            }
            self.frames_ready.notify_with_custom_event_id(EventId::new(event::DATA))?;
            if Self::wait_on(&self.monitor_progress, Duration::from_millis(50))? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
    }

    fn apply_gate(&mut self, action: GateAction, step: u64, gone: &mut dyn FnMut() -> anyhow::Result<bool>) -> anyhow::Result<Flow> {
        // A killed process is dead already: its clean-up is waited for, not its exit notice.
        let mut dead = || Ok(false);
        let outcome = match action {
            GateAction::AgentDown { robot } if robot.index() < self.robots.len() => {
                *self.absent.of_mut(robot) = true;
                *self.hung.of_mut(robot) = false;
                tracing::warn!(robot = robot.get(), step, "agent killed by the fault schedule: the robot is absent");
                self.await_condition(CLEANUP_PATIENCE, |l| l.subscribers_of_robot(robot) == 0, &mut dead)?
            }
            GateAction::AgentUp { robot } if robot.index() < self.robots.len() => {
                let back = self.await_condition(self.timeouts.connect, |l| l.subscribers_of_robot(robot) > 0, gone)?;
                match back {
                    Awaited::Done => {
                        *self.absent.of_mut(robot) = false;
                        tracing::info!(robot = robot.get(), step, "agent rejoined at its gate");
                    }
                    Awaited::TimedOut => tracing::warn!(robot = robot.get(), step, "the restarted agent did not subscribe in time: the robot stays absent"),
                    Awaited::Gone => tracing::warn!(robot = robot.get(), step, "the restarted agent exited before it subscribed: the robot stays absent"),
                    Awaited::Stopped => {}
                }
                back
            }
            GateAction::MonitorDown => {
                self.monitor_absent = true;
                tracing::warn!(step, "monitor killed by the fault schedule: frames go unrecorded until it is back");
                self.await_condition(CLEANUP_PATIENCE, |l| l.monitor_subscribers() == 0, &mut dead)?
            }
            GateAction::MonitorUp => {
                let back = self.await_condition(self.timeouts.connect, |l| l.monitor_subscribers() > 0, gone)?;
                match back {
                    Awaited::Done => {
                        self.monitor_absent = false;
                        tracing::info!(step, "monitor rejoined at its gate");
                    }
                    Awaited::Gone => tracing::warn!(step, "the restarted monitor exited before it subscribed: frames go unrecorded"),
                    Awaited::TimedOut | Awaited::Stopped => {}
                }
                back
            }
            GateAction::WorldDown | GateAction::AgentDown { .. } | GateAction::AgentUp { .. } => Awaited::Done,
        };
        Ok(if outcome == Awaited::Stopped { Flow::Stop } else { Flow::Continue })
    }

    fn missing_reason(&self, robot: RobotId) -> &'static str {
        if self.absent.get(robot.index()).copied().unwrap_or(false) {
            "agent_absent"
        } else if self.hung.get(robot.index()).copied().unwrap_or(false) {
            "agent_hung"
        } else {
            "timeout"
        }
    }

    fn send_frame(&mut self, frame: &Frame) -> anyhow::Result<Flow> {
        if self.monitor_absent {
            if self.frames_service.dynamic_config().number_of_subscribers() == 0 {
                self.frames_unmonitored += 1;
                return Ok(Flow::Continue);
            }
            self.monitor_absent = false;
            tracing::info!(step = frame.header.step, "monitor rejoined");
        }
        let deadline = Instant::now() + self.timeouts.monitor;
        loop {
            let mut sample = self.frames.loan_slice_uninit(frame.robots.len())?;
            *sample.user_header_mut() = frame.header;
            if sample.write_from_slice(&frame.robots).send()? > 0 {
                break;
            }
            // The monitor's buffer is full, or the monitor is gone.
            let _ = self.node.try_cleanup_dead_nodes();
            let gone = self.frames_service.dynamic_config().number_of_subscribers() == 0;
            if gone || Instant::now() >= deadline {
                tracing::warn!(step = frame.header.step, stalled = !gone, "monitor lost: frames go unrecorded until a monitor rejoins");
                self.monitor_absent = true;
                self.frames_unmonitored += 1;
                return Ok(Flow::Continue);
            }
            self.frames_ready.notify_with_custom_event_id(EventId::new(event::DATA))?;
            if Self::wait_on(&self.monitor_progress, Duration::from_millis(100))? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
        self.frames_sent += 1;
        if self.frames_sent.is_multiple_of(FRAME_NOTIFY_EVERY) {
            self.frames_ready.notify_with_custom_event_id(EventId::new(event::DATA))?;
        }
        Ok(Flow::Continue)
    }

    fn unmonitored_frames(&self) -> u64 {
        self.frames_unmonitored
    }

    fn finish(&mut self, report: &RunReport) -> anyhow::Result<()> {
        publish_bytes(&self.report, &self.report_name, &codec::encode("run report", report)?)?;
        self.frames_ready.notify_with_custom_event_id(EventId::new(event::END))?;
        for r in &self.robots {
            r.wake.notify_with_custom_event_id(EventId::new(event::END))?;
        }
        // The report lives in this process's memory: stay until the monitor confirms it
        // has it (bounded), or the monitor is gone.
        // After a termination signal the launcher escalates within seconds: be brief.
        let patience = if bus::termination_requested() { Duration::from_secs(2) } else { self.timeouts.monitor };
        let deadline = Instant::now() + patience;
        let mut confirmed = false;
        while !confirmed && Instant::now() < deadline {
            if self.frames_service.dynamic_config().number_of_subscribers() == 0 {
                break;
            }
            bus::timed_wait(&self.monitor_progress, Duration::from_millis(50), |e| confirmed |= e.id.as_value() == event::END)?;
        }
        if !confirmed {
            tracing::warn!("the monitor did not confirm the run report");
        }
        Ok(())
    }
}
