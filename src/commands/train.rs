//! `psonn train`.

pub use psonn::flags::TrainArgs;
use psonn::identification::model_kind::ModelKind;
use psonn::jobs::train::{TrainJob, TrainResult};
use psonn::optim::stop::StopSignal;
use psonn::optim::{Observer, Outcome, Pause, Progress};
use psonn::Error;

use super::common::ChosenBackend;
use super::progress::Bar;
use super::session::{Session, Workload};
use crate::terminal::{note, say};

/// Checks the flags and the data without training: the job and its size.
pub fn check(args: &TrainArgs) -> Result<(TrainJob, Workload), Error> {
    let job = args.job()?;
    let (data, layout) = job.prepare()?;
    let iterations = job.iterations();
    let workload = Workload {
        particles: job.pso.particles as u64,
        params: layout.params() as u64,
        samples: data.train.len as u64,
        iterations: iterations as u64,
        columns: (layout.inputs() + layout.outputs()) as u64,
        steps: iterations as u64,
        ..Workload::default()
    };
    Ok((job, workload))
}

/// A training's progress on the session's bar, and its notices as lines.
struct TrainProgress<'a> {
    reporter: &'a dyn super::session::Reporter,
    total: u32,
}

impl Observer for TrainProgress<'_> {
    fn progress(&mut self, p: Progress) {
        self.reporter
            .progress(p.iteration, self.total.max(p.total), p.best);
    }

    fn notice(&mut self, line: &str) {
        self.reporter.note(line);
    }
}

/// Trains in `session`: its backend, its folder (for results and checkpoints), its stop.
pub fn execute(args: &TrainArgs, session: &Session) -> Result<Outcome<Box<TrainResult>>, Error> {
    let mut job = args.job()?;
    job.control.stop = session.stop.clone();
    if job.control.checkpoint_dir.is_some() {
        job.control.checkpoint_dir = Some(session.out.clone());
    }
    let outcome = job.run_controlled(
        session.backend,
        &mut TrainProgress {
            reporter: session.reporter,
            total: job.iterations(),
        },
    )?;
    if let Outcome::Finished(r) = &outcome {
        if let Some(halt) = &r.summary.halt {
            session
                .reporter
                .note(&format!("{}: {halt}", r.summary.method.label()));
        }
        r.write(&session.out)?;
    }
    Ok(outcome)
}

/// Runs `psonn train`.
pub fn run(args: TrainArgs) -> Result<(), Error> {
    // Settings are refused before a backend is created; the job loads and checks its data
    // itself, before any optimisation.
    let job = args.job()?;
    job.validate()?;
    if args.data.is_some() && job.lags.is_none() && !args.common.quiet {
        note!(
            "notice: without --lags the rows are fitted as independent samples (a static map); for a time series give --lags, or start with psonn identify"
        );
    }
    let backend = args.common.backend()?;
    let bar = Bar::new(job.iterations(), args.common.quiet);
    let out = args.out_dir();
    let session = Session {
        backend: backend.as_ref(),
        out: out.clone(),
        reporter: &bar,
        stop: StopSignal::new(),
    };
    let outcome = execute(&args, &session);
    bar.finish();
    let result = match outcome? {
        Outcome::Finished(r) => r,
        Outcome::Paused(Pause { iteration, .. }) => {
            if !args.common.quiet {
                say!(
                    "stopped at iteration {iteration}; checkpoint {}; continue with the same flags and --resume {}",
                    out.join(psonn::optim::checkpoint::FILE).display(),
                    out.display()
                );
            }
            return Ok(());
        }
    };
    if args.common.json {
        say!("{}", psonn::report::output::json(&result.summary)?);
    } else if !args.common.quiet {
        report(&result, &out);
    }
    Ok(())
}

fn report(r: &TrainResult, out: &std::path::Path) {
    let s = &r.summary;
    let name = s.method.label();
    let fitted = match s.config.fit {
        psonn::identification::simulation::Fit::OneStep => "E_T",
        psonn::identification::simulation::Fit::Simulation { .. } => "simulation error",
    };
    let kind = s.model_kind();
    let structure = match kind {
        ModelKind::StateSpace(ss) => format!(
            "state-space model ({} states, f and g of {} neurons, {} parameters)",
            ss.states, ss.hidden, s.params
        ),
        ModelKind::NarxLinear => format!("{:?} beside a linear path", s.layers),
        ModelKind::Net => format!("{:?}", s.layers),
    };
    // A state-space model is not a network: its method alone names the fit (LM, PSO, PSO-LM).
    let name = match kind {
        ModelKind::StateSpace(_) => s.method.name().to_uppercase(),
        ModelKind::Net | ModelKind::NarxLinear => name.to_string(),
    };
    // LM and BP count epochs; a swarm counts iterations.
    let steps = if s.method.is_gradient() {
        "epochs"
    } else {
        "iterations"
    };
    say!(
        "{name} {structure} on {}: {fitted} {:.6} after {} {steps} in {:.3} s ({:.3e} forward passes/s, {})",
        s.data_source,
        s.final_e_t,
        s.iterations,
        s.wall_time_s,
        s.forward_passes_per_s,
        s.backend.label()
    );
    // A dynamic model is judged by its free run: those lines first, the one-step figures and
    // the correction rates (computed on measured regressors) after.
    if let Some(n) = &s.narx {
        let trained = match kind {
            ModelKind::StateSpace(_) => "model",
            ModelKind::Net | ModelKind::NarxLinear => "network",
        };
        let models = [(trained, &n.network), ("ARX", &n.arx), ("OE", &n.oe)];
        let f = |fits: &[psonn::identification::narx::Fit]| {
            fits.iter()
                .map(|f| match f.diverged {
                    true => format!("{} diverged (RMS {:.3e})", f.output, f.rms),
                    false => format!("{} RMS {:.4} fit {:.1} %", f.output, f.rms, f.fit_percent),
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        for (label, e) in models {
            say!("  {label:7} test free-run: {}", f(&e.free_run));
        }
        for (label, e) in models {
            say!("  {label:7} test one-step: {}", f(&e.one_step));
        }
    }
    for (part, m) in [("train", Some(&s.train)), ("test", s.test.as_ref())] {
        if let Some(m) = m {
            let outs: Vec<String> = m
                .outputs
                .iter()
                .map(|o| {
                    format!(
                        "{} CR {:.2} % MSE {:.3e}",
                        o.output, o.correction_rate, o.mse
                    )
                })
                .collect();
            let one_step = if s.narx.is_some() { " one-step" } else { "" };
            say!(
                "  {part:5} ({} samples){one_step}: E_T {:.6}; {}",
                m.samples,
                m.e_t,
                outs.join("; ")
            );
        }
    }
    say!("  results in {}", out.display());
}
