//! `scripts/gpu-bench.sh` run as a GPU machine would run it, with its sizes shrunk for a CPU
//! driver (lavapipe in CI): every step ends, every figure is written as it is made, the
//! simulation kernel's included beside the CPU's, and the agreement is compared. Skipped with a
//! notice without an adapter (failing under PSONN_REQUIRE_GPU=1).

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// Runs `scripts/gpu-bench.sh` with small sizes into `out`, with `env` besides.
fn gpu_bench(out: &Path, env: &[(&str, &str)]) -> std::process::Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/gpu-bench.sh");
    Command::new("bash")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_psonn"))
        .arg(out)
        .env("PSONN_BENCH_SIZES", "small")
        .env("PSONN_BENCH_BUDGET", "400")
        .envs(env.iter().copied())
        .output()
        .unwrap()
}

#[test]
fn the_gpu_bench_script_returns_every_figure_written_as_it_goes() {
    let Some(_) = common::skips::gpu_adapter("scripts/gpu-bench.sh") else {
        return;
    };
    // The script asks for Vulkan unless told otherwise; here it is told the graphics API of the
    // adapter the test found (Mesa's GL on a machine without a Vulkan driver), so it runs on
    // what this machine has.
    let api = psonn::backend::gpu::adapters()[0]
        .graphics_backend
        .to_lowercase();
    let out = tempfile::tempdir().unwrap();
    let o = gpu_bench(
        out.path(),
        &[("PSONN_BENCH_SOFTWARE_OK", "1"), ("WGPU_BACKEND", &api)],
    );
    let file = |name: &str| std::fs::read_to_string(out.path().join(name)).unwrap_or_default();
    assert!(
        o.status.success(),
        "{}{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        file("timings.txt"),
        file("errors.txt")
    );
    let records: Vec<Value> = file("results.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let names: Vec<&str> = records
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    for step in [
        "adapter",
        "paper",
        "simulation",
        "state-space",
        "loop",
        "agree-paper-gpu",
        "break-even",
        "fast",
        "shape-thread-long",
        "wide",
        "scara-gpu",
        "sweep-batched",
        "press-on-gpu",
    ] {
        assert!(names.contains(&step), "{step} missing: {names:?}");
    }
    for r in &records {
        assert_eq!(r["rc"], 0, "{r}\n{}", file("errors.txt"));
        assert!(r["result"].is_object() || r["result"].is_array(), "{r}");
    }
    let of = |name: &str| &records[names.iter().position(|n| *n == name).unwrap()]["result"];
    // The paper's ratio and the simulation kernel, each from one bench of both backends.
    for case in ["paper", "simulation", "state-space"] {
        let rows = of(case)["rows"].as_array().unwrap();
        assert_eq!(rows[0]["backend"], "cpu", "{case}: {rows:?}");
        let gpu = rows
            .iter()
            .find(|r| r["backend"] != "cpu")
            .expect("a GPU row");
        assert!(gpu["speedup_over_cpu"].as_f64().is_some(), "{case}: {gpu}");
    }
    let gpu = &of("simulation")["rows"][1];
    assert_eq!(gpu["kernel"], "narx-sim", "{gpu}");
    assert_eq!(gpu["fit"], "simulation");
    assert_eq!(of("state-space")["rows"][1]["kernel"], "ss-sim");
    let agreement = file("agreement.txt");
    assert_eq!(agreement.lines().count(), 3, "{agreement}");
    assert!(!agreement.contains("missing"), "{agreement}");
    assert!(file("timings.txt").contains("done"));
    assert!(out.path().join("runs.tgz").exists());
}

#[test]
fn the_gpu_bench_script_stops_at_once_without_a_hardware_adapter() {
    let out = tempfile::tempdir().unwrap();
    let o = gpu_bench(out.path(), &[]);
    if o.status.success() {
        common::skips::not_here("gpu-bench.sh without a hardware adapter: this machine has one");
        return;
    }
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("no hardware GPU adapter"));
    let records = std::fs::read_to_string(out.path().join("results.jsonl")).unwrap();
    assert_eq!(
        records.lines().count(),
        1,
        "only the adapter check ran: {records}"
    );
}
