//! Blocked cross-validation of a time series: the estimation part cut into contiguous blocks,
//! each held out in turn while the blocks around it train as separate records.

use std::ops::Range;
use std::sync::Arc;

use crate::data::Table;
use crate::error::{DataError, Error};

/// The name of the record column a fold's training table carries (the blocks before the held-out
/// one are record 0, those after it record 1), so no regressor or simulation window of the fit
/// reaches across the gap the held-out block leaves.
pub const RECORD_COLUMN: &str = "psonn_fold_record";

/// Default number of blocks. Four keep three quarters of the estimation data in every fit, so a
/// fold's model is close to the one refitted on all of it, and give four held-out blocks for a
/// score that no single hard block decides; each further fold costs one more fit per candidate.
pub const DEFAULT_FOLDS: usize = 4;

/// Fewest rows a held-out block may have: enough for its free run to show the dynamics rather
/// than its initial transient.
pub const MIN_BLOCK_ROWS: usize = 30;

/// The `k` contiguous blocks of `rows` rows, the first `rows % k` one row longer.
pub fn blocks(rows: usize, k: usize) -> Vec<Range<usize>> {
    let (base, extra) = (rows / k.max(1), rows % k.max(1));
    let mut start = 0;
    (0..k)
        .map(|i| {
            let len = base + usize::from(i < extra);
            let b = start..start + len;
            start += len;
            b
        })
        .collect()
}

/// One fold: the rows that train (records of their own) and the held-out block.
pub struct Fold {
    /// The estimation rows outside the held-out block, with [`RECORD_COLUMN`].
    pub train: Arc<Table>,
    /// The held-out block, simulated from its own first samples.
    pub held_out: Arc<Table>,
    /// Its rows in the estimation part.
    pub block: Range<usize>,
}

/// The folds of `estimation` cut into `k` blocks, each block at least `min_rows` long
/// (the lags' start plus [`MIN_BLOCK_ROWS`]).
pub fn folds(estimation: &Table, k: usize, min_rows: usize) -> Result<Vec<Fold>, Error> {
    let rows = estimation.rows();
    if k < 2 || rows / k < min_rows {
        return Err(DataError::Whole {
            path: estimation.source.clone(),
            message: format!(
                "{rows} estimation rows make {k} blocks of {} rows; cross-validation needs at least 2 blocks of {min_rows} rows (fewer folds or a longer record)",
                rows / k.max(1)
            ),
        }
        .into());
    }
    Ok(blocks(rows, k)
        .into_iter()
        .map(|block| {
            let before = estimation.slice(0..block.start);
            let after = estimation.slice(block.end..rows);
            let mark = |t: Table, id: f64| -> Table {
                let mut t = t;
                let n = t.rows();
                t.columns.push((RECORD_COLUMN.to_string(), vec![id; n]));
                t
            };
            let parts: Vec<Table> = [(before, 0.0), (after, 1.0)]
                .into_iter()
                .filter(|(t, _)| t.rows() > 0)
                .map(|(t, id)| mark(t, id))
                .collect();
            let mut train = Table::concat(&parts);
            train.source = format!(
                "{} without rows {}..{}",
                estimation.source, block.start, block.end
            );
            let mut held_out = estimation.slice(block.clone());
            held_out.source = format!("{} rows {}..{}", estimation.source, block.start, block.end);
            Fold {
                train: Arc::new(train),
                held_out: Arc::new(held_out),
                block,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(n: usize) -> Table {
        Table::from_columns(
            "rec",
            vec![
                ("u".into(), (0..n).map(|i| i as f64).collect()),
                ("y".into(), (0..n).map(|i| (i * 2) as f64).collect()),
            ],
        )
        .unwrap()
    }

    #[test]
    fn blocks_cover_every_row_once_in_order() {
        let b = blocks(10, 4);
        assert_eq!(b, vec![0..3, 3..6, 6..8, 8..10]);
    }

    #[test]
    fn a_fold_trains_on_every_other_row_as_two_records_and_holds_its_block_out() {
        let f = folds(&table(200), 4, 30).unwrap();
        assert_eq!(f.len(), 4);
        let inner = &f[1];
        assert_eq!(inner.block, 50..100);
        assert_eq!(inner.held_out.column("u").unwrap()[0], 50.0);
        assert_eq!(inner.train.rows(), 150);
        assert_eq!(
            inner.train.records(RECORD_COLUMN).unwrap(),
            vec![0..50, 50..150]
        );
        assert_eq!(inner.train.column("u").unwrap()[50], 100.0);
        // The first and last folds train on one record.
        assert_eq!(f[0].train.records(RECORD_COLUMN).unwrap(), vec![0..150]);
    }

    #[test]
    fn blocks_too_short_for_the_lags_are_refused_naming_the_sizes() {
        let e = folds(&table(100), 4, 40).err().unwrap().to_string();
        assert!(
            e.contains("100 estimation rows make 4 blocks of 25 rows"),
            "{e}"
        );
    }
}
