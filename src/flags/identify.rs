//! The flags of `psonn identify` and the job they describe (the CLI's; the service and Python
//! parse an identification through the same [`IdentifyArgs`]).

use std::path::PathBuf;

use clap::Args;

use crate::data::normalise::parse_named_range;
use crate::jobs::identify::{candidates, folds, IdentifyJob};
use crate::jobs::sweep::Shard;
use crate::jobs::train::DataSource;
use crate::{ConfigError, Error};

use super::CommonArgs;

/// Flags of `psonn identify`.
#[derive(Args, Debug)]
pub struct IdentifyArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// The record, a CSV file with a header, rows in time order: its first half estimates and
    /// its second half tests, unless --test-data gives the test record.
    #[arg(long, value_name = "FILE")]
    pub data: PathBuf,
    /// A separate test record with the same columns: all of --data then estimates.
    #[arg(long, value_name = "FILE")]
    pub test_data: Option<PathBuf>,
    /// What summary.json and messages call the --data file (default: its path).
    #[arg(long, value_name = "NAME")]
    pub data_name: Option<String>,
    /// Input columns by name.
    #[arg(long, value_delimiter = ',', value_name = "A,B", required = true)]
    pub inputs: Vec<String>,
    /// Output columns by name.
    #[arg(long, value_delimiter = ',', value_name = "C,D", required = true)]
    pub outputs: Vec<String>,
    /// Fixed normalisation range of a column, eq. (8); repeatable. Unset columns use the
    /// estimation part's min and max.
    #[arg(long = "range", value_name = "NAME=MIN:MAX")]
    pub ranges: Vec<String>,
    /// Contiguous blocks the estimation part is cut into; each is held out once.
    #[arg(long, default_value_t = folds::DEFAULT_FOLDS)]
    pub folds: usize,
    /// The default grid's size: each nonlinear swarm candidate is fitted from this many seeds
    /// (from --seed on), each LM candidate from three times as many, so the run takes about
    /// this many times as long.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub budget: u32,
    /// Add a candidate: NAME=FLAGS, the flags of `psonn train` (with --lags); repeatable. Fitted
    /// from --budget seeds like the default ones.
    #[arg(long = "candidate", value_name = "NAME=FLAGS")]
    pub candidates: Vec<String>,
    /// default (ARX and OE of orders 1 to --max-order and the default nonlinear fits) or linear
    /// (ARX and OE only: with --candidate, only those besides the linear models).
    #[arg(long, default_value = "default")]
    pub grid: String,
    /// The highest ARX and OE order of the grid (n_u = n_y = 1 … N); on a short record the
    /// orders whose lags leave a held-out block fewer than 30 rows to score are left out.
    #[arg(long, default_value_t = candidates::LINEAR_ORDERS, value_name = "N")]
    pub max_order: usize,
    /// Score only shard I of N of the block fits into --out's cv/ and choose nothing (a
    /// cluster's job array, every shard on one shared folder); the same command without
    /// --shard then takes every score from there and chooses, refits and tests.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Leave out the means: by default the mean of each nonlinear fit's seeds (their free runs
    /// averaged) and an ensemble selected across all candidates (members drawn while they lower
    /// the blocks' score) are scored on the held-out blocks as more candidates, and when one is
    /// chosen its members are refitted and written to --out's ensemble/.
    #[arg(long)]
    pub no_ensemble: bool,
    /// Hold saturated outputs: an output that sits exactly at its largest or smallest value in
    /// at least 1 % of the estimation rows (a sensor's range, an overflow) is held at that
    /// limit in every candidate's free run and in model.json's.
    #[arg(long)]
    pub saturation: bool,
}

/// The highest `--max-order` taken: ARX and OE orders past it need blocks longer than most
/// records give, and their least squares grows with the square of the regressors.
const MAX_ORDER: usize = 50;

impl IdentifyArgs {
    /// The results folder (default `runs/identify`).
    pub fn out_dir(&self) -> PathBuf {
        self.common.out_dir("runs/identify")
    }

    /// The library job these flags describe.
    pub fn job(&self) -> Result<IdentifyJob, Error> {
        if self.budget == 0 || self.budget > 64 {
            return Err(ConfigError::new(
                "budget",
                format!("expected 1 to 64, got {}", self.budget),
            )
            .into());
        }
        let seed = self.common.seed_or(1);
        let mut job = IdentifyJob::new(
            DataSource::csv_named(self.data.clone(), self.data_name.as_deref()),
            self.test_data.clone().map(DataSource::csv),
            (self.inputs.clone(), self.outputs.clone()),
            self.budget,
            seed,
        );
        job.folds = self.folds;
        if !(1..=MAX_ORDER).contains(&self.max_order) {
            return Err(ConfigError::new(
                "max-order",
                format!("expected 1 to {MAX_ORDER}, got {}", self.max_order),
            )
            .into());
        }
        match self.grid.as_str() {
            // The default grid with its linear orders up to --max-order.
            "default" => {
                let columns = (self.inputs.len(), self.outputs.len());
                job.candidates =
                    candidates::default_grid(columns, self.budget, seed, self.max_order);
            }
            "linear" => job.candidates = candidates::linear_grid(self.max_order),
            other => {
                return Err(ConfigError::new(
                    "grid",
                    format!("expected default or linear, got '{other}'"),
                )
                .into())
            }
        }
        let seeds: Vec<u64> = (0..self.budget as u64).map(|s| seed + s).collect();
        for c in &self.candidates {
            job.candidates
                .extend(candidates::parse_candidate(c, &seeds)?);
        }
        for r in &self.ranges {
            let (name, range) = parse_named_range(r)?;
            job.ranges.insert(name, range);
        }
        job.shard = self.shard.as_deref().map(Shard::parse).transpose()?;
        job.ensembles = !self.no_ensemble;
        job.saturation = self.saturation;
        job.cache = Some(self.out_dir().join("cv"));
        // As many fits at a time as --threads (0: every core).
        job.workers = match self.common.threads {
            0 => std::thread::available_parallelism().map_or(1, usize::from),
            n => n,
        };
        Ok(job)
    }
}
