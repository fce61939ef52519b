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
    /// The lines are a best so far (they only fall, and hold between the points reported):
    /// drawn as steps, never as slopes between reports.
    pub step: bool,
    /// The lines.
    pub series: Vec<CurveSeries>,
    /// A sweep's finished cells.
    pub cells: Vec<CellPoint>,
}

/// A named curve: (x, y) points.
pub type NamedCurve = (String, Vec<(f64, f64)>);

/// The curves of a finished run's `convergence.csv` (`iteration,<name>,…`), by column name;
/// None when the file is missing or unreadable.
pub fn curve_file(path: &Path) -> Option<Vec<NamedCurve>> {
    let mut reader = csv::Reader::from_path(path).ok()?;
    let names: Vec<String> = reader
        .headers()
        .ok()?
        .iter()
        .skip(1)
        .map(str::to_string)
        .collect();
    let mut curves: Vec<NamedCurve> = names.into_iter().map(|n| (n, Vec::new())).collect();
    for record in reader.records() {
        let record = record.ok()?;
        let x: f64 = record.get(0)?.parse().ok()?;
        for (cell, (_, points)) in record.iter().skip(1).zip(curves.iter_mut()) {
            if !cell.is_empty() {
                points.push((x, cell.parse().ok()?));
            }
        }
    }
    Some(curves)
}

/// Points a chart is drawn from at most: a longer curve keeps, per column of
/// [`DRAWN_COLUMNS`], its first point and its lowest and highest, so no step or spike is lost.
pub const DRAWN_COLUMNS: usize = 1000;

/// `points` (x increasing) reduced to the first, lowest and highest point of each of
/// [`DRAWN_COLUMNS`] equal x ranges, in order, and the last point.
pub fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= 3 * DRAWN_COLUMNS {
        return points;
    }
    let (x0, x1) = (points[0].0, points[points.len() - 1].0);
    let width = (x1 - x0) / DRAWN_COLUMNS as f64;
    let column = |x: f64| (((x - x0) / width) as usize).min(DRAWN_COLUMNS - 1);
    let mut out = Vec::with_capacity(3 * DRAWN_COLUMNS + 1);
    let mut i = 0;
    while i < points.len() {
        let c = column(points[i].0);
        let mut j = i;
        let (mut lo, mut hi) = (i, i);
        while j < points.len() && column(points[j].0) == c {
            if points[j].1 < points[lo].1 {
                lo = j;
            }
            if points[j].1 > points[hi].1 {
                hi = j;
            }
            j += 1;
        }
        let mut kept = vec![i, lo, hi];
        kept.sort_unstable();
        kept.dedup();
        out.extend(kept.into_iter().map(|k| points[k]));
        i = j;
    }
    if out.last() != points.last() {
        out.push(points[points.len() - 1]);
    }
    out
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

/// A job's curves: a finished run's whole history (its `convergence.csv`), otherwise every
/// point reported so far (`reported`, in order); a sweep's finished cells from its folder `dir`.
pub fn curves(job: &JobRecord, dir: &Path, reported: Vec<(f64, f64)>) -> Curves {
    let finite: Vec<(f64, f64)> = reported.into_iter().filter(|p| p.1.is_finite()).collect();
    let finished = (job.state == super::store::JobState::Finished)
        .then(|| curve_file(&dir.join("convergence.csv")))
        .flatten();
    let one = |name: &str, points: Vec<(f64, f64)>| {
        vec![CurveSeries {
            name: name.to_string(),
            points,
        }]
    };
    // The finished file's curves under `name(column)`, or `live` while there is none.
    let whole = |name: &dyn Fn(&str) -> String, live: Vec<CurveSeries>| match &finished {
        Some(curves) => curves
            .iter()
            .map(|(column, points)| CurveSeries {
                name: name(column),
                points: points.clone(),
            })
            .collect(),
        None => live,
    };
    let gradient = matches!(field(job, "method"), Some("bp" | "lm"));
    let step = !(job.kind == "train" && gradient);
    let (x_label, y_label, series, cells) = match (job.kind.as_str(), field(job, "plant")) {
        ("train", _) => {
            let method = field(job, "method").unwrap_or("pso");
            let (x, name) = match method {
                "bp" => ("epoch", "BP-NN E_T"),
                "lm" => ("epoch", "LM-NN E_T"),
                _ => ("iteration", "PSO-NN global best E_T"),
            };
            let series = whole(&|_| name.to_string(), one(name, finite));
            (x, "E_T", series, Vec::new())
        }
        ("tune", Some("scara")) => {
            let first = match field(job, "joint") {
                Some("2") => 2,
                _ => 1,
            };
            let live = runs_of(finite)
                .into_iter()
                .enumerate()
                .map(|(i, points)| CurveSeries {
                    name: format!("joint {}", first + i),
                    points,
                })
                .collect();
            let series = whole(&|column| column.replace('_', " "), live);
            ("iteration", "global best W(K)", series, Vec::new())
        }
        ("tune", _) => {
            let series = whole(&|_| "press".to_string(), one("press", finite));
            ("iteration", "best ram RMS error [mm]", series, Vec::new())
        }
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
            // One run's value (a seed of one cell), not the grid's means: said so on the axis.
            (
                "runs done",
                "lowest final E_T of a single run",
                one("lowest single run so far", finite),
                cells,
            )
        }
        _ => ("step", "best", one("best", finite), Vec::new()),
    };
    let series: Vec<CurveSeries> = series
        .into_iter()
        .map(|s| CurveSeries {
            points: decimate(s.points),
            ..s
        })
        .collect();
    let log_y = series
        .iter()
        .flat_map(|s| s.points.iter())
        .all(|&(_, y)| y > 0.0);
    Curves {
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        integer_x: true,
        log_y,
        step,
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
        step: curves.step,
    })
    .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_curve_keeps_each_columns_first_lowest_and_highest_point() {
        let mut points: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64, 1.0)).collect();
        points[54_321].1 = 0.25;
        points[77_777].1 = 9.0;
        let drawn = decimate(points.clone());
        assert!(drawn.len() <= 3 * DRAWN_COLUMNS + 1, "{}", drawn.len());
        assert!(drawn.contains(&(54_321.0, 0.25)) && drawn.contains(&(77_777.0, 9.0)));
        assert_eq!(
            (drawn[0], *drawn.last().unwrap()),
            (points[0], points[99_999])
        );
        assert!(drawn.windows(2).all(|w| w[0].0 < w[1].0), "in order");
        let short: Vec<(f64, f64)> = (0..16).map(|i| (i as f64, 16.0 - i as f64)).collect();
        assert_eq!(
            decimate(short.clone()),
            short,
            "a short curve is drawn whole"
        );
    }

    #[test]
    fn a_finished_runs_curves_come_from_its_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("convergence.csv");
        psonn::report::output::write_curves_csv(
            &path,
            &[("joint_1", &[3.0, 3.0, 1.0]), ("joint_2", &[5.0, 2.0])],
        )
        .unwrap();
        let curves = curve_file(&path).unwrap();
        assert_eq!(
            curves[0],
            ("joint_1".into(), vec![(0.0, 3.0), (1.0, 3.0), (2.0, 1.0)])
        );
        assert_eq!(curves[1], ("joint_2".into(), vec![(0.0, 5.0), (1.0, 2.0)]));
    }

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
