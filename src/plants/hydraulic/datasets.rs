//! The built-in data sets: the paper's two experiments recorded from the simulated ARTISAN
//! robot (plants.md §2.5), so every command runs on a fresh machine with no files.
//!
//! * `arbitrary`: 120 samples of the waypoint trajectory (12 s);
//! * `circle`: 240 samples of the circle (24 s).
//!
//! Columns `k, t, theta2_ref, l2_ref, theta2, l2` (degrees and cm); NN inputs are the references,
//! outputs the measured responses (with the spec's sensor noise, seed [`DATA_SEED`]); ranges the
//! paper's θ2 ±18°, L2 69…154 cm; split interleaved (60/60 and 120/120).

use super::recording::{record, Recording, RecordingConfig};
use super::trajectory::Trajectory;
use crate::data::{DatasetSpec, Range, Split, Table};
use crate::error::ConfigError;

/// Noise seed of the built-in recordings (fixed, so the data do not change with `--seed`).
pub const DATA_SEED: u64 = 2011;
/// Default network inputs.
pub const INPUTS: [&str; 2] = ["theta2_ref", "l2_ref"];
/// Default network outputs.
pub const OUTPUTS: [&str; 2] = ["theta2", "l2"];

/// One of the paper's experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Builtin {
    /// The arbitrary (waypoint) trajectory, 120 samples.
    Arbitrary,
    /// The circular trajectory, 240 samples.
    Circle,
}

impl Builtin {
    /// Their names, as `--dataset` takes them.
    pub const NAMES: [&str; 2] = ["arbitrary", "circle"];

    /// Parses `arbitrary` or `circle`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "arbitrary" => Ok(Self::Arbitrary),
            "circle" => Ok(Self::Circle),
            other => Err(ConfigError::new(
                "dataset",
                format!("expected arbitrary or circle, got '{other}'"),
            )),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Arbitrary => "arbitrary",
            Self::Circle => "circle",
        }
    }

    /// The paper's sample count.
    pub fn samples(self) -> usize {
        match self {
            Self::Arbitrary => 120,
            Self::Circle => 240,
        }
    }

    /// Its trajectory.
    pub fn trajectory(self) -> Trajectory {
        match self {
            Self::Arbitrary => Trajectory::arbitrary(),
            Self::Circle => Trajectory::circle(),
        }
    }

    /// The recording settings.
    pub fn recording_config(self) -> RecordingConfig {
        RecordingConfig::new(self.trajectory(), self.samples(), DATA_SEED)
    }

    /// The recorded data as a table: simulated once per process (the recording is fixed by
    /// its seed; simulating it takes tens of milliseconds, more than a short run), then copied.
    pub fn table(self) -> Table {
        static TABLES: [std::sync::OnceLock<Table>; 2] =
            [std::sync::OnceLock::new(), std::sync::OnceLock::new()];
        let slot = match self {
            Builtin::Arbitrary => &TABLES[0],
            Builtin::Circle => &TABLES[1],
        };
        slot.get_or_init(|| {
            recording_table(
                &format!("<built-in: {} trajectory, simulated ARTISAN>", self.name()),
                &record(&self.recording_config()),
            )
        })
        .clone()
    }
}

/// A recording as a table with columns `k, t, theta2_ref, l2_ref, theta2, l2`.
pub fn recording_table(source: &str, r: &Recording) -> Table {
    let s = &r.samples;
    let col = |name: &str, f: &dyn Fn(&crate::plants::hydraulic::recording::Sample) -> f64| {
        (name.to_string(), s.iter().map(f).collect::<Vec<f64>>())
    };
    Table {
        source: source.to_string(),
        columns: vec![
            col("k", &|x| x.k as f64),
            col("t", &|x| x.t),
            col("theta2_ref", &|x| x.theta_ref),
            col("l2_ref", &|x| x.l_ref),
            col("theta2", &|x| x.theta),
            col("l2", &|x| x.l),
        ],
        labels: None,
        lines: (2..s.len() as u64 + 2).collect(),
    }
}

/// The paper's ranges: θ2 ±18°, L2 69…154 cm, for references and responses alike.
pub fn ranges() -> [(&'static str, f64, f64); 4] {
    [
        ("theta2_ref", -18.0, 18.0),
        ("l2_ref", 69.0, 154.0),
        ("theta2", -18.0, 18.0),
        ("l2", 69.0, 154.0),
    ]
}

/// The paper's job: references in, responses out, the paper's ranges, interleaved split.
pub fn spec() -> DatasetSpec {
    DatasetSpec {
        inputs: INPUTS.map(String::from).to_vec(),
        outputs: OUTPUTS.map(String::from).to_vec(),
        ranges: ranges()
            .iter()
            .map(|&(n, min, max)| (n.to_string(), Range { min, max }))
            .collect(),
        split: Split::Interleaved,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;

    #[test]
    fn builtin_sets_split_in_halves_inside_the_unit_interval() {
        // §8 checks 8 and 10: 60/60 and 120/120, all normalised values in [0, 1].
        for (b, half) in [(Builtin::Arbitrary, 60), (Builtin::Circle, 120)] {
            let d = Dataset::build(&b.table(), &spec()).unwrap();
            assert_eq!((d.train.len, d.test.len), (half, half));
            let all = d
                .train
                .x
                .iter()
                .chain(&d.train.y)
                .chain(&d.test.x)
                .chain(&d.test.y);
            assert!(all.into_iter().all(|v| (0.0..=1.0).contains(v)), "{b:?}");
        }
    }
}
