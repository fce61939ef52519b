//! Results on disk: files written atomically, JSON, and the plots.

pub mod output;
pub mod plot;
