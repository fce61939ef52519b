//! Records and jobs the identify tests share.

use super::IdentifyJob;
use crate::jobs::train::DataSource;

/// A record of `rows` samples of a first-order system driven by a square wave, as a file.
fn record(rows: usize) -> (tempfile::TempDir, DataSource) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.csv");
    let mut csv = String::from("u,y\n");
    let mut y = 0.0;
    for t in 0..rows {
        let u = if (t / 37) % 2 == 0 { 1.0 } else { -1.0 };
        y = 0.9 * y + 0.1 * u;
        csv.push_str(&format!("{u},{y}\n"));
    }
    std::fs::write(&path, csv).unwrap();
    (dir, DataSource::csv(path))
}

/// The default job (budget 1, seed 1) on the u and y of [`record`]`(rows)`.
pub(super) fn default_job(rows: usize) -> (tempfile::TempDir, IdentifyJob) {
    let (dir, source) = record(rows);
    let cols = (vec!["u".to_string()], vec!["y".to_string()]);
    (dir, IdentifyJob::new(source, None, cols, 1, 1))
}
