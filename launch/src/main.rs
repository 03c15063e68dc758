//! `enclose-launch`: runs a swarm and prints its summary (see the crate's documentation).

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = enclose_launch::cli::Args::parse();
    let status = enclose_launch::launch(args);
    std::process::ExitCode::from(u8::try_from(status).unwrap_or(1))
}
