//! The status page at `/` and the convergence curves it shows.

use psonn::report::plot::{self, Chart, Series};

use super::store::JobRecord;

/// The page: jobs with state and progress, each job's convergence curve, live from the events.
pub const STATUS_PAGE: &str = include_str!("status.html");

/// The (iteration, E_T) points of a train run's `convergence.csv`, if it has one.
pub fn curve_file(path: &std::path::Path) -> Option<Vec<(f64, f64)>> {
    let mut reader = csv::Reader::from_path(path).ok()?;
    reader
        .records()
        .map(|r| {
            let r = r.ok()?;
            Some((r.get(0)?.parse().ok()?, r.get(1)?.parse().ok()?))
        })
        .collect()
}

/// A job's curve so far as SVG; None before its first report.
pub fn convergence_svg(job: &JobRecord, points: Vec<(f64, f64)>) -> Option<String> {
    if points.is_empty() {
        return None;
    }
    let (x_label, y_label) = match job.kind.as_str() {
        "train" => ("iteration", "global best E_T"),
        "sweep" => ("cells done", "E_T of the cell just finished"),
        "tune" => ("iteration", "global best fitness"),
        _ => ("step", "best"),
    };
    let log_y = points.iter().all(|&(_, y)| y > 0.0);
    let title = format!("job {} ({})", job.id, job.kind);
    plot::svg(&Chart {
        title: &title,
        x_label,
        y_label,
        series: &[Series {
            name: "PSO gbest".into(),
            points,
        }],
        log_y,
    })
    .ok()
}
