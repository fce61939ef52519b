//! Lines for the terminal. A reader that closes the pipe early (`psonn train --json | head`) has
//! taken what it wanted: the results are on disk by then, so psonn exits quietly with status 0
//! instead of panicking in `println!`. A closed stderr drops the line.

use std::io::Write;

/// Writes one line on stdout; on a closed pipe, exits with status 0.
pub fn stdout_line(args: std::fmt::Arguments) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
    }
}

/// Writes one line on stderr; a write that fails is dropped (there is nowhere to report it).
pub fn stderr_line(args: std::fmt::Arguments) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_fmt(args).and_then(|()| err.write_all(b"\n"));
}

/// `println!` that survives a closed pipe.
macro_rules! say {
    ($($arg:tt)*) => { $crate::terminal::stdout_line(format_args!($($arg)*)) };
}

/// `eprintln!` that survives a closed pipe.
macro_rules! note {
    ($($arg:tt)*) => { $crate::terminal::stderr_line(format_args!($($arg)*)) };
}

pub(crate) use note;
pub(crate) use say;
