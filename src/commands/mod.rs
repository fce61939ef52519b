//! Every command, as the CLI and the service both run it: its flags (which are also the
//! service's request fields), its validation and its execution in a [`session::Session`]. The
//! conventions they share (`--out`, `--json`, `--quiet`, `--seed`, `--backend`) are in
//! [`common`].

pub mod bench;
pub mod common;
pub mod identify;
pub mod predict;
pub mod press;
pub mod progress;
pub mod reproduce;
pub mod session;
pub mod simulate;
pub mod sweep;
pub mod train;
pub mod tune;

use psonn::error::Vocabulary;
use psonn::Error;

/// The one-line message for an error in the command line's words; configuration errors name
/// the flag.
pub fn describe(e: &Error) -> String {
    e.message(Vocabulary::Flags)
}

/// The one-line message for an error in the service's words: settings as its JSON request
/// fields.
pub fn describe_to_service(e: &Error) -> String {
    e.message(Vocabulary::Json)
}
