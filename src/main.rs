//! The `psonn` command line: parses flags, runs a library job, reports errors once.
//! Exit codes: 0 success, 2 bad input (flags, files, configs), 1 internal failure.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::main()
}
