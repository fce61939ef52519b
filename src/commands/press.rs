//! `psonn simulate press`.

use clap::{Args, ValueHint};

use psonn::plants::press::casff::{simulate, CascadeGains, Control, PressResult, PressRun};
use psonn::plants::press::motion::Motion;
use psonn::plants::press::{PressParams, TON};
use psonn::report::output::{create_dir, json, write_atomic};
use psonn::report::plot::{self, Chart, Series};
use psonn::{ConfigError, Error};

use super::common::CommonArgs;
use crate::terminal::say;

/// The press, its load and the motion: shared by `simulate press` and `tune press`.
#[derive(Args, Debug)]
pub struct MotionArgs {
    /// conventional (constant crank speed), pendulum, ram (the built-in ram profile) or a CSV of
    /// ram knots (columns t [s], x [mm]).
    #[arg(long, default_value = "pendulum", value_hint = ValueHint::FilePath)]
    profile: String,
    /// Forming load near bottom dead centre, metric tons.
    #[arg(long, default_value_t = 50.0, allow_negative_numbers = true)]
    load_tons: f64,
    /// Strokes per minute of the conventional profile.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    spm: f64,
    /// Period of the pendulum profile, s.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    period: f64,
}

impl MotionArgs {
    /// The motion and the plant these flags describe.
    pub fn setup(&self) -> Result<(Motion, PressParams), Error> {
        setup(&self.profile, self.load_tons, self.spm, self.period)
    }
}

/// Flags of `psonn simulate press`.
#[derive(Args, Debug)]
pub struct PressArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    motion: MotionArgs,
    /// casff, cascade (no feed-forward), or both side by side.
    #[arg(long, default_value = "both")]
    control: String,
    /// Simulated time, s (default: two strokes, after 1 s of start-up for conventional).
    #[arg(long)]
    horizon: Option<f64>,
}

/// The motions `--profile` names; any other value is a CSV file of ram knots.
pub const BUILT_IN_PROFILES: [&str; 3] = ["conventional", "pendulum", "ram"];

fn setup(
    profile: &str,
    load_tons: f64,
    spm: f64,
    period: f64,
) -> Result<(Motion, PressParams), Error> {
    if !(load_tons.is_finite() && (0.0..=200.0).contains(&load_tons)) {
        return Err(
            ConfigError::new("load-tons", format!("must be in [0, 200], got {load_tons}")).into(),
        );
    }
    let press = PressParams {
        load: load_tons * TON,
        ..Default::default()
    };
    let motion = match profile {
        "conventional" => {
            if !(spm.is_finite() && spm > 0.0 && spm <= 120.0) {
                return Err(
                    ConfigError::new("spm", format!("must be in (0, 120], got {spm}")).into(),
                );
            }
            Motion::Conventional { spm }
        }
        "pendulum" => {
            if !(period.is_finite() && (0.5..=60.0).contains(&period)) {
                return Err(ConfigError::new(
                    "period",
                    format!("must be in [0.5, 60] s, got {period}"),
                )
                .into());
            }
            Motion::Pendulum { period }
        }
        "ram" => Motion::default_ram(),
        path => Motion::from_csv(std::path::Path::new(path), &press)?,
    };
    Ok((motion, press))
}

fn controls(text: &str) -> Result<Vec<Control>, ConfigError> {
    match text {
        "casff" => Ok(vec![Control::Casff]),
        "cascade" => Ok(vec![Control::Cascade]),
        "both" => Ok(vec![Control::Casff, Control::Cascade]),
        other => Err(ConfigError::new(
            "control",
            format!("expected casff, cascade or both, got '{other}'"),
        )),
    }
}

fn name(c: Control) -> &'static str {
    match c {
        Control::Casff => "casff",
        Control::Cascade => "cascade",
    }
}

/// The results table.
pub fn print_table(results: &[PressResult]) {
    say!(
        "{:<8} {:>12} {:>12} {:>14} {:>14} {:>9} {:>9} {:>12}",
        "control",
        "ram RMS mm",
        "ram max mm",
        "crank RMS rad",
        "crank max rad",
        "peak i A",
        "peak v V",
        "J/stroke"
    );
    for r in results {
        say!(
            "{:<8} {:>12.4} {:>12.4} {:>14.3e} {:>14.3e} {:>9.2} {:>9.1} {:>12.1}",
            name(r.control),
            r.ram_error_rms_mm,
            r.ram_error_max_mm,
            r.crank_error_rms_rad,
            r.crank_error_max_rad,
            r.peak_current,
            r.peak_voltage,
            r.energy_per_stroke_j
        );
    }
}

/// One controller's time series (`press-<control>.csv`) and its position, velocity and current
/// plots.
fn write_run(out: &std::path::Path, r: &PressResult) -> Result<(), Error> {
    let c = name(r.control);
    let mut csv =
        String::from("t,x_ref_mm,x_mm,v_ref_mm_s,v_mm_s,theta_ref,theta,current_a,voltage_v\n");
    for s in &r.samples {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            s.t, s.x_ref, s.x, s.v_ref, s.v, s.theta_ref, s.theta, s.current, s.voltage
        ));
    }
    write_atomic(&out.join(format!("press-{c}.csv")), csv.as_bytes())?;
    let series = |f: fn(&psonn::plants::press::casff::PressSample) -> f64| {
        r.samples.iter().map(|s| (s.t, f(s))).collect::<Vec<_>>()
    };
    let line = |name: &str, points| Series {
        name: name.into(),
        points,
    };
    let charts = [
        (
            "position",
            "ram position",
            "x [mm]",
            vec![
                line("reference", series(|s| s.x_ref)),
                line("actual", series(|s| s.x)),
            ],
        ),
        (
            "velocity",
            "ram velocity",
            "v [mm/s]",
            vec![
                line("reference", series(|s| s.v_ref)),
                line("actual", series(|s| s.v)),
            ],
        ),
        (
            "current",
            "motor current",
            "i [A]",
            vec![line("current", series(|s| s.current))],
        ),
    ];
    for (stem, title, unit, lines) in charts {
        let t = format!("servo press, {c}: {title}");
        plot::write(
            &out.join(format!("{stem}-{c}")),
            &Chart {
                title: &t,
                x_label: "t [s]",
                y_label: unit,
                series: &lines,
                log_y: false,
                step: false,
            },
        )?;
    }
    Ok(())
}

/// Runs `psonn simulate press`.
pub fn run(args: PressArgs) -> Result<(), Error> {
    let (motion, press) = args.motion.setup()?;
    let which = controls(&args.control)?;
    // The conventional profile starts with a speed step; it is measured from 1 s on, over whole
    // strokes by default (energy per stroke needs them: the ram's potential energy returns).
    let settle = if matches!(motion, Motion::Conventional { .. }) {
        1.0
    } else {
        0.0
    };
    let horizon = args.horizon.unwrap_or(settle + 2.0 * motion.stroke_time());
    if !(horizon.is_finite() && horizon > settle && horizon <= 120.0) {
        return Err(ConfigError::new(
            "horizon",
            format!("must be in ({settle}, 120] s, got {horizon}"),
        )
        .into());
    }
    let measure_from = settle;
    let results: Vec<PressResult> = which
        .iter()
        .map(|&control| {
            simulate(
                &press,
                &PressRun {
                    motion: motion.clone(),
                    control,
                    gains: CascadeGains::hand_tuned(&press),
                    horizon,
                    dt: 5e-5,
                    measure_from,
                    record_every: 20,
                },
            )
        })
        .collect();
    let out = create_dir(&args.common.out_dir("runs/simulate-press"))?;
    for r in &results {
        write_run(&out, r)?;
    }
    write_atomic(&out.join("summary.json"), json(&results)?.as_bytes())?;
    if args.common.json {
        say!("{}", json(&results)?);
    } else if !args.common.quiet {
        print_table(&results);
        say!("results in {}", out.display());
    }
    Ok(())
}
