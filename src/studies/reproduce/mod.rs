//! `psonn reproduce`: the first paper end to end on the simulated robot. For both experiments
//! (arbitrary, circle), PSO-NN, BP-NN and LM-NN from the same initial weights over several
//! seeds; the Table 2 comparison beside the paper's values, E_T after the run, wall times, the
//! iteration from which PSO-NN stays below each gradient method, and Figures 7–9.

mod report;

use std::path::Path;

use serde::Serialize;

use crate::backend::Backend;
use crate::data::{Dataset, Samples};
use crate::error::{ConfigError, Error};
use crate::identification::metrics::Stat;
use crate::jobs::train::{Method, TrainJob, TrainResult};
use crate::net::MlpLayout;
use crate::optim::stop::StopSignal;
use crate::optim::{BpConfig, LmConfig, Observer, PolishConfig, PsoConfig, VelocityRule};
use crate::plants::hydraulic::datasets::Builtin;
use crate::report::output::{create_dir, json, write_atomic};
use crate::report::plot::{self, Chart, Series};
use crate::studies::controller::{
    self as controller, CompensatorConfig, ControllerRun, TrackingComparison,
};
use crate::studies::dynamic_controller::{self, DynamicComparison, DynamicModel};

/// The paper's figures (Daş, Dülger & Kapucu 2011): E_T after 5000 iterations and the crossing.
pub const PAPER_PSO_E_T: f64 = 0.010995;
/// BP-NN's E_T after 5000 epochs in the paper.
pub const PAPER_BP_E_T: f64 = 0.042751;
/// The iteration from which PSO-NN's error stays below BP-NN's in the paper.
pub const PAPER_CROSSING: u32 = 388;

/// The paper's Table 2: test correction rates [%] per experiment (arbitrary, circle) and output
/// (θ2, L2), PSO-NN then BP-NN.
pub const PAPER_TABLE_2: [[(f64, f64); 2]; 2] = [
    [(96.425, 93.0746), (90.2669, 88.1498)],
    [(96.407, 89.321), (95.574, 86.4)],
];

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ReproduceConfig {
    /// Seeds 1..=seeds.
    pub seeds: u32,
    /// The swarm (paper: 45 particles, 5000 iterations).
    pub pso: PsoConfig,
    /// BP-NN (5000 epochs).
    pub bp: BpConfig,
    /// LM-NN (up to 5000 epochs).
    pub lm: LmConfig,
    /// A swarm run beside the paper's, from the same seeds (see [`best_swarm`]).
    pub variant: Option<SwarmVariant>,
    /// Ends the runs early when raised.
    pub stop: StopSignal,
}

impl ReproduceConfig {
    /// Checks the seed count (the optimiser settings are checked by each job).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.seeds == 0 || self.seeds > 1000 {
            return Err(ConfigError::new(
                "seeds",
                format!("must be 1 to 1000, got {}", self.seeds),
            ));
        }
        Ok(())
    }
}

/// A swarm configuration other than the paper's, run beside it and labelled.
#[derive(Clone, Debug, PartialEq)]
pub struct SwarmVariant {
    /// How reports name it.
    pub label: String,
    /// What it is, for the report's sentence under its table.
    pub about: String,
    /// PSO, or PSO–LM (the swarm polished by LM).
    pub method: Method,
    /// Its settings (iterations as the paper's run).
    pub pso: PsoConfig,
    /// PSO–LM's polish (unused by PSO).
    pub polish: PolishConfig,
}

/// The best pure swarm measured on the paper's protocol (docs/swarms.md): global best with
/// Clerc & Kennedy's constriction (c1 = c2 = 2.05), 450 particles.
pub fn best_swarm(iterations: u32) -> SwarmVariant {
    let (c1, c2) = (2.05, 2.05);
    SwarmVariant {
        label: "PSO-NN, constriction, 450 particles".into(),
        about: "the best pure swarm measured on this protocol (docs/swarms.md)".into(),
        method: Method::PSO,
        polish: PolishConfig::defaults(false),
        pso: PsoConfig {
            particles: 450,
            iterations,
            inertia: VelocityRule::Constriction {
                chi: crate::optim::pso::constriction_factor(c1, c2),
            },
            c1,
            c2,
            ..Default::default()
        },
    }
}

/// The hybrid on the paper's swarm: PSO–LM with its defaults for a static error (every 250
/// iterations the five best personal bests take 250 LM epochs, and the run ends with one more
/// polish; docs/baselines.md).
pub fn hybrid_swarm(iterations: u32) -> SwarmVariant {
    let polish = PolishConfig::defaults(false);
    SwarmVariant {
        label: format!(
            "PSO-LM-NN, 45 particles, {} polished every {} iterations by {} LM epochs",
            polish.particles, polish.every, polish.steps
        ),
        about: "the paper's swarm whose best particles Levenberg–Marquardt polishes (PSO–LM, \
                a memetic hybrid; docs/baselines.md)"
            .into(),
        method: Method::PSO_LM,
        pso: PsoConfig {
            iterations,
            ..Default::default()
        },
        polish,
    }
}

/// The variant's figures beside the paper's methods.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VariantSummary {
    /// Its label.
    pub label: String,
    /// What it is.
    pub about: String,
    /// Its figures over the seeds.
    pub summary: MethodSummary,
    /// Seeds where it ended below BP-NN.
    pub wins_over_bp: u32,
    /// Seeds where it ended below LM-NN.
    pub wins_over_lm: u32,
}

/// One method's figures over the seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MethodSummary {
    /// Final training E_T.
    pub e_t: Stat,
    /// Test correction rate per output (θ2, L2), percent.
    pub test_correction_rate: Vec<Stat>,
    /// Test MSE per output.
    pub test_mse: Vec<Stat>,
    /// Wall time of one run, s.
    pub wall_time_s: Stat,
    /// Epochs run (a gradient method may stop early).
    pub iterations: Stat,
}

/// One experiment's results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExperimentSummary {
    /// `arbitrary` or `circle`.
    pub experiment: String,
    /// Samples (train + test).
    pub samples: usize,
    /// PSO-NN.
    pub pso: MethodSummary,
    /// BP-NN.
    pub bp: MethodSummary,
    /// LM-NN.
    pub lm: MethodSummary,
    /// Per seed: the iteration from which PSO-NN's E_T stays below BP-NN's (None: it does not).
    pub crossing: Vec<Option<u32>>,
    /// Per seed: the same against LM-NN (a curve that stopped early holds its last value).
    pub crossing_lm: Vec<Option<u32>>,
    /// Seeds where PSO-NN ended below BP-NN.
    pub pso_wins: u32,
    /// Seeds where PSO-NN ended below LM-NN.
    pub pso_wins_over_lm: u32,
    /// The swarm run beside the paper's, when one was asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variant: Option<VariantSummary>,
    /// The PSO-trained reference correction on seed 1's PSO-NN model, run on the simulator.
    pub control: Option<TrackingComparison>,
    /// The same correction trained through a NARX model fitted on its simulation error.
    pub control_dynamic: Option<DynamicComparison>,
    /// The same correction trained through a neural state-space model fitted likewise.
    pub control_state_space: Option<DynamicComparison>,
}

/// The iteration from which `a` stays strictly below `b` to the end, if any; a curve shorter
/// than the other (a run that stopped early) holds its last value.
pub fn stays_below_from(a: &[f64], b: &[f64]) -> Option<u32> {
    let n = a.len().max(b.len());
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let at = |c: &[f64], i: usize| c[i.min(c.len() - 1)];
    let below = |i: usize| at(a, i) < at(b, i);
    if !below(n - 1) {
        return None;
    }
    let mut from = n - 1;
    while from > 0 && below(from - 1) {
        from -= 1;
    }
    Some(from as u32)
}

/// Seeds where `a` ended with a lower E_T than `b`.
fn wins(a: &[TrainResult], b: &[TrainResult]) -> u32 {
    a.iter()
        .zip(b)
        .filter(|(p, q)| p.summary.final_e_t < q.summary.final_e_t)
        .count() as u32
}

/// Per seed, where `a`'s curve stays below `b`'s.
fn crossings(a: &[TrainResult], b: &[TrainResult]) -> Vec<Option<u32>> {
    a.iter()
        .zip(b)
        .map(|(p, q)| stays_below_from(&p.convergence, &q.convergence))
        .collect()
}

fn summarise(runs: &[TrainResult]) -> MethodSummary {
    let outputs = runs[0].summary.train.outputs.len();
    let test = |k: usize, f: fn(&crate::jobs::train::OutputMetrics) -> f64| -> Stat {
        Stat::of(
            &runs
                .iter()
                .filter_map(|r| r.summary.test.as_ref().map(|t| f(&t.outputs[k])))
                .collect::<Vec<_>>(),
        )
    };
    MethodSummary {
        e_t: Stat::of(&runs.iter().map(|r| r.summary.final_e_t).collect::<Vec<_>>()),
        test_correction_rate: (0..outputs)
            .map(|k| test(k, |o| o.correction_rate))
            .collect(),
        test_mse: (0..outputs).map(|k| test(k, |o| o.mse)).collect(),
        wall_time_s: Stat::of(
            &runs
                .iter()
                .map(|r| r.summary.wall_time_s)
                .collect::<Vec<_>>(),
        ),
        iterations: Stat::of(
            &runs
                .iter()
                .map(|r| r.summary.iterations as f64)
                .collect::<Vec<_>>(),
        ),
    }
}

/// Runs of one experiment: PSO-NN, BP-NN and LM-NN for each seed.
pub struct ExperimentRuns {
    /// Which.
    pub experiment: Builtin,
    /// PSO-NN per seed.
    pub pso: Vec<TrainResult>,
    /// BP-NN per seed.
    pub bp: Vec<TrainResult>,
    /// LM-NN per seed.
    pub lm: Vec<TrainResult>,
    /// The variant per seed (empty without one).
    pub variant: Vec<TrainResult>,
    /// Seed 1's data set (for the figures).
    pub data: Dataset,
    /// Its network.
    pub layout: MlpLayout,
}

/// The phases [`reproduce`] reports: every seed of both experiments, then the two controller
/// studies of each.
pub fn phases(cfg: &ReproduceConfig) -> u32 {
    2 * cfg.seeds + 4
}

/// Runs both experiments; `progress(what)` after each seed, naming it.
pub fn run(
    cfg: &ReproduceConfig,
    backend: &dyn Backend,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<ExperimentRuns>, Error> {
    cfg.validate()?;
    let mut all = Vec::new();
    for experiment in [Builtin::Arbitrary, Builtin::Circle] {
        let mut job = TrainJob::paper(experiment, Method::PSO, 1);
        job.pso = cfg.pso.clone();
        job.bp = cfg.bp.clone();
        job.lm = cfg.lm.clone();
        job.control.stop = cfg.stop.clone();
        let (data, layout) = job.prepare()?;
        let (mut pso, mut bp, mut lm, mut variant) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for seed in 1..=cfg.seeds as u64 {
            job.seed = seed;
            for (method, runs) in [
                (Method::PSO, &mut pso),
                (Method::BP, &mut bp),
                (Method::LM, &mut lm),
            ] {
                job.method = method;
                runs.push(job.run(backend, &mut |_| {})?);
            }
            if let Some(v) = &cfg.variant {
                let mut other = job.clone();
                other.method = v.method;
                other.pso = v.pso.clone();
                other.polish = v.polish.clone();
                // As `psonn train --method M` sets it (a PSO–LM polish has its own).
                other.lm.min_gradient = TrainJob::default_min_gradient(v.method, false);
                variant.push(other.run(backend, &mut |_| {})?);
            }
            progress(&format!(
                "{}: seed {seed}/{} done",
                experiment.name(),
                cfg.seeds
            ));
        }
        all.push(ExperimentRuns {
            experiment,
            pso,
            bp,
            lm,
            variant,
            data,
            layout,
        });
    }
    Ok(all)
}

/// The summary of one experiment's runs.
pub fn summary(runs: &ExperimentRuns, variant: Option<&SwarmVariant>) -> ExperimentSummary {
    ExperimentSummary {
        experiment: runs.experiment.name().to_string(),
        samples: runs.data.train.len + runs.data.test.len,
        pso: summarise(&runs.pso),
        bp: summarise(&runs.bp),
        lm: summarise(&runs.lm),
        crossing: crossings(&runs.pso, &runs.bp),
        crossing_lm: crossings(&runs.pso, &runs.lm),
        pso_wins: wins(&runs.pso, &runs.bp),
        pso_wins_over_lm: wins(&runs.pso, &runs.lm),
        variant: variant
            .filter(|_| !runs.variant.is_empty())
            .map(|v| VariantSummary {
                label: v.label.clone(),
                about: v.about.clone(),
                summary: summarise(&runs.variant),
                wins_over_bp: wins(&runs.variant, &runs.bp),
                wins_over_lm: wins(&runs.variant, &runs.lm),
            }),
        control: None,
        control_dynamic: None,
        control_state_space: None,
    }
}

/// Network outputs in physical units for `samples` (samples × outputs).
fn physical(run: &TrainResult, layout: &MlpLayout, samples: &Samples) -> Vec<f64> {
    let blocks = crate::backend::cpu::blocks(layout, samples);
    let out = psonn_fallback::mlp_eval::predict(layout, &run.model.weights, &blocks);
    let n_out = layout.outputs();
    out.iter()
        .enumerate()
        .map(|(i, &v)| run.model.outputs[i % n_out].range.denormalise(v as f64))
        .collect()
}

/// The three methods' seed-1 runs with their labels, in the order the figures draw them.
fn seed_one(runs: &ExperimentRuns) -> [(&'static str, &TrainResult); 3] {
    [
        ("PSO-NN (global best)", &runs.pso[0]),
        ("BP-NN", &runs.bp[0]),
        ("LM-NN", &runs.lm[0]),
    ]
}

/// Figures 7 (θ2) and 8 (L2): measured response vs PSO-NN, BP-NN and LM-NN on the test samples
/// (seed 1), and Figure 9: the three convergence curves (seed 1), log scale.
pub fn write_figures(
    runs: &ExperimentRuns,
    dir: &Path,
    variant: Option<&SwarmVariant>,
) -> Result<(), Error> {
    let name = runs.experiment.name();
    let test = &runs.data.test;
    let methods = seed_one(runs);
    let predicted: Vec<Vec<f64>> = methods
        .iter()
        .map(|(_, r)| physical(r, &runs.layout, test))
        .collect();
    let n_out = runs.layout.outputs();
    for (k, (fig, unit)) in [("fig7", "θ2 [deg]"), ("fig8", "L2 [cm]")]
        .into_iter()
        .enumerate()
        .take(n_out)
    {
        let range = runs.data.outputs[k].range;
        let measured: Vec<(f64, f64)> = (0..test.len)
            .map(|s| (s as f64, range.denormalise(test.y[s * n_out + k] as f64)))
            .collect();
        let mut series = vec![Series {
            name: "measured (simulated robot)".into(),
            points: measured,
        }];
        for ((label, _), p) in methods.iter().zip(&predicted) {
            series.push(Series {
                name: label.split(' ').next().unwrap_or(label).into(),
                points: (0..test.len)
                    .map(|s| (s as f64, p[s * n_out + k]))
                    .collect(),
            });
        }
        let title = format!(
            "{} trajectory, test samples: {}",
            name,
            unit.split(' ').next().unwrap_or(unit)
        );
        plot::write(
            &dir.join(format!("{fig}-{name}")),
            &Chart {
                title: &title,
                x_label: "test sample",
                y_label: unit,
                series: &series,
                log_y: false,
                step: false,
            },
        )?;
    }
    let curve = |name: &str, r: &TrainResult| Series {
        name: name.into(),
        points: r
            .convergence
            .iter()
            .enumerate()
            .map(|(i, &e)| (i as f64, e))
            .collect(),
    };
    let mut series: Vec<Series> = methods.iter().map(|(label, r)| curve(label, r)).collect();
    if let (Some(v), Some(r)) = (variant, runs.variant.first()) {
        series.push(curve(&v.label, r));
    }
    let title = format!("{name} trajectory: training error E_T");
    plot::write(
        &dir.join(format!("fig9-{name}")),
        &Chart {
            title: &title,
            x_label: "iteration / epoch",
            y_label: "E_T",
            series: &series,
            log_y: true,
            step: false,
        },
    )
}

/// Runs everything and writes `report.md`, `summary.json` and the figures into `dir`;
/// `progress(what)` after each of the [`phases`].
pub fn reproduce(
    cfg: &ReproduceConfig,
    backend: &dyn Backend,
    dir: &Path,
    progress: &mut dyn FnMut(&str),
    controller: &mut dyn Observer,
) -> Result<Vec<ExperimentSummary>, Error> {
    let runs = run(cfg, backend, progress)?;
    create_dir(dir)?;
    let mut summaries: Vec<ExperimentSummary> = runs
        .iter()
        .map(|r| summary(r, cfg.variant.as_ref()))
        .collect();
    for (s, r) in summaries.iter_mut().zip(&runs) {
        let mut run = ControllerRun {
            backend,
            stop: &cfg.stop,
            observer: controller,
        };
        s.control = Some(controller::compare(
            r.experiment,
            &r.pso[0].model,
            &r.layout,
            &CompensatorConfig::default(),
            &mut run,
        )?);
        progress(&format!(
            "{}: controller through the static model done",
            r.experiment.name()
        ));
        s.control_dynamic = Some(dynamic_controller::compare(
            r.experiment,
            DynamicModel::Narx,
            &CompensatorConfig::default(),
            &mut run,
        )?);
        s.control_state_space = Some(dynamic_controller::compare(
            r.experiment,
            DynamicModel::StateSpace,
            &CompensatorConfig::default(),
            &mut run,
        )?);
        progress(&format!(
            "{}: controller through the dynamic model done",
            r.experiment.name()
        ));
    }
    for r in &runs {
        write_figures(r, dir, cfg.variant.as_ref())?;
    }
    write_atomic(&dir.join("summary.json"), json(&summaries)?.as_bytes())?;
    write_atomic(
        &dir.join("report.md"),
        report::report(cfg, &summaries, &backend.info().name).as_bytes(),
    )?;
    Ok(summaries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_is_where_the_first_curve_stays_below() {
        assert_eq!(
            stays_below_from(&[5.0, 3.0, 1.0, 0.5], &[4.0, 2.0, 2.0, 1.0]),
            Some(2)
        );
        assert_eq!(stays_below_from(&[1.0, 1.0], &[2.0, 2.0]), Some(0));
        assert_eq!(stays_below_from(&[1.0, 3.0], &[2.0, 2.0]), None);
    }

    #[test]
    fn a_curve_that_stopped_early_holds_its_last_value() {
        assert_eq!(
            stays_below_from(&[5.0, 3.0, 1.0, 0.5], &[4.0, 0.8]),
            Some(3)
        );
        assert_eq!(stays_below_from(&[5.0, 0.5], &[4.0, 2.0, 1.0, 0.4]), None);
    }
}
