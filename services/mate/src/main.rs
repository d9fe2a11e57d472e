//! `mate`: every MATE service as a subcommand, the all-in-one mesh, and the offline tools.
//!
//! This binary is the composition root: it parses arguments and wires the libraries together,
//! one module per group of subcommands under `cmd/`; the work itself lives in the crates.

mod cmd;

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "mate",
    version,
    about = "MATE mesh: multi-humanoid collaboration data collection"
)]
struct Cli {
    #[command(subcommand)]
    command: cmd::Command,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    Cli::parse().command.run().await
}
