//! The Python package (`python/`) and its pytest suite, as one test of `cargo test`: the package
//! is installed from the repository into a virtual environment under `target/` (maturin, numpy,
//! pytest, pandas, tqdm, matplotlib, pyswarms and scikit-learn from the package index) and `python/tests` runs
//! against this build's `psonn` binary (the suite compares the package's bits with the CLI's). Without Python 3 or
//! the package index the test is skipped with a notice; `PSONN_REQUIRE_PYTHON=1` (as in CI)
//! makes that a failure. `PSONN_PYTHON` names an interpreter where psonn is already installed.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn required() -> bool {
    std::env::var("PSONN_REQUIRE_PYTHON").as_deref() == Ok("1")
}

/// A step that could not run here: a failure when required, else a notice.
fn unavailable(what: &str, output: Option<&Output>) {
    let detail = output
        .map(|o| String::from_utf8_lossy(&o.stderr).to_string())
        .unwrap_or_default();
    assert!(!required(), "PSONN_REQUIRE_PYTHON=1 but {what}\n{detail}");
    common::skips::not_here(&format!("the Python package's tests: {what}"));
}

fn run(cmd: &mut Command) -> Option<Output> {
    cmd.output().ok()
}

/// The interpreter of a virtual environment with this checkout's package installed, built
/// under `target/python-venv` (its Rust build in `target/python-build`, apart from the build
/// running this test).
fn installed() -> Option<PathBuf> {
    if let Some(python) = std::env::var_os("PSONN_PYTHON") {
        return Some(PathBuf::from(python));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join("target/python-venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        let made = run(Command::new("python3").args(["-m", "venv"]).arg(&venv));
        if !made.as_ref().is_some_and(|o| o.status.success()) {
            unavailable("python3 -m venv failed (no Python 3?)", made.as_ref());
            return None;
        }
    }
    let pip = run(Command::new(&python)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .arg(root.join("python"))
        // pyswarms: its plotters are run on the drop-in's histories, its backend beside the
        // drop-in's; scikit-learn: the iris set of pyswarms' neural-network example.
        .args([
            "pytest",
            "pandas",
            "tqdm",
            "matplotlib",
            "pyswarms==1.3.0",
            "scikit-learn",
        ])
        .env("CARGO_TARGET_DIR", root.join("target/python-build")));
    if !pip.as_ref().is_some_and(|o| o.status.success()) {
        unavailable(
            "pip install ./python failed (no package index?)",
            pip.as_ref(),
        );
        return None;
    }
    Some(python)
}

#[test]
fn the_python_package_passes_its_pytest_suite() {
    let Some(python) = installed() else { return };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(&python)
        .args(["-m", "pytest", "-q", "-rs", "python/tests"])
        .current_dir(root)
        .env("PSONN_BIN", env!("CARGO_BIN_EXE_psonn"))
        .output()
        .expect("running pytest");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "pytest failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Skipped pytest cases are said as this binary's skips are.
    for line in text.lines().filter(|l| l.starts_with("SKIPPED")) {
        common::skips::not_here(line);
    }
}
