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
