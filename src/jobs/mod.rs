//! The jobs the CLI and the service run on user data: a training, an identification (the
//! model a record's held-out blocks choose), a sweep over swarm and network sizes, a bench of
//! the backends.

pub mod bench;
pub mod identify;
pub mod sweep;
pub mod train;
