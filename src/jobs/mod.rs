//! The jobs the CLI and the service run on user data: a training, a sweep over swarm and
//! network sizes, a bench of the backends.

pub mod bench;
pub mod sweep;
pub mod train;
