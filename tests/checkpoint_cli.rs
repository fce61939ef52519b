//! Checkpoint and resume through the real binary: time slices, a kill -9, another backend, and
//! damaged or foreign checkpoints refused.

use std::path::Path;
use std::time::{Duration, Instant};

mod common;

use common::{psonn, refused};

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    psonn()
        .args([
            "train",
            "--quiet",
            "--iterations",
            "300",
            "--seed",
            "3",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `train` continuing the run in `out`.
fn resume(out: &Path, extra: &[&str]) -> std::process::Output {
    psonn()
        .args(["train", "--quiet", "--iterations", "300", "--seed", "3"])
        .args(extra)
        .arg("--resume")
        .arg(out)
        .output()
        .unwrap()
}

fn same_run(a: &Path, b: &Path) {
    let read = |p: &Path, f: &str| std::fs::read_to_string(p.join(f)).unwrap();
    assert_eq!(read(a, "convergence.csv"), read(b, "convergence.csv"));
    let weights = |p: &Path| {
        serde_json::from_str::<serde_json::Value>(&read(p, "model.json")).unwrap()["weights"]
            .clone()
    };
    assert_eq!(weights(a), weights(b));
}

#[test]
fn a_sliced_run_ends_bit_identical_to_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let (full, sliced) = (dir.path().join("full"), dir.path().join("sliced"));
    assert!(train(&full, &["--backend", "cpu"]).status.success());
    let o = train(
        &sliced,
        &[
            "--backend",
            "cpu",
            "--checkpoint-every",
            "40",
            "--stop-after",
            "130",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !sliced.join("summary.json").exists(),
        "a stopped run must not look complete"
    );
    let o = resume(
        &sliced,
        &[
            "--backend",
            "cpu",
            "--checkpoint-every",
            "40",
            "--stop-after",
            "100",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = psonn()
        .args([
            "train",
            "--quiet",
            "--iterations",
            "300",
            "--seed",
            "3",
            "--backend",
            "cpu",
            "--checkpoint-every",
            "40",
            "--resume",
        ])
        .arg(&sliced)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_run(&full, &sliced);
}

#[test]
fn a_killed_run_resumes_to_the_same_result() {
    let dir = tempfile::tempdir().unwrap();
    let (full, killed) = (dir.path().join("full"), dir.path().join("killed"));
    let args = [
        "train",
        "--quiet",
        "--backend",
        "cpu",
        "--iterations",
        "20000",
        "--seed",
        "8",
        "--checkpoint-every",
        "500",
        "--out",
    ];
    let bin = assert_cmd::cargo::cargo_bin("psonn");
    let mut child = std::process::Command::new(&bin)
        .args(args)
        .arg(&killed)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !killed.join("checkpoint.bin").exists() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        killed.join("checkpoint.bin").exists(),
        "no checkpoint was written"
    );
    let o = std::process::Command::new(&bin)
        .args(args)
        .arg(&killed)
        .arg("--resume")
        .arg(&killed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = std::process::Command::new(&bin)
        .args(&args[..args.len() - 3])
        .arg("--out")
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success());
    same_run(&full, &killed);
}

#[test]
fn a_cpu_checkpoint_resumes_on_the_gpu_when_there_is_one() {
    let Some(agreement) = common::skips::gpu_adapter("cross-backend resume") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (full, mixed) = (dir.path().join("full"), dir.path().join("mixed"));
    assert!(train(&full, &["--backend", "cpu", "--iterations", "120"])
        .status
        .success());
    assert!(train(
        &mixed,
        &[
            "--backend",
            "cpu",
            "--iterations",
            "120",
            "--checkpoint-every",
            "50",
            "--stop-after",
            "50"
        ]
    )
    .status
    .success());
    let o = resume(
        &mixed,
        &[
            "--backend",
            "gpu",
            "--iterations",
            "120",
            "--checkpoint-every",
            "50",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    if common::skips::bit_identical(agreement, "CPU checkpoint resumed on the GPU") {
        same_run(&full, &mixed);
    }
}

#[test]
fn damaged_and_foreign_checkpoints_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    assert!(train(
        &run,
        &[
            "--backend",
            "cpu",
            "--checkpoint-every",
            "50",
            "--stop-after",
            "50"
        ]
    )
    .status
    .success());
    // Another seed is another run.
    refused(
        psonn()
            .args([
                "train",
                "--quiet",
                "--backend",
                "cpu",
                "--iterations",
                "300",
                "--seed",
                "4",
                "--resume",
            ])
            .arg(&run),
        "belongs to another run",
    );
    let ck = run.join("checkpoint.bin");
    let mut bytes = std::fs::read(&ck).unwrap();
    // A checkpoint of another format is refused with both versions, not misread.
    let mut older = bytes.clone();
    older[7] = b'1';
    std::fs::write(&ck, &older).unwrap();
    let o = resume(&run, &["--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("a checkpoint of format 1 (this psonn reads format 3)"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    std::fs::write(&ck, &bytes).unwrap();
    let o = resume(&run, &["--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("checksum mismatch"));
    assert!(!run.join("summary.json").exists());
}
