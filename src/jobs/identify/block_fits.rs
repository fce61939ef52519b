//! The cross-validation's block fits: every candidate fitted on the other blocks and judged by
//! its free run on the held-out one, from the cache where it holds the fit, side by side on the
//! CPU's workers or batched in a backend's dispatches.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use super::cache::{kept_run, Cache};
use super::seed_mean::FreeRun;
use super::{
    fitted_on, folds, rows_of, trace_of, Candidate, Data, Disqualified, FoldScore, IdentifyJob,
    Watch,
};
use crate::backend::Backend;
use crate::data::Table;
use crate::error::Error;
use crate::jobs::sweep::Shard;
use crate::jobs::train::TrainJob;

impl IdentifyJob {
    /// Every candidate on every fold (with `share`, the fits of that shard), [`IdentifyJob::
    /// workers`] fits at a time. Each fit is the same whatever runs beside it, so the scores do
    /// not depend on the number of workers.
    pub(super) fn cross_validate(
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

/// One fold's score, or why it does not count.
pub(super) type FoldResult = Result<FoldScore, Disqualified>;

/// One block fit's score, its seconds, whether the cache held it, and its free run on the block
/// (for the means).
pub(super) struct Fitted {
    pub(super) score: FoldResult,
    pub(super) seconds: f64,
    pub(super) cached: bool,
    pub(super) run: Option<FreeRun>,
}

/// One block fit as the scores are gathered: its score, seconds and free run.
pub(super) type BlockFit = (FoldResult, f64, Option<FreeRun>);

/// The block fits, candidate by candidate and block by block, and the scores of those that
/// ran (every one without a shard).
pub(super) struct Shared {
    pub(super) work: Vec<(usize, usize)>,
    pub(super) results: Vec<Option<BlockFit>>,
    pub(super) from_cache: usize,
}

impl Shared {
    /// The scores per candidate, per block; every block fit must have run.
    pub(super) fn gathered(self, candidates: usize, folds: usize) -> Result<Scored, Error> {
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
pub(super) struct Scored {
    pub(super) scores: Vec<Vec<FoldResult>>,
    pub(super) runs: Vec<Vec<Option<FreeRun>>>,
    pub(super) seconds: Vec<f64>,
    pub(super) fits: usize,
}
