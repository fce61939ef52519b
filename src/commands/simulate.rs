//! `psonn simulate`: record a simulated plant.

use clap::{Args, Subcommand};
use serde::Serialize;

use psonn::plants::hydraulic::datasets::{self, Builtin};
use psonn::plants::hydraulic::recording::{record, tracking_error, Recording, RecordingConfig};
use psonn::plants::hydraulic::trajectory::Trajectory;
use psonn::report::output::{create_dir, json, write_atomic};
use psonn::Error;

use super::common::CommonArgs;
use crate::terminal::say;

/// Which plant.
#[derive(Subcommand, Debug)]
pub enum SimulateCommand {
    /// The ARTISAN electro-hydraulic robot (RP): a closed-loop recording for identification.
    Hydraulic(HydraulicArgs),
    /// The servo crank press under cascade (feed-forward) control.
    Press(super::press::PressArgs),
}

/// Flags of `psonn simulate hydraulic`.
#[derive(Args, Debug)]
pub struct HydraulicArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// arbitrary, circle, or a CSV of waypoints (columns t [s], theta2 [deg], l2 [cm]).
    #[arg(long, default_value = "arbitrary")]
    trajectory: String,
    /// Samples recorded every 0.1 s (default: 120 for arbitrary, 240 for circle, else enough to
    /// cover the waypoints).
    #[arg(long)]
    samples: Option<usize>,
    /// Sensor noise σ on θ2, degrees.
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    noise_theta_deg: f64,
    /// Sensor noise σ on L2, mm.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    noise_l_mm: f64,
}

#[derive(Serialize)]
struct SimulateSummary {
    trajectory: String,
    samples: usize,
    seed: u64,
    data: String,
    theta_error_rms_deg: f64,
    theta_error_max_deg: f64,
    l_error_rms_mm: f64,
    l_error_max_mm: f64,
    max_valve_command: f64,
    max_load_pressure_pa: f64,
}

/// The trajectory named on the command line (a built-in one or a waypoint file), its name and
/// its default sample count (one every 0.1 s).
fn trajectory_of(arg: &str) -> Result<(String, Trajectory, usize), Error> {
    Ok(match arg {
        "arbitrary" | "circle" => {
            let b = Builtin::parse(arg)?;
            (b.name().to_string(), b.trajectory(), b.samples())
        }
        path => {
            let t = Trajectory::from_csv(std::path::Path::new(path))?;
            let span = match &t {
                Trajectory::Waypoints(p) => p[p.len() - 1].0 - p[0].0,
                Trajectory::Circle { period, .. } => *period,
            };
            (
                "waypoints".to_string(),
                t,
                (span / 0.1).floor() as usize + 1,
            )
        }
    })
}

/// The recording as CSV: physical columns, the normalised ones, the interleaved split.
fn recording_csv(recording: &Recording) -> String {
    let mut csv = String::from("k,t,theta2_ref,l2_ref,theta2,l2,in1,in2,out1,out2,split\n");
    let [(_, t_lo, t_hi), (_, l_lo, l_hi), ..] = datasets::ranges();
    let n_theta = |v: f64| (v - t_lo) / (t_hi - t_lo);
    let n_l = |v: f64| (v - l_lo) / (l_hi - l_lo);
    for s in &recording.samples {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            s.k,
            s.t,
            s.theta_ref,
            s.l_ref,
            s.theta,
            s.l,
            n_theta(s.theta_ref),
            n_l(s.l_ref),
            n_theta(s.theta),
            n_l(s.l),
            if s.k % 2 == 0 { "train" } else { "test" }
        ));
    }
    csv
}

/// Runs `psonn simulate`.
pub fn run(command: SimulateCommand) -> Result<(), Error> {
    let args = match command {
        SimulateCommand::Hydraulic(args) => args,
        SimulateCommand::Press(args) => return super::press::run(args),
    };
    let (name, trajectory, default_samples) = trajectory_of(&args.trajectory)?;
    let mut cfg = RecordingConfig::new(
        trajectory,
        args.samples.unwrap_or(default_samples),
        args.common.seed_or(datasets::DATA_SEED),
    );
    cfg.noise_theta_deg = args.noise_theta_deg;
    cfg.noise_l_mm = args.noise_l_mm;
    cfg.validate()?;
    let recording = record(&cfg);
    let csv = recording_csv(&recording);
    let out = create_dir(&args.common.out_dir("runs/simulate"))?;
    let file = out.join(format!("{name}.csv"));
    write_atomic(&file, csv.as_bytes())?;
    let (t_rms, t_max, l_rms, l_max) = tracking_error(&recording);
    let summary = SimulateSummary {
        trajectory: name,
        samples: recording.samples.len(),
        seed: cfg.seed,
        data: file.display().to_string(),
        theta_error_rms_deg: t_rms,
        theta_error_max_deg: t_max,
        l_error_rms_mm: l_rms,
        l_error_max_mm: l_max,
        max_valve_command: recording.max_command,
        max_load_pressure_pa: recording.max_pressure,
    };
    write_atomic(&out.join("summary.json"), json(&summary)?.as_bytes())?;
    if args.common.json {
        say!("{}", json(&summary)?);
    } else if !args.common.quiet {
        say!(
            "{} samples of the {} trajectory in {}: tracking error θ2 RMS {:.3}° (max {:.3}°), L2 RMS {:.2} mm (max {:.2} mm); max |u| {:.2}, max |P_L| {:.2} MPa",
            summary.samples,
            summary.trajectory,
            summary.data,
            t_rms,
            t_max,
            l_rms,
            l_max,
            recording.max_command,
            recording.max_pressure / 1e6
        );
    }
    Ok(())
}
