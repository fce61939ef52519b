//! The command line's flags, parsed by the library: every command's common flags
//! ([`CommonArgs`]), `psonn train`'s ([`TrainArgs`]), `psonn identify`'s, `psonn sweep`'s and `psonn bench`'s, which
//! the CLI, the service and the Python package share, so each refuses a bad setting with the same message.

mod bench;
mod common;
mod identify;
mod sweep;
mod train;

pub use bench::BenchArgs;
pub use common::CommonArgs;
pub use identify::IdentifyArgs;
pub use sweep::SweepArgs;
pub use train::TrainArgs;
