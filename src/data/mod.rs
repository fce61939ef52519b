//! Data: CSV tables, the built-in data sets (simulated ARTISAN recordings), normalisation (eq. 8) and the train/test
//! split.

pub mod coverage;
pub mod dataset;
pub mod normalise;
pub mod table;

pub use dataset::{Column, Dataset, DatasetSpec, Samples, Split};
pub use normalise::Range;
pub use table::Table;
