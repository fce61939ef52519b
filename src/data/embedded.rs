//! The built-in default data set, so `psonn train` runs on a fresh machine with no files.
//!
//! A documented deterministic formula (until the hydraulic robot simulator provides the paper's
//! data): a smooth 2-D reference trajectory in the paper's joint space, elevation θ2 in degrees
//! and reach L2 in cm, and the response of a first-order lag to it, sampled every Ts = 0.1 s:
//!
//! * θ2_ref(t) = 12 sin(2πt/6) + 4 sin(2πt/2.5) °
//! * L2_ref(t) = 111.5 + 30 sin(2πt/8 + 0.6) + 8 cos(2πt/3) cm
//! * y_k = a·y_(k−1) + (1 − a)·u_k, a = e^(−Ts/τ), y_0 = u_0; τ = 0.15 s for θ2, 0.25 s for L2
//!
//! 120 samples, columns `t, theta2_ref, l2_ref, theta2, l2`; all inside the paper's ranges
//! (θ2 ±18°, L2 69…154 cm).

use std::f64::consts::PI;

use super::table::Table;
use super::{DatasetSpec, Range, Split};

/// Number of samples of the default data set.
pub const SAMPLES: usize = 120;
/// Sampling period in seconds.
pub const TS: f64 = 0.1;
/// How the embedded data set is named in outputs.
pub const SOURCE: &str = "<embedded: first-order lag, 120 samples>";
/// Default network inputs.
pub const INPUTS: [&str; 2] = ["theta2_ref", "l2_ref"];
/// Default network outputs.
pub const OUTPUTS: [&str; 2] = ["theta2", "l2"];

/// The default ranges: the paper's θ2 ±18°, L2 69…154 cm, for references and responses alike.
pub fn ranges() -> [(&'static str, f64, f64); 4] {
    [
        ("theta2_ref", -18.0, 18.0),
        ("l2_ref", 69.0, 154.0),
        ("theta2", -18.0, 18.0),
        ("l2", 69.0, 154.0),
    ]
}

/// The default job's columns: references in, responses out, the paper's ranges, interleaved.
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

/// The table, every column.
pub fn table() -> Table {
    let (a_theta, a_l) = ((-TS / 0.15).exp(), (-TS / 0.25).exp());
    let mut cols: [Vec<f64>; 5] = Default::default();
    let (mut y_theta, mut y_l) = (0.0, 0.0);
    for k in 0..SAMPLES {
        let t = k as f64 * TS;
        let u_theta = 12.0 * (2.0 * PI * t / 6.0).sin() + 4.0 * (2.0 * PI * t / 2.5).sin();
        let u_l =
            111.5 + 30.0 * (2.0 * PI * t / 8.0 + 0.6).sin() + 8.0 * (2.0 * PI * t / 3.0).cos();
        if k == 0 {
            (y_theta, y_l) = (u_theta, u_l);
        } else {
            y_theta = a_theta * y_theta + (1.0 - a_theta) * u_theta;
            y_l = a_l * y_l + (1.0 - a_l) * u_l;
        }
        for (c, v) in cols.iter_mut().zip([t, u_theta, u_l, y_theta, y_l]) {
            c.push(v);
        }
    }
    let names = ["t", "theta2_ref", "l2_ref", "theta2", "l2"];
    Table {
        source: SOURCE.to_string(),
        columns: names.iter().map(|n| n.to_string()).zip(cols).collect(),
        labels: None,
        lines: (2..SAMPLES as u64 + 2).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn has_120_samples_inside_the_paper_ranges() {
        let t = table();
        assert_eq!(t.rows(), SAMPLES);
        for (name, lo, hi) in ranges() {
            let col = t.column(name).unwrap();
            assert!(
                col.iter().all(|v| (lo..=hi).contains(v)),
                "{name} leaves [{lo}, {hi}]"
            );
        }
    }

    #[test]
    fn the_response_lags_the_reference() {
        let t = table();
        let (u, y) = (t.column("theta2_ref").unwrap(), t.column("theta2").unwrap());
        assert!(u.iter().zip(y).skip(1).any(|(a, b)| (a - b).abs() > 0.5));
    }
}
