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

pub mod skips;
