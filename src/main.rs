//! The `psonn` command line: parses flags, runs a library job, reports errors once.
//! Exit codes: 0 success, 2 bad input (flags, files, configs), 1 internal failure.

mod cli;
mod commands;
mod service;
mod terminal;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Mesa's Vulkan drivers print "error: XDG_RUNTIME_DIR is invalid" on every instance created
    // without one (headless machines, CI). Give them a private one before any thread starts.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("psonn-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            std::env::set_var("XDG_RUNTIME_DIR", dir);
        }
    }
    cli::main()
}
