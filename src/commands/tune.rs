//! `psonn tune`.

use clap::{Args, Subcommand};

use psonn::optim::stop::StopSignal;
use psonn::optim::{Observer, Progress};
use psonn::plants::press::casff::Control;
use psonn::plants::press::PressParams;
use psonn::plants::scara::PidOptions;
use psonn::report::output::{create_dir, json, write_atomic, write_curves_csv};
use psonn::report::plot::{self, Chart, Series};
use psonn::studies::press_tuning::{PressTuneConfig, PressTuning};
use psonn::studies::scara_tuning::{self, JointTuning, TuneConfig};
use psonn::{ConfigError, Error};

use super::common::{ChosenBackend, CommonArgs};
use super::progress::Bar;
use super::session::{Session, Workload};
use crate::terminal::say;

/// What to tune.
#[derive(Subcommand, Debug)]
pub enum TuneCommand {
    /// PID gains of the SCARA joints by PSO with Gaing's W(K).
    Scara(ScaraArgs),
    /// Cascade gains of the servo press (position P, velocity PI) by PSO on the ram error.
    Press(PressTuneArgs),
}

/// Flags of `psonn tune press`.
#[derive(Args, Debug)]
pub struct PressTuneArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    motion: super::press::MotionArgs,
    /// casff or cascade: the controller whose gains are tuned.
    #[arg(long, default_value = "cascade")]
    control: String,
    /// Swarm size.
    #[arg(long, default_value_t = 20)]
    particles: usize,
    /// PSO iterations.
    #[arg(long, default_value_t = 30)]
    iterations: u32,
}

impl PressTuneArgs {
    /// The tuning these flags describe, checked, and the press it runs on.
    fn config(&self) -> Result<(PressTuneConfig, PressParams), Error> {
        let (motion, press) = self.motion.setup()?;
        let control = match self.control.as_str() {
            "casff" => Control::Casff,
            "cascade" => Control::Cascade,
            other => {
                return Err(ConfigError::new(
                    "control",
                    format!("expected casff or cascade, got '{other}'"),
                )
                .into())
            }
        };
        let mut cfg = PressTuneConfig::new(motion, control, self.common.seed_or(1));
        cfg.pso.particles = self.particles;
        cfg.pso.iterations = self.iterations;
        cfg.validate()?;
        Ok((cfg, press))
    }
}

/// The press integrates at 50 µs: one stroke's steps are an evaluation's "samples".
const PRESS_DT: f64 = 5e-5;

/// Checks the flags: one evaluation is a simulated stroke.
pub fn check_press(args: &PressTuneArgs) -> Result<Workload, Error> {
    let (cfg, _) = args.config()?;
    Ok(Workload {
        particles: cfg.pso.particles as u64,
        params: 3,
        samples: (cfg.motion.stroke_time() / PRESS_DT).ceil() as u64,
        iterations: cfg.pso.iterations as u64,
        columns: 0,
        steps: cfg.pso.iterations as u64,
        ..Workload::default()
    })
}

/// The press tune's progress: the bar, a line per report, and the backend's notices.
struct PressProgress<'a> {
    reporter: &'a dyn super::session::Reporter,
    total: u32,
}

impl Observer for PressProgress<'_> {
    fn progress(&mut self, p: Progress) {
        self.reporter.progress(p.iteration, self.total, p.best);
        self.reporter.note(&format!(
            "iteration {}: best ram RMS error {:.4} mm",
            p.iteration, p.best
        ));
    }

    fn notice(&mut self, line: &str) {
        self.reporter.note(line);
    }
}

/// Tunes the press in the session (on the host's cores: the press has no kernel, so a GPU
/// backend runs it on the CPU and says so); writes the convergence picture and `summary.json`.
pub fn execute_press(args: &PressTuneArgs, session: &Session) -> Result<PressTuning, Error> {
    let (mut cfg, press) = args.config()?;
    cfg.stop = session.stop.clone();
    let total = cfg.pso.iterations;
    let result = psonn::studies::press_tuning::tune(
        &press,
        &cfg,
        session.backend,
        &mut PressProgress {
            reporter: session.reporter,
            total,
        },
    )?;
    let out = create_dir(&session.out)?;
    let curve: Vec<(f64, f64)> = result
        .history
        .iter()
        .enumerate()
        .map(|(i, &e)| (i as f64, e))
        .collect();
    plot::write(
        &out.join("convergence"),
        &Chart {
            title: "servo press: PSO global best RMS ram error",
            x_label: "iteration",
            y_label: "RMS ram error [mm]",
            series: &[Series {
                name: "PSO gbest".into(),
                points: curve,
            }],
            log_y: true,
            step: true,
        },
    )?;
    write_curves_csv(
        &out.join("convergence.csv"),
        &[("rms_error_mm", &result.history)],
    )?;
    write_atomic(&out.join("summary.json"), json(&result)?.as_bytes())?;
    Ok(result)
}

fn run_press(args: PressTuneArgs) -> Result<(), Error> {
    args.config()?;
    let out = args.common.out_dir("runs/tune-press");
    let bar = Bar::new(args.iterations, args.common.quiet || args.common.json);
    let backend = args.common.backend()?;
    let session = Session {
        backend: backend.as_ref(),
        out: out.clone(),
        reporter: &bar,
        stop: StopSignal::new(),
    };
    let result = execute_press(&args, &session);
    bar.finish();
    let result = result?;
    if args.common.json {
        say!("{}", json(&result)?);
    } else if !args.common.quiet {
        for (label, g) in [("hand-tuned", result.hand_tuned), ("PSO", result.tuned)] {
            say!("{label:<11} K_pp {:8.2}  K_pv {:7.3}  K_iv {:8.1}  (current loop K_pi {:.2}, K_ii {:.0})", g.k_pp, g.k_pv, g.k_iv, g.k_pi, g.k_ii);
        }
        super::press::print_table(&[
            result.hand_tuned_result.clone(),
            result.tuned_result.clone(),
        ]);
        say!(
            "(first row: hand-tuned, second: PSO; {} control)",
            args.control
        );
        say!("results in {}", out.display());
    }
    Ok(())
}

/// Flags of `psonn tune scara`.
#[derive(Args, Debug)]
pub struct ScaraArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// 1, 2 or both.
    #[arg(long, default_value = "both")]
    joint: String,
    /// Validate on the coupled model with both joints stepping (tuning always uses the
    /// decoupled model at worst-case inertia).
    #[arg(long)]
    coupled: bool,
    /// Step amplitude, rad.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    step: f64,
    /// Swarm size.
    #[arg(long, default_value_t = 45)]
    particles: usize,
    /// PSO iterations.
    #[arg(long, default_value_t = 1000)]
    iterations: u32,
    /// Low-pass the derivative term with bandwidth N rad/s (e.g. 100).
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    derivative_filter: Option<f64>,
    /// Conditional integration while the amplifier saturates.
    #[arg(long)]
    anti_windup: bool,
}

impl ScaraArgs {
    /// The tuning these flags describe, checked.
    fn config(&self) -> Result<TuneConfig, Error> {
        let joints = match self.joint.as_str() {
            "1" => vec![0],
            "2" => vec![1],
            "both" => vec![0, 1],
            other => {
                return Err(ConfigError::new(
                    "joint",
                    format!("expected 1, 2 or both, got '{other}'"),
                )
                .into())
            }
        };
        let mut cfg = TuneConfig {
            joints,
            coupled: self.coupled,
            step: self.step,
            seed: self.common.seed_or(1),
            options: PidOptions {
                derivative_filter: self.derivative_filter,
                anti_windup: self.anti_windup,
            },
            ..Default::default()
        };
        cfg.pso.particles = self.particles;
        cfg.pso.iterations = self.iterations;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Checks the flags: one evaluation is a closed-loop step simulation.
pub fn check_scara(args: &ScaraArgs) -> Result<Workload, Error> {
    let cfg = args.config()?;
    Ok(Workload {
        particles: cfg.pso.particles as u64,
        params: 3,
        samples: (cfg.horizon / cfg.dt).ceil() as u64,
        iterations: cfg.pso.iterations as u64 * cfg.joints.len() as u64,
        // Its progress counts each joint's iterations.
        steps: cfg.pso.iterations as u64,
        columns: 0,
        ..Workload::default()
    })
}

/// What `tune scara` found: each joint's tuning and the summary written.
pub struct ScaraTuned {
    /// Per joint.
    pub joints: Vec<JointTuning>,
    /// `summary.json`.
    pub summary: Vec<serde_json::Value>,
}

/// One joint's convergence curve and step response (PSO-PID beside the hand-tuned gains).
fn write_joint_plots(
    out: &std::path::Path,
    r: &JointTuning,
    step: f64,
    coupled: bool,
) -> Result<(), Error> {
    let j = r.joint;
    let curve: Vec<(f64, f64)> = r
        .history
        .iter()
        .enumerate()
        .map(|(i, &w)| (i as f64, w))
        .collect();
    let title = format!("SCARA joint {j}: PSO-PID global best W(K)");
    plot::write(
        &out.join(format!("convergence-joint{j}")),
        &Chart {
            title: &title,
            x_label: "iteration",
            y_label: "W(K)",
            series: &[Series {
                name: "PSO gbest".into(),
                points: curve,
            }],
            log_y: true,
            step: true,
        },
    )?;
    let reference: Vec<(f64, f64)> = r.response.iter().map(|&(t, _, _)| (t, step)).collect();
    let series = [
        Series {
            name: "reference".into(),
            points: reference,
        },
        Series {
            // Four significant digits, as the summary's table gives them (Ki is often 0.1…).
            name: format!(
                "PSO-PID ({}, {}, {})",
                plot::tick_label(r.gains[0]),
                plot::tick_label(r.gains[1]),
                plot::tick_label(r.gains[2])
            ),
            points: r.response.iter().map(|&(t, q, _)| (t, q)).collect(),
        },
        Series {
            name: format!(
                "hand-tuned ({}, {}, {})",
                r.baseline_gains[0], r.baseline_gains[1], r.baseline_gains[2]
            ),
            points: r.response.iter().map(|&(t, _, q)| (t, q)).collect(),
        },
    ];
    let model = if coupled { "coupled" } else { "decoupled" };
    let title = format!("SCARA joint {j}: step response ({model} model)");
    plot::write(
        &out.join(format!("step-joint{j}")),
        &Chart {
            title: &title,
            x_label: "t [s]",
            y_label: "q [rad]",
            series: &series,
            log_y: false,
            step: false,
        },
    )?;
    Ok(())
}

/// Tunes the SCARA joints in the session; writes the pictures and `summary.json`.
pub fn execute_scara(args: &ScaraArgs, session: &Session) -> Result<ScaraTuned, Error> {
    let mut cfg = args.config()?;
    cfg.stop = session.stop.clone();
    let total = cfg.pso.iterations;
    let backend = session.backend;
    let results = scara_tuning::tune(&cfg, backend, &mut |joint, it, w| {
        session.reporter.progress(it, total, w);
        if it % 250 == 0 {
            session
                .reporter
                .note(&format!("joint {joint}: iteration {it}, best W {w:.4}"));
        }
    })?;
    let out = create_dir(&session.out)?;
    for r in &results {
        write_joint_plots(&out, r, cfg.step, cfg.coupled)?;
    }
    let names: Vec<String> = results
        .iter()
        .map(|r| format!("joint_{}", r.joint))
        .collect();
    let curves: Vec<(&str, &[f64])> = names
        .iter()
        .zip(&results)
        .map(|(n, r)| (n.as_str(), r.history.as_slice()))
        .collect();
    write_curves_csv(&out.join("convergence.csv"), &curves)?;
    let summary: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            serde_json::json!({
                "joint": r.joint, "gains": r.gains, "w_tuning": r.w_tuning, "pso": r.pso,
                "baseline_gains": r.baseline_gains, "baseline": r.baseline,
                "iterations": r.history.len() - 1, "backend": backend.info(), "seed": cfg.seed, "coupled_validation": cfg.coupled,
            })
        })
        .collect();
    write_atomic(&out.join("summary.json"), json(&summary)?.as_bytes())?;
    Ok(ScaraTuned {
        joints: results,
        summary,
    })
}

/// Runs `psonn tune scara`: gains, metrics beside the hand-tuned baseline, W, the convergence
/// and the step responses (SVG and PNG), `summary.json`.
pub fn run(command: TuneCommand) -> Result<(), Error> {
    let args = match command {
        TuneCommand::Scara(args) => args,
        TuneCommand::Press(args) => return run_press(args),
    };
    args.config()?;
    let backend = args.common.backend()?;
    let out = args.common.out_dir("runs/tune-scara");
    let bar = Bar::new(args.iterations, args.common.quiet || args.common.json);
    let session = Session {
        backend: backend.as_ref(),
        out: out.clone(),
        reporter: &bar,
        stop: StopSignal::new(),
    };
    let tuned = execute_scara(&args, &session);
    bar.finish();
    let ScaraTuned {
        joints: results,
        summary,
    } = tuned?;
    if args.common.json {
        say!("{}", json(&summary)?);
    } else if !args.common.quiet {
        say!(
            "{:<6} {:<10} {:>8} {:>8} {:>8} {:>7} {:>7} {:>7} {:>8} {:>7}",
            "joint",
            "method",
            "Kp",
            "Ki",
            "Kd",
            "Mp",
            "tr [s]",
            "ts [s]",
            "Ess",
            "W"
        );
        for r in &results {
            for (name, g, m) in [
                ("PSO", r.gains, r.pso),
                ("hand", r.baseline_gains, r.baseline),
            ] {
                say!(
                    "{:<6} {:<10} {:>8.2} {:>8.2} {:>8.3} {:>7.4} {:>7.4} {:>7.4} {:>8.5} {:>7.4}",
                    r.joint,
                    name,
                    g[0],
                    g[1],
                    g[2],
                    m.overshoot,
                    m.rise_time,
                    m.settling_time,
                    m.steady_state_error,
                    m.w
                );
            }
        }
        say!("results in {}", out.display());
    }
    Ok(())
}
