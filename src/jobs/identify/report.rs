//! What an identification writes: `model.json`, `candidates.csv`, `report.md`, the pictures
//! (the chosen model's free run on the test part beside the best linear one's; the CV score of
//! every candidate) and, last, `summary.json`.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::{CandidateReport, IdentifyResult, Parts, TestFit};
use crate::error::Error;
use crate::report::output::{create_dir, json, write_atomic};
use crate::report::plot::{self, Chart, Series};

/// `summary.json` of an identification.
#[derive(Serialize)]
pub struct IdentifySummary<'a> {
    /// The psonn version.
    pub psonn_version: &'static str,
    /// The parts' sizes and the blocks.
    pub parts: &'a Parts,
    /// The chosen candidate.
    pub chosen: &'a CandidateReport,
    /// The best linear candidate.
    pub best_linear: &'a CandidateReport,
    /// True when the chosen model is linear.
    pub linear_chosen: bool,
    /// How much lower the chosen model's CV score is than the best linear one's, in percent.
    pub cv_gain_over_linear_percent: f64,
    /// The one-line verdict.
    pub verdict: String,
    /// The chosen model and the best linear one on the test part (which decided nothing).
    pub test: &'a [TestFit],
    /// Every candidate.
    pub candidates: &'a [CandidateReport],
    /// Default candidates left out of this record (a swarm fit over the budget's bound, a
    /// linear order too long for the blocks).
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    pub left_out: &'a [super::LeftOut],
    /// A chosen mean's members, as `ensemble/` holds them: `psonn predict --model` each, a
    /// member drawn twice by the ensemble selection named twice.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ensemble: Vec<String>,
    /// Block fits (candidates × blocks).
    pub block_fits: usize,
    /// Of them, taken from `cv/` (an earlier run's or a shard's).
    pub from_cache: usize,
    /// Where the outputs saturate in the estimation part: every simulated run (the blocks', the
    /// refits', the test part's) was held there, and `model.json` holds its runs there too.
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    pub output_limits: &'a [crate::identification::saturation::OutputLimit],
    /// Seconds in all.
    pub seconds: f64,
}

/// Why no nonlinear candidate was chosen over a linear one whose CV score is `bar`: none scored
/// below it, or those that did were not eligible (their notes in the candidates table).
fn nonlinear_below(candidates: &[CandidateReport], bar: f64) -> String {
    let below = candidates
        .iter()
        .filter(|r| !r.linear && r.cv.is_some_and(|s| s < bar))
        .count();
    match below {
        0 => "no nonlinear candidate scored below it on the held-out blocks".to_string(),
        1 => "the one nonlinear candidate that scored below it on the held-out blocks was not eligible".to_string(),
        n => format!("the {n} nonlinear candidates that scored below it on the held-out blocks were not eligible"),
    }
}

impl IdentifyResult {
    /// The chosen candidate.
    pub fn chosen(&self) -> &CandidateReport {
        &self.candidates[self.chosen]
    }

    /// A chosen mean's member files, relative to the results folder, once per draw.
    pub fn ensemble_files(&self) -> Vec<String> {
        self.ensemble
            .iter()
            .map(|(name, _)| {
                format!(
                    "ensemble/{}.model.json",
                    crate::report::output::file_safe(name)
                )
            })
            .collect()
    }

    /// How to run a chosen mean: `psonn predict` with every member, once per draw.
    pub fn ensemble_hint(&self) -> Option<String> {
        (!self.ensemble.is_empty()).then(|| {
            format!(
                "the mean of {} free runs: psonn predict --model {} (model.json is the member drawn most often, of those the one with the lowest CV score)",
                self.ensemble.len(),
                self.ensemble_files().join(" --model ")
            )
        })
    }

    /// The one-line verdict: which model, how it compares with the best linear one.
    pub fn verdict(&self) -> String {
        let (c, l) = (self.chosen(), &self.candidates[self.best_linear]);
        if c.linear {
            let bar = c.cv.unwrap_or(f64::NAN);
            format!(
                "a linear model is the answer: {} (CV {bar:.4}); {}",
                c.name,
                nonlinear_below(&self.candidates, bar)
            )
        } else {
            format!(
                "{} (CV {:.4}) simulates the held-out blocks {:.1} % better than the best linear model, {} (CV {:.4})",
                c.name,
                c.cv.unwrap_or(f64::NAN),
                self.cv_gain(),
                l.name,
                l.cv.unwrap_or(f64::NAN)
            )
        }
    }

    /// The test part's fits: the chosen model's, then the best linear one's unless it is the
    /// chosen one.
    pub fn test_fits(&self) -> &[TestFit] {
        let n = if self.chosen == self.best_linear {
            1
        } else {
            2
        };
        &self.test[..n]
    }

    /// How much lower the chosen CV score is than the best linear one, in percent.
    pub fn cv_gain(&self) -> f64 {
        let (c, l) = (self.chosen(), &self.candidates[self.best_linear]);
        match (c.cv, l.cv) {
            (Some(c), Some(l)) if l > 0.0 => 100.0 * (1.0 - c / l),
            _ => 0.0,
        }
    }

    /// `summary.json`'s content.
    pub fn summary(&self) -> IdentifySummary<'_> {
        IdentifySummary {
            psonn_version: env!("CARGO_PKG_VERSION"),
            parts: &self.parts,
            chosen: self.chosen(),
            best_linear: &self.candidates[self.best_linear],
            linear_chosen: self.chosen().linear,
            cv_gain_over_linear_percent: self.cv_gain(),
            verdict: self.verdict(),
            test: self.test_fits(),
            candidates: &self.candidates,
            left_out: &self.left_out,
            ensemble: self.ensemble_files(),
            block_fits: self.block_fits,
            from_cache: self.from_cache,
            output_limits: &self.output_limits,
            seconds: self.seconds,
        }
    }

    /// The outputs' limits as one line (`y ≤ 10`), if any.
    pub fn limits_text(&self) -> Option<String> {
        (!self.output_limits.is_empty()).then(|| {
            self.output_limits
                .iter()
                .map(|l| l.describe())
                .collect::<Vec<_>>()
                .join(", ")
        })
    }

    /// Where the test part leaves the estimation part's ranges, as one line, if it does.
    pub fn outside_text(&self) -> Option<String> {
        crate::data::coverage::sentence(&self.parts.test_outside_range)
    }

    /// Writes the results into `dir` (the chosen nonlinear fit's own run folder in `dir/run`),
    /// `summary.json` last.
    pub fn write(&self, dir: &Path) -> Result<(), Error> {
        create_dir(dir)?;
        write_atomic(&dir.join("model.json"), json(&self.model)?.as_bytes())?;
        if !self.ensemble.is_empty() {
            create_dir(&dir.join("ensemble"))?;
        }
        let mut written = std::collections::BTreeSet::new();
        for ((_, model), file) in self.ensemble.iter().zip(self.ensemble_files()) {
            if written.insert(file.clone()) {
                write_atomic(&dir.join(file), json(model)?.as_bytes())?;
            }
        }
        if let Some(run) = &self.run {
            run.write(&dir.join("run"))?;
        }
        write_atomic(
            &dir.join("candidates.csv"),
            self.candidates_csv().as_bytes(),
        )?;
        write_atomic(&dir.join("report.md"), self.report_md().as_bytes())?;
        self.plots(dir)?;
        write_atomic(&dir.join("summary.json"), json(&self.summary())?.as_bytes())
    }

    /// One row a candidate: name, linear, CV score, each fold's score, why disqualified, time,
    /// flags. Numbers in full (shortest round-trip form).
    fn candidates_csv(&self) -> String {
        let k = self.parts.blocks.len();
        let mut s = String::from("candidate,linear,cv");
        for i in 1..=k {
            let _ = write!(s, ",fold{i}");
        }
        s.push_str(",excluded,seconds,flags\n");
        for c in &self.candidates {
            let cv = c.cv.map(|v| v.to_string()).unwrap_or_default();
            let _ = write!(s, "{},{},{cv}", c.name, c.linear);
            for f in &c.folds {
                let v = f.as_ref().map(|f| f.score.to_string()).unwrap_or_default();
                let _ = write!(s, ",{v}");
            }
            let why = c
                .disqualified()
                .map(|(k, d)| format!("fold {}: {d}", k + 1))
                .or_else(|| c.ineligible.clone())
                .unwrap_or_default();
            let _ = writeln!(
                s,
                ",\"{}\",{},\"{}\"",
                why.replace('"', "'"),
                c.seconds,
                c.flags
            );
        }
        s
    }

    /// The report: the verdict, the test figures, the candidates table best first.
    fn report_md(&self) -> String {
        let mut s = String::from("# psonn identify\n\n");
        let p = &self.parts;
        let _ = writeln!(
            s,
            "Record `{}`: {} estimation rows in {} contiguous blocks ({}), {} test rows. Every candidate was fitted on the other blocks and scored by its free run on the held-out block (RMS over the output's standard deviation; the folds' geometric mean is the CV score). The test part decided nothing.\n",
            p.source,
            p.estimation,
            p.blocks.len(),
            p.blocks
                .iter()
                .map(|b| format!("{}..{}", b.start, b.end))
                .collect::<Vec<_>>()
                .join(", "),
            p.test
        );
        let _ = writeln!(s, "**{}.**\n", self.verdict());
        if let Some(limits) = self.limits_text() {
            let _ = writeln!(
                s,
                "The estimation part's outputs saturate ({limits}: at least {:.0} % of its rows sit exactly there), and `--saturation` held every simulated run, the blocks', the refits' and the test part's, at that limit; `model.json` holds its runs there too.\n",
                100.0 * crate::identification::saturation::SATURATED_SHARE
            );
        }
        if let Some(hint) = self.ensemble_hint() {
            let _ = writeln!(s, "The chosen model is {hint}.\n");
        }
        let _ = writeln!(
            s,
            "| on the test part | free-run RMS | fit |\n|---|---|---|"
        );
        for t in self.test_fits() {
            let _ = writeln!(
                s,
                "| {}{} | {} | {} |",
                t.name,
                if t.diverged { " (diverged)" } else { "" },
                t.rms_text(),
                t.fit_text()
            );
        }
        if let Some(outside) = self.outside_text() {
            let _ = writeln!(
                s,
                "\nThe test part leaves the estimation part's range (by more than {:.0} % of its span): {outside}. Every model extrapolates there, which no held-out block tested, so the test figures say as much of how the models extrapolate as of how well they fit.",
                100.0 * crate::data::coverage::MARGIN_SHARE
            );
        }
        let _ = writeln!(
            s,
            "\n## Candidates, best CV score first\n\n| candidate | CV score | folds | seconds | flags |\n|---|---|---|---|---|"
        );
        let mut order: Vec<&CandidateReport> = self.candidates.iter().collect();
        order.sort_by(|a, b| {
            a.cv.unwrap_or(f64::INFINITY)
                .total_cmp(&b.cv.unwrap_or(f64::INFINITY))
        });
        for c in order {
            let cv = match (c.cv, c.disqualified()) {
                (Some(v), _) => match &c.ineligible {
                    Some(why) => format!("{v:.4} ({why})"),
                    None => format!("{v:.4}"),
                },
                (None, Some((k, d))) => format!("disqualified (fold {}: {d})", k + 1),
                (None, None) => "—".into(),
            };
            let folds = c
                .folds
                .iter()
                .map(|f| f.as_ref().map_or("—".into(), |f| format!("{:.4}", f.score)))
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(
                s,
                "| {}{} | {cv} | {folds} | {:.1} | `{}` |",
                c.name,
                if c.name == self.chosen().name {
                    " **(chosen)**"
                } else {
                    ""
                },
                c.seconds,
                c.flags
            );
        }
        self.left_out_md(&mut s);
        s
    }

    /// The report's section on the default candidates left out of this record, if any.
    fn left_out_md(&self, s: &mut String) {
        if self.left_out.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "\n## Left out of this record\n\n| candidate | why |\n|---|---|"
        );
        for l in &self.left_out {
            let _ = writeln!(s, "| {} | {} |", l.name, l.why.sentence());
        }
    }

    /// `free-run-<output>.svg/.png` (test part: measured, chosen, best linear) and `cv.svg/.png`
    /// (the CV score of every candidate that was not disqualified).
    fn plots(&self, dir: &Path) -> Result<(), Error> {
        let t = &self.trace;
        for (k, name) in t.outputs.iter().enumerate() {
            let line = |label: String, rows: &[Vec<f64>]| Series {
                name: label,
                points: t
                    .steps
                    .iter()
                    .zip(rows)
                    .map(|(&s, r)| (s as f64, r[k]))
                    .collect(),
            };
            // Drawn last so the chosen model's line lies on top.
            let mut series = vec![line("measured".into(), &t.measured)];
            if self.chosen != self.best_linear {
                series.push(line(format!("{}, free run", self.test[1].name), &t.arx));
            }
            series.push(line(
                format!("{} (chosen), free run", self.test[0].name),
                &t.network,
            ));
            plot::write(
                &dir.join(format!(
                    "free-run-{}",
                    crate::report::output::file_safe(name)
                )),
                &Chart {
                    title: &format!("test part in simulation: {name}"),
                    x_label: "time step",
                    y_label: name,
                    series: &series,
                    log_y: false,
                    step: false,
                },
            )?;
        }
        let scored = |linear: bool| Series {
            name: if linear { "linear" } else { "nonlinear" }.into(),
            points: self
                .candidates
                .iter()
                .enumerate()
                .filter(|(_, c)| c.linear == linear)
                .filter_map(|(i, c)| c.cv.map(|v| (i as f64, v)))
                .collect(),
        };
        plot::write(
            &dir.join("cv"),
            &Chart {
                title: "CV score per candidate (lower is better)",
                x_label: "candidate (candidates.csv order)",
                y_label: "CV score",
                series: &[scored(true), scored(false)],
                log_y: true,
                step: false,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(name: &str, linear: bool, cv: f64) -> CandidateReport {
        CandidateReport {
            name: name.into(),
            linear,
            flags: String::new(),
            folds: Vec::new(),
            cv: Some(cv),
            seconds: 0.0,
            ineligible: (!linear).then(|| "not eligible".to_string()),
        }
    }

    #[test]
    fn a_linear_answer_says_whether_nonlinear_candidates_scored_below_it_and_were_not_eligible() {
        let mut c = vec![report("arx-2", true, 0.3), report("ss/s1", false, 0.4)];
        assert_eq!(
            nonlinear_below(&c, 0.3),
            "no nonlinear candidate scored below it on the held-out blocks"
        );
        c.push(report("ss/s2", false, 0.2));
        assert!(nonlinear_below(&c, 0.3).starts_with("the one nonlinear candidate"));
        c.push(report("ss/s3", false, 0.25));
        assert_eq!(
            nonlinear_below(&c, 0.3),
            "the 2 nonlinear candidates that scored below it on the held-out blocks were not eligible"
        );
    }
}
