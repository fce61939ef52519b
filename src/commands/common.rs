//! Flags every command takes ([`CommonArgs`], parsed by the library) and the backend they
//! choose, with its fallback notice on the terminal.

use psonn::backend::Backend;
pub use psonn::flags::CommonArgs;
use psonn::Error;

use crate::terminal::note;

/// The backend a command's flags choose.
pub trait ChosenBackend {
    /// The backend the flags ask for; prints the fallback notice unless quiet.
    fn backend(&self) -> Result<Box<dyn Backend>, Error>;
}

impl ChosenBackend for CommonArgs {
    fn backend(&self) -> Result<Box<dyn Backend>, Error> {
        let (backend, notice) = self.select_backend()?;
        if let (Some(n), false) = (notice, self.quiet) {
            note!("{n}");
        }
        Ok(backend)
    }
}
