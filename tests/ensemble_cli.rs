//! Ensembles of trained models (`psonn predict --model A --model B …`) through the real binary:
//! the mean of the members' predictions, their fits, and the members it refuses.

mod common;

use std::path::{Path, PathBuf};

use common::{json_of, psonn, refused, series_csv};

/// Trains a small model on `data` into `dir/<out>` and returns its `model.json`.
fn train(dir: &Path, data: &Path, out: &str, args: &[&str]) -> PathBuf {
    let run = dir.join(out);
    let o = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--quiet",
            "--inputs",
            "u",
            "--outputs",
            "y",
        ])
        .args(["--particles", "10", "--iterations", "20", "--data"])
        .arg(data)
        .arg("--out")
        .arg(&run)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    run.join("model.json")
}

/// `psonn predict` of `models` on `data` into `dir/<out>`: its summary and its predictions'
/// rows (header dropped), each split at commas.
fn predict(
    dir: &Path,
    models: &[&Path],
    data: &Path,
    out: &str,
) -> (serde_json::Value, Vec<Vec<f64>>) {
    let mut cmd = psonn();
    cmd.args(["predict", "--json", "--data"]).arg(data);
    for m in models {
        cmd.arg("--model").arg(m);
    }
    let summary = json_of(cmd.arg("--out").arg(dir.join(out)));
    let text = std::fs::read_to_string(dir.join(out).join("predictions.csv")).unwrap();
    let rows = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (summary, rows)
}

#[test]
fn an_ensembles_free_run_is_the_mean_of_its_members_free_runs() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(200)).unwrap();
    let narx = ["--lags", "2,2", "--layers", "4,5,1", "--split", "halves"];
    let a = train(
        dir.path(),
        &data,
        "a",
        &[&narx[..], &["--seed", "1"]].concat(),
    );
    let b = train(
        dir.path(),
        &data,
        "b",
        &[&narx[..], &["--seed", "2"]].concat(),
    );
    let (sa, ra) = predict(dir.path(), &[&a], &data, "pa");
    let (sb, rb) = predict(dir.path(), &[&b], &data, "pb");
    let (se, re) = predict(dir.path(), &[&a, &b], &data, "pe");
    assert_eq!(re.len(), ra.len());
    // Columns: row, y, y_pred, y_sim.
    let (mut squares, mut n) = (0.0, 0.0);
    for ((e, x), y) in re.iter().zip(&ra).zip(&rb) {
        assert_eq!(e[0], x[0], "the same rows");
        for c in [2, 3] {
            let mean = 0.5 * (x[c] + y[c]);
            assert!((e[c] - mean).abs() <= 1e-12 * mean.abs().max(1.0), "{e:?}");
        }
        squares += (e[3] - e[1]).powi(2);
        n += 1.0;
    }
    let rms = se["free_run"][0]["rms"].as_f64().unwrap();
    assert!((rms - (squares / n).sqrt()).abs() < 1e-9 * rms);
    // Each member's fits are its own summary's (which also names the rows outside its ranges).
    let fits = |s: &serde_json::Value| {
        let mut s = s.clone();
        s.as_object_mut().unwrap().remove("outside_range");
        s
    };
    assert_eq!(se["members"][0], fits(&sa));
    assert_eq!(se["members"][1], fits(&sb));
    assert!(sa.get("members").is_none(), "one model: no members");
    let o = psonn()
        .args(["predict", "--data"])
        .arg(&data)
        .arg("--model")
        .arg(&a)
        .arg("--model")
        .arg(&b)
        .arg("--out")
        .arg(dir.path().join("text"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(
        text.contains("the ensemble of 2 models") && text.contains("a/model.json: free-run y RMS"),
        "{text}"
    );
}

#[test]
fn a_static_ensemble_predicts_the_mean_of_its_members() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("table.csv");
    let mut csv = String::from("u,y\n");
    for i in 0..40 {
        let u = i as f64 / 40.0;
        csv.push_str(&format!("{u},{}\n", u * u));
    }
    std::fs::write(&data, csv).unwrap();
    let net = ["--layers", "1,3,1"];
    let a = train(
        dir.path(),
        &data,
        "a",
        &[&net[..], &["--seed", "1"]].concat(),
    );
    let b = train(
        dir.path(),
        &data,
        "b",
        &[&net[..], &["--seed", "2"]].concat(),
    );
    let (_, ra) = predict(dir.path(), &[&a], &data, "pa");
    let (_, rb) = predict(dir.path(), &[&b], &data, "pb");
    let (s, re) = predict(dir.path(), &[&a, &b], &data, "pe");
    assert_eq!(s["model"].as_array().map(Vec::len), Some(2));
    for ((e, x), y) in re.iter().zip(&ra).zip(&rb) {
        let mean = 0.5 * (x[1] + y[1]);
        assert!((e[1] - mean).abs() <= 1e-12 * mean.abs().max(1.0));
    }
}

#[test]
fn members_of_different_systems_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(120)).unwrap();
    let narx = train(
        dir.path(),
        &data,
        "narx",
        &["--lags", "1,1", "--layers", "2,3,1", "--split", "halves"],
    );
    let stat = train(dir.path(), &data, "static", &["--layers", "1,3,1"]);
    refused(
        psonn()
            .args(["predict", "--data"])
            .arg(&data)
            .arg("--model")
            .arg(&narx)
            .arg("--model")
            .arg(&stat),
        "static/model.json does not match the data: an ensemble's members are all time-series",
    );
}
