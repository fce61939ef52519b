//! `psonn sweep` and `psonn merge` through the real binary: grid validation, resume after a
//! kill, shards merged equal to the full sweep.

use std::path::Path;
use std::time::{Duration, Instant};

mod common;

use common::{psonn, refused, series_csv};

const GRID: [&str; 10] = [
    "sweep",
    "--quiet",
    "--backend",
    "cpu",
    "--particles",
    "8,20",
    "--hidden",
    "3,6",
    "--iterations",
    "60",
];

/// The numbers of results.json (wall times and speeds differ between runs by nature).
fn numbers(dir: &Path) -> Vec<(String, f64, Vec<f64>, Vec<f64>)> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let floats = |x: &serde_json::Value| {
        x.as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    v["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                format!("{}", c["cell"]),
                c["train_e_t"].as_f64().unwrap(),
                floats(&c["test_mse"]),
                floats(&c["test_correction_rate"]),
            )
        })
        .collect()
}

#[test]
fn shards_merged_equal_the_full_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    assert!(psonn()
        .args(GRID)
        .args(["--seeds", "2", "--out"])
        .arg(&full)
        .output()
        .unwrap()
        .status
        .success());
    for i in 0..3 {
        let shard = dir.path().join(format!("shard{i}"));
        let o = psonn()
            .args(GRID)
            .args(["--seeds", "2", "--shard", &format!("{i}/3"), "--out"])
            .arg(&shard)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let merged = dir.path().join("merged");
    let o = psonn()
        .args(["merge", "--quiet", "--out"])
        .arg(&merged)
        .args((0..3).map(|i| dir.path().join(format!("shard{i}"))))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(numbers(&full).len(), 8);
    assert_eq!(numbers(&full), numbers(&merged));
    for f in [
        "results.csv",
        "cr-vs-particles.svg",
        "time-vs-particles.png",
        "e_t-heatmap.svg",
    ] {
        assert!(merged.join(f).exists(), "{f}");
    }
    let map = std::fs::read_to_string(merged.join("e_t-heatmap.svg")).unwrap();
    assert!(
        map.contains("\nlower\n") && map.contains("\nhigher\n"),
        "the heatmap has its scale"
    );
    // A shard of another sweep is refused.
    let other = dir.path().join("other");
    assert!(psonn()
        .args(GRID)
        .args(["--seeds", "1", "--out"])
        .arg(&other)
        .output()
        .unwrap()
        .status
        .success());
    refused(
        psonn()
            .args(["merge", "--out"])
            .arg(dir.path().join("m2"))
            .arg(&full)
            .arg(&other),
        "is another sweep",
    );
}

#[test]
fn a_killed_sweep_resumes_and_skips_finished_cells() {
    let dir = tempfile::tempdir().unwrap();
    let (full, killed) = (dir.path().join("full"), dir.path().join("killed"));
    let grid = [
        "sweep",
        "--quiet",
        "--backend",
        "cpu",
        "--particles",
        "30,60",
        "--hidden",
        "10,20",
        "--iterations",
        "3000",
        "--seeds",
        "2",
        "--out",
    ];
    let bin = assert_cmd::cargo::cargo_bin("psonn");
    let mut child = std::process::Command::new(&bin)
        .args(grid)
        .arg(&killed)
        .spawn()
        .unwrap();
    let start = Instant::now();
    let count = |d: &Path| {
        std::fs::read_dir(d.join("cells"))
            .map(|r| r.count())
            .unwrap_or(0)
    };
    while count(&killed) < 2 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = count(&killed);
    assert!(
        (2..8).contains(&before),
        "{before} cells finished before the kill"
    );
    let o = std::process::Command::new(&bin)
        .args(&grid[..grid.len() - 1])
        .args(["--out"])
        .arg(&killed)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = std::process::Command::new(&bin)
        .args(&grid[..grid.len() - 1])
        .arg("--out")
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(numbers(&full), numbers(&killed));
    // Re-running a finished sweep skips every cell and says so.
    let o = psonn()
        .args([
            "sweep",
            "--backend",
            "cpu",
            "--particles",
            "30,60",
            "--hidden",
            "10,20",
            "--iterations",
            "3000",
            "--seeds",
            "2",
            "--out",
        ])
        .arg(&killed)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("8 of 8 cells already finished"));
}

#[test]
fn a_folder_of_another_sweep_is_not_reused() {
    let dir = tempfile::tempdir().unwrap();
    assert!(psonn()
        .args(GRID)
        .args(["--seeds", "1", "--out"])
        .arg(dir.path())
        .output()
        .unwrap()
        .status
        .success());
    refused(
        psonn()
            .args(GRID)
            .args(["--seeds", "2", "--out"])
            .arg(dir.path()),
        "holds another sweep",
    );
}

#[test]
fn bad_grids_are_refused_with_the_reason() {
    let refuse = |args: &[&str], message: &str| {
        let o = psonn()
            .args(["sweep", "--backend", "cpu"])
            .args(args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(message), "{args:?}: {e}");
    };
    refuse(&["--hidden", "5"], "--particles: the list is empty");
    refuse(
        &["--particles", "0,5", "--hidden", "5"],
        "--particles: sizes must be positive",
    );
    refuse(
        &["--particles", "5,5", "--hidden", "5"],
        "--particles: 5 is listed twice",
    );
    refuse(
        &[
            "--particles",
            "5",
            "--hidden",
            "5",
            "--layers-template",
            "2,20,2",
        ],
        "has no H",
    );
    refuse(
        &["--particles", "5", "--hidden", "5", "--shard", "3/3"],
        "--shard: expected I/N",
    );
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("grid.toml");
    std::fs::write(&toml, "particles = [45, 450]\nhidden = [5,\n").unwrap();
    refuse(&["--config", toml.to_str().unwrap()], "grid.toml");
    std::fs::write(
        &toml,
        "particles = [45]\nhidden = [5]\nseeds = 1\ncolour = 3\n",
    )
    .unwrap();
    refuse(&["--config", toml.to_str().unwrap()], "unknown field");
    std::fs::write(
        &toml,
        "particles = [12]\nhidden = [4]\nseeds = 1\niterations = 10\n",
    )
    .unwrap();
    let o = psonn()
        .args([
            "sweep",
            "--quiet",
            "--backend",
            "cpu",
            "--config",
            toml.to_str().unwrap(),
            "--out",
        ])
        .arg(dir.path().join("ok"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn gpu_batched_cells_equal_cells_run_alone() {
    let Some(agreement) = common::skips::gpu_adapter("batched GPU sweep") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let grid = [
        "sweep",
        "--quiet",
        "--backend",
        "gpu",
        "--particles",
        "5,12",
        "--hidden",
        "3",
        "--seeds",
        "2",
        "--iterations",
        "30",
        "--out",
    ];
    let (batched, alone) = (dir.path().join("batched"), dir.path().join("alone"));
    let o = psonn().args(grid).arg(&batched).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = psonn()
        .args(grid)
        .arg(&alone)
        .arg("--no-batch")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(batched.join("results.json")).unwrap())
            .unwrap();
    assert_eq!(
        v["cells"][0]["batch"], 4,
        "all four cells of the one network share the dispatches"
    );
    if common::skips::bit_identical(agreement, "batched cells against cells alone") {
        assert_eq!(numbers(&batched), numbers(&alone));
    }
}

#[test]
fn a_shard_folder_refuses_a_run_of_another_shard_and_a_merge_of_mixed_counts() {
    let dir = tempfile::tempdir().unwrap();
    let shard = |i: usize, n: usize| dir.path().join(format!("shard{i}-of-{n}"));
    let run = |spec: &str, out: &Path| {
        let mut cmd = psonn();
        cmd.args(GRID)
            .args(["--seeds", "1", "--shard", spec, "--out"])
            .arg(out);
        cmd
    };
    let o = run("1/4", &shard(1, 4)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The same shard again resumes; a hand re-run with another count or index is refused
    // before it writes a cell.
    assert!(run("1/4", &shard(1, 4)).output().unwrap().status.success());
    let cells = || {
        std::fs::read_dir(shard(1, 4).join("cells"))
            .unwrap()
            .count()
    };
    let before = cells();
    refused(
        &mut run("1/3", &shard(1, 4)),
        "holds shard 1/4 of this sweep, this run is shard 1/3",
    );
    refused(
        &mut run("2/4", &shard(1, 4)),
        "holds shard 1/4 of this sweep, this run is shard 2/4",
    );
    refused(
        psonn()
            .args(GRID)
            .args(["--seeds", "1", "--out"])
            .arg(shard(1, 4)),
        "this run is the whole sweep",
    );
    assert_eq!(cells(), before);
    let o = run("0/3", &shard(0, 3)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(
        psonn()
            .args(["merge", "--out"])
            .arg(dir.path().join("merged"))
            .arg(shard(1, 4))
            .arg(shard(0, 3)),
        "shards of different shard counts",
    );
}

#[test]
fn a_half_written_shard_merges_its_finished_cells_and_the_missing_ones_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let shards: Vec<_> = (0..2)
        .map(|i| dir.path().join(format!("shard{i}")))
        .collect();
    for (i, shard) in shards.iter().enumerate() {
        let o = psonn()
            .args(GRID)
            .args(["--seeds", "1", "--shard", &format!("{i}/2"), "--out"])
            .arg(shard)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // The task of shard 1 was killed after its first cell: remove the other one's file.
    let mut cells: Vec<_> = std::fs::read_dir(shards[1].join("cells"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    cells.sort();
    assert_eq!(cells.len(), 2);
    std::fs::remove_file(&cells[1]).unwrap();
    let lost = cells[1].file_stem().unwrap().to_string_lossy().to_string();
    let merged = dir.path().join("merged");
    let o = psonn()
        .args(["merge", "--out"])
        .arg(&merged)
        .args(&shards)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning: 1 cell(s) of the sweep are in none of the folders")
            && stderr.contains(&lost),
        "{stderr}"
    );
    assert_eq!(numbers(&merged).len(), 3);
}

/// Runs the sweep `cmd` into `out`, expects success, and returns its `sweep.json`.
fn planned(cmd: &mut assert_cmd::Command, out: &std::path::Path) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out.join("sweep.json")).unwrap()
}

#[test]
fn a_sweep_runs_a_swarm_variant_in_every_cell_and_its_plan_says_which() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vn");
    let plan = planned(
        psonn()
            .args(GRID)
            .args([
                "--seeds",
                "1",
                "--topology",
                "von-neumann",
                "--velocity",
                "constriction",
                "--out",
            ])
            .arg(&out),
        &out,
    );
    assert!(
        plan.contains("\"topology\": \"von-neumann\"")
            && plan.contains("\"velocity\": \"constriction\""),
        "{plan}"
    );
    // The paper's swarm gives other numbers on the same grid.
    let paper = dir.path().join("paper");
    assert!(psonn()
        .args(GRID)
        .args(["--seeds", "1", "--out"])
        .arg(&paper)
        .output()
        .unwrap()
        .status
        .success());
    assert_ne!(numbers(&out), numbers(&paper));
    refused(
        psonn().args(GRID).args(["--topology", "star"]),
        "--topology: expected global, ring, von-neumann, random, dms[:GROUP:REGROUP] (such as dms:3:5) or nearest[:K[:P]] (such as nearest:3:2), got 'star'",
    );
}

#[test]
fn a_narx_sweep_fits_the_simulation_error_in_every_cell_as_train_does() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(120)).unwrap();
    let out = dir.path().join("narx");
    // The NARX settings of every cell and of the `psonn train` it is compared with.
    let narx = [
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--lags",
        "2,2",
        "--split",
        "halves",
        "--fit",
        "simulation",
        "--horizon",
        "15",
    ];
    let plan = planned(
        psonn()
            .args(GRID)
            .args(["--seeds", "1", "--dataset"])
            .arg(&data)
            .args(narx)
            .args(["--layers-template", "4,H,1"])
            .arg("--out")
            .arg(&out),
        &out,
    );
    assert!(
        plan.contains("\"fit\": \"simulation\"") && plan.contains("\"horizon\": 15"),
        "{plan}"
    );
    // The cell of 8 particles, 3 hidden is `psonn train` with the same settings.
    let cell: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let first = cell["cells"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["cell"]["particles"] == 8 && c["cell"]["hidden"] == 3)
        .unwrap()
        .clone();
    let trained = common::json_of(
        psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--json",
                "--particles",
                "8",
                "--iterations",
                "60",
            ])
            .args(narx)
            .args(["--layers", "4,3,1", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(dir.path().join("train")),
    );
    assert_eq!(first["train_e_t"], trained["final_e_t"], "{first}");
    refused(
        psonn().args(GRID).args(["--lags", "2,2"]),
        "--lags: NARX lags are for CSV time series",
    );
}

#[test]
fn a_state_space_sweep_gives_each_cell_the_model_train_gives() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(120)).unwrap();
    let out = dir.path().join("ss");
    let ss = [
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--lags",
        "2,2",
        "--split",
        "halves",
        "--model",
        "ss",
        "--fit",
        "simulation",
    ];
    let plan = planned(
        psonn()
            .args(GRID)
            .args(["--seeds", "1", "--dataset"])
            .arg(&data)
            .args(ss)
            .arg("--out")
            .arg(&out),
        &out,
    );
    assert!(plan.contains("\"model\": \"ss\""), "{plan}");
    let cells: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let cell = cells["cells"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["cell"]["particles"] == 20 && c["cell"]["hidden"] == 6)
        .unwrap()
        .clone();
    // The cell of 20 particles, f and g of 6 neurons is `psonn train --model ss --hidden 6`
    // with the sweep's velocity rule (inertia unless the sweep names another; train's own
    // default for a state-space swarm is constriction).
    let trained = common::json_of(
        psonn()
            .args(["train", "--backend", "cpu", "--json", "--particles", "20"])
            .args([
                "--iterations",
                "60",
                "--hidden",
                "6",
                "--velocity",
                "inertia",
            ])
            .args(ss)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(dir.path().join("train")),
    );
    assert_eq!(cell["train_e_t"], trained["final_e_t"], "{cell}");
    refused(
        psonn()
            .args(GRID)
            .arg("--dataset")
            .arg(&data)
            .args(&ss[..10]),
        "--fit: a state-space sweep fits the simulation error",
    );
}

#[test]
fn gpu_batched_time_series_cells_equal_cells_run_alone() {
    let Some(agreement) = common::skips::gpu_adapter("batched GPU sweep of time-series cells")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(120)).unwrap();
    // State-space cells (each seed from its own warm start) and NARX simulation cells: the
    // swarms of one hidden size each fit their own problem in one batch; NARX one-step cells
    // share their lagged samples.
    for (name, model) in [
        ("ss", &["--model", "ss", "--fit", "simulation"][..]),
        (
            "narx",
            &["--layers-template", "4,H,1", "--fit", "simulation"][..],
        ),
        (
            "narx-one-step",
            &["--layers-template", "4,H,1", "--fit", "one-step"][..],
        ),
    ] {
        let run = |out: &Path, batch: bool| {
            let mut cmd = psonn();
            cmd.args(["sweep", "--quiet", "--backend", "gpu"])
                .args(["--particles", "5,12", "--hidden", "3", "--seeds", "2"])
                .args(["--iterations", "30", "--dataset"])
                .arg(&data)
                .args(["--inputs", "u", "--outputs", "y", "--lags", "2,2"])
                .args(["--split", "halves"])
                .args(model)
                .arg("--out")
                .arg(out);
            if !batch {
                cmd.arg("--no-batch");
            }
            let o = cmd.output().unwrap();
            assert!(
                o.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        };
        let (batched, alone) = (
            dir.path().join(format!("{name}-b")),
            dir.path().join(format!("{name}-a")),
        );
        run(&batched, true);
        run(&alone, false);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(batched.join("results.json")).unwrap())
                .unwrap();
        assert_eq!(
            v["cells"][0]["batch"], 4,
            "{name}: the four cells share the dispatches"
        );
        if common::skips::bit_identical(agreement, "batched time-series cells against cells alone")
        {
            assert_eq!(numbers(&batched), numbers(&alone), "{name}");
        }
    }
}
