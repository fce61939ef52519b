//! The status page at `/`, and the curves it draws: per job kind, what its progress means (a
//! training's E_T, a SCARA tune's W per joint, a sweep's grid filling in).

use std::path::Path;

use serde::Serialize;

use psonn::report::plot::{self, Chart, Series};

use super::store::JobRecord;

/// The page: the job list, a job's view, comparisons; live from the event streams.
pub const STATUS_PAGE: &str = include_str!("status.html");

/// One line of a job's chart.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct CurveSeries {
    /// Legend label.
    pub name: String,
    /// (x, y) points.
    #[schema(value_type = Vec<Vec<f64>>)]
    pub points: Vec<(f64, f64)>,
}

/// A finished sweep cell, for the grid's heatmap.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct CellPoint {
    /// Data set.
    pub dataset: String,
    /// Swarm size.
    pub particles: usize,
    /// Hidden size.
    pub hidden: usize,
    /// Seed.
    pub seed: u64,
    /// Final training E_T.
    pub train_e_t: f64,
}

/// What a job's progress means, ready to draw: `GET /v1/jobs/{id}/curves`.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Curves {
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Whether the x values are counts (iterations, epochs, cells).
    pub integer_x: bool,
    /// A logarithmic y axis suits it (every value positive).
    pub log_y: bool,
    /// The lines.
    pub series: Vec<CurveSeries>,
    /// A sweep's finished cells.
    pub cells: Vec<CellPoint>,
}

/// The (iteration, E_T) points of a train run's `convergence.csv`, if it has one.
pub fn curve_file(path: &Path) -> Option<Vec<(f64, f64)>> {
    let mut reader = csv::Reader::from_path(path).ok()?;
    reader
        .records()
        .map(|r| {
            let r = r.ok()?;
            Some((r.get(0)?.parse().ok()?, r.get(1)?.parse().ok()?))
        })
        .collect()
}

fn field<'a>(job: &'a JobRecord, name: &str) -> Option<&'a str> {
    job.request.get(name).and_then(|v| v.as_str())
}

/// Splits `points` (in the order reported) where the step count starts again: the SCARA tune
/// reports its joints one after the other.
fn runs_of(points: Vec<(f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    for p in points {
        match runs.last_mut() {
            Some(run) if run.last().is_some_and(|&(x, _)| p.0 >= x) => run.push(p),
            _ => runs.push(vec![p]),
        }
    }
    runs
}

/// A job's curves from its reports so far (`reported`, in order) and its folder `dir` (a
/// finished training's `convergence.csv`, a sweep's cells).
pub fn curves(job: &JobRecord, dir: &Path, reported: Vec<(f64, f64)>) -> Curves {
    let finite: Vec<(f64, f64)> = reported.into_iter().filter(|p| p.1.is_finite()).collect();
    let one = |name: &str, points: Vec<(f64, f64)>| {
        vec![CurveSeries {
            name: name.to_string(),
            points,
        }]
    };
    let (x_label, y_label, series, cells) = match (job.kind.as_str(), field(job, "plant")) {
        ("train", _) => {
            let method = field(job, "method").unwrap_or("pso");
            let points = match curve_file(&dir.join("convergence.csv")) {
                Some(p) if job.state == super::store::JobState::Finished => p,
                _ => finite,
            };
            let (x, name) = match method {
                "bp" => ("epoch", "BP-NN E_T"),
                "lm" => ("epoch", "LM-NN E_T"),
                _ => ("iteration", "PSO-NN global best E_T"),
            };
            (x, "E_T", one(name, points), Vec::new())
        }
        ("tune", Some("scara")) => {
            let first = match field(job, "joint") {
                Some("2") => 2,
                _ => 1,
            };
            let series = runs_of(finite)
                .into_iter()
                .enumerate()
                .map(|(i, points)| CurveSeries {
                    name: format!("joint {}", first + i),
                    points,
                })
                .collect();
            ("iteration", "global best W(K)", series, Vec::new())
        }
        ("tune", _) => (
            "iteration",
            "best ram RMS error [mm]",
            one("press", finite),
            Vec::new(),
        ),
        ("sweep", _) => {
            let cells = psonn::jobs::sweep::finished(dir)
                .map(|done| {
                    done.into_values()
                        .map(|r| CellPoint {
                            dataset: r.cell.dataset,
                            particles: r.cell.particles,
                            hidden: r.cell.hidden,
                            seed: r.cell.seed,
                            train_e_t: r.train_e_t,
                        })
                        .collect()
                })
                .unwrap_or_default();
            (
                "cells done",
                "best cell's E_T so far",
                one("best so far", finite),
                cells,
            )
        }
        _ => ("step", "best", one("best", finite), Vec::new()),
    };
    let log_y = series
        .iter()
        .flat_map(|s| s.points.iter())
        .all(|&(_, y)| y > 0.0);
    Curves {
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        integer_x: true,
        log_y,
        series: series
            .into_iter()
            .filter(|s| !s.points.is_empty())
            .collect(),
        cells,
    }
}

/// A job's curves as SVG; None before its first report.
pub fn convergence_svg(job: &JobRecord, curves: &Curves) -> Option<String> {
    if curves.series.is_empty() {
        return None;
    }
    let series: Vec<Series> = curves
        .series
        .iter()
        .map(|s| Series {
            name: s.name.clone(),
            points: s.points.clone(),
        })
        .collect();
    let title = format!("job {} ({})", job.id, job.kind);
    plot::svg(&Chart {
        title: &title,
        x_label: &curves.x_label,
        y_label: &curves.y_label,
        series: &series,
        log_y: curves.log_y,
    })
    .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restarted_step_count_begins_a_new_run() {
        let runs = runs_of(vec![
            (0.0, 3.0),
            (50.0, 2.0),
            (100.0, 1.0),
            (0.0, 5.0),
            (50.0, 4.0),
        ]);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[1], vec![(0.0, 5.0), (50.0, 4.0)]);
    }
}
