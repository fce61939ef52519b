//! `psonn predict`.

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use psonn::data::Table;
use psonn::model::Model;
use psonn::output::{create_dir, json, write_atomic};
use psonn::Error;

use super::common::CommonArgs;

/// Flags of `psonn predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// A `model.json` written by `psonn train`.
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// CSV file holding the model's input columns.
    #[arg(long, value_name = "FILE")]
    data: PathBuf,
}

#[derive(Serialize)]
struct PredictSummary {
    model: String,
    data: String,
    rows: usize,
    predictions: String,
}

/// Runs `psonn predict`: writes `predictions.csv` (the inputs, then each output as
/// `<name>_pred`, physical units).
pub fn run(args: PredictArgs) -> Result<(), Error> {
    let (model, layout) = Model::load(&args.model)?;
    let inputs: Vec<String> = model.inputs.iter().map(|c| c.name.clone()).collect();
    let table = Table::read_csv(&args.data, &inputs, None)?;
    let predicted = model.predict(&layout, &table);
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
        model: args.model.display().to_string(),
        data: args.data.display().to_string(),
        rows: table.rows(),
        predictions: file.display().to_string(),
    };
    write_atomic(&out.join("summary.json"), json(&summary).as_bytes())?;
    if args.common.json {
        println!("{}", json(&summary));
    } else if !args.common.quiet {
        println!(
            "{} predictions from {} written to {}",
            table.rows(),
            args.model.display(),
            file.display()
        );
    }
    Ok(())
}
