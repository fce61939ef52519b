//! A CSV file read into the columns a job needs.

use std::io::Read;
use std::path::Path;

use crate::error::DataError;

/// Numeric columns picked by name from a CSV file with a header, plus an optional text column
/// (the train/test label).
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Where the data came from: a path or `<built-in: …>`.
    pub source: String,
    /// The numeric columns, in the order asked for: (name, values).
    pub columns: Vec<(String, Vec<f64>)>,
    /// The label column's cells, if one was asked for.
    pub labels: Option<Vec<String>>,
    /// 1-based file line of each row (for error messages after reading).
    pub lines: Vec<u64>,
}

impl Table {
    /// `train`'s rows then `test`'s (same columns), labelled `train` and `test` for
    /// [`crate::data::Split::Column`].
    pub fn stacked(train: &Table, test: &Table) -> Table {
        let labels = std::iter::repeat_n("train".to_string(), train.rows())
            .chain(std::iter::repeat_n("test".to_string(), test.rows()))
            .collect();
        Table {
            labels: Some(labels),
            ..Table::concat(&[train.clone(), test.clone()])
        }
    }

    /// The tables end to end (same columns as the first), labels kept when every one has them.
    pub fn concat(tables: &[Table]) -> Table {
        let Some(first) = tables.first() else {
            return Table {
                source: String::new(),
                columns: Vec::new(),
                labels: None,
                lines: Vec::new(),
            };
        };
        let columns = first
            .columns
            .iter()
            .map(|(name, _)| {
                let values = tables
                    .iter()
                    .flat_map(|t| t.column(name).unwrap_or(&[]).iter().copied())
                    .collect();
                (name.clone(), values)
            })
            .collect();
        let labels = tables
            .iter()
            .map(|t| t.labels.clone())
            .collect::<Option<Vec<_>>>()
            .map(|l| l.concat());
        Table {
            source: first.source.clone(),
            columns,
            labels,
            lines: tables
                .iter()
                .flat_map(|t| t.lines.iter().copied())
                .collect(),
        }
    }

    /// The rows `rows` (every column and label), named after their first file line.
    pub fn slice(&self, rows: std::ops::Range<usize>) -> Table {
        Table {
            source: match self.lines.get(rows.start) {
                Some(line) => format!("{} (record from line {line})", self.source),
                None => self.source.clone(),
            },
            columns: self
                .columns
                .iter()
                .map(|(n, v)| (n.clone(), v[rows.clone()].to_vec()))
                .collect(),
            labels: self.labels.as_ref().map(|l| l[rows.clone()].to_vec()),
            lines: self.lines[rows].to_vec(),
        }
    }

    /// The records of a file holding several experiments: the runs of rows with the same value
    /// in the numeric column `column`. A value that comes back after another record is an error
    /// (records are contiguous), naming its line.
    pub fn records(&self, column: &str) -> Result<Vec<std::ops::Range<usize>>, DataError> {
        let ids = self.column(column).ok_or_else(|| DataError::Whole {
            path: self.source.clone(),
            message: format!("no record column '{column}'"),
        })?;
        let mut out: Vec<std::ops::Range<usize>> = Vec::new();
        let mut seen: Vec<f64> = Vec::new();
        for (r, &id) in ids.iter().enumerate() {
            match out.last_mut() {
                Some(last) if ids[last.start] == id => last.end = r + 1,
                _ => {
                    if seen.contains(&id) {
                        return Err(DataError::At {
                            path: self.source.clone(),
                            line: self.lines[r],
                            column: None,
                            message: format!(
                                "record column '{column}': record {id} comes back after other records; a record's rows must be contiguous"
                            ),
                        });
                    }
                    seen.push(id);
                    out.push(r..r + 1);
                }
            }
        }
        Ok(out)
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// The values of the numeric column `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// A table of columns held in memory (the Python package's arrays): `source` names it in
    /// errors, and a row's "line" is its 1-based row number. Columns of unequal length and
    /// values that are not finite are refused, naming the column and the row.
    pub fn from_columns(source: &str, columns: Vec<(String, Vec<f64>)>) -> Result<Self, DataError> {
        let rows = columns.first().map_or(0, |(_, v)| v.len());
        for (name, values) in &columns {
            if values.len() != rows {
                return Err(DataError::Whole {
                    path: source.to_string(),
                    message: format!(
                        "column '{name}' has {} rows, the first column {rows}",
                        values.len()
                    ),
                });
            }
            if let Some(r) = values.iter().position(|v| !v.is_finite()) {
                return Err(DataError::At {
                    path: source.to_string(),
                    line: r as u64 + 1,
                    column: None,
                    message: format!("column '{name}': {} is not a finite number", values[r]),
                });
            }
        }
        Ok(Self {
            source: source.to_string(),
            columns,
            labels: None,
            lines: (1..=rows as u64).collect(),
        })
    }

    /// The numeric columns `numeric` of this table, in that order (as [`Table::from_reader`]
    /// picks them from a file's header).
    pub fn select(&self, numeric: &[String]) -> Result<Self, DataError> {
        let columns = numeric
            .iter()
            .map(|name| {
                let values = self.column(name).ok_or_else(|| DataError::Whole {
                    path: self.source.clone(),
                    message: format!(
                        "no column '{name}' (columns: {})",
                        self.columns
                            .iter()
                            .map(|(n, _)| n.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                })?;
                Ok((name.clone(), values.to_vec()))
            })
            .collect::<Result<_, DataError>>()?;
        Ok(Self {
            source: self.source.clone(),
            columns,
            labels: self.labels.clone(),
            lines: self.lines.clone(),
        })
    }

    /// Reads `path`, keeping the numeric columns `numeric` and the text column `label`.
    pub fn read_csv(
        path: &Path,
        numeric: &[String],
        label: Option<&str>,
    ) -> Result<Self, DataError> {
        let file = std::fs::File::open(path).map_err(|source| DataError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_reader(&path.display().to_string(), file, numeric, label)
    }

    /// As [`Table::read_csv`] from any reader; `source` names it in errors.
    pub fn from_reader(
        source: &str,
        reader: impl Read,
        numeric: &[String],
        label: Option<&str>,
    ) -> Result<Self, DataError> {
        let whole = |message: String| DataError::Whole {
            path: source.to_string(),
            message,
        };
        let at = |line: u64, column: Option<usize>, message: String| DataError::At {
            path: source.to_string(),
            line,
            column,
            message,
        };
        // The whole text first: a record's line is counted from its byte offset, because the
        // csv reader's own line count falls behind on CRLF line endings.
        let mut text = Vec::new();
        let mut reader = reader;
        reader
            .read_to_end(&mut text)
            .map_err(|e| whole(format!("read error: {e}")))?;
        let newlines: Vec<u64> = text
            .iter()
            .enumerate()
            .filter(|(_, b)| **b == b'\n')
            .map(|(i, _)| i as u64)
            .collect();
        // The reader may place a record at the line ending before it: its line is that of
        // its first character.
        let line_at = |byte: u64| {
            let skipped = text
                .iter()
                .skip(byte as usize)
                .take_while(|b| matches!(b, b'\r' | b'\n'))
                .count() as u64;
            1 + newlines.partition_point(|&n| n < byte + skipped) as u64
        };
        let csv_error = |e: csv::Error| csv_error(source, e, &line_at);
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_slice());
        let header = rdr.headers().map_err(csv_error)?.clone();
        if header.is_empty() || header.iter().all(str::is_empty) {
            return Err(whole(
                "empty file: expected a header line naming the columns".into(),
            ));
        }
        let names: Vec<&str> = header.iter().collect();
        let find = |name: &str| {
            names.iter().position(|n| *n == name).ok_or_else(|| {
                at(
                    1,
                    None,
                    format!(
                        "no column '{name}' in the header (columns: {})",
                        names.join(", ")
                    ),
                )
            })
        };
        let picked: Vec<usize> = numeric.iter().map(|n| find(n)).collect::<Result<_, _>>()?;
        let label_index = label.map(find).transpose()?;

        let mut columns: Vec<(String, Vec<f64>)> =
            numeric.iter().map(|n| (n.clone(), Vec::new())).collect();
        let mut labels = label_index.map(|_| Vec::new());
        let mut lines = Vec::new();
        for record in rdr.records() {
            let record = record.map_err(csv_error)?;
            let line = record.position().map_or(0, |p| line_at(p.byte()));
            if record.iter().all(str::is_empty) {
                continue;
            }
            for (slot, &c) in columns.iter_mut().zip(&picked) {
                let cell = &record[c];
                let value: f64 = cell.parse().map_err(|_| {
                    at(
                        line,
                        Some(c + 1),
                        format!("column '{}': '{cell}' is not a number", slot.0),
                    )
                })?;
                if !value.is_finite() {
                    return Err(at(
                        line,
                        Some(c + 1),
                        format!("column '{}': {cell} is not a finite number", slot.0),
                    ));
                }
                slot.1.push(value);
            }
            if let (Some(labels), Some(c)) = (labels.as_mut(), label_index) {
                labels.push(record[c].to_string());
            }
            lines.push(line);
        }
        Ok(Self {
            source: source.to_string(),
            columns,
            labels,
            lines,
        })
    }
}

fn csv_error(source: &str, e: csv::Error, line_at: &dyn Fn(u64) -> u64) -> DataError {
    let line = e.position().map_or(0, |p| line_at(p.byte()));
    let message = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("ragged row: {len} fields where the header has {expected_len}")
        }
        csv::ErrorKind::Utf8 { .. } => "not valid UTF-8 text".to_string(),
        csv::ErrorKind::Io(io) => format!("read error: {io}"),
        _ => e.to_string(),
    };
    DataError::At {
        path: source.to_string(),
        line,
        column: None,
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Table, DataError> {
        Table::from_reader("t.csv", text.as_bytes(), &["a".into(), "b".into()], None)
    }

    #[test]
    fn picks_columns_by_name_in_the_order_asked() {
        let t = read("b,x,a\n1,hello,2\n3,world,4\n").unwrap();
        assert_eq!(t.column("a").unwrap(), &[2.0, 4.0]);
        assert_eq!(t.column("b").unwrap(), &[1.0, 3.0]);
        assert_eq!(t.lines, vec![2, 3]);
    }

    #[test]
    fn a_crlf_file_names_the_same_lines_as_an_lf_file() {
        let e = read("a,b\r\n1,2\r\n3,oops\r\n").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:3:2:"), "{e}");
        let t = read("a,b\r\n1,2\r\n\r\n3,4\r\n").unwrap();
        assert_eq!(t.lines, vec![2, 4]);
    }

    #[test]
    fn a_non_numeric_cell_names_line_and_column() {
        let e = read("a,b\n1,2\n3,oops\n").unwrap_err().to_string();
        assert_eq!(e, "t.csv:3:2: column 'b': 'oops' is not a number");
    }

    #[test]
    fn a_ragged_row_names_its_line() {
        let e = read("a,b\n1,2\n3\n").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:3: ragged row"), "{e}");
    }

    #[test]
    fn an_unknown_column_lists_the_header() {
        let e = read("a,c\n1,2\n").unwrap_err().to_string();
        assert_eq!(e, "t.csv:1: no column 'b' in the header (columns: a, c)");
    }

    #[test]
    fn nan_and_infinity_are_refused() {
        assert!(read("a,b\n1,NaN\n")
            .unwrap_err()
            .to_string()
            .contains("not a finite number"));
        assert!(read("a,b\ninf,1\n")
            .unwrap_err()
            .to_string()
            .contains("not a finite number"));
    }

    #[test]
    fn an_empty_file_has_no_header() {
        assert!(read("").unwrap_err().to_string().contains("empty file"));
    }
}
