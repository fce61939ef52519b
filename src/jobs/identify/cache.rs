//! The block fits' cache: one record a fit and fold in the results folder's `cv/`, keyed by the
//! candidate, its flags and seed and the fold's data bits, so a stopped run resumes where it
//! was and shards on several machines share one folder.

use super::block_fits::{BlockFit, Fitted, FoldResult};
use super::seed_mean::FreeRun;
use super::{Candidate, Data, IdentifyJob};
use crate::error::Error;
use crate::jobs::train::{DataSource, TrainJob, TrainResult};

/// Where a block fit is cached (none without a cache folder), and the key its record holds.
pub(super) type Cache = (Option<std::path::PathBuf>, String);

impl IdentifyJob {
    /// Where a candidate's fit on fold `k` is cached (none without a cache folder), and the
    /// key its record must hold.
    pub(super) fn cache_of(&self, c: &Candidate, job: &TrainJob, k: usize, data: &Data) -> Cache {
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
    pub(super) fn cached(&self, (file, key): &Cache) -> Option<Fitted> {
        let (score, seconds, run) = file.as_ref().and_then(|f| read_cached(f, key))?;
        // The means need the run: a scored fit cached without one is fitted again.
        (!(self.ensembles && score.is_ok() && run.is_none())).then_some(Fitted {
            score,
            seconds,
            cached: true,
            run,
        })
    }
}

/// A nonlinear block fit's free run on its held-out block, its model (with the outputs' limits)
/// written beside the cache record for a look at what each block's fit became (`psonn predict
/// --model` loads it; several make an ensemble).
pub(super) fn kept_run(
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
