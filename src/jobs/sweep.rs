//! `psonn sweep`: a grid of PSO-NN runs over swarm sizes, hidden-layer sizes, seeds and data
//! sets, resumable cell by cell and divisible into shards for a cluster's job array.
//!
//! A sweep folder holds `sweep.json` (the plan and its fingerprint), `cells/<id>.json` (one file
//! per finished cell, written atomically) and the aggregate `results.csv`, `results.json` and
//! pictures. Re-running the same command skips finished cells; a killed sweep loses only the
//! cells in flight. Cells are pure functions of their seed, so the numbers of a resumed or
//! sharded sweep equal an uninterrupted one's (wall times aside).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::backend::Backend;
use crate::data::Split;
use crate::error::{ConfigError, DataError, Error};
use crate::flags::TrainArgs;
use crate::identification::model_kind::ModelName;
use crate::identification::narx::Lags;
use crate::identification::simulation::Fit;
use crate::jobs::train::{Method, TrainJob};
use crate::optim::pso::velocity_rule;
use crate::optim::stop::StopSignal;
use crate::optim::TopologyConfig;
use crate::report::output::{create_dir, json, write_atomic};

/// The grid, as a TOML file or flags give it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepPlan {
    /// Swarm sizes.
    pub particles: Vec<usize>,
    /// Hidden-layer sizes, substituted for `H` in the template.
    pub hidden: Vec<usize>,
    /// Seeds 1..=seeds per cell.
    pub seeds: u32,
    /// Data sets: `arbitrary`, `circle` or CSV paths (with `inputs`/`outputs`).
    #[serde(default = "default_datasets")]
    pub datasets: Vec<String>,
    /// Input columns of CSV data sets.
    #[serde(default)]
    pub inputs: Vec<String>,
    /// Output columns of CSV data sets.
    #[serde(default)]
    pub outputs: Vec<String>,
    /// Layer list with `H` for the hidden size.
    #[serde(default = "default_template")]
    pub layers_template: String,
    /// PSO iterations per cell.
    #[serde(default = "default_iterations")]
    pub iterations: u32,
    /// `exact` or `fast` arithmetic for every cell.
    #[serde(default = "crate::net::default_numerics_name")]
    pub numerics: String,
    /// `pso`, `bp`, `lm`, `pso-lm` or `clpso` for every cell (the gradient methods start from the best
    /// particle of the cell's initial swarm). Left out of the plan file when `pso`, so a PSO sweep's
    /// fingerprint does not depend on it.
    #[serde(default = "default_method", skip_serializing_if = "is_pso")]
    pub method: String,
    /// The swarm's topology in every cell: `global`, `ring` (radius 1), `von-neumann`,
    /// `random`, `dms[:GROUP:REGROUP]` or `nearest[:K[:P]]`.
    /// Left out of the plan file when global.
    #[serde(default = "default_topology", skip_serializing_if = "is_global")]
    pub topology: String,
    /// The velocity rule in every cell: `inertia` (the paper's), `constriction` or
    /// `competitive[:PHI]`. Left out
    /// of the plan file when inertia.
    #[serde(default = "default_velocity", skip_serializing_if = "is_inertia")]
    pub velocity: String,
    /// NARX lags `NU,NY[,NK]` for CSV time series (the template's first size must be
    /// NU·inputs + NY·outputs). Left out of the plan file when none, as are the four below.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lags: Option<String>,
    /// The train/test split of CSV data sets: `interleaved`, `halves` or `column`.
    #[serde(default = "default_split", skip_serializing_if = "is_interleaved")]
    pub split: String,
    /// `one-step` or `simulation` (with lags).
    #[serde(default = "default_fit", skip_serializing_if = "is_one_step")]
    pub fit: String,
    /// Simulation windows of this many steps (with `fit = simulation`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// The numeric column numbering the records of a CSV data set (with lags).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<String>,
    /// `net` or `ss`: a neural state-space model in each cell, f and g of the cell's hidden
    /// size (with lags N,N and the simulation fit).
    #[serde(default = "default_model", skip_serializing_if = "is_net")]
    pub model: String,
    /// With `model = "ss"`: states (none: outputs × N).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub states: Option<usize>,
}

fn default_model() -> String {
    "net".into()
}

fn is_net(model: &str) -> bool {
    model == "net"
}

fn default_split() -> String {
    "interleaved".into()
}

fn is_interleaved(split: &str) -> bool {
    split == "interleaved"
}

fn default_fit() -> String {
    "one-step".into()
}

fn is_one_step(fit: &str) -> bool {
    fit == "one-step"
}

fn default_topology() -> String {
    "global".into()
}

fn is_global(topology: &str) -> bool {
    topology == "global"
}

fn default_velocity() -> String {
    "inertia".into()
}

fn is_inertia(velocity: &str) -> bool {
    velocity == "inertia"
}

fn default_method() -> String {
    "pso".into()
}

fn is_pso(method: &str) -> bool {
    method == "pso"
}

fn default_datasets() -> Vec<String> {
    vec!["arbitrary".into()]
}

fn default_template() -> String {
    "2,H,2".into()
}

fn default_iterations() -> u32 {
    1000
}

/// One cell of the grid.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Data set.
    pub dataset: String,
    /// Swarm size.
    pub particles: usize,
    /// Hidden size.
    pub hidden: usize,
    /// Seed.
    pub seed: u64,
}

impl Cell {
    /// A file-name-safe, unique id.
    pub fn id(&self) -> String {
        let name = crate::report::output::file_safe(&self.dataset);
        format!("{name}-p{}-h{}-s{}", self.particles, self.hidden, self.seed)
    }
}

/// One finished cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    /// The cell.
    pub cell: Cell,
    /// Final training E_T.
    pub train_e_t: f64,
    /// Test MSE per output.
    pub test_mse: Vec<f64>,
    /// Test correction rate per output, percent.
    pub test_correction_rate: Vec<f64>,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Forward passes per second.
    pub forward_passes_per_s: f64,
    /// Backend kind.
    pub backend: String,
    /// Cells run in the same dispatches as this one (1: alone); its wall time is the batch's
    /// divided among them.
    pub batch: usize,
    /// Adapter or CPU description.
    pub adapter: String,
}

/// `i/n`: this machine runs cells with index ≡ i (mod n), 0-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` (0 ≤ I < N).
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::new(
                "shard",
                format!("expected I/N with 0 ≤ I < N, such as 0/4, got '{text}'"),
            )
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// How a folder's claim reads: a shard, or the whole sweep (unsharded runs and merges).
fn share(shard: Option<Shard>) -> String {
    shard.map_or_else(|| "the whole sweep".to_string(), |s| format!("shard {s}"))
}

impl SweepPlan {
    /// Reads a TOML plan.
    pub fn from_toml(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|source| DataError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let plan: Self = toml::from_str(&text).map_err(|e| DataError::Whole {
            path: path.display().to_string(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        Ok(plan)
    }

    /// Loads and checks the first cell's data (every cell reads the same files, so a missing
    /// column or a bad row is refused before any training).
    pub fn check_data(&self) -> Result<(), Error> {
        if let Some(cell) = self.cells().first() {
            self.job(cell)?.prepare()?;
        }
        Ok(())
    }

    /// Checks the grid: non-empty lists, no zero or duplicate sizes, a template with `H`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let list = |field: &str, v: &[usize]| -> Result<(), ConfigError> {
            if v.is_empty() {
                return Err(ConfigError::new(field, "the list is empty"));
            }
            if v.contains(&0) {
                return Err(ConfigError::new(field, "sizes must be positive"));
            }
            let mut sorted = v.to_vec();
            sorted.sort_unstable();
            if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
                return Err(ConfigError::new(field, format!("{} is listed twice", w[0])));
            }
            Ok(())
        };
        list("particles", &self.particles)?;
        list("hidden", &self.hidden)?;
        if self.seeds == 0 || self.seeds > 1000 {
            return Err(ConfigError::new(
                "seeds",
                format!("must be 1 to 1000, got {}", self.seeds),
            ));
        }
        if self.datasets.is_empty() {
            return Err(ConfigError::new("dataset", "the list is empty"));
        }
        if !self.layers_template.split(',').any(|s| s.trim() == "H") {
            return Err(ConfigError::new(
                "layers-template",
                format!("'{}' has no H for the hidden size", self.layers_template),
            ));
        }
        crate::net::parse_numerics(&self.numerics)?;
        Method::parse(&self.method)?;
        TopologyConfig::parse(&self.topology, 1)?;
        velocity_rule(&self.velocity, None, None, None)?;
        Split::parse(&self.split)?;
        Fit::parse(&self.fit, self.horizon)?;
        match (ModelName::parse(&self.model)?, self.states) {
            (ModelName::NarxLinear, _) => return Err(ConfigError::new(
                "model",
                "a sweep's cells are networks (net) or state-space models (ss), got 'narx-linear'",
            )),
            (ModelName::Net, Some(_)) => {
                return Err(ConfigError::new("states", "is a setting of ⟨model=ss⟩"))
            }
            (ModelName::Net, None) => {}
            (ModelName::StateSpace, _) if self.fit != "simulation" => {
                return Err(ConfigError::new(
                    "fit",
                    "a state-space sweep fits the simulation error: give ⟨fit=simulation⟩",
                ))
            }
            (ModelName::StateSpace, _) => {}
        }
        if let Some(lags) = &self.lags {
            Lags::parse(lags)?;
            if self
                .datasets
                .iter()
                .any(|d| d == "arbitrary" || d == "circle")
            {
                return Err(ConfigError::new(
                    "lags",
                    "NARX lags are for CSV time series, not the built-in data sets",
                ));
            }
        }
        Ok(())
    }

    /// True when the cells can share a GPU batch: swarms on a network's E_T of static samples or
    /// of a time series' lagged samples ([`TrainJob::run_batch`]), or on a simulation error,
    /// each cell on its own problem (a state-space model's warm start depends on the seed;
    /// [`TrainJob::run_series_batch`]).
    pub fn batchable(&self) -> bool {
        Method::parse(&self.method).is_ok_and(|m| m.is_plain_swarm())
    }

    /// Every cell, sorted.
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for d in &self.datasets {
            for &p in &self.particles {
                for &h in &self.hidden {
                    for s in 1..=self.seeds as u64 {
                        cells.push(Cell {
                            dataset: d.clone(),
                            particles: p,
                            hidden: h,
                            seed: s,
                        });
                    }
                }
            }
        }
        cells.sort();
        cells
    }

    /// Identifies the sweep: shards and resumed runs must share it.
    pub fn fingerprint(&self) -> Result<u32, Error> {
        Ok(crc32fast::hash(json(self)?.as_bytes()))
    }

    /// `psonn train`'s flags for one cell: the plan's settings, the cell's data set, swarm
    /// size, hidden size and seed.
    pub fn train_words(&self, cell: &Cell) -> Vec<String> {
        let mut w: Vec<String> = Vec::new();
        let mut flag = |name: &str, value: String| {
            w.push(format!("--{name}"));
            w.push(value);
        };
        match cell.dataset.as_str() {
            "arbitrary" | "circle" => flag("dataset", cell.dataset.clone()),
            path => {
                flag("data", path.to_string());
                flag("inputs", self.inputs.join(","));
                flag("outputs", self.outputs.join(","));
                flag("split", self.split.clone());
            }
        }
        flag(
            "layers",
            self.layers_template.replace('H', &cell.hidden.to_string()),
        );
        flag("numerics", self.numerics.clone());
        flag("method", self.method.clone());
        flag("particles", cell.particles.to_string());
        flag("iterations", self.iterations.to_string());
        flag("topology", self.topology.clone());
        flag("velocity", self.velocity.clone());
        flag("fit", self.fit.clone());
        if let Some(h) = self.horizon {
            flag("horizon", h.to_string());
        }
        if let Some(l) = &self.lags {
            flag("lags", l.clone());
        }
        if let Some(r) = &self.record {
            flag("record", r.clone());
        }
        if matches!(ModelName::parse(&self.model), Ok(ModelName::StateSpace)) {
            flag("model", "ss".into());
            flag("hidden", cell.hidden.to_string());
            if let Some(n) = self.states {
                flag("states", n.to_string());
            }
        }
        flag("seed", cell.seed.to_string());
        w
    }

    /// The train job of one cell: `psonn train` with [`SweepPlan::train_words`], so a cell is
    /// exactly the run those flags make.
    pub fn job(&self, cell: &Cell) -> Result<TrainJob, Error> {
        let words = self.train_words(cell);
        let args = TrainArgs::from_words(&words)
            .map_err(|e| ConfigError::new("sweep", format!("cell {}: {}", cell.id(), e.reason)))?;
        args.job().map_err(|e| match e {
            // The cell's layers are the template's, with its hidden size for H.
            Error::Config(e) if e.field == "layers" => ConfigError::new(
                "layers-template",
                format!(
                    "'{}' with H = {}: {}",
                    self.layers_template, cell.hidden, e.reason
                ),
            )
            .into(),
            other => other,
        })
    }
}

#[derive(Serialize, Deserialize, PartialEq)]
struct PlanFile {
    fingerprint: u32,
    plan: SweepPlan,
    /// The shard this folder runs (absent: the whole sweep), so a re-run with another shard
    /// count or index cannot mix its cells into it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shard: Option<Shard>,
}

/// Checks (or records) that `dir` holds this sweep, and `shard` of it.
pub fn claim(dir: &Path, plan: &SweepPlan, shard: Option<Shard>) -> Result<(), Error> {
    create_dir(&dir.join("cells"))?;
    let path = dir.join("sweep.json");
    let mine = PlanFile {
        fingerprint: plan.fingerprint()?,
        plan: plan.clone(),
        shard,
    };
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let theirs: PlanFile = serde_json::from_str(&text).map_err(|e| DataError::Whole {
                path: path.display().to_string(),
                message: format!("not a psonn sweep plan: {e}"),
            })?;
            if theirs.fingerprint != mine.fingerprint || theirs.plan != mine.plan {
                return Err(ConfigError::new("out", format!("{} holds another sweep (fingerprint {:08x}, this one {:08x}); use another ⟨out⟩", dir.display(), theirs.fingerprint, mine.fingerprint)).into());
            }
            if theirs.shard != mine.shard {
                return Err(ConfigError::new(
                    "shard",
                    format!(
                        "{} holds {} of this sweep, this run is {}; give the folder's own shard, or another ⟨out⟩",
                        dir.display(),
                        share(theirs.shard),
                        share(mine.shard)
                    ),
                )
                .into());
            }
            Ok(())
        }
        Err(_) => write_atomic(&path, json(&mine)?.as_bytes()),
    }
}

/// Finished cells in `dir`.
pub fn finished(dir: &Path) -> Result<BTreeMap<String, CellResult>, Error> {
    let mut out = BTreeMap::new();
    let cells = dir.join("cells");
    let Ok(entries) = std::fs::read_dir(&cells) else {
        return Ok(out);
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            let text = std::fs::read_to_string(&p).map_err(|source| DataError::Io {
                path: p.clone(),
                source,
            })?;
            let r: CellResult = serde_json::from_str(&text).map_err(|e| DataError::Whole {
                path: p.display().to_string(),
                message: format!("not a sweep cell: {e}"),
            })?;
            out.insert(r.cell.id(), r);
        }
    }
    Ok(out)
}

/// Runs the cells of `shard` not yet finished in `dir`; `report(done, total, result)` after each.
/// A raised `stop` ends the sweep between cells (and inside a cell run alone); the finished
/// cells stay in `dir`, so running again continues.
/// With `batch` on a GPU backend, the cells of one network and data set (all seeds and swarm
/// sizes) run together in the same dispatches ([`TrainJob::run_batch`]; a time series' swarms
/// on a simulation error each on its own problem, [`TrainJob::run_series_batch`]); the CPU
/// backend runs cells one by one (its workers already fill every core).
pub fn run(
    plan: &SweepPlan,
    shard: Option<Shard>,
    backend: &dyn Backend,
    dir: &Path,
    batch: bool,
    stop: &StopSignal,
    report: &mut dyn FnMut(usize, usize, Option<&CellResult>),
) -> Result<usize, Error> {
    plan.validate()?;
    claim(dir, plan, shard)?;
    let done = finished(dir)?;
    let mine: Vec<Cell> = plan
        .cells()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shard.is_none_or(|s| i % s.count == s.index))
        .map(|(_, c)| c)
        .collect();
    let todo: Vec<&Cell> = mine
        .iter()
        .filter(|c| !done.contains_key(&c.id()))
        .collect();
    let skipped = mine.len() - todo.len();
    report(skipped, mine.len(), None);
    // Only swarms share dispatches; a gradient method trains one network on the host.
    let batching = batch && backend.info().kind != "cpu" && plan.batchable();
    let groups: Vec<Vec<&Cell>> = if batching {
        let mut by_net: BTreeMap<(&str, usize), Vec<&Cell>> = BTreeMap::new();
        for cell in todo {
            by_net
                .entry((cell.dataset.as_str(), cell.hidden))
                .or_default()
                .push(cell);
        }
        by_net.into_values().collect()
    } else {
        todo.into_iter().map(|c| vec![c]).collect()
    };
    let mut finished_now = skipped;
    for group in groups {
        stop.check()?;
        let jobs: Vec<TrainJob> = group
            .iter()
            .map(|c| {
                let mut job = plan.job(c)?;
                job.control.stop = stop.clone();
                Ok(job)
            })
            .collect::<Result<_, Error>>()?;
        let start = Instant::now();
        let results = match &jobs[..] {
            [job] => vec![job.run(backend, &mut |_| {})?],
            // One-step cells share their samples; a simulation's problem is each cell's own.
            [first, ..] if first.series_batchable() && !first.one_step_network() => {
                TrainJob::run_series_batch(&jobs, backend)?
            }
            _ => TrainJob::run_batch(&jobs, backend)?,
        };
        let wall = start.elapsed().as_secs_f64() / group.len() as f64;
        for (cell, r) in group.iter().zip(results) {
            let s = &r.summary;
            let test = s.test.as_ref();
            let result = CellResult {
                cell: (*cell).clone(),
                train_e_t: s.final_e_t,
                test_mse: test
                    .map(|t| t.outputs.iter().map(|o| o.mse).collect())
                    .unwrap_or_default(),
                test_correction_rate: test
                    .map(|t| t.outputs.iter().map(|o| o.correction_rate).collect())
                    .unwrap_or_default(),
                wall_time_s: wall,
                forward_passes_per_s: s.forward_passes as f64 / wall.max(1e-9),
                backend: s.backend.kind.clone(),
                batch: group.len(),
                adapter: s.backend.name.clone(),
            };
            write_atomic(
                &dir.join("cells").join(format!("{}.json", cell.id())),
                json(&result)?.as_bytes(),
            )?;
            finished_now += 1;
            report(finished_now, mine.len(), Some(&result));
        }
    }
    Ok(skipped)
}

/// Mean ± std of a cell group over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupSummary {
    /// Data set.
    pub dataset: String,
    /// Swarm size.
    pub particles: usize,
    /// Hidden size.
    pub hidden: usize,
    /// Seeds present.
    pub seeds: usize,
    /// Final train E_T.
    pub train_e_t: crate::identification::metrics::Stat,
    /// Test MSE per output.
    pub test_mse: Vec<crate::identification::metrics::Stat>,
    /// Test CR per output.
    pub test_correction_rate: Vec<crate::identification::metrics::Stat>,
    /// Wall time, s.
    pub wall_time_s: crate::identification::metrics::Stat,
    /// Forward passes per second.
    pub forward_passes_per_s: crate::identification::metrics::Stat,
    /// Backend and adapter of the first cell.
    pub backend: String,
}

/// Writes `results.csv`, `results.json` and the pictures from the cells in `dir`.
pub fn aggregate(dir: &Path) -> Result<Vec<GroupSummary>, Error> {
    use crate::identification::metrics::Stat;
    let cells = finished(dir)?;
    let mut groups: BTreeMap<(String, usize, usize), Vec<&CellResult>> = BTreeMap::new();
    for r in cells.values() {
        groups
            .entry((r.cell.dataset.clone(), r.cell.particles, r.cell.hidden))
            .or_default()
            .push(r);
    }
    let stat = |v: Vec<f64>| Stat::of(&v);
    let summaries: Vec<GroupSummary> = groups
        .iter()
        .map(|((d, p, h), rs)| {
            let outputs = rs[0].test_mse.len();
            GroupSummary {
                dataset: d.clone(),
                particles: *p,
                hidden: *h,
                seeds: rs.len(),
                train_e_t: stat(rs.iter().map(|r| r.train_e_t).collect()),
                test_mse: (0..outputs)
                    .map(|k| stat(rs.iter().map(|r| r.test_mse[k]).collect()))
                    .collect(),
                test_correction_rate: (0..outputs)
                    .map(|k| stat(rs.iter().map(|r| r.test_correction_rate[k]).collect()))
                    .collect(),
                wall_time_s: stat(rs.iter().map(|r| r.wall_time_s).collect()),
                forward_passes_per_s: stat(rs.iter().map(|r| r.forward_passes_per_s).collect()),
                backend: format!("{} ({})", rs[0].backend, rs[0].adapter),
            }
        })
        .collect();
    let mut csv = String::from("dataset,particles,hidden,seed,train_e_t,test_mse,test_cr,wall_time_s,forward_passes_per_s,backend,adapter\n");
    // In the grid's order by number (the cells are kept by name, where 10 sorts before 5).
    let mut rows: Vec<&CellResult> = cells.values().collect();
    rows.sort_by(|a, b| {
        let key = |r: &CellResult| {
            (
                r.cell.dataset.clone(),
                r.cell.particles,
                r.cell.hidden,
                r.cell.seed,
            )
        };
        key(a).cmp(&key(b))
    });
    for r in rows {
        let join = |v: &[f64]| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(";")
        };
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            r.cell.dataset,
            r.cell.particles,
            r.cell.hidden,
            r.cell.seed,
            r.train_e_t,
            join(&r.test_mse),
            join(&r.test_correction_rate),
            r.wall_time_s,
            r.forward_passes_per_s,
            r.backend,
            r.adapter
        ));
    }
    write_atomic(&dir.join("results.csv"), csv.as_bytes())?;
    let rows: Vec<&CellResult> = cells.values().collect();
    write_atomic(
        &dir.join("results.json"),
        json(&serde_json::json!({ "cells": rows, "summary": summaries }))?.as_bytes(),
    )?;
    pictures(dir, &summaries)?;
    Ok(summaries)
}

fn pictures(dir: &Path, groups: &[GroupSummary]) -> Result<(), Error> {
    use crate::report::plot::{self, Chart, Series};
    let Some(first) = groups.first() else {
        return Ok(());
    };
    let data: Vec<&GroupSummary> = groups
        .iter()
        .filter(|g| g.dataset == first.dataset)
        .collect();
    let mut hidden: Vec<usize> = data.iter().map(|g| g.hidden).collect();
    hidden.dedup();
    hidden.sort_unstable();
    hidden.dedup();
    let line = |h: usize, f: &dyn Fn(&GroupSummary) -> f64| -> Vec<(f64, f64)> {
        let mut pts: Vec<(f64, f64)> = data
            .iter()
            .filter(|g| g.hidden == h)
            .map(|g| ((g.particles as f64).log10(), f(g)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        pts
    };
    let cr = |g: &GroupSummary| {
        g.test_correction_rate.iter().map(|s| s.mean).sum::<f64>()
            / g.test_correction_rate.len().max(1) as f64
    };
    let series: Vec<Series> = hidden
        .iter()
        .map(|&h| Series {
            name: format!("H = {h}"),
            points: line(h, &cr),
        })
        .collect();
    let title = format!("{}: mean test CR vs swarm size", first.dataset);
    plot::write(
        &dir.join("cr-vs-particles"),
        &Chart {
            title: &title,
            x_label: "log10 particles",
            y_label: "test CR [%]",
            series: &series,
            log_y: false,
            step: false,
        },
    )?;
    let series: Vec<Series> = hidden
        .iter()
        .map(|&h| Series {
            name: format!("H = {h}, {}", first.backend),
            points: line(h, &|g| g.wall_time_s.mean),
        })
        .collect();
    plot::write(
        &dir.join("time-vs-particles"),
        &Chart {
            title: "wall time per run vs swarm size",
            x_label: "log10 particles",
            y_label: "seconds",
            series: &series,
            log_y: true,
            step: false,
        },
    )?;
    let mut particles: Vec<usize> = data.iter().map(|g| g.particles).collect();
    particles.sort_unstable();
    particles.dedup();
    let cell = |p: usize, h: usize| {
        data.iter()
            .find(|g| g.particles == p && g.hidden == h)
            .map(|g| g.train_e_t.mean)
    };
    let values: Vec<Vec<Option<f64>>> = hidden
        .iter()
        .map(|&h| particles.iter().map(|&p| cell(p, h)).collect())
        .collect();
    let title = format!("{}: final training E_T (mean over seeds)", first.dataset);
    plot::heatmap(
        &dir.join("e_t-heatmap"),
        &title,
        "particles",
        "hidden",
        &particles.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
        &hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>(),
        &values,
    )
}

/// Combines shard folders into `out`, refusing folders of different sweeps.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Merged, Error> {
    let read_plan = |d: &Path| -> Result<PlanFile, Error> {
        let p = d.join("sweep.json");
        let text = std::fs::read_to_string(&p).map_err(|source| DataError::Io {
            path: p.clone(),
            source,
        })?;
        Ok(serde_json::from_str(&text).map_err(|e| DataError::Whole {
            path: p.display().to_string(),
            message: format!("not a psonn sweep plan: {e}"),
        })?)
    };
    let Some(first) = dirs.first() else {
        return Err(ConfigError::new("merge", "give at least one sweep folder").into());
    };
    let plan = read_plan(first)?;
    for d in &dirs[1..] {
        let other = read_plan(d)?;
        let counts = other.shard.zip(plan.shard).map(|(a, b)| (a.count, b.count));
        if other.fingerprint == plan.fingerprint && counts.is_some_and(|(a, b)| a != b) {
            return Err(ConfigError::new(
                "merge",
                format!(
                    "{} holds {} and {} holds {}: shards of different shard counts",
                    d.display(),
                    share(other.shard),
                    first.display(),
                    share(plan.shard)
                ),
            )
            .into());
        }
        if other.fingerprint != plan.fingerprint || other.plan != plan.plan {
            return Err(ConfigError::new(
                "merge",
                format!(
                    "{} is another sweep than {} (fingerprints {:08x} and {:08x})",
                    d.display(),
                    first.display(),
                    other.fingerprint,
                    plan.fingerprint
                ),
            )
            .into());
        }
    }
    claim(out, &plan.plan, None)?;
    for d in dirs {
        for (id, r) in finished(d)? {
            write_atomic(
                &out.join("cells").join(format!("{id}.json")),
                json(&r)?.as_bytes(),
            )?;
        }
    }
    let done = finished(out)?;
    let missing = plan
        .plan
        .cells()
        .iter()
        .map(Cell::id)
        .filter(|id| !done.contains_key(id))
        .collect();
    Ok(Merged {
        groups: aggregate(out)?,
        missing,
    })
}

/// What [`merge`] combined.
#[derive(Clone, Debug, PartialEq)]
pub struct Merged {
    /// The aggregate per (data set, particles, hidden).
    pub groups: Vec<GroupSummary>,
    /// Ids of the plan's cells no folder had finished (a shard killed before its end).
    pub missing: Vec<String>,
}
