//! The in-process monitor on a thread of its own: the world hands it frames in batches
//! over a bounded channel, so checking every step (a quarter of the in-process run's time
//! on one thread) runs beside the world and the agents on a second core. The monitor sees
//! the same frames in the same order as when called directly: its summary is the same.

use enclose_monitor::summary::Summary;
use enclose_monitor::{Monitor, MonitorError};
use enclose_truth::world_to_monitor::{Frame, RunReport};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

/// Robot-frames a batch holds (a batch of n-robot frames holds this / n frames): a
/// hand-over wakes the monitor's thread on the other core, about 13 us here, so at
/// n = 5 one per 3 276 steps.
const BATCH_ROBOTS: usize = 16_384;
/// Batches in flight: the world runs at most this many batches ahead of the monitor.
const IN_FLIGHT: usize = 4;

/// A batch: its frames (buffers reused from batch to batch) and how many are filled.
struct Batch {
    frames: Vec<Frame>,
    filled: usize,
}

impl Batch {
    fn new() -> Self {
        Self { frames: Vec::new(), filled: 0 }
    }

    /// Copies `frame` into the next slot, reusing the slot's robot buffer.
    fn push(&mut self, frame: &Frame) {
        match self.frames.get_mut(self.filled) {
            Some(slot) => {
                slot.header = frame.header;
                slot.robots.clear();
                slot.robots.extend_from_slice(&frame.robots);
            }
            None => self.frames.push(frame.clone()),
        }
        self.filled += 1;
    }
}

/// The monitor's thread and the channels to it.
pub struct MonitorThread {
    batch: Batch,
    /// Frames a batch holds (from the first frame's robot count).
    frames_per_batch: usize,
    to_monitor: Option<SyncSender<Batch>>,
    spare: Receiver<Batch>,
    handle: Option<JoinHandle<Result<Monitor, MonitorError>>>,
}

impl MonitorThread {
    /// Starts `monitor` on a thread named "monitor".
    pub fn start(mut monitor: Monitor) -> std::io::Result<Self> {
        let (to_monitor, batches) = sync_channel::<Batch>(IN_FLIGHT);
        let (give_back, spare) = sync_channel::<Batch>(IN_FLIGHT + 1);
        let handle = std::thread::Builder::new().name("monitor".into()).spawn(move || {
            for mut batch in batches {
                for frame in &batch.frames[..batch.filled] {
                    monitor.observe(frame)?;
                }
                batch.filled = 0;
                // The world may have finished and gone: a batch not taken back is dropped.
                let _ = give_back.try_send(batch);
            }
            Ok(monitor)
        })?;
        Ok(Self { batch: Batch::new(), frames_per_batch: 0, to_monitor: Some(to_monitor), spare, handle: Some(handle) })
    }

    /// Hands `frame` to the monitor (in the next batch). An error is the monitor's own,
    /// when its thread stopped on it.
    pub fn observe(&mut self, frame: &Frame) -> anyhow::Result<()> {
        if self.frames_per_batch == 0 {
            self.frames_per_batch = (BATCH_ROBOTS / frame.robots.len().max(1)).max(1);
        }
        self.batch.push(frame);
        if self.batch.filled >= self.frames_per_batch {
            self.hand_over()?;
        }
        Ok(())
    }

    fn hand_over(&mut self) -> anyhow::Result<()> {
        let next = self.spare.try_recv().unwrap_or_else(|_| Batch::new());
        let full = std::mem::replace(&mut self.batch, next);
        let sent = self.to_monitor.as_ref().is_some_and(|tx| tx.send(full).is_ok());
        if !sent {
            // The thread ended early: on the monitor's error, which finish reports.
            return Err(self.join().err().unwrap_or_else(|| anyhow::anyhow!("the monitor thread ended early")));
        }
        Ok(())
    }

    fn join(&mut self) -> anyhow::Result<Monitor> {
        self.to_monitor = None;
        let handle = self.handle.take().ok_or_else(|| anyhow::anyhow!("the monitor thread was already joined"))?;
        match handle.join() {
            Ok(result) => Ok(result?),
            Err(_) => anyhow::bail!("the monitor thread panicked"),
        }
    }

    /// Hands over the last frames, waits for the monitor to check them and has it write
    /// the run's summary.
    pub fn finish(mut self, report: &RunReport) -> anyhow::Result<Summary> {
        if self.batch.filled > 0 {
            self.hand_over()?;
        }
        Ok(self.join()?.finish(report)?)
    }
}

impl Drop for MonitorThread {
    /// A run that ended on an error never calls [`MonitorThread::finish`]: the monitor still
    /// gets the frames so far (its record then holds every frame up to the error, as when
    /// it was called directly) and the thread is joined, so it is not left writing while
    /// the launcher goes on.
    fn drop(&mut self) {
        if self.handle.is_none() {
            return;
        }
        if self.batch.filled > 0 {
            let last = std::mem::replace(&mut self.batch, Batch::new());
            if let Some(tx) = &self.to_monitor {
                let _ = tx.send(last);
            }
        }
        if let Err(e) = self.join() {
            tracing::warn!("the in-process monitor stopped on: {e:#}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_monitor::OutputRates;
    use enclose_world::sim::{Applied, World};

    /// `steps` frames of the paper scenario with every robot standing still.
    fn frames(steps: usize) -> (enclose_truth::scenario::Scenario, Vec<Frame>) {
        let scenario = enclose_truth::scenario::paper_section4();
        let mut world = World::new(scenario.clone());
        let applied = vec![Applied::Stop; scenario.robot_count()];
        let frames = (0..steps)
            .map(|_| {
                let f = world.frame(&applied);
                world.advance(&applied);
                f
            })
            .collect();
        (scenario, frames)
    }

    #[test]
    fn the_monitor_on_its_thread_sums_up_the_frames_as_when_called_directly() {
        // More than one batch (3 276 frames at n = 5) and a part-filled last one.
        let (scenario, frames) = frames(7_000);
        let report = RunReport { steps: frames.len() as u64, mode: "in-process".into(), ..RunReport::default() };
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut direct = Monitor::create(a.path(), &scenario, OutputRates::default(), "t").unwrap();
        for f in &frames {
            direct.observe(f).unwrap();
        }
        let direct = direct.finish(&report).unwrap();
        let mut threaded = MonitorThread::start(Monitor::create(b.path(), &scenario, OutputRates::default(), "t").unwrap()).unwrap();
        for f in &frames {
            threaded.observe(f).unwrap();
        }
        let threaded = threaded.finish(&report).unwrap();
        assert_eq!(threaded.frames_seen, 7_000);
        assert_eq!(serde_json::to_value(&threaded).unwrap(), serde_json::to_value(&direct).unwrap());
        let record = |d: &tempfile::TempDir| std::fs::read(d.path().join("record.bin")).unwrap();
        assert_eq!(record(&a), record(&b), "the same record, frame for frame");
    }

    #[test]
    fn a_run_that_ends_on_an_error_still_records_every_frame_so_far() {
        // Dropped without finish (the world loop returned an error): the frames of the
        // part-filled batch are recorded and the thread is joined before drop returns.
        let (scenario, frames) = frames(4_600);
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut direct = Monitor::create(a.path(), &scenario, OutputRates::default(), "t").unwrap();
        for f in &frames {
            direct.observe(f).unwrap();
        }
        drop(direct);
        let mut threaded = MonitorThread::start(Monitor::create(b.path(), &scenario, OutputRates::default(), "t").unwrap()).unwrap();
        for f in &frames {
            threaded.observe(f).unwrap();
        }
        drop(threaded);
        let record = |d: &tempfile::TempDir| enclose_monitor::record::read_record(&d.path().join("record.bin")).unwrap();
        let (direct, threaded) = (record(&a), record(&b));
        assert_eq!(threaded.effective_frames().len(), 10, "steps 0, 500, ..., 4 500");
        assert_eq!(threaded.entries, direct.entries);
    }
}
