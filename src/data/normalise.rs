//! Min–max normalisation, eq. (8): y_n = (y − y_min)/(y_max − y_min).

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// The physical range of a column that maps onto [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Value that maps to 0.
    pub min: f64,
    /// Value that maps to 1.
    pub max: f64,
}

impl Range {
    /// A range with min < max, both finite.
    pub fn new(min: f64, max: f64) -> Result<Self, ConfigError> {
        if !(min.is_finite() && max.is_finite()) || min >= max {
            return Err(ConfigError::new(
                "range",
                format!("needs finite min < max, got {min}:{max}"),
            ));
        }
        Ok(Self { min, max })
    }

    /// eq. (8).
    pub fn normalise(&self, y: f64) -> f64 {
        (y - self.min) / (self.max - self.min)
    }

    /// The inverse of eq. (8), back to physical units.
    pub fn denormalise(&self, y_n: f64) -> f64 {
        self.min + y_n * (self.max - self.min)
    }
}

/// Parses `name=min:max` (`theta2=-18:18`).
pub fn parse_named_range(text: &str) -> Result<(String, Range), ConfigError> {
    let bad = || {
        ConfigError::new(
            "range",
            format!("expected NAME=MIN:MAX such as theta2=-18:18, got '{text}'"),
        )
    };
    let (name, span) = text.split_once('=').ok_or_else(bad)?;
    let (lo, hi) = span.split_once(':').ok_or_else(bad)?;
    let lo: f64 = lo.trim().parse().map_err(|_| bad())?;
    let hi: f64 = hi.trim().parse().map_err(|_| bad())?;
    let range = Range::new(lo, hi)
        .map_err(|e| ConfigError::new("range", format!("{name}: {}", e.reason)))?;
    Ok((name.trim().to_string(), range))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_ranges_map_their_ends_to_zero_and_one() {
        let theta = Range::new(-18.0, 18.0).unwrap();
        let reach = Range::new(69.0, 154.0).unwrap();
        assert_eq!(theta.normalise(-18.0), 0.0);
        assert_eq!(theta.normalise(18.0), 1.0);
        assert_eq!(reach.normalise(69.0), 0.0);
        assert_eq!(reach.normalise(154.0), 1.0);
        assert!((reach.denormalise(reach.normalise(101.3)) - 101.3).abs() < 1e-12);
    }

    #[test]
    fn an_empty_range_is_refused() {
        assert!(parse_named_range("x=3:3").is_err());
        assert!(parse_named_range("x=4:3").is_err());
        assert!(parse_named_range("x").is_err());
        assert_eq!(
            parse_named_range("theta2=-18:18").unwrap().1,
            Range {
                min: -18.0,
                max: 18.0
            }
        );
    }
}
