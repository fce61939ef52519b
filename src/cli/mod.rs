//! The command line: the parser and the dispatch to each command (`crate::commands`), and the
//! exit codes: 0 success, 2 bad input, 1 internal failure.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands::{
    bench, describe, identify, predict, reproduce, simulate, sweep, train, tune,
};
use crate::terminal::note;

/// psonn: particle-swarm training of feed-forward networks (PSO-NN) and its BP-NN baseline.
#[derive(Parser, Debug)]
#[command(
    name = "psonn",
    version,
    about,
    propagate_version = true,
    args_override_self = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a network by PSO (PSO-NN) or back-propagation (BP-NN); writes a run folder.
    Train(Box<train::TrainArgs>),
    /// Identify a dynamic model of a record: candidates cross-validated on held-out blocks of
    /// the estimation part, the best refitted and tested; writes model.json and a report.
    Identify(Box<identify::IdentifyArgs>),
    /// Predict with a saved model; writes predictions in physical units.
    Predict(predict::PredictArgs),
    /// Reproduce the PSO-NN paper on the simulated robot: report, tables, Figures 7–9.
    Reproduce(reproduce::ReproduceArgs),
    /// Record a simulated plant to CSV.
    #[command(subcommand)]
    Simulate(simulate::SimulateCommand),
    /// Tune controllers by PSO: SCARA PID gains (Gaing's W(K)), servo-press cascade gains.
    #[command(subcommand)]
    Tune(tune::TuneCommand),
    /// Run a grid of PSO-NN trainings (swarm sizes × hidden sizes × seeds × data sets).
    Sweep(Box<sweep::SweepArgs>),
    /// Combine the folders of a sharded sweep.
    Merge(sweep::MergeArgs),
    /// Measure forward passes per second and time per PSO iteration, per backend and size.
    Bench(bench::BenchArgs),
    /// Run the training service: a JSON HTTP API with a job queue, event streams, a status page.
    Serve(Box<crate::service::ServeArgs>),
}

/// Parses the command line, runs the command, reports an error once.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(args) => train::run(*args),
        Command::Identify(args) => identify::run(*args),
        Command::Predict(args) => predict::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::Simulate(command) => simulate::run(command),
        Command::Tune(command) => tune::run(command),
        Command::Sweep(args) => sweep::run(*args),
        Command::Merge(args) => sweep::merge(args),
        Command::Serve(args) => crate::service::run(*args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            note!("psonn: {}", describe(&e));
            ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}
