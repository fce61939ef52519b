//! `psonn reproduce`.

use clap::Args;

use psonn::optim::stop::StopSignal;
use psonn::optim::{BpConfig, LmConfig, PsoConfig};
use psonn::report::output::json;
use psonn::studies::reproduce::{self, ExperimentSummary, ReproduceConfig};
use psonn::Error;

use super::common::{ChosenBackend, CommonArgs};
use super::progress::Bar;
use super::session::{NotesOf, Session, Workload};
use crate::terminal::say;

/// Flags of `psonn reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Seeds 1..=N per experiment and method.
    #[arg(long, default_value_t = 10)]
    seeds: u32,
    /// PSO iterations and BP epochs (paper: 5000).
    #[arg(long, default_value_t = 5000)]
    iterations: u32,
    /// Swarm size (paper: 45).
    #[arg(long, default_value_t = 45)]
    particles: usize,
    /// paper (the paper's swarm only), best (also the best pure swarm measured on this
    /// protocol: global best with constriction, 450 particles; docs/swarms.md) or hybrid (also
    /// PSO-LM: the paper's swarm polished by LM with `train --method pso-lm`'s defaults),
    /// labelled beside it.
    #[arg(long, default_value = "paper")]
    swarm: String,
}

impl ReproduceArgs {
    /// The experiment these flags describe, checked.
    fn config(&self) -> Result<ReproduceConfig, Error> {
        let cfg = ReproduceConfig {
            seeds: self.seeds,
            pso: PsoConfig {
                particles: self.particles,
                iterations: self.iterations,
                ..Default::default()
            },
            bp: BpConfig::with_epochs(self.iterations),
            lm: LmConfig::with_epochs(self.iterations),
            variant: match self.swarm.as_str() {
                "paper" => None,
                "best" => Some(reproduce::best_swarm(self.iterations)),
                "hybrid" => Some(reproduce::hybrid_swarm(self.iterations)),
                other => {
                    return Err(psonn::ConfigError::new(
                        "swarm",
                        format!("expected paper, best or hybrid, got '{other}'"),
                    )
                    .into())
                }
            },
            stop: StopSignal::new(),
        };
        cfg.validate()?;
        cfg.pso.validate(PAPER_PARAMS)?;
        cfg.bp.validate()?;
        cfg.lm.validate(PAPER_PARAMS)?;
        if let Some(v) = &cfg.variant {
            v.pso.validate(PAPER_PARAMS)?;
            if v.method.polishes() {
                v.polish.validate(v.pso.particles)?;
            }
        }
        Ok(cfg)
    }
}

/// The paper's 2-20-2 network.
const PAPER_PARAMS: usize = 102;

/// Checks the flags: the size of the largest run (the circle's 120 training samples).
pub fn check(args: &ReproduceArgs) -> Result<Workload, Error> {
    let cfg = args.config()?;
    let one = Workload {
        particles: cfg.pso.particles as u64,
        params: PAPER_PARAMS as u64,
        samples: 120,
        iterations: cfg.pso.iterations as u64,
        columns: 4,
        ..Workload::default()
    };
    // Both experiments, PSO-NN and the controller per seed: counted as two runs of the largest,
    // and the variant's swarm beside them.
    let runs = 2 * cfg.seeds as u64;
    let variant = cfg.variant.as_ref().map_or(0, |v| {
        v.pso.particles as u64 / cfg.pso.particles.max(1) as u64
    });
    Ok(Workload {
        runs,
        work: one
            .total_work()
            .saturating_mul(runs)
            .saturating_mul(1 + variant),
        steps: u64::from(reproduce::phases(&cfg)),
        ..one
    })
}

/// Runs both experiments in the session; writes `report.md`, `summary.json`, Figures 7–9.
pub fn execute(args: &ReproduceArgs, session: &Session) -> Result<Vec<ExperimentSummary>, Error> {
    let mut cfg = args.config()?;
    cfg.stop = session.stop.clone();
    let total = reproduce::phases(&cfg);
    let mut done = 0;
    reproduce::reproduce(
        &cfg,
        session.backend,
        &session.out,
        &mut |what| {
            done += 1;
            session.reporter.progress(done, total, f64::NAN);
            session.reporter.note(what);
        },
        &mut NotesOf(session.reporter),
    )
}

/// Runs `psonn reproduce`: both experiments, both methods, `--seeds` seeds; writes `report.md`,
/// `summary.json`, Figures 7–9 (SVG and PNG) into `--out`.
pub fn run(args: ReproduceArgs) -> Result<(), Error> {
    let cfg = args.config()?;
    let backend = args.common.backend()?;
    let out = args.common.out_dir("runs/reproduce");
    let quiet = args.common.quiet || args.common.json;
    let bar = Bar::new(reproduce::phases(&cfg), quiet);
    let session = Session {
        backend: backend.as_ref(),
        out: out.clone(),
        reporter: &bar,
        stop: StopSignal::new(),
    };
    let summaries = execute(&args, &session);
    bar.finish();
    let summaries = summaries?;
    if args.common.json {
        say!("{}", json(&summaries)?);
    } else if !args.common.quiet {
        for s in &summaries {
            let cr = |m: &psonn::studies::reproduce::MethodSummary| {
                format!(
                    "θ2 {:.2} % L2 {:.2} %",
                    m.test_correction_rate[0].mean, m.test_correction_rate[1].mean
                )
            };
            say!(
                "{:9}  E_T PSO-NN {:.6} ± {:.6}  BP-NN {:.6} ± {:.6}  LM-NN {:.6} ± {:.6}  (PSO-NN lower than BP-NN in {}/{} seeds, than LM-NN in {}/{})",
                s.experiment,
                s.pso.e_t.mean,
                s.pso.e_t.std,
                s.bp.e_t.mean,
                s.bp.e_t.std,
                s.lm.e_t.mean,
                s.lm.e_t.std,
                s.pso_wins,
                s.crossing.len(),
                s.pso_wins_over_lm,
                s.crossing_lm.len()
            );
            say!(
                "{:9}  test CR PSO-NN {}, BP-NN {}, LM-NN {}",
                "",
                cr(&s.pso),
                cr(&s.bp),
                cr(&s.lm)
            );
            if let Some(v) = &s.variant {
                say!(
                    "{:9}  beside it, {}: E_T {:.6} ± {:.6}, lower than BP-NN in {}/{} seeds, than LM-NN in {}/{}; test CR {}",
                    "",
                    v.label,
                    v.summary.e_t.mean,
                    v.summary.e_t.std,
                    v.wins_over_bp,
                    s.crossing.len(),
                    v.wins_over_lm,
                    s.crossing.len(),
                    cr(&v.summary)
                );
            }
        }
        say!(
            "paper: E_T PSO-NN {} BP-NN {}, crossing at iteration {}",
            reproduce::PAPER_PSO_E_T,
            reproduce::PAPER_BP_E_T,
            reproduce::PAPER_CROSSING
        );
        say!("report: {}", out.join("report.md").display());
    }
    Ok(())
}
