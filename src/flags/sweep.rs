//! The flags of `psonn sweep` and the grid they describe (the CLI, the service and the Python
//! package's `psonn.sweep`).

// The fields' doc comments are the CLI's help text: their `[...]` are optional parts of a
// value (`NU,NY[,NK]`), not links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::path::PathBuf;

use clap::{Args, ValueHint};

use crate::jobs::sweep::SweepPlan;
use crate::Error;

use super::CommonArgs;

/// Flags of `psonn sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Swarm sizes.
    #[arg(long, value_delimiter = ',', value_name = "N,N,...")]
    pub particles: Vec<usize>,
    /// Hidden-layer sizes (for H in --layers-template).
    #[arg(long, value_delimiter = ',', value_name = "H,H,...")]
    pub hidden: Vec<usize>,
    /// Seeds 1..=N per (particles, hidden).
    #[arg(long, default_value_t = 5)]
    pub seeds: u32,
    /// Data sets: arbitrary, circle or CSV files (with --inputs/--outputs).
    #[arg(long, value_delimiter = ',', default_value = "arbitrary", value_hint = ValueHint::FilePath)]
    pub dataset: Vec<String>,
    /// Input columns of CSV data sets.
    #[arg(long, value_delimiter = ',')]
    pub inputs: Vec<String>,
    /// Output columns of CSV data sets.
    #[arg(long, value_delimiter = ',')]
    pub outputs: Vec<String>,
    /// Layer list with H for the hidden size.
    #[arg(long, default_value = "2,H,2")]
    pub layers_template: String,
    /// PSO iterations (BP/LM epochs) per run.
    #[arg(long, default_value_t = 1000)]
    pub iterations: u32,
    /// pso, bp, lm, pso-lm or clpso in every cell (bp and lm start from the best particle of the cell's
    /// initial swarm; pso-lm polishes with the train command's defaults).
    #[arg(long, default_value = "pso")]
    pub method: String,
    /// The swarm's topology in every cell: global, ring (radius 1), von-neumann, random,
    /// dms[:GROUP:REGROUP] or nearest[:K[:P]].
    #[arg(long, default_value = "global")]
    pub topology: String,
    /// The velocity rule in every cell: inertia (0.9 → 0.4, c1 = c2 = 2), constriction
    /// (χ with c1 = c2 = 2.05), competitive[:PHI] or comprehensive[:GAP].
    #[arg(long, default_value = "inertia")]
    pub velocity: String,
    /// exact or fast arithmetic (see `psonn train --help`).
    #[arg(long, default_value = "exact")]
    pub numerics: String,
    /// NARX lags NU,NY[,NK] for CSV time series (see `psonn train --help`).
    #[arg(long, value_name = "NU,NY[,NK]")]
    pub lags: Option<String>,
    /// Train/test split of CSV data sets: interleaved, halves or column.
    #[arg(long, default_value = "interleaved")]
    pub split: String,
    /// With --lags: one-step or simulation (see `psonn train --help`).
    #[arg(long, default_value = "one-step")]
    pub fit: String,
    /// With --fit simulation: windows of H steps.
    #[arg(long, value_name = "H")]
    pub horizon: Option<usize>,
    /// With --lags: the numeric column numbering the records of a CSV data set.
    #[arg(long, value_name = "COLUMN")]
    pub record: Option<String>,
    /// net (the template's network) or ss (a neural state-space model whose f and g have each
    /// cell's hidden size; needs --lags N,N and --fit simulation; see `psonn train --help`).
    #[arg(long, default_value = "net")]
    pub model: String,
    /// --model ss: states (default: outputs × N, the ARX realisation's).
    #[arg(long, value_name = "NX")]
    pub states: Option<usize>,
    /// The grid from a TOML file instead of the flags above.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["particles", "hidden"])]
    pub config: Option<PathBuf>,
    /// Run every cell alone even on a GPU (by default a GPU runs the cells of one network and
    /// data set together in the same dispatches).
    #[arg(long)]
    pub no_batch: bool,
    /// Run only cells i, i+N, … of the sorted grid (0-based I/N), e.g. a Slurm array task.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
}

impl SweepArgs {
    /// The grid these flags (or `--config`) describe.
    pub fn plan(&self) -> Result<SweepPlan, Error> {
        let plan = match &self.config {
            Some(path) => SweepPlan::from_toml(path)?,
            None => SweepPlan {
                particles: self.particles.clone(),
                hidden: self.hidden.clone(),
                seeds: self.seeds,
                datasets: self.dataset.clone(),
                inputs: self.inputs.clone(),
                outputs: self.outputs.clone(),
                layers_template: self.layers_template.clone(),
                iterations: self.iterations,
                numerics: self.numerics.clone(),
                method: self.method.clone(),
                topology: self.topology.clone(),
                velocity: self.velocity.clone(),
                lags: self.lags.clone(),
                split: self.split.clone(),
                fit: self.fit.clone(),
                horizon: self.horizon,
                record: self.record.clone(),
                model: self.model.clone(),
                states: self.states,
            },
        };
        plan.validate()?;
        Ok(plan)
    }
}
