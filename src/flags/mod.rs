//! The command line's flags, parsed by the library: every command's common flags
//! ([`CommonArgs`]) and `psonn train`'s ([`TrainArgs`]), which the CLI, the service and the
//! Python package share, so each refuses a bad setting with the same message.

mod common;
mod train;

pub use common::CommonArgs;
pub use train::TrainArgs;
