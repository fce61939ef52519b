//! `psonn predict`.

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use psonn::data::coverage::{self, OutsideRange};
use psonn::data::{Range, Table};
use psonn::identification::ensemble::{self, Member};
use psonn::identification::narx::Evaluation;
use psonn::report::output::{create_dir, json, write_atomic};
use psonn::Error;

use super::common::CommonArgs;
use super::session::Workload;
use crate::terminal::say;

/// Flags of `psonn predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// A `model.json` written by `psonn train`; given more than once, the ensemble of those
    /// models (the mean of their predictions; each member's fits in `summary.json`).
    #[arg(long, value_name = "FILE", required = true)]
    model: Vec<PathBuf>,
    /// CSV file holding the model's input columns.
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
}

#[derive(Serialize)]
struct PredictSummary {
    model: ModelPaths,
    data: String,
    rows: usize,
    predictions: String,
    outside_range: Vec<OutsideRange>,
}

/// The model file, or an ensemble's files.
#[derive(Serialize)]
#[serde(untagged)]
enum ModelPaths {
    One(String),
    Ensemble(Vec<String>),
}

impl ModelPaths {
    fn of(paths: &[PathBuf]) -> Self {
        match paths {
            [one] => Self::One(one.display().to_string()),
            many => Self::Ensemble(many.iter().map(|p| p.display().to_string()).collect()),
        }
    }

    fn text(&self) -> String {
        match self {
            Self::One(p) => p.clone(),
            Self::Ensemble(ps) => format!("the ensemble of {}", ps.join(", ")),
        }
    }
}

/// A time-series prediction's fits: the model's (an ensemble's mean), and with an ensemble each
/// member's on the same rows.
#[derive(Serialize)]
struct EnsembleFits<'a> {
    #[serde(flatten)]
    fits: &'a Evaluation,
    #[serde(skip_serializing_if = "Option::is_none")]
    members: Option<&'a [Evaluation]>,
    outside_range: &'a [OutsideRange],
}

/// The models of `args`, loaded and checked to make one ensemble.
fn members(args: &PredictArgs) -> Result<Vec<Member>, Error> {
    let members = args
        .model
        .iter()
        .map(|p| Member::load(p.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    ensemble::check(&members)?;
    Ok(members)
}

/// The data's columns a prediction reads: a static model's inputs, a NARX model's series.
fn columns(member: &Member) -> Vec<String> {
    match member.model.series_spec() {
        Some(spec) => spec.numeric_columns(),
        None => member.model.inputs.iter().map(|c| c.name.clone()).collect(),
    }
}

/// The data's columns with values outside the range every member was fitted on: the models
/// extrapolate there.
fn outside_range(members: &[Member], table: &Table) -> Vec<OutsideRange> {
    let mut fitted = members[0].model.fitted_ranges();
    for m in &members[1..] {
        for (column, r) in m.model.fitted_ranges() {
            fitted
                .entry(column)
                .and_modify(|f: &mut Range| {
                    f.min = f.min.max(r.min);
                    f.max = f.max.min(r.max);
                })
                .or_insert(r);
        }
    }
    coverage::outside_ranges(table, &fitted)
}

/// The line the CLI says of `outside`, if anything is outside.
fn outside_line(outside: &[OutsideRange]) -> Option<String> {
    coverage::sentence(outside).map(|s| {
        format!("the data leave the range the model was fitted on (it extrapolates there): {s}")
    })
}

/// What the service checks before queueing a prediction: the models load and agree, the data
/// has their columns; its size (the models' parameters over the data's rows).
pub fn check(args: &PredictArgs) -> Result<Workload, Error> {
    let members = members(args)?;
    let columns = columns(&members[0]);
    let table = Table::read_csv(&args.data, &columns, None)?;
    Ok(Workload {
        particles: members.len() as u64,
        params: members[0].layout.params() as u64,
        samples: table.rows() as u64,
        iterations: 1,
        columns: columns.len() as u64,
        runs: 1,
        work: 0,
        steps: 1,
    })
}

/// Runs a prediction for the service: its summary, as `--json` prints it.
pub fn execute(args: &PredictArgs) -> Result<String, Error> {
    predict(args).map(|(summary, _)| summary)
}

/// Runs `psonn predict`: writes `predictions.csv` (the inputs, then each output as
/// `<name>_pred`, physical units).
pub fn run(args: PredictArgs) -> Result<(), Error> {
    let (summary, lines) = predict(&args)?;
    if args.common.json {
        say!("{summary}");
    } else if !args.common.quiet {
        for line in lines {
            say!("{line}");
        }
    }
    Ok(())
}

/// The prediction's files written; its summary and what the CLI says of it.
fn predict(args: &PredictArgs) -> Result<(String, Vec<String>), Error> {
    let members = members(args)?;
    let (model, layout) = (&members[0].model, &members[0].layout);
    if model.narx.is_some() {
        return predict_narx(args, &members);
    }
    let inputs = columns(&members[0]);
    let table = Table::read_csv(&args.data, &inputs, None)?;
    // One model is the ensemble of one (its mean is itself, to the bit).
    let predicted = ensemble::predict(&members, &table);
    let mut csv = inputs.join(",");
    for c in &model.outputs {
        csv.push_str(&format!(",{}_pred", c.name));
    }
    csv.push('\n');
    let n_out = layout.outputs();
    for r in 0..table.rows() {
        let mut cells: Vec<String> = table
            .columns
            .iter()
            .map(|(_, v)| v[r].to_string())
            .collect();
        cells.extend(
            predicted[r * n_out..(r + 1) * n_out]
                .iter()
                .map(|v| v.to_string()),
        );
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    let out = create_dir(&args.common.out_dir("runs/predict"))?;
    let file = out.join("predictions.csv");
    write_atomic(&file, csv.as_bytes())?;
    let summary = PredictSummary {
        model: ModelPaths::of(&args.model),
        data: args.data.display().to_string(),
        rows: table.rows(),
        predictions: file.display().to_string(),
        outside_range: outside_range(&members, &table),
    };
    let text = json(&summary)?;
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    let line = format!(
        "{} predictions from {} written to {}",
        table.rows(),
        summary.model.text(),
        file.display()
    );
    Ok((
        text,
        outside_line(&summary.outside_range)
            .into_iter()
            .chain([line])
            .collect(),
    ))
}

/// A NARX model needs the recorded outputs as its past: writes, per time step from the first
/// with every regressor, the one-step-ahead prediction `<y>_pred` and the free-run simulation
/// `<y>_sim`, with the fits in `summary.json` (an ensemble's: the mean's, each member's beside).
fn predict_narx(args: &PredictArgs, members: &[Member]) -> Result<(String, Vec<String>), Error> {
    let model = &members[0].model;
    let spec = model
        .series_spec()
        .unwrap_or_else(|| unreachable!("a NARX model"));
    let outputs = spec.outputs.clone();
    let table = Table::read_csv(&args.data, &spec.numeric_columns(), None)?;
    let ensemble::Simulated {
        runs,
        fits,
        members: of_members,
    } = ensemble::simulate(members, &table)?;
    // One model's summary has no members.
    let of_members = (members.len() > 1).then_some(of_members);
    let (one, free) = (&runs.one, &runs.free);
    let mut csv = String::from("row");
    for y in &outputs {
        csv.push_str(&format!(",{y},{y}_pred,{y}_sim"));
    }
    csv.push('\n');
    for (i, &t) in runs.rows.iter().enumerate() {
        csv.push_str(&t.to_string());
        for (k, y) in outputs.iter().enumerate() {
            let actual = table.column(y).map_or(f64::NAN, |c| c[t]);
            csv.push_str(&format!(",{actual},{},{}", one[i][k], free[i][k]));
        }
        csv.push('\n');
    }
    let out = create_dir(&args.common.out_dir("runs/predict"))?;
    let file = out.join("predictions.csv");
    write_atomic(&file, csv.as_bytes())?;
    let outside = outside_range(members, &table);
    let summary = EnsembleFits {
        fits: &fits,
        members: of_members.as_deref(),
        outside_range: &outside,
    };
    let text = json(&summary)?;
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    let mut lines = Vec::new();
    if let Some(of) = summary.members {
        lines.push(format!(
            "the ensemble of {} models (the mean of their predictions)",
            of.len()
        ));
        for (path, m) in args.model.iter().zip(of) {
            let fits: Vec<String> = m
                .free_run
                .iter()
                .map(|f| format!("{} RMS {:.4}", f.output, f.rms))
                .collect();
            lines.push(format!(
                "  {}: free-run {}",
                path.display(),
                fits.join("; ")
            ));
        }
    }
    for (label, f) in [("one-step", &fits.one_step), ("free-run", &fits.free_run)] {
        let fits: Vec<String> = f
            .iter()
            .map(|f| format!("{} RMS {:.4} fit {:.1} %", f.output, f.rms, f.fit_percent))
            .collect();
        lines.push(format!("{label}: {}", fits.join("; ")));
    }
    lines.extend(outside_line(&outside));
    lines.push(format!("predictions written to {}", file.display()));
    Ok((text, lines))
}
