//! The inertia weight schedule.

/// Inertia weight w of eq. (1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Inertia {
    /// The same w every iteration.
    Constant(f32),
    /// Linearly decreasing from `start` at the first iteration to `end` at the last
    /// (Shi & Eberhart 1998: 0.9 → 0.4).
    Linear {
        /// w at iteration 1.
        start: f32,
        /// w at the last iteration.
        end: f32,
    },
}

impl Inertia {
    /// w at `iteration` (1-based) of a run of `total` iterations. Computed in f64 and rounded
    /// once, on the host, so every backend uses the same f32.
    pub fn at(&self, iteration: u32, total: u32) -> f32 {
        match *self {
            Inertia::Constant(w) => w,
            Inertia::Linear { start, end } => {
                if total <= 1 {
                    return start;
                }
                let frac = (iteration.saturating_sub(1)) as f64 / (total - 1) as f64;
                (start as f64 + (end as f64 - start as f64) * frac.min(1.0)) as f32
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_schedule_runs_from_start_to_end() {
        let w = Inertia::Linear {
            start: 0.9,
            end: 0.4,
        };
        assert_eq!(w.at(1, 5000), 0.9);
        assert_eq!(w.at(5000, 5000), 0.4);
        assert!((w.at(2500, 5000) - 0.65).abs() < 1e-3);
    }
}
