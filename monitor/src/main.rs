//! `enclose-monitor --run NAME --run-dir DIR`: records every constraint margin of a run.

use anyhow::Context;
use clap::Parser;
use enclose_bus as ipc;
use enclose_monitor::transport::{self, MonitorEnding, MonitorTimeouts};
use enclose_monitor::view::scene::TimelineChoice;
use enclose_monitor::OutputRates;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Checks every step of a run from ground truth and writes record.bin, margins.csv,
/// summary.json and plots/ into the run directory.
#[derive(Debug, Parser)]
#[command(name = "enclose-monitor", version, allow_negative_numbers = true)]
struct Args {
    /// Name of the run to monitor (the world's --run).
    #[arg(long, required_unless_present_any = ["show", "latency", "export_mcap", "row", "row_header", "sweep_plot"])]
    run: Option<String>,
    /// Run directory to write into.
    #[arg(long, required_unless_present_any = ["show", "latency", "export_mcap", "row", "row_header", "sweep_plot"])]
    run_dir: Option<PathBuf>,
    /// Print the one-screen summary of an existing run directory and exit
    /// (status 0 when its verdict is pass, 1 otherwise).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["run", "run_dir"])]
    show: Option<PathBuf>,
    /// Print the timing of an existing run directory and exit: every step's hops per
    /// process (merged from timing/*.hlog), then the traced lockstep steps (sensor ->
    /// agent -> command -> world) from its tracing logs.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["run", "run_dir", "show"])]
    latency: Option<PathBuf>,
    /// Write `run.mcap` into an existing run directory from its record.bin and summary
    /// (MCAP with Foxglove schemas: the scene, every robot's signals, the run's events) and
    /// exit.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["run", "run_dir", "show", "latency"])]
    export_mcap: Option<PathBuf>,
    /// Print one line of tab-separated columns for an existing run directory (contacts,
    /// clearances, filter counts, the paper's constraints, verdict, wall time,
    /// fingerprint: --row-header names them) and exit; the row is named after the
    /// directory, or --row-name.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["run", "run_dir", "show", "latency", "export_mcap", "row_header"])]
    row: Option<PathBuf>,
    /// With --row: the name in its first column.
    #[arg(long, value_name = "NAME", requires = "row", allow_hyphen_values = true)]
    row_name: Option<String>,
    /// Print the names of --row's columns and exit.
    #[arg(long, conflicts_with_all = ["run", "run_dir", "show", "latency", "export_mcap"])]
    row_header: bool,
    /// How --row and --row-header print: tsv (tab-separated) or aligned (padded columns).
    #[arg(long, value_enum, default_value_t = enclose_monitor::row::RowFormat::Tsv)]
    row_format: enclose_monitor::row::RowFormat,
    /// Draw the figure of a sweep into FILE (SVG, and a PNG beside it) and exit: for the
    /// runs given by --sweep-run, in order, the robot-steps in violation of each of the
    /// paper's constraints and the contacts, against the runs' labels.
    #[arg(long, value_name = "FILE", requires = "sweep_run", conflicts_with_all = ["run", "run_dir", "show", "latency", "export_mcap", "row", "row_header"])]
    sweep_plot: Option<PathBuf>,
    /// With --sweep-plot: one run of the sweep, its setting's label and its directory.
    #[arg(long, value_name = "LABEL=RUN_DIR", value_parser = enclose_monitor::plots::sweep::parse_run, requires = "sweep_plot", allow_hyphen_values = true)]
    sweep_run: Vec<(String, PathBuf)>,
    /// With --sweep-plot: the figure's title.
    #[arg(long, value_name = "TITLE", default_value = "sweep", requires = "sweep_plot", allow_hyphen_values = true)]
    sweep_title: String,
    /// Seconds to look for the run before giving up.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    connect_timeout: f64,
    /// Seconds to wait for a lost world (killed, restarting from its snapshot) to come
    /// back before ending the record as incomplete.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    world_timeout: f64,
    /// Simulated seconds between rows of margins.csv.
    #[arg(long, default_value_t = 0.1, value_parser = enclose_common::cli::seconds)]
    csv_interval: f64,
    /// Simulated seconds between frames kept in record.bin.
    #[arg(long, default_value_t = 0.05, value_parser = enclose_common::cli::seconds)]
    record_interval: f64,
    /// Serve the run live to Foxglove (WebSocket) on 127.0.0.1:PORT, at the record
    /// interval (0: a free port); the address goes into RUN_DIR/live.addr.
    #[arg(long, value_name = "PORT")]
    live: Option<u16>,
    /// With --live: wait up to SECONDS for a viewer to subscribe before joining the run,
    /// so that it gets the run from its first frame (the world waits for the monitor
    /// within its --connect-timeout).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, value_parser = enclose_common::cli::seconds, requires = "live")]
    live_wait: f64,
    /// What the clock of --export-mcap's recording and of --live reads: simulated
    /// (simulated time from 1970-01-01 00:00:00) or wall (simulated time from the instant
    /// the run's world started).
    #[arg(long, value_enum, default_value_t = TimelineChoice::Simulated)]
    timeline: TimelineChoice,
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Bad input: exit 2, as every binary of the project.
    if let Err(e) = enclose_common::logging::wall_clock_offset() {
        enclose_common::errln!("enclose-monitor: error: {e}");
        return ExitCode::from(2);
    }
    match run(&args) {
        Ok(code) => code,
        Err(e) => {
            tracing::error!("{e:#}");
            enclose_common::errln!("enclose-monitor: error: {}", enclose_common::cli::describe(e.as_ref()));
            // A file that cannot be written (a full disk) is the machine's fault.
            let io =
                e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some() || matches!(c.downcast_ref(), Some(enclose_monitor::MonitorError::Io { .. })));
            ExitCode::from(if io { 4 } else { 1 })
        }
    }
}

fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if let Some(dir) = &args.latency {
        enclose_common::out!("{}", enclose_monitor::latency::report(dir)?).context("writing to stdout")?;
        return Ok(ExitCode::SUCCESS);
    }
    if args.row_header {
        enclose_common::outln!("{}", enclose_monitor::row::header(args.row_format)).context("writing to stdout")?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = &args.row {
        let name = args.row_name.clone().unwrap_or_else(|| dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned()));
        // A directory without a readable summary still gives its row (a table shows the
        // hole), and the exit status says so.
        return Ok(match enclose_monitor::row::row_of(&name, dir, args.row_format) {
            Ok(row) => {
                enclose_common::outln!("{row}").context("writing to stdout")?;
                ExitCode::SUCCESS
            }
            Err(row) => {
                enclose_common::outln!("{row}").context("writing to stdout")?;
                enclose_common::errln!("enclose-monitor: --row {}: no readable summary.json", dir.display());
                ExitCode::from(2)
            }
        });
    }
    if let Some(file) = &args.sweep_plot {
        // A run directory without a readable summary is the caller's bad input (as for
        // --row), not the machine's fault.
        let sweep = match enclose_monitor::plots::sweep::Sweep::read(&args.sweep_title, &args.sweep_run) {
            Ok(sweep) => sweep,
            Err(e) => {
                enclose_common::errln!("enclose-monitor: --sweep-run: {e}");
                return Ok(ExitCode::from(2));
            }
        };
        for f in enclose_monitor::plots::render_sweep(file, &sweep)? {
            enclose_common::outln!("{}", f.display()).context("writing to stdout")?;
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = &args.export_mcap {
        let e = enclose_monitor::view::export::export(dir, args.timeline)?;
        let total: u64 = e.messages.values().sum();
        enclose_common::outln!("{}: {total} messages on {} channels, {} bytes", e.path.display(), e.messages.len(), e.bytes).context("writing to stdout")?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = &args.show {
        let (text, pass) = enclose_monitor::show::summary_text(dir)?;
        enclose_common::out!("{text}").context("writing to stdout")?;
        return Ok(if pass { ExitCode::SUCCESS } else { ExitCode::from(1) });
    }
    let (Some(run), Some(run_dir)) = (&args.run, &args.run_dir) else { unreachable!("clap requires both") };
    ipc::check_run_name(run)?;
    ipc::ipc_domain()?;
    let _guard = enclose_common::logging::init(run_dir, "monitor").with_context(|| format!("creating the log file in {}", run_dir.display()))?;
    ipc::quiet_iceoryx_logs();
    ipc::install_signal_handling();
    let key = ipc::TruthKey::from_env()?;
    let node = ipc::node(run, "monitor").context("creating the iceoryx2 node")?;
    let rates = OutputRates {
        csv: args.csv_interval,
        record: args.record_interval,
        live: args.live,
        live_wait: args.live_wait,
        timeline: args.timeline,
        ..OutputRates::default()
    };
    let timeouts = MonitorTimeouts {
        connect: Duration::from_secs_f64(args.connect_timeout),
        world_silence: Duration::from_secs_f64(args.world_timeout),
        report: Duration::from_secs(5),
    };
    let ending = transport::run(&node, run, &key, run_dir, rates, timeouts);
    drop(node);
    ipc::clean_up_if_orphaned(run);
    match ending? {
        None => Ok(ExitCode::SUCCESS),
        Some(MonitorEnding::Complete(s)) if !s.output_errors.is_empty() => {
            enclose_common::errln!("enclose-monitor: summary written, but not every output: {}", s.output_errors.join("; "));
            Ok(ExitCode::from(4))
        }
        Some(MonitorEnding::Complete(s)) => {
            tracing::info!(verdict = %s.verdict, "summary written");
            Ok(ExitCode::SUCCESS)
        }
        Some(MonitorEnding::Incomplete(_, why)) => {
            enclose_common::errln!("enclose-monitor: run record incomplete: {why}");
            Ok(ExitCode::from(3))
        }
    }
}
