//! The `terraplan` command line: a thin layer over the library.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use terraplan::experiment::{self, Config};

/// terraplan — plan multi-UAV aerial-imaging missions over irregular terrain: a NURBS terrain
/// model, scanning waypoints from a camera model, and fleet routes from a MILP solved to a
/// proven gap.
#[derive(Parser)]
#[command(name = "terraplan", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment config end to end (terrain → waypoints → routes) and write its results.
    Run {
        /// Experiment config (TOML), e.g. experiments/quick.toml.
        config: PathBuf,
        /// Output folder; the config's `output` or results/<name> when absent.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { config, out } => {
            let cfg = Config::load(&config)?;
            let summary = experiment::run(&cfg, &config, out.as_deref())
                .with_context(|| format!("running {}", config.display()))?;
            let dir = out.unwrap_or_else(|| cfg.output_dir());
            println!(
                "{}: {} terrain points, altitude {:.1} m, cells {:.1} m, {} waypoints ({} × {}) → {}",
                summary.scenario,
                summary.terrain_points,
                summary.altitude_m,
                summary.cell_size_m[0],
                summary.waypoints,
                summary.cells[0],
                summary.cells[1],
                dir.display()
            );
        }
    }
    Ok(())
}
