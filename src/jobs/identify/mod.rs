//! The identify job: a record in, a validated model out. Every candidate (ARX and OE over
//! orders, nonlinear fits from several seeds) is fitted on the estimation part's other blocks
//! and scored by its free run on the held-out one ([`folds`], [`score`]); the best
//! cross-validated candidate, never one that scores worse than the best linear model, is
//! refitted on the whole estimation part, and only then simulated on the test part, which
//! decides nothing.

mod block_fits;
mod bounds;
mod cache;
pub mod candidates;
mod choice;
mod ensemble_selection;
#[cfg(test)]
mod fixtures;
pub mod folds;
mod hand_over;
mod parts;
mod pool;
mod refit_checks;
mod report;
mod result;
pub mod score;
mod seed_mean;
mod settle;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use crate::backend::Backend;
use crate::data::coverage;
use crate::data::{DatasetSpec, Range, Split, Table};
use crate::error::{ConfigError, Error};
use crate::identification::model::Model;
use crate::jobs::sweep::Shard;
use crate::jobs::train::{DataSource, FreeRunTrace, TrainJob, TrainResult};
use crate::optim::stop::StopSignal;
use crate::vocabulary::setting;

use block_fits::FoldResult;
use bounds::Loaded;
pub use candidates::Candidate;
pub use choice::MAX_DISQUALIFIED_SHARE;
use parts::{rows_of, test_fit, Data};
use pool::Pool;
pub use refit_checks::REFIT_REFUSED;
pub use result::{
    CandidateReport, FitSize, IdentifyResult, LeftOut, LeftOutWhy, Parts, ShareDone, TestFit, Watch,
};
pub use score::{Disqualified, FoldScore};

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
        let mut pool = Pool::new(
            &self.candidates,
            (scored.scores, scored.seconds),
            &library,
            self.ensembles,
        );
        watch.fit(scored.fits, scored.fits, "refit");
        let settled = self.settle(backend, &mut pool, &library, (&templates, &folds, &data))?;
        let (chosen, best_linear, linear) = (settled.chosen, settled.best_linear, settled.linear);
        let reports = pool.reports;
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
        let (model, run, trace, chosen_test) = match settled.members {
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
            Some((distinct, refits)) => {
                // The chosen fit refitted, or each member of a chosen mean (a fit's seeds, a
                // selected ensemble's candidates); the runs averaged, a member once per draw.
                let handed = hand_over::hand_over(
                    (chosen, &reports),
                    (&distinct, &pool.members_of[chosen]),
                    refits,
                    &data,
                    (&linear.1, &linear_run),
                )?;
                ensemble = handed.ensemble;
                (handed.model, handed.run, handed.trace, handed.test)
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
