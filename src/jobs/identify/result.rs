//! What an identification reports: each candidate's cross-validation, the chosen model and the
//! best linear one on the test part, the parts' sizes, the candidates left out, and a shard's
//! share of the block fits.

use serde::Serialize;

use super::score::Disqualified;
use super::FoldScore;
use crate::data::coverage::OutsideRange;
use crate::identification::model::Model;
use crate::identification::saturation::OutputLimit;
use crate::jobs::train::{FreeRunTrace, TrainResult};

/// What one shard of an identification did: its block fits, scored into the cache.
#[derive(Clone, Debug, Serialize)]
pub struct ShareDone {
    /// psonn's version.
    pub psonn_version: &'static str,
    /// The shard, `I/N`.
    pub shard: String,
    /// Block fits of this shard.
    pub block_fits: usize,
    /// Of them, taken from the cache.
    pub from_cache: usize,
    /// Block fits of the whole identification (every shard's).
    pub total_block_fits: usize,
    /// Seconds in all.
    pub seconds: f64,
}

/// A default candidate left out of a record, and why.
#[derive(Clone, Debug, Serialize)]
pub struct LeftOut {
    /// The candidate.
    pub name: String,
    /// Why.
    #[serde(flatten)]
    pub why: LeftOutWhy,
}

/// Why a default candidate was left out of a record.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum LeftOutWhy {
    /// A swarm fit: one fit would take more than the budget's bound.
    Work {
        /// Particle·steps one of its fits would take (particles × iterations × training rows).
        work: u64,
        /// The budget's bound.
        cap: u64,
        /// The smallest `--budget` that includes it.
        budget: u64,
    },
    /// A linear order whose lags leave a held-out block fewer than
    /// [`super::folds::MIN_BLOCK_ROWS`] rows to score.
    Lags {
        /// The block rows its lags need.
        needs: usize,
        /// The rows of the shortest block.
        blocks: usize,
    },
}

impl LeftOutWhy {
    /// Why, as the report and the CLI say it.
    pub fn sentence(&self) -> String {
        match self {
            Self::Work { work, cap, budget } => format!(
                "one fit would simulate {:.1e} particle·steps (particles × iterations × training rows), over the budget's {:.1e}; `--budget {budget}` includes it",
                *work as f64, *cap as f64
            ),
            Self::Lags { needs, blocks } => format!(
                "its lags leave too few rows to score: it needs blocks of {needs} rows, the blocks hold {blocks}"
            ),
        }
    }
}

/// Hears an identification's progress.
pub trait Watch {
    /// `done` of `total` fits; `what` names the last one finished (candidate and fold).
    fn fit(&mut self, done: usize, total: usize, what: &str);
}

impl<F: FnMut(usize, usize, &str)> Watch for F {
    fn fit(&mut self, done: usize, total: usize, what: &str) {
        self(done, total, what)
    }
}

/// A candidate's cross-validation.
#[derive(Clone, Debug, Serialize)]
pub struct CandidateReport {
    /// Its name (`arx-3`, `ss3-h10-lm/s1`).
    pub name: String,
    /// Linear (ARX, OE) or not.
    pub linear: bool,
    /// The `psonn train` flags that fit it.
    pub flags: String,
    /// Each held-out block's score, or why it does not count.
    pub folds: Vec<Result<FoldScore, Disqualified>>,
    /// The geometric mean of the folds' scores; `None` when disqualified.
    pub cv: Option<f64>,
    /// Seconds its fits took.
    pub seconds: f64,
    /// Why it may not be chosen although it has a CV score: too many other seeds of the same
    /// fit were disqualified, or its refit on the whole estimation part (or a member's) left the
    /// measured range there, failed from the later blocks' starts or kept its start (epoch 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ineligible: Option<String>,
}

impl CandidateReport {
    /// The first fold's reason for disqualifying the candidate.
    pub fn disqualified(&self) -> Option<(usize, &Disqualified)> {
        self.folds
            .iter()
            .enumerate()
            .find_map(|(k, f)| f.as_ref().err().map(|d| (k, d)))
    }
}

/// A model's free run on the test part.
#[derive(Clone, Debug, Serialize)]
pub struct TestFit {
    /// The candidate.
    pub name: String,
    /// RMS per output, physical units.
    pub rms: Vec<f64>,
    /// Fit per output, 100·(1 − ‖y − ŷ‖/‖y − ȳ‖).
    pub fit_percent: Vec<f64>,
    /// The run diverged as `psonn train` says it (far outside the range, not a number, or an
    /// RMS above the measured output's standard deviation).
    pub diverged: bool,
}

impl TestFit {
    /// The RMS of each output, as the report prints it.
    pub fn rms_text(&self) -> String {
        let v: Vec<String> = self.rms.iter().map(|v| format!("{v:.5}")).collect();
        v.join(", ")
    }

    /// The fit of each output, as the report prints it.
    pub fn fit_text(&self) -> String {
        let v: Vec<String> = self
            .fit_percent
            .iter()
            .map(|v| format!("{v:.1} %"))
            .collect();
        v.join(", ")
    }
}

/// What an identification found.
pub struct IdentifyResult {
    /// Every candidate's cross-validation, in the job's order.
    pub candidates: Vec<CandidateReport>,
    /// Index of the chosen candidate.
    pub chosen: usize,
    /// Index of the best linear candidate.
    pub best_linear: usize,
    /// The chosen candidate refitted on the whole estimation part.
    pub model: Model,
    /// Its run (a nonlinear candidate's `psonn train` result).
    pub run: Option<Box<TrainResult>>,
    /// The chosen model and the best linear one on the test part.
    pub test: [TestFit; 2],
    /// Their free runs there (`network`: the chosen model's; `arx`: the best linear one's).
    pub trace: FreeRunTrace,
    /// Rows of the estimation and test parts, and the blocks.
    pub parts: Parts,
    /// Seconds in all.
    pub seconds: f64,
    /// Default candidates left out of this record (a swarm fit over the budget's bound, a linear
    /// order too long for the blocks).
    pub left_out: Vec<LeftOut>,
    /// A chosen mean's members, each refitted: name and model, once per draw (empty
    /// otherwise).
    pub ensemble: Vec<(String, Model)>,
    /// Block fits (candidates × blocks).
    pub block_fits: usize,
    /// Of them, taken from the cache (an earlier run's or a shard's).
    pub from_cache: usize,
    /// Where the outputs saturate in the estimation part: every simulated run was held there.
    pub output_limits: Vec<OutputLimit>,
}

/// The size of one fit.
#[derive(Clone, Copy, Debug)]
pub struct FitSize {
    /// Particles of its swarm (the OE refinement's for a linear candidate).
    pub particles: usize,
    /// Parameters per particle.
    pub params: usize,
    /// Training rows.
    pub samples: usize,
    /// Iterations or epochs.
    pub iterations: u32,
    /// Inputs and outputs of its network.
    pub columns: usize,
}

/// The sizes of the parts.
#[derive(Clone, Debug, Serialize)]
pub struct Parts {
    /// What the record is called.
    pub source: String,
    /// Estimation rows.
    pub estimation: usize,
    /// Test rows.
    pub test: usize,
    /// The held-out blocks (rows of the estimation part).
    pub blocks: Vec<std::ops::Range<usize>>,
    /// The test part's columns with values outside the estimation part's ranges (the
    /// normalisation ranges): every model extrapolates there, which no held-out block tested.
    pub test_outside_range: Vec<OutsideRange>,
}
