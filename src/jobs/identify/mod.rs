//! The identify job: a record in, a validated model out. Every candidate (ARX and OE over
//! orders, nonlinear fits from several seeds) is fitted on the estimation part's other blocks
//! and scored by its free run on the held-out one ([`folds`], [`score`]); the best
//! cross-validated candidate, never one that scores worse than the best linear model, is
//! refitted on the whole estimation part, and only then simulated on the test part, which
//! decides nothing.

pub mod candidates;
mod ensemble_selection;
pub mod folds;
mod report;
pub mod score;
mod seed_mean;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::backend::Backend;
use crate::data::coverage::{self, OutsideRange};
use crate::data::{Column, DatasetSpec, Range, Split, Table};
use crate::error::{ConfigError, DataError, Error};
use crate::identification::model::Model;
use crate::identification::saturation::{self, OutputLimit};
use crate::jobs::sweep::Shard;
use crate::jobs::train::{DataSource, FreeRunTrace, TrainJob, TrainResult};
use crate::optim::stop::StopSignal;
use crate::vocabulary::setting;

pub use candidates::Candidate;
pub use score::{Disqualified, FoldScore};
use seed_mean::FreeRun;

/// Everything that defines an identification.
#[derive(Clone, Debug)]
pub struct IdentifyJob {
    /// The record: the estimation part, or (without `test_source`) the whole record, whose
    /// first half estimates and second half tests.
    pub source: DataSource,
    /// A separate test record (same columns).
    pub test_source: Option<DataSource>,
    /// Input columns.
    pub inputs: Vec<String>,
    /// Output columns.
    pub outputs: Vec<String>,
    /// Fixed normalisation ranges; other columns take the estimation part's min and max.
    pub ranges: BTreeMap<String, Range>,
    /// Blocks of the estimation part ([`folds::DEFAULT_FOLDS`]).
    pub folds: usize,
    /// The candidates, in report order.
    pub candidates: Vec<Candidate>,
    /// Where each fold's score is kept as it is made, so a stopped run resumes where it was.
    pub cache: Option<PathBuf>,
    /// Raised to stop between fits.
    pub stop: StopSignal,
    /// Fits run at a time (each on the backend's own threads too).
    pub workers: usize,
    /// The particle·steps one bounded (default-grid swarm) fit may take; past it the
    /// candidate is left out, and the report says so. None: no bound.
    pub swarm_work_cap: Option<u64>,
    /// The share of the block fits this process scores into the cache ([`IdentifyJob::
    /// run_share`]); None: all of them, then the choice ([`IdentifyJob::run`]).
    pub shard: Option<Shard>,
    /// Whether the means are candidates too: of each nonlinear fit's seeds (their free runs on
    /// each held-out block, averaged), and the ensemble selected across every candidate
    /// (docs/identify.md, "The selected ensemble").
    pub ensembles: bool,
    /// Whether outputs that saturate in the estimation part are held at their limits in every
    /// simulated run ([`crate::identification::saturation`]; off by default: docs/identify.md,
    /// "Saturated outputs").
    pub saturation: bool,
}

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
    /// [`folds::MIN_BLOCK_ROWS`] rows to score.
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

/// A job within its swarm bound: its candidates, their train jobs in the same order, and the
/// default candidates the bound left out.
struct Loaded {
    job: IdentifyJob,
    templates: Vec<TrainJob>,
    left_out: Vec<LeftOut>,
}

/// The estimation and test parts with the columns' ranges, the outputs' spread and where they
/// saturate.
struct Data {
    estimation: Arc<Table>,
    test: Arc<Table>,
    spec: DatasetSpec,
    outputs: Vec<Column>,
    scale: Vec<f64>,
    limits: Vec<OutputLimit>,
}

impl Data {
    /// `model` with the outputs' limits, so that its runs are held as identify's are.
    fn limited(&self, model: Model) -> Model {
        Model {
            output_limits: self.limits.clone(),
            ..model
        }
    }

    /// `run` (rows × outputs) held at the outputs' limits.
    fn held(&self, mut run: FreeRun) -> FreeRun {
        saturation::hold(&self.limits, &self.outputs, &mut run);
        run
    }

    /// A free run (as simulated) judged against `measured` by the blocks' rule and scored held
    /// at the outputs' limits: it may pass a limit only where the measured output sits at it.
    /// Returns the judgement and the held run (both runs checked, the held one scored).
    fn judge(
        &self,
        measured: &[Vec<f64>],
        run: FreeRun,
    ) -> (Result<score::FoldScore, Disqualified>, FreeRun) {
        let seen = saturation::excused(&self.limits, &self.outputs, measured, &run);
        let held = self.held(run);
        let judged = score::check(&self.outputs, &seen)
            .and_then(|()| score::check(&self.outputs, &held))
            .map(|()| score::fold_score(&self.outputs, &self.scale, measured, &held));
        (judged, held)
    }
}

impl IdentifyJob {
    /// The default job on a record: the default grid at `budget`, [`folds::DEFAULT_FOLDS`].
    pub fn new(
        source: DataSource,
        test_source: Option<DataSource>,
        (inputs, outputs): (Vec<String>, Vec<String>),
        budget: u32,
        seed: u64,
    ) -> Self {
        let columns = (inputs.len(), outputs.len());
        let candidates = candidates::default_grid(columns, budget, seed, candidates::LINEAR_ORDERS);
        Self {
            source,
            test_source,
            inputs,
            outputs,
            ranges: BTreeMap::new(),
            folds: folds::DEFAULT_FOLDS,
            candidates,
            cache: None,
            stop: StopSignal::new(),
            workers: 1,
            swarm_work_cap: Some(candidates::SWARM_WORK_PER_BUDGET * u64::from(budget.max(1))),
            shard: None,
            ensembles: true,
            saturation: false,
        }
    }

    /// The default candidates this record cannot take, left out; the rest of the job as it is:
    /// the bounded swarm fits whose one fit would take more than `cap`, and the linear orders
    /// whose lags leave a held-out block fewer than [`folds::MIN_BLOCK_ROWS`] rows (the grid's
    /// highest orders on a short record; a user's candidate is never left out, and a record too
    /// short for the lowest order is refused when the blocks are cut). `rows`: the estimation
    /// part's.
    /// `templates`: the candidates' train jobs ([`IdentifyJob::validate`]); the kept ones are
    /// returned with the job.
    fn within_bounds(&self, templates: Vec<TrainJob>, cap: u64, rows: usize) -> Loaded {
        // A fold's fit trains on every block but one: at most this many rows.
        let (rows, block) = (rows - rows / self.folds.max(1), rows / self.folds.max(1));
        let start = |t: &TrainJob| t.lags.map_or(0, |l| l.start());
        // The lowest order stays, so that a record too short for it is refused with the sizes.
        let lowest = self
            .candidates
            .iter()
            .zip(&templates)
            .filter(|(c, _)| c.is_linear())
            .map(|(_, t)| start(t))
            .min();
        let mut kept = Vec::new();
        let mut kept_templates = Vec::new();
        let mut left_out = Vec::new();
        for (c, t) in self.candidates.iter().zip(templates) {
            let needs = start(&t) + folds::MIN_BLOCK_ROWS;
            if c.is_linear() && needs > block && Some(start(&t)) != lowest {
                let why = LeftOutWhy::Lags {
                    needs,
                    blocks: block,
                };
                left_out.push(LeftOut {
                    name: c.name(),
                    why,
                });
                continue;
            }
            let swarm = t.method.is_plain_swarm();
            if let (Candidate::Train { bounded: true, .. }, true) = (c, swarm) {
                let work = t.pso.particles as u64 * u64::from(t.pso.iterations) * rows as u64;
                if work > cap {
                    let per = candidates::SWARM_WORK_PER_BUDGET;
                    let budget = work.div_ceil(per);
                    let why = LeftOutWhy::Work { work, cap, budget };
                    left_out.push(LeftOut {
                        name: c.name(),
                        why,
                    });
                    continue;
                }
            }
            kept.push(c.clone());
            kept_templates.push(t);
        }
        let job = IdentifyJob {
            candidates: kept,
            swarm_work_cap: None,
            ..self.clone()
        };
        Loaded {
            job,
            templates: kept_templates,
            left_out,
        }
    }

    /// The candidates' flags checked, the parts loaded once, and the job within its swarm bound
    /// where it has one ([`IdentifyJob::within_bounds`]) with what that left out.
    fn loaded(&self) -> Result<(Loaded, Data), Error> {
        let templates = self.validate()?;
        let data = self.data()?;
        let loaded = match self.swarm_work_cap {
            Some(cap) => self.within_bounds(templates, cap, data.estimation.rows()),
            None => Loaded {
                job: self.clone(),
                templates,
                left_out: Vec::new(),
            },
        };
        Ok((loaded, data))
    }

    /// Checks the settings and every candidate's flags without loading data: the candidates'
    /// train jobs (a linear candidate's is its lags' job).
    pub fn validate(&self) -> Result<Vec<TrainJob>, Error> {
        if self.inputs.is_empty() || self.outputs.is_empty() {
            return Err(ConfigError::new("inputs", "identify needs ⟨inputs⟩ and ⟨outputs⟩").into());
        }
        if self.folds < 2 || self.folds > 20 {
            return Err(ConfigError::new(
                "folds",
                format!("expected 2 to 20 blocks, got {}", self.folds),
            )
            .into());
        }
        if !self.candidates.iter().any(Candidate::is_linear) {
            return Err(ConfigError::new(
                "candidate",
                "the candidates need at least one linear model (the answer when nothing nonlinear beats it)",
            )
            .into());
        }
        self.candidates.iter().map(|c| self.template(c)).collect()
    }

    /// The train job of a candidate, on a placeholder source.
    fn template(&self, c: &Candidate) -> Result<TrainJob, Error> {
        let regressors = |order: usize| order * (self.inputs.len() + self.outputs.len());
        let (flags, seed) = match c {
            Candidate::Arx { order } | Candidate::Oe { order } => (
                vec![
                    "--lags".to_string(),
                    format!("{order},{order}"),
                    "--layers".to_string(),
                    format!("{},{}", regressors(*order), self.outputs.len()),
                ],
                1,
            ),
            Candidate::Train { flags, seed, .. } => (flags.clone(), *seed),
        };
        let mut words = vec![
            "--data".to_string(),
            "estimation.csv".to_string(),
            "--test-data".to_string(),
            "held-out.csv".to_string(),
            "--inputs".to_string(),
            self.inputs.join(","),
            "--outputs".to_string(),
            self.outputs.join(","),
            "--seed".to_string(),
            seed.to_string(),
        ];
        words.extend(flags);
        let args = crate::flags::TrainArgs::from_words(&words)
            .map_err(|e| ConfigError::new("candidate", format!("'{}': {}", c.name(), e.reason)))?;
        let job = args.job().map_err(|e| match e {
            Error::Config(e) => ConfigError::new(
                "candidate",
                format!("'{}': {}: {}", c.name(), setting(&e.field, None), e.reason),
            )
            .into(),
            other => other,
        })?;
        if job.lags.is_none() {
            return Err(ConfigError::new(
                "candidate",
                format!("'{}': a dynamic model needs ⟨lags⟩", c.name()),
            )
            .into());
        }
        job.validate().map_err(|e| match e {
            Error::Config(e) => Error::from(ConfigError::new(
                "candidate",
                format!("'{}': {}: {}", c.name(), setting(&e.field, None), e.reason),
            )),
            other => other,
        })?;
        Ok(job)
    }

    /// The size of every fit on the whole estimation part (the largest of a candidate's fits),
    /// in the job's order (without the candidates the swarm bound leaves out), checked against
    /// the data: what the service admits a job by.
    pub fn fit_sizes(&self) -> Result<Vec<FitSize>, Error> {
        let (Loaded { job, templates, .. }, data) = self.loaded()?;
        job.candidates
            .iter()
            .zip(&templates)
            .map(|(c, template)| {
                let job = fitted_on(template, &data.spec, &data.estimation, &data.test);
                let (prepared, layout) = job.prepare()?;
                let (particles, iterations) = match c {
                    Candidate::Arx { .. } | Candidate::Oe { .. } => crate::jobs::train::OE_SWARM,
                    Candidate::Train { .. } => (job.pso.particles, job.iterations()),
                };
                Ok(FitSize {
                    particles,
                    params: layout.params(),
                    samples: prepared.train.len,
                    iterations,
                    columns: layout.inputs() + layout.outputs(),
                })
            })
            .collect()
    }

    /// Loads the parts: estimation and test, ranges fixed from the estimation part.
    fn data(&self) -> Result<Data, Error> {
        let plain = DatasetSpec {
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            ranges: BTreeMap::new(),
            split: Split::Interleaved,
        };
        let record = self.source.load(&plain)?;
        let (estimation, test) = match &self.test_source {
            Some(t) => (record, t.load(&plain)?),
            None => {
                let half = record.rows().div_ceil(2);
                let (mut e, mut t) = (record.slice(0..half), record.slice(half..record.rows()));
                e.source = format!("{} (first half)", record.source);
                t.source = format!("{} (second half)", record.source);
                (e, t)
            }
        };
        let mut spec = plain;
        for name in spec.numeric_columns() {
            let range = match self.ranges.get(&name) {
                Some(r) => *r,
                None => {
                    let v = estimation.column(&name).unwrap_or(&[]);
                    let (lo, hi) = v
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                            (a.min(x), b.max(x))
                        });
                    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
                        return Err(DataError::Whole {
                            path: estimation.source.clone(),
                            message: format!(
                                "column '{name}' is constant in the estimation part ({} rows): nothing to identify from it",
                                estimation.rows()
                            ),
                        }
                        .into());
                    }
                    Range { min: lo, max: hi }
                }
            };
            spec.ranges.insert(name, range);
        }
        let outputs: Vec<Column> = self
            .outputs
            .iter()
            .map(|n| Column {
                name: n.clone(),
                range: spec.ranges[n],
            })
            .collect();
        let measured = rows_of(&estimation, &self.outputs);
        let scale = score::spread(&measured, outputs.len());
        let limits = if self.saturation {
            saturation::detect(&self.outputs, &estimation)
        } else {
            Vec::new()
        };
        Ok(Data {
            estimation: Arc::new(estimation),
            test: Arc::new(test),
            spec,
            outputs,
            scale,
            limits,
        })
    }

    /// Runs every candidate on every fold, chooses, refits and tests.
    pub fn run(
        &self,
        backend: &dyn Backend,
        watch: &mut dyn Watch,
    ) -> Result<IdentifyResult, Error> {
        if let Some(shard) = self.shard {
            return Err(ConfigError::new(
                "shard",
                format!("shard {shard} scores its share of the block fits (run_share); the choice is made by a run without a shard"),
            )
            .into());
        }
        let (loaded, data) = self.loaded()?;
        let mut result = loaded.job.run_on(loaded.templates, data, backend, watch)?;
        result.left_out = loaded.left_out;
        Ok(result)
    }

    /// [`IdentifyJob::run`] on the loaded parts, every candidate of this job (`templates`: their
    /// train jobs).
    fn run_on(
        &self,
        templates: Vec<TrainJob>,
        data: Data,
        backend: &dyn Backend,
        watch: &mut dyn Watch,
    ) -> Result<IdentifyResult, Error> {
        let start = Instant::now();
        let folds = self.prepare(&templates, &data)?;
        let scored = self.cross_validate(backend, (&templates, &folds, &data), watch, None)?;
        let from_cache = scored.from_cache;
        let scored = scored.gathered(self.candidates.len(), folds.len())?;
        let mut reports = Vec::with_capacity(self.candidates.len());
        for ((c, scores), seconds) in self
            .candidates
            .iter()
            .zip(scored.scores)
            .zip(scored.seconds)
        {
            let cv = scores
                .iter()
                .map(|s| s.as_ref().ok().map(|f| f.score))
                .collect::<Option<Vec<f64>>>()
                .and_then(|s| score::cv_score(&s));
            reports.push(CandidateReport {
                name: c.name(),
                linear: c.is_linear(),
                flags: c.flags(),
                folds: scores,
                cv,
                seconds,
                ineligible: None,
            });
        }
        mark_fragile_fits(&self.candidates, &mut reports);
        // Each report's seeds: itself, or a seed mean's (appended after every candidate).
        let mut members_of: Vec<Vec<usize>> = (0..reports.len()).map(|i| vec![i]).collect();
        // The reports that are seed means (of one fit's seeds).
        let mut seed_means = BTreeSet::new();
        // Every held-out block's measured rows: a run covers the last rows of its block.
        let blocks: Vec<Vec<Vec<f64>>> = folds
            .iter()
            .map(|f| rows_of(&f.held_out, &self.outputs))
            .collect();
        let library = ensemble_selection::Library {
            runs: &scored.runs,
            blocks: &blocks,
            outputs: &data.outputs,
            scale: &data.scale,
        };
        if self.ensembles {
            for mean in seed_mean::seed_means(&self.candidates, &reports, &library) {
                seed_means.insert(reports.len());
                reports.push(mean.report);
                members_of.push(mean.members);
            }
            if let Some(selected) =
                ensemble_selection::select_ensemble(&reports, self.candidates.len(), &library)
            {
                reports.push(selected.report);
                members_of.push(selected.members);
            }
        }
        watch.fit(scored.fits, scored.fits, "refit");
        // Each refit runs over the test part too, but what is chosen reads only the
        // estimation part: a refit whose free run over it leaves the measured range (the
        // blocks' rule) makes its candidate, and any mean it is a member of, ineligible; a
        // nonlinear choice whose refit (a mean's: its members' runs averaged), started from the
        // later blocks' first samples, does not beat the best linear candidate's CV score there
        // is ineligible itself; and the choice is made again.
        let refit = |i: usize| fitted_on(&templates[i], &data.spec, &data.estimation, &data.test);
        let internal =
            |what: &str| Error::Backend(crate::error::BackendError::Internal(what.to_string()));
        // Every refit made, by candidate: a choice made again refits only what is new to it.
        let mut linear_fits: BTreeMap<usize, (Model, FreeRunTrace)> = BTreeMap::new();
        let mut member_fits: BTreeMap<usize, Refitted> = BTreeMap::new();
        let (chosen, best_linear, refit_members) = loop {
            let (chosen, best_linear) = choose(&reports, self.candidates.len())?;
            if let std::collections::btree_map::Entry::Vacant(slot) = linear_fits.entry(best_linear)
            {
                let c = &self.candidates[best_linear];
                slot.insert(self.linear_fit(backend, c, &refit(best_linear))?);
            }
            if let Some(why) = linear_fits
                .get(&best_linear)
                .and_then(|(model, _)| refit_fault(model, &data))
            {
                reports[best_linear].ineligible = Some(why);
                continue;
            }
            if chosen == best_linear {
                break (chosen, best_linear, None);
            }
            let mut distinct = members_of[chosen].clone();
            distinct.sort_unstable();
            distinct.dedup();
            let new: Vec<usize> = distinct
                .iter()
                .copied()
                .filter(|i| !member_fits.contains_key(i))
                .collect();
            member_fits.extend(
                new.iter()
                    .copied()
                    .zip(self.refit_members(backend, &new, &refit, &data)?),
            );
            let faults: Vec<(usize, String)> = distinct
                .iter()
                .filter_map(|&i| {
                    let r = member_fits.get(&i)?;
                    refit_fault(&r.model, &data)
                        .or_else(|| r.result.as_ref().and_then(kept_start))
                        .map(|w| (i, w))
                })
                .collect();
            if faults.is_empty() {
                let restart = match (reports[chosen].linear, reports[best_linear].cv) {
                    (false, Some(bar)) => {
                        let models: Vec<&Model> = members_of[chosen]
                            .iter()
                            .filter_map(|i| member_fits.get(i).map(|r| &r.model))
                            .collect();
                        restart_fault(&models, &data, &folds, bar)
                    }
                    _ => None,
                };
                match restart {
                    None => break (chosen, best_linear, Some(distinct)),
                    Some(why) => {
                        reports[chosen].ineligible = Some(why);
                        continue;
                    }
                }
            }
            for (i, why) in &faults {
                reports[*i].ineligible = Some(why.clone());
            }
            if reports[chosen].ineligible.is_none() {
                let names: Vec<&str> = faults
                    .iter()
                    .map(|(i, _)| reports[*i].name.as_str())
                    .collect();
                reports[chosen].ineligible = Some(format!(
                    "{REFIT_REFUSED}, its member {} failed the refit's checks there",
                    names.join(", ")
                ));
            }
            // A seed mean whose member's refit failed is made again of the seeds whose refits
            // passed (all refitted already), scored on the blocks as the first was, and
            // competes in its place: with more seeds (a larger budget) one bad refit is more
            // likely, and it should cost the fit that seed, not its mean.
            if seed_means.contains(&chosen) {
                let failed: Vec<usize> = faults.iter().map(|(i, _)| *i).collect();
                let members = &members_of[chosen];
                if let Some(mean) =
                    seed_mean::without(&self.candidates, &reports, &library, members, &failed)
                {
                    seed_means.insert(reports.len());
                    reports.push(mean.report);
                    members_of.push(mean.members);
                }
            }
        };
        let linear = linear_fits
            .remove(&best_linear)
            .ok_or_else(|| internal("the best linear candidate was not refitted"))?;
        let linear_run = data.held(trace_of(&self.candidates[best_linear], &linear.1));
        // Each model's free run is scored against the measured rows of its own trace: the
        // lags of two models start their runs at different rows.
        let linear_test = test_fit(
            &reports[best_linear].name,
            &data,
            &linear.1.measured,
            &linear_run,
        );
        let mut ensemble = Vec::new();
        let (model, run, trace, chosen_test) = match refit_members {
            None => {
                let trace = FreeRunTrace {
                    network: linear_run.clone(),
                    arx: linear_run,
                    oe: Vec::new(),
                    model: "chosen model",
                    ..linear.1
                };
                (data.limited(linear.0), None, trace, linear_test.clone())
            }
            Some(distinct) => {
                let refits = distinct
                    .iter()
                    .map(|i| {
                        member_fits
                            .remove(i)
                            .ok_or_else(|| internal("a member was not refitted"))
                    })
                    .collect::<Result<Vec<Refitted>, Error>>()?;
                // The chosen fit refitted, or each member of a chosen mean (a fit's seeds, a
                // selected ensemble's candidates); the runs averaged, a member once per draw.
                let members = &members_of[chosen];
                let of = |i: usize| &refits[distinct.binary_search(&i).unwrap_or(0)];
                // Every run ends at the test part's last row; a member of longer lags starts later.
                let steps = refits.iter().map(|r| r.steps.len()).min().unwrap_or(0);
                let tail = |v: &[Vec<f64>]| v[v.len() - steps..].to_vec();
                let first = &refits[0];
                if refits.iter().any(|r| {
                    r.steps[r.steps.len() - steps..] != first.steps[first.steps.len() - steps..]
                }) {
                    return Err(internal("the members' test runs end on different steps"));
                }
                let drawn: Vec<&FreeRun> = members.iter().map(|&i| &of(i).run).collect();
                let own = FreeRunTrace {
                    steps: first.steps[first.steps.len() - steps..].to_vec(),
                    measured: tail(&first.measured),
                    network: seed_mean::mean_run(&drawn),
                    arx: Vec::new(),
                    oe: Vec::new(),
                    model: "chosen model",
                    outputs: first.outputs.clone(),
                };
                let chosen_test =
                    test_fit(&reports[chosen].name, &data, &own.measured, &own.network);
                if members.len() > 1 {
                    ensemble = members
                        .iter()
                        .map(|&i| (reports[i].name.clone(), data.limited(of(i).model.clone())))
                        .collect();
                }
                // model.json and run/: the member drawn most often, of those the one with the
                // lowest CV score (a seed mean's: its best seed).
                let weight = |i: usize| members.iter().filter(|&&m| m == i).count();
                let cv = |i: usize| reports[i].cv.unwrap_or(f64::INFINITY);
                let best = distinct
                    .iter()
                    .copied()
                    .min_by(|&a, &b| weight(b).cmp(&weight(a)).then(cv(a).total_cmp(&cv(b))))
                    .unwrap_or(chosen);
                let mut refits = refits;
                let best = refits.swap_remove(distinct.binary_search(&best).unwrap_or(0));
                // The picture: the steps both runs cover, the best linear run looked up by step.
                let at: BTreeMap<usize, &Vec<f64>> =
                    linear.1.steps.iter().copied().zip(&linear_run).collect();
                let rows: Vec<usize> = (0..own.steps.len())
                    .filter(|&i| at.contains_key(&own.steps[i]))
                    .collect();
                let trace = FreeRunTrace {
                    steps: rows.iter().map(|&i| own.steps[i]).collect(),
                    measured: rows.iter().map(|&i| own.measured[i].clone()).collect(),
                    network: rows.iter().map(|&i| own.network[i].clone()).collect(),
                    arx: rows.iter().map(|&i| at[&own.steps[i]].clone()).collect(),
                    oe: Vec::new(),
                    model: "chosen model",
                    outputs: own.outputs.clone(),
                };
                (
                    data.limited(best.model),
                    best.result.map(Box::new),
                    trace,
                    chosen_test,
                )
            }
        };
        let test = [chosen_test, linear_test];
        Ok(IdentifyResult {
            candidates: reports,
            chosen,
            best_linear,
            model,
            run,
            test,
            trace,
            parts: Parts {
                source: data.estimation.source.clone(),
                estimation: data.estimation.rows(),
                test: data.test.rows(),
                blocks: folds.iter().map(|f| f.block.clone()).collect(),
                test_outside_range: coverage::outside_ranges(&data.test, &data.spec.ranges),
            },
            seconds: start.elapsed().as_secs_f64(),
            left_out: Vec::new(),
            ensemble,
            block_fits: scored.fits,
            from_cache,
            output_limits: data.limits.clone(),
        })
    }

    /// Scores this job's shard of the block fits (every fit i of the candidates × blocks, in
    /// report order, with i ≡ I mod N) into the cache, and chooses nothing: shards on several
    /// machines share one folder, and a run without a shard then finds every score there and
    /// only chooses, refits and tests.
    pub fn run_share(
        &self,
        backend: &dyn Backend,
        watch: &mut dyn Watch,
    ) -> Result<ShareDone, Error> {
        let shard = self.shard.unwrap_or(Shard { index: 0, count: 1 });
        if self.cache.is_none() {
            return Err(ConfigError::new(
                "shard",
                "a shard's scores are kept in the results folder's cv/: give it a folder",
            )
            .into());
        }
        // The same candidates as the run that chooses, so the shards divide its fits.
        let (Loaded { job, templates, .. }, data) = self.loaded()?;
        let start = Instant::now();
        let folds = job.prepare(&templates, &data)?;
        let shared =
            job.cross_validate(backend, (&templates, &folds, &data), watch, Some(shard))?;
        Ok(ShareDone {
            psonn_version: env!("CARGO_PKG_VERSION"),
            shard: shard.to_string(),
            block_fits: shared.results.iter().filter(|r| r.is_some()).count(),
            from_cache: shared.from_cache,
            total_block_fits: shared.work.len(),
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The blocks of the loaded parts, long enough for the candidates' lags (`templates`: their
    /// train jobs); the cache's folder made.
    fn prepare(&self, templates: &[TrainJob], data: &Data) -> Result<Vec<folds::Fold>, Error> {
        let longest = templates
            .iter()
            .filter_map(|j| j.lags.map(|l| l.start()))
            .max()
            .unwrap_or(0);
        let folds = folds::folds(
            &data.estimation,
            self.folds,
            longest + folds::MIN_BLOCK_ROWS,
        )?;
        if let Some(dir) = &self.cache {
            crate::report::output::create_dir(dir)?;
        }
        Ok(folds)
    }

    /// Every candidate on every fold (with `share`, the fits of that shard), [`IdentifyJob::
    /// workers`] fits at a time. Each fit is the same whatever runs beside it, so the scores do
    /// not depend on the number of workers.
    fn cross_validate(
        &self,
        backend: &dyn Backend,
        (templates, folds, data): (&[TrainJob], &[folds::Fold], &Data),
        watch: &mut dyn Watch,
        share: Option<Shard>,
    ) -> Result<Shared, Error> {
        let work: Vec<(usize, usize)> = (0..self.candidates.len())
            .flat_map(|c| (0..folds.len()).map(move |k| (c, k)))
            .collect();
        let mine: Vec<usize> = (0..work.len())
            .filter(|i| share.is_none_or(|s| i % s.count == s.index))
            .collect();
        let total = mine.len();
        let next = AtomicUsize::new(0);
        let abort = AtomicBool::new(false);
        let mut results: Vec<Option<BlockFit>> = vec![None; work.len()];
        let mut from_cache = 0;
        let mut first_error = None;
        // What the progress line names: the candidate and its block.
        let label = |i: usize| {
            let (c, k) = work[i];
            format!(
                "{} fold {}/{}",
                self.candidates[c].name(),
                k + 1,
                folds.len()
            )
        };
        if let Some(&i) = mine.first() {
            watch.fit(0, total, &label(i));
        }
        let mut done = 0;
        if backend.batches_in_dispatches() {
            let batched = self.batched_block_fits(
                backend,
                (templates, folds, data),
                (&work, &mine),
                &mut |i| {
                    done += 1;
                    watch.fit(done, total, &label(i));
                },
            )?;
            for (i, fitted) in batched {
                from_cache += usize::from(fitted.cached);
                results[i] = Some((fitted.score, fitted.seconds, fitted.run));
            }
        }
        // The workers take what no batch fitted.
        let mine: Vec<usize> = mine.into_iter().filter(|&i| results[i].is_none()).collect();
        std::thread::scope(|scope| {
            let (tx, rx) = std::sync::mpsc::channel::<(usize, Result<Fitted, Error>)>();
            for _ in 0..self.workers.clamp(1, total.max(1)) {
                let tx = tx.clone();
                let (next, abort, work, mine) = (&next, &abort, &work, &mine);
                scope.spawn(move || loop {
                    let n = next.fetch_add(1, Ordering::SeqCst);
                    if n >= mine.len() || abort.load(Ordering::SeqCst) || self.stop.is_raised() {
                        break;
                    }
                    let i = mine[n];
                    let (c, k) = work[i];
                    let fold = &folds[k];
                    let job = fitted_on(&templates[c], &data.spec, &fold.train, &fold.held_out);
                    let r = self.fold_score(
                        backend,
                        &self.candidates[c],
                        &job,
                        (k, &fold.held_out),
                        data,
                    );
                    if r.is_err() {
                        abort.store(true, Ordering::SeqCst);
                    }
                    if tx.send((i, r)).is_err() {
                        break;
                    }
                });
            }
            drop(tx);
            for (i, r) in rx {
                done += 1;
                watch.fit(done, total, &label(i));
                match r {
                    Ok(fitted) => {
                        from_cache += usize::from(fitted.cached);
                        results[i] = Some((fitted.score, fitted.seconds, fitted.run));
                    }
                    Err(e) => {
                        first_error.get_or_insert(e);
                    }
                }
            }
        });
        if let Some(e) = first_error {
            return Err(e);
        }
        if self.stop.is_raised() {
            return Err(Error::Stopped);
        }
        Ok(Shared {
            work,
            results,
            from_cache,
        })
    }

    /// Each of `members` refitted on the whole estimation part (`refit(i)`, its job) and run
    /// over the test part: the linear ones by their baselines, a fit's swarm seeds as one batch
    /// on a backend that batches in dispatches, the others side by side, as many at a time as
    /// the block fits ran (each is the same whatever runs beside it).
    fn refit_members(
        &self,
        backend: &dyn Backend,
        members: &[usize],
        refit: &(dyn Fn(usize) -> TrainJob + Sync),
        data: &Data,
    ) -> Result<Vec<Refitted>, Error> {
        let internal =
            |what: &str| Error::Backend(crate::error::BackendError::Internal(what.to_string()));
        let mut done: Vec<Option<Refitted>> = (0..members.len()).map(|_| None).collect();
        for (slot, &i) in members.iter().enumerate() {
            let c = &self.candidates[i];
            if c.is_linear() {
                let (model, trace) = self.linear_fit(backend, c, &refit(i))?;
                done[slot] = Some(Refitted {
                    model,
                    run: data.held(trace_of(c, &trace)),
                    steps: trace.steps,
                    measured: trace.measured,
                    outputs: trace.outputs,
                    result: None,
                });
            }
        }
        let refitted = |r: TrainResult| -> Result<Refitted, Error> {
            let trace = r
                .free_run
                .clone()
                .ok_or_else(|| internal("a dynamic model's run has no free run"))?;
            Ok(Refitted {
                model: r.model.clone(),
                run: data.held(trace.network),
                steps: trace.steps,
                measured: trace.measured,
                outputs: trace.outputs,
                result: Some(r),
            })
        };
        // On a backend that batches in dispatches, a mean's swarm seeds are refitted as one
        // batch (each as it would be alone); a batch that fails leaves them to the fits below.
        if backend.batches_in_dispatches() {
            // Each fit's (its flags') slots and refit jobs.
            let mut fits: Vec<(String, Vec<usize>, Vec<TrainJob>)> = Vec::new();
            for s in (0..members.len()).filter(|&s| done[s].is_none()) {
                let job = refit(members[s]);
                if !job.series_batchable() {
                    continue;
                }
                let key = self.candidates[members[s]].flags();
                match fits.iter_mut().find(|(k, _, _)| *k == key) {
                    Some((_, slots, jobs)) => {
                        slots.push(s);
                        jobs.push(job);
                    }
                    None => fits.push((key, vec![s], vec![job])),
                }
            }
            for (_, slots, jobs) in fits.into_iter().filter(|(_, s, _)| s.len() > 1) {
                if let Ok(results) = TrainJob::run_series_batch(&jobs, backend) {
                    for (&slot, r) in slots.iter().zip(results) {
                        done[slot] = Some(refitted(r)?);
                    }
                }
            }
        }
        let nonlinear: Vec<usize> = (0..members.len()).filter(|&s| done[s].is_none()).collect();
        for batch in nonlinear.chunks(self.workers.max(1)) {
            let ran: Vec<Result<TrainResult, Error>> = std::thread::scope(|scope| {
                let handles: Vec<_> = batch
                    .iter()
                    .map(|&slot| {
                        let job = refit(members[slot]);
                        scope.spawn(move || job.run(backend, &mut |_: crate::optim::Progress| {}))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|_| Err(internal("a refit's thread panicked")))
                    })
                    .collect()
            });
            for (&slot, r) in batch.iter().zip(ran) {
                done[slot] = Some(refitted(r?)?);
            }
        }
        done.into_iter()
            .map(|r| r.ok_or_else(|| internal("a member was not refitted")))
            .collect()
    }

    /// A linear candidate's model and free run on `job`'s test part.
    fn linear_fit(
        &self,
        backend: &dyn Backend,
        c: &Candidate,
        job: &TrainJob,
    ) -> Result<(Model, FreeRunTrace), Error> {
        let b = job.linear_baselines(backend)?;
        let model = match c {
            Candidate::Oe { .. } => b.oe,
            _ => b.arx,
        };
        Ok((model, b.trace))
    }

    /// Where a candidate's fit on fold `k` is cached (none without a cache folder), and the
    /// key its record must hold.
    fn cache_of(&self, c: &Candidate, job: &TrainJob, k: usize, data: &Data) -> Cache {
        let key = format!("{:08x}", fingerprint(c, job, data));
        let file = self.cache.as_ref().map(|dir| {
            dir.join(format!(
                "{}-fold{}.json",
                crate::report::output::file_safe(&c.name()),
                k + 1
            ))
        });
        (file, key)
    }

    /// The cached fit of a candidate on a fold, where the cache holds it (with its run when
    /// the means need one).
    fn cached(&self, (file, key): &Cache) -> Option<Fitted> {
        let (score, seconds, run) = file.as_ref().and_then(|f| read_cached(f, key))?;
        // The means need the run: a scored fit cached without one is fitted again.
        (!(self.ensembles && score.is_ok() && run.is_none())).then_some(Fitted {
            score,
            seconds,
            cached: true,
            run,
        })
    }

    /// One candidate's score on fold `k` (its held-out block `held_out`), from the cache when it
    /// holds it.
    fn fold_score(
        &self,
        backend: &dyn Backend,
        c: &Candidate,
        job: &TrainJob,
        (k, held_out): (usize, &Table),
        data: &Data,
    ) -> Result<Fitted, Error> {
        let cache = self.cache_of(c, job, k, data);
        if let Some(fitted) = self.cached(&cache) {
            return Ok(fitted);
        }
        let t0 = Instant::now();
        let run = match c {
            Candidate::Arx { .. } | Candidate::Oe { .. } => {
                job.linear_baselines(backend).map(|b| trace_of(c, &b.trace))
            }
            Candidate::Train { .. } => job
                .run(backend, &mut |_: crate::optim::Progress| {})
                .and_then(|r| kept_run(&cache.0, r, data)),
        };
        self.judged(
            c,
            job,
            held_out,
            data,
            (run, t0.elapsed().as_secs_f64()),
            &cache,
        )
    }

    /// A block fit's free run judged on its held-out block, and written to the cache: the
    /// score, or why the candidate is disqualified there; a failing backend, file or stop ends
    /// the run instead.
    fn judged(
        &self,
        c: &Candidate,
        job: &TrainJob,
        held_out: &Table,
        data: &Data,
        (run, seconds): (Result<FreeRun, Error>, f64),
        (file, key): &Cache,
    ) -> Result<Fitted, Error> {
        let mut kept = None;
        let scored = match run {
            Ok(simulated) => {
                let measured =
                    rows_of(held_out, &self.outputs).split_off(job.lags.map_or(0, |l| l.start()));
                // Step k of the free run is row start + k of the block: a run of another length
                // would be scored against the wrong rows.
                if simulated.len() != measured.len() {
                    return Err(crate::error::BackendError::Internal(format!(
                        "{}: a free run of {} steps over a block of {} scored rows",
                        c.name(),
                        simulated.len(),
                        measured.len()
                    ))
                    .into());
                }
                let (judged, held) = data.judge(&measured, simulated);
                if judged.is_ok() {
                    kept = Some(held);
                }
                judged
            }
            // What the candidate asked of this block (its settings, its data, its model) fails
            // the candidate; a failing backend, file or stop ends the run and is not cached.
            Err(e @ (Error::Config(_) | Error::Data(_) | Error::Model(_))) => {
                Err(Disqualified::Failed {
                    message: e.to_string(),
                })
            }
            Err(e) => return Err(e),
        };
        if let Some(f) = file {
            let record = serde_json::json!({
                "key": key,
                "score": &scored,
                "seconds": seconds,
                "run": &kept,
            });
            crate::report::output::write_atomic(f, record.to_string().as_bytes())?;
        }
        Ok(Fitted {
            score: scored,
            seconds,
            cached: false,
            run: kept,
        })
    }

    /// On a backend that runs swarms in shared dispatches, the block fits of `mine` (indices
    /// into `work`) that are swarms on a simulation error: those the cache holds from there,
    /// the others every fold and seed of one fit (the same flags) in one batch
    /// ([`TrainJob::run_series_batch`]). Returns what it fitted or read, by index into `work`;
    /// a batch that fails is left to the fits one by one, which fail or not as they would.
    fn batched_block_fits(
        &self,
        backend: &dyn Backend,
        (templates, folds, data): (&[TrainJob], &[folds::Fold], &Data),
        (work, mine): (&[(usize, usize)], &[usize]),
        watch: &mut dyn FnMut(usize),
    ) -> Result<Vec<(usize, Fitted)>, Error> {
        let mut done = Vec::new();
        // One fit's block fits: their indices into `work`, their jobs and their cache places.
        type Group = (Vec<usize>, Vec<TrainJob>, Vec<Cache>);
        let mut groups: Vec<(&[String], Group)> = Vec::new();
        for &i in mine {
            let (c, k) = work[i];
            let Candidate::Train { flags, .. } = &self.candidates[c] else {
                continue;
            };
            let fold = &folds[k];
            let job = fitted_on(&templates[c], &data.spec, &fold.train, &fold.held_out);
            if !job.series_batchable() {
                continue;
            }
            let cache = self.cache_of(&self.candidates[c], &job, k, data);
            if let Some(fitted) = self.cached(&cache) {
                done.push((i, fitted));
                watch(i);
                continue;
            }
            // A fit is its flags (its seeds differ in the seed alone).
            let at = match groups.iter().position(|(f, _)| *f == flags.as_slice()) {
                Some(at) => at,
                None => {
                    groups.push((flags, Default::default()));
                    groups.len() - 1
                }
            };
            let (indices, jobs, caches) = &mut groups[at].1;
            indices.push(i);
            jobs.push(job);
            caches.push(cache);
        }
        for (_, (indices, jobs, caches)) in groups.into_iter().filter(|(_, g)| g.0.len() > 1) {
            if self.stop.is_raised() {
                return Err(Error::Stopped);
            }
            let t0 = Instant::now();
            let Ok(results) = TrainJob::run_series_batch(&jobs, backend) else {
                continue;
            };
            // A batch's fits share its time.
            let seconds = t0.elapsed().as_secs_f64() / jobs.len() as f64;
            for (((&i, job), cache), r) in indices.iter().zip(&jobs).zip(&caches).zip(results) {
                let (c, k) = work[i];
                let run = kept_run(&cache.0, r, data);
                let fitted = self.judged(
                    &self.candidates[c],
                    job,
                    &folds[k].held_out,
                    data,
                    (run, seconds),
                    cache,
                )?;
                done.push((i, fitted));
                watch(i);
            }
        }
        Ok(done)
    }
}

/// Where a block fit is cached (none without a cache folder), and the key its record holds.
type Cache = (Option<std::path::PathBuf>, String);

/// A nonlinear block fit's free run on its held-out block, its model (with the outputs' limits)
/// written beside the cache record for a look at what each block's fit became (`psonn predict
/// --model` loads it; several make an ensemble).
fn kept_run(
    file: &Option<std::path::PathBuf>,
    r: TrainResult,
    data: &Data,
) -> Result<FreeRun, Error> {
    let run = r.free_run.map(|t| t.network).unwrap_or_default();
    if let Some(f) = file {
        let model = f.with_extension("model.json");
        let text = crate::report::output::json(&data.limited(r.model))?;
        crate::report::output::write_atomic(&model, text.as_bytes())?;
    }
    Ok(run)
}

/// A member of the chosen model refitted on the whole estimation part: its model as fitted (the
/// outputs' limits are added where it is handed over), its free run over the test part (steps,
/// measured rows and the run held at the limits), and a nonlinear fit's whole result.
struct Refitted {
    model: Model,
    run: Vec<Vec<f64>>,
    steps: Vec<usize>,
    measured: Vec<Vec<f64>>,
    outputs: Vec<String>,
    result: Option<TrainResult>,
}

/// One fold's score, or why it does not count.
type FoldResult = Result<FoldScore, Disqualified>;

/// One block fit's score, its seconds, whether the cache held it, and its free run on the block
/// (for the means).
struct Fitted {
    score: FoldResult,
    seconds: f64,
    cached: bool,
    run: Option<FreeRun>,
}

/// One block fit as the scores are gathered: its score, seconds and free run.
type BlockFit = (FoldResult, f64, Option<FreeRun>);

/// The block fits, candidate by candidate and block by block, and the scores of those that
/// ran (every one without a shard).
struct Shared {
    work: Vec<(usize, usize)>,
    results: Vec<Option<BlockFit>>,
    from_cache: usize,
}

impl Shared {
    /// The scores per candidate, per block; every block fit must have run.
    fn gathered(self, candidates: usize, folds: usize) -> Result<Scored, Error> {
        let mut scores = vec![Vec::with_capacity(folds); candidates];
        let mut runs = vec![Vec::with_capacity(folds); candidates];
        let mut seconds = vec![0.0; candidates];
        let fits = self.work.len();
        for ((c, _), r) in self.work.iter().zip(self.results) {
            let Some((score, s, run)) = r else {
                return Err(Error::Stopped);
            };
            scores[*c].push(score);
            runs[*c].push(run);
            seconds[*c] += s;
        }
        Ok(Scored {
            scores,
            runs,
            seconds,
            fits,
        })
    }
}

/// The cross-validation's scores: per candidate, per fold; the seconds of each candidate's fits.
struct Scored {
    scores: Vec<Vec<FoldResult>>,
    runs: Vec<Vec<Option<FreeRun>>>,
    seconds: Vec<f64>,
    fits: usize,
}

/// The free run of a linear candidate in a baselines trace (ARX's or OE's).
fn trace_of(c: &Candidate, t: &FreeRunTrace) -> Vec<Vec<f64>> {
    match c {
        Candidate::Oe { .. } => t.oe.clone(),
        _ => t.arx.clone(),
    }
}

/// `template` fitted on `train` and tested on `test`, with the fixed ranges of `spec`.
fn fitted_on(
    template: &TrainJob,
    spec: &DatasetSpec,
    train: &Arc<Table>,
    test: &Arc<Table>,
) -> TrainJob {
    let record = train
        .column(folds::RECORD_COLUMN)
        .is_some()
        .then(|| folds::RECORD_COLUMN.to_string());
    TrainJob {
        source: DataSource::Memory(Arc::clone(train)),
        test_source: Some(DataSource::Memory(Arc::clone(test))),
        spec: DatasetSpec {
            split: Split::Interleaved,
            ..spec.clone()
        },
        record,
        ..template.clone()
    }
}

/// The rows of `columns` in `table`.
fn rows_of(table: &Table, columns: &[String]) -> Vec<Vec<f64>> {
    let cols: Vec<&[f64]> = columns
        .iter()
        .map(|n| table.column(n).unwrap_or(&[]))
        .collect();
    (0..table.rows())
        .map(|r| {
            cols.iter()
                .map(|c| c.get(r).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// Most of a nonlinear fit's seeds that may be disqualified for its other seeds to stay
/// eligible, as a share: above it the fit is not chosen, however low a seed's score.
pub const MAX_DISQUALIFIED_SHARE: f64 = 0.25;

/// Marks every seed of a nonlinear fit ineligible when more than [`MAX_DISQUALIFIED_SHARE`] of
/// its seeds were disqualified. The refit on the whole estimation part is one more draw of the
/// same procedure: where its free runs leave the measured range on held-out blocks that often,
/// the refit may too, on data nobody checks it on. A share, not a count, so that a larger
/// budget (more seeds of every fit) does not exclude a fit for drawing more seeds: with three
/// seeds one disqualified seed excludes the fit; with twelve, four do.
fn mark_fragile_fits(candidates: &[Candidate], reports: &mut [CandidateReport]) {
    let group = |c: &Candidate| match c {
        Candidate::Train { name, flags, .. } => Some((name.clone(), flags.clone())),
        _ => None,
    };
    for i in 0..reports.len() {
        let Some(mine) = group(&candidates[i]) else {
            continue;
        };
        if reports[i].cv.is_none() {
            continue;
        }
        let siblings: Vec<&CandidateReport> = candidates
            .iter()
            .zip(reports.iter())
            .filter(|(c, _)| group(c).as_ref() == Some(&mine))
            .map(|(_, r)| r)
            .collect();
        let failed: Vec<&str> = siblings
            .iter()
            .filter(|r| r.cv.is_none())
            .map(|r| r.name.as_str())
            .collect();
        if failed.len() as f64 > MAX_DISQUALIFIED_SHARE * siblings.len() as f64 {
            // Every seed of the fit carries this note: the first few names, each seed's own
            // reason being in its own row.
            let named = failed.len().min(NAMED_SEEDS);
            let more = match failed.len() - named {
                0 => String::new(),
                n => format!(" and {n} more"),
            };
            reports[i].ineligible = Some(format!(
                "not eligible: {} of {} seeds of the same fit were disqualified ({}{more})",
                failed.len(),
                siblings.len(),
                failed[..named].join(", ")
            ));
        }
    }
}

/// How many of a fit's disqualified seeds the note on its other seeds names.
const NAMED_SEEDS: usize = 4;

/// The chosen candidate and the best linear one of the first `base` (the candidates, without
/// the means after them): the lowest CV score; a nonlinear candidate only when it scores below
/// every linear one (a mean of linear models, which is one, included).
fn choose(reports: &[CandidateReport], base: usize) -> Result<(usize, usize), Error> {
    let best = |linear: bool, among: &[CandidateReport]| {
        among
            .iter()
            .enumerate()
            .filter(|(_, r)| r.linear == linear && r.ineligible.is_none())
            .filter_map(|(i, r)| r.cv.map(|s| (i, s)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let Some((linear, _)) = best(true, &reports[..base.min(reports.len())]) else {
        return Err(DataError::Whole {
            path: "identify".into(),
            message: "every linear candidate was disqualified on some block or by its refit: the record does not fit even a linear model (see candidates.csv)".into(),
        }
        .into());
    };
    let (lowest_linear, linear_cv) = best(true, reports).unwrap_or((linear, f64::INFINITY));
    let chosen = match best(false, reports) {
        Some((i, s)) if s < linear_cv => i,
        _ => lowest_linear,
    };
    Ok((chosen, linear))
}

/// Why a refitted model (as fitted, without the outputs' limits) may not be handed over: its free
/// run over the whole estimation part (from its first measured samples) judged as a held-out
/// block's is (the report's note); None when it passes.
fn refit_fault(model: &Model, data: &Data) -> Option<String> {
    let failed = |message: String| Some(refit_note(&Disqualified::Failed { message }));
    let layout = match model.layout() {
        Ok(l) => l,
        Err(e) => return failed(e.to_string()),
    };
    match model.simulate(&layout, &data.estimation) {
        Ok(Some((runs, _))) => data
            .judge(&runs.truth, runs.free)
            .0
            .err()
            .map(|why| refit_note(&why)),
        Ok(None) => None,
        Err(e) => failed(e.to_string()),
    }
}

/// Why a gradient refit may not be handed over: its early stopping kept epoch 0, the weights it
/// started from (a state-space model's: the ARX realisation of its lags, which simulates as
/// that linear candidate does), so the model handed over would not be the fit the blocks scored
/// but its start, whose own CV score is another candidate's (the report's note; None otherwise).
fn kept_start(r: &TrainResult) -> Option<String> {
    (r.summary.method.is_gradient() && r.summary.kept_epoch == Some(0)).then(|| {
        format!(
            "{REFIT_REFUSED}, its early stopping kept epoch 0: the model would be the weights it started from, not a fit of them"
        )
    })
}

/// Why a nonlinear refit may not be handed over although its run from the estimation part's
/// first samples passes: started from the first samples of each later block, as a held-out block
/// is, its free runs (a mean's: the mean of its members' runs, a member once per draw) do not
/// score below `linear_cv`, the best linear candidate's CV score. Those rows were part of its
/// fit, which flatters it, so a refit that does not beat the linear model there cannot be
/// expected to beat it from a new start (the test part's); its block fits did, and the refit is
/// one more draw. A state-space model fitted on one long free run has seen one start of its
/// encoder, and a draw whose encoder misreads other starts shows here (the report's note; None
/// when it passes).
fn restart_fault(
    models: &[&Model],
    data: &Data,
    folds: &[folds::Fold],
    linear_cv: f64,
) -> Option<String> {
    let refused = |f: &folds::Fold, why: String| {
        Some(format!(
            "{REFIT_REFUSED}, its free run from the first samples of rows {}..{} failed{why}",
            f.block.start, f.block.end
        ))
    };
    let layouts = models
        .iter()
        .map(|m| m.layout())
        .collect::<Result<Vec<_>, _>>();
    let layouts = match layouts {
        Ok(l) => l,
        Err(e) => return Some(format!("{REFIT_REFUSED}, its model failed: {e}")),
    };
    let mut scores = Vec::new();
    for f in folds.iter().filter(|f| f.block.start > 0) {
        let mut runs = Vec::with_capacity(models.len());
        for (model, layout) in models.iter().zip(&layouts) {
            match model.simulate(layout, &f.held_out) {
                Ok(Some((r, _))) => runs.push(r),
                Ok(None) => return None,
                Err(e) => return refused(f, format!(": {e}")),
            }
        }
        let mean = seed_mean::mean_run(&runs.iter().map(|r| &r.free).collect::<Vec<_>>());
        // Every run ends at the block's last row, the truth with it.
        let truth = &runs.first()?.truth;
        let measured = &truth[truth.len() - mean.len()..];
        match data.judge(measured, mean).0 {
            Ok(s) => scores.push(s.score),
            Err(why) => return refused(f, format!(" the blocks' rule: {why}")),
        }
    }
    let restart = score::cv_score(&scores)?;
    (restart >= linear_cv).then(|| {
        format!(
            "{REFIT_REFUSED}, its free runs from the first samples of the later blocks score {restart:.4} there (rows it was fitted on), not below the best linear candidate's CV score {linear_cv:.4}"
        )
    })
}

/// How the note on a candidate begins whose refit (or a member's) failed the checks on the
/// whole estimation part.
pub const REFIT_REFUSED: &str = "not eligible: refitted on the whole estimation part";

/// The report's note on a candidate whose refit's run over the estimation part failed the
/// blocks' rule.
fn refit_note(why: &Disqualified) -> String {
    format!("{REFIT_REFUSED}, its free run there failed the blocks' rule: {why}")
}

/// The fit of `simulated` against the test part's `measured` outputs.
fn test_fit(name: &str, data: &Data, measured: &[Vec<f64>], simulated: &[Vec<f64>]) -> TestFit {
    // The fits and the divergence rule of every psonn free run.
    let fits = crate::identification::narx::fits(&data.outputs, measured, simulated);
    TestFit {
        name: name.to_string(),
        rms: fits.iter().map(|f| f.rms).collect(),
        fit_percent: fits.iter().map(|f| f.fit_percent).collect(),
        diverged: fits.iter().any(|f| f.diverged),
    }
}

/// Identifies a candidate's fit on a fold: its flags, seed, lags and the fold's data bits.
fn fingerprint(c: &Candidate, job: &TrainJob, data: &Data) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut key = serde_json::json!({ "candidate": c, "spec": &data.spec });
    // A run held at output limits scores otherwise (none: the key of a record without them).
    if !data.limits.is_empty() {
        key["output_limits"] = serde_json::json!(&data.limits);
    }
    h.update(key.to_string().as_bytes());
    for source in [Some(&job.source), job.test_source.as_ref()]
        .into_iter()
        .flatten()
    {
        if let DataSource::Memory(t) = source {
            for (name, values) in &t.columns {
                h.update(name.as_bytes());
                for v in values {
                    h.update(&v.to_le_bytes());
                }
            }
        }
    }
    h.finalize()
}

/// A cached fold score whose key matches.
fn read_cached(file: &std::path::Path, key: &str) -> Option<BlockFit> {
    #[derive(serde::Deserialize)]
    struct Cached {
        key: String,
        score: FoldResult,
        #[serde(default)]
        seconds: f64,
        #[serde(default)]
        run: Option<FreeRun>,
    }
    let c: Cached = serde_json::from_str(&std::fs::read_to_string(file).ok()?).ok()?;
    (c.key == key).then_some((c.score, c.seconds, c.run))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(c: &Candidate, cv: Option<f64>) -> CandidateReport {
        CandidateReport {
            name: c.name(),
            linear: c.is_linear(),
            flags: c.flags(),
            folds: Vec::new(),
            cv,
            seconds: 0.0,
            ineligible: None,
        }
    }

    fn seed(name: &str, seed: u64) -> Candidate {
        Candidate::Train {
            name: name.into(),
            flags: vec!["--lags".into(), "2,2".into()],
            seed,
            bounded: false,
        }
    }

    #[test]
    fn a_fit_whose_other_seed_was_disqualified_is_not_chosen_however_low_its_score() {
        let candidates = vec![
            Candidate::Oe { order: 2 },
            seed("ss", 1),
            seed("ss", 2),
            seed("narx", 1),
        ];
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.9), Some(0.3), None, Some(0.6)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        mark_fragile_fits(&candidates, &mut reports);
        let why = reports[1].ineligible.as_deref().unwrap();
        assert!(
            why.contains("1 of 2 seeds") && why.contains("ss/s2"),
            "{why}"
        );
        assert!(reports[3].ineligible.is_none());
        assert_eq!(choose(&reports, reports.len()).unwrap(), (3, 0));
    }

    /// Twelve seeds of one fit, those `scored` (by index) with a CV score and the others
    /// disqualified, marked by [`mark_fragile_fits`].
    fn twelve_seeds(scored: impl Fn(usize) -> bool) -> Vec<CandidateReport> {
        let candidates: Vec<Candidate> = (1..=12).map(|s| seed("ss", s)).collect();
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .enumerate()
            .map(|(i, c)| report(c, scored(i).then_some(0.3)))
            .collect();
        mark_fragile_fits(&candidates, &mut reports);
        reports
    }

    #[test]
    fn one_disqualified_seed_in_twelve_leaves_the_others_eligible() {
        let reports = twelve_seeds(|i| i != 4);
        assert!(reports.iter().all(|r| r.ineligible.is_none()));
    }

    #[test]
    fn the_note_on_a_fragile_fits_seeds_names_the_first_four_disqualified_and_counts_the_rest() {
        let reports = twelve_seeds(|i| i % 2 == 0);
        assert_eq!(
            reports[0].ineligible.as_deref(),
            Some("not eligible: 6 of 12 seeds of the same fit were disqualified (ss/s2, ss/s4, ss/s6, ss/s8 and 2 more)")
        );
    }

    #[test]
    fn a_nonlinear_fit_no_better_than_the_best_linear_one_is_not_chosen() {
        let candidates = [Candidate::Arx { order: 1 }, seed("ss", 1)];
        let reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.5), Some(0.5)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        assert_eq!(choose(&reports, reports.len()).unwrap(), (0, 0));
    }

    #[test]
    fn a_mean_of_linear_models_may_be_chosen_but_the_best_linear_candidate_stays_a_candidate() {
        let candidates = [Candidate::Arx { order: 1 }, Candidate::Oe { order: 2 }];
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.5), Some(0.4)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        let mut mean = report(&candidates[0], Some(0.3));
        mean.name = ensemble_selection::NAME.into();
        reports.push(mean);
        assert_eq!(choose(&reports, 2).unwrap(), (2, 1));
    }

    /// A record of `rows` samples of a first-order system driven by a square wave, as a file.
    fn record(rows: usize) -> (tempfile::TempDir, DataSource) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rec.csv");
        let mut csv = String::from("u,y\n");
        let mut y = 0.0;
        for t in 0..rows {
            let u = if (t / 37) % 2 == 0 { 1.0 } else { -1.0 };
            y = 0.9 * y + 0.1 * u;
            csv.push_str(&format!("{u},{y}\n"));
        }
        std::fs::write(&path, csv).unwrap();
        (dir, DataSource::csv(path))
    }

    /// The default job (budget 1, seed 1) on the u and y of [`record`]`(rows)`.
    fn default_job(rows: usize) -> (tempfile::TempDir, IdentifyJob) {
        let (dir, source) = record(rows);
        let cols = (vec!["u".to_string()], vec!["y".to_string()]);
        (dir, IdentifyJob::new(source, None, cols, 1, 1))
    }

    /// `job` with a swarm bound of `cap` particle·steps a fit.
    fn bounded(job: &IdentifyJob, cap: u64) -> IdentifyJob {
        IdentifyJob {
            swarm_work_cap: Some(cap),
            ..job.clone()
        }
    }

    #[test]
    fn a_refit_is_refused_when_its_runs_from_the_later_blocks_do_not_beat_the_linear_cv_score() {
        let (_dir, job) = default_job(400);
        let templates = job.validate().unwrap();
        let data = job.data().unwrap();
        let folds = job.prepare(&templates, &data).unwrap();
        assert_eq!(job.candidates[0].name(), "arx-1");
        let backend = crate::backend::cpu::CpuBackend::new(1).unwrap();
        let refit = fitted_on(&templates[0], &data.spec, &data.estimation, &data.test);
        let (arx, _) = job
            .linear_fit(&backend, &job.candidates[0], &refit)
            .unwrap();
        // ARX-1 (its input lag starts at delay 1; this plant's y answers u at the same step):
        // from each later block's start its free run scores 0.08 (RMS over the output's
        // spread), below a bar of 0.5, not below 0.05.
        assert_eq!(restart_fault(&[&arx], &data, &folds, 0.5), None);
        assert_eq!(restart_fault(&[&arx, &arx], &data, &folds, 0.5), None);
        let why = restart_fault(&[&arx], &data, &folds, 0.05).unwrap();
        assert!(why.starts_with(REFIT_REFUSED), "{why}");
        assert!(
            why.contains("score 0.0800 there (rows it was fitted on), not below the best linear candidate's CV score 0.0500"),
            "{why}"
        );
        // A member whose output is stuck at its range's floor drags the mean's runs off.
        let stuck = Model {
            weights: vec![-50.0; arx.weights.len()],
            ..arx.clone()
        };
        assert!(restart_fault(&[&stuck], &data, &folds, 0.5).is_some());
        assert!(restart_fault(&[&arx, &stuck], &data, &folds, 0.5).is_some());
    }

    #[test]
    fn a_gradient_refit_whose_early_stopping_kept_epoch_0_is_refused_as_its_own_start() {
        let (_dir, job) = default_job(400);
        let templates = job.validate().unwrap();
        let data = job.data().unwrap();
        let i = job
            .candidates
            .iter()
            .position(|c| c.name() == "ss3-lm/s1")
            .unwrap();
        let backend = crate::backend::cpu::CpuBackend::new(1).unwrap();
        let refit = fitted_on(&templates[i], &data.spec, &data.estimation, &data.test);
        let mut r = refit
            .run(&backend, &mut |_: crate::optim::Progress| {})
            .unwrap();
        r.summary.kept_epoch = Some(0);
        let why = kept_start(&r).unwrap();
        assert!(why.starts_with(REFIT_REFUSED), "{why}");
        assert!(why.contains("kept epoch 0"), "{why}");
        // A later epoch is a fit; a swarm's iteration 0 is the best of its initial particles.
        r.summary.kept_epoch = Some(4);
        assert_eq!(kept_start(&r), None);
        r.summary.kept_epoch = None;
        assert_eq!(kept_start(&r), None);
        r.summary.kept_epoch = Some(0);
        r.summary.method = crate::jobs::train::Method::PSO_LM;
        assert_eq!(kept_start(&r), None);
    }

    #[test]
    fn a_short_record_leaves_out_the_linear_orders_too_long_for_its_blocks_and_names_them() {
        // 290 rows: 145 estimate, four blocks of 36 rows; order n needs n + 30.
        let (_dir, job) = default_job(290);
        let (
            Loaded {
                job: kept,
                templates,
                left_out: left,
            },
            _,
        ) = bounded(&job, u64::MAX).loaded().unwrap();
        let names: Vec<&str> = left.iter().map(|l| l.name.as_str()).collect();
        let expected: Vec<String> = (7..=candidates::LINEAR_ORDERS)
            .flat_map(|n| [format!("arx-{n}"), format!("oe-{n}")])
            .collect();
        assert_eq!(names, expected);
        assert!(matches!(
            left[0].why,
            LeftOutWhy::Lags {
                needs: 37,
                blocks: 36
            }
        ));
        assert!(left[0]
            .why
            .sentence()
            .contains("blocks of 37 rows, the blocks hold 36"));
        assert!(kept.candidates.iter().any(|c| c.name() == "oe-6"));
        assert_eq!(kept.candidates.len(), job.candidates.len() - expected.len());
        assert_eq!(templates.len(), kept.candidates.len());
    }

    #[test]
    fn a_long_record_leaves_out_the_default_swarm_fits_and_keeps_lm_linear_and_a_users_own() {
        let (_dir, mut job) = default_job(400);
        let swarm = "--model ss --lags 2,2 --particles 10 --iterations 10";
        job.candidates
            .extend(candidates::parse_candidate(&format!("mine={swarm}"), &[1]).unwrap());
        // The record's 200 estimation rows against the real bound: every fit stays.
        let (real, _) = job.loaded().unwrap();
        assert!(real.left_out.is_empty());
        assert_eq!(real.job.candidates, job.candidates);
        // A bound of one particle·step: every default swarm fit goes, nothing else.
        let (
            Loaded {
                job: kept,
                templates,
                left_out: left,
            },
            _,
        ) = bounded(&job, 1).loaded().unwrap();
        let left: Vec<&str> = left.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(
            left,
            [
                "ss3-pso/s1",
                "narx3-sim/s1",
                "narx3-onestep/s1",
                "narxlin3-sim/s1"
            ]
        );
        assert_eq!(kept.candidates.len(), job.candidates.len() - 4);
        assert!(kept.candidates.iter().any(|c| c.name() == "mine/s1"));
        assert!(kept.candidates.iter().any(|c| c.name() == "ss3-lm300/s3"));
        assert_eq!(kept.swarm_work_cap, None);
        // The kept candidates' train jobs, in their order: the user's swarm is the last.
        assert_eq!(templates.len(), kept.candidates.len());
        assert_eq!(templates.last().unwrap().pso.particles, 10);
    }
}
