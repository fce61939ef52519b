//! Writing results so that a reader never sees a half-written file under its final name.

use std::path::{Path, PathBuf};

use crate::error::Error;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let wrap = |source| Error::Output {
        path: path.to_path_buf(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(wrap)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        wrap(e)
    })
}

/// Creates the results folder (and its parents).
pub fn create_dir(dir: &Path) -> Result<PathBuf, Error> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Output {
        path: dir.to_path_buf(),
        source,
    })?;
    Ok(dir.to_path_buf())
}

/// JSON text of `value`, pretty-printed; a value JSON cannot hold (a map with non-string keys)
/// is an error, never text in a results file.
pub fn json<T: serde::Serialize>(value: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(value).map_err(|source| Error::Serialise {
        what: std::any::type_name::<T>().to_string(),
        source,
    })
}

/// Writes per-iteration curves as CSV: a header `iteration,<name>,…`, then one row per
/// iteration, a curve shorter than the others leaving its cells empty. Every value is written
/// in full (Rust's shortest round-trip form), so the file holds the run's exact history.
pub fn write_curves_csv(path: &Path, curves: &[(&str, &[f64])]) -> Result<(), Error> {
    let mut text = String::from("iteration");
    for (name, _) in curves {
        text.push(',');
        text.push_str(name);
    }
    text.push('\n');
    let rows = curves.iter().map(|(_, c)| c.len()).max().unwrap_or(0);
    for i in 0..rows {
        text.push_str(&i.to_string());
        for (_, c) in curves {
            text.push(',');
            if let Some(v) = c.get(i) {
                text.push_str(&v.to_string());
            }
        }
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// `name` as a file-name part: ASCII letters and digits kept, everything else `_`.
pub fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_number_written_reads_back_to_the_same_bits() {
        // Values whose nearest-digit parse differs from the exact one by an ULP without
        // serde_json's float_roundtrip (the first is a sweep cell's correction rate).
        let mut values = vec![98.15115233262381, 0.1 + 0.2, 1.0 / 3.0, 5e-324, f64::MAX];
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..10_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() {
                values.push(v);
            }
        }
        let text = json(&values).unwrap();
        let back: Vec<f64> = serde_json::from_str(&text).unwrap();
        for (v, b) in values.iter().zip(&back) {
            assert_eq!(v.to_bits(), b.to_bits(), "{v:e} read back as {b:e}");
        }
    }
}
