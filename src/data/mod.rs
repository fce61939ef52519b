//! Data: CSV tables, the embedded default data set, normalisation (eq. 8) and the train/test
//! split.

pub mod dataset;
pub mod embedded;
pub mod normalise;
pub mod table;

pub use dataset::{Column, Dataset, DatasetSpec, Samples, Split};
pub use normalise::Range;
pub use table::Table;
