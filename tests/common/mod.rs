//! Helpers shared by the CLI test files: the real binary, and the two ways a run ends.

#![allow(
    dead_code,
    reason = "each test file uses the helpers it needs, not all of them"
)]

use assert_cmd::Command;

/// The `psonn` binary under test.
pub fn psonn() -> Command {
    Command::cargo_bin("psonn").unwrap()
}

/// Runs `cmd`, expects exit code 2 (bad input) and `message` on stderr, and no panic.
pub fn refused(cmd: &mut Command, message: &str) {
    let o = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2; stderr: {stderr}"
    );
    assert!(
        stderr.contains(message),
        "expected '{message}' in: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Runs `cmd`, expects success, and parses its stdout as JSON.
pub fn json_of(cmd: &mut Command) -> serde_json::Value {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A record of y(t) = 0.5 y(t−1) + 0.3 u(t−1) from y(0) = `y0`, u a sine of phase `phase`, as CSV
/// text with columns u, y.
pub fn linear_record(n: usize, y0: f64, phase: f64) -> String {
    let u: Vec<f64> = (0..n).map(|t| (t as f64 * 0.21 + phase).sin()).collect();
    let mut y = vec![y0; n];
    for t in 1..n {
        y[t] = 0.5 * y[t - 1] + 0.3 * u[t - 1];
    }
    let mut s = String::from("u,y\n");
    for t in 0..n {
        s.push_str(&format!("{},{}\n", u[t], y[t]));
    }
    s
}

/// A nonlinear series y(t) = 0.5 y(t−1) + 0.3 u(t−1)², u a sum of sines, as CSV text (u, y).
pub fn series_csv(n: usize) -> String {
    let mut s = String::from("u,y\n");
    let mut y = 0.0;
    for t in 0..n {
        let u = (t as f64 * 0.37).sin() + 0.5 * (t as f64 * 0.11).cos();
        s.push_str(&format!("{u},{y}\n"));
        y = 0.5 * y + 0.3 * u * u;
    }
    s
}

pub mod skips;

/// The last column of a run folder's `convergence.csv`: the best error after each iteration.
#[allow(dead_code)] // each test binary uses part of this module
pub fn convergence(run: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("convergence.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}
