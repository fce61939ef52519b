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
        if let Some(dir) = private_runtime_dir() {
            std::env::set_var("XDG_RUNTIME_DIR", dir);
        }
    }
    cli::main()
}

/// `$TMPDIR/psonn-runtime-<uid>`, made 0700, used only if it is a real folder of this user that
/// no one else can enter (another local user could have made it first, to watch or feed the
/// drivers' sockets); None otherwise, and Mesa just warns.
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    // SAFETY: geteuid has no preconditions and only reads the process's credentials.
    let uid = unsafe { libc::geteuid() };
    let dir = std::env::temp_dir().join(format!("psonn-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    let meta = std::fs::symlink_metadata(&dir).ok()?;
    let private = meta.is_dir() && meta.uid() == uid && meta.mode() & 0o077 == 0;
    private.then_some(dir)
}
