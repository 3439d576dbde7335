//! Reports of a study (thesis Section 6.3: Figures 6.6–6.12, Tables 6.3, A.3, A.4): the
//! runs' metrics as CSV, pairwise Mann–Whitney U tests of descriptors, critical-difference
//! diagrams, curves with bootstrap bands, the runtime table, and a Markdown and an HTML
//! page gathering them, with the thesis's numbers beside ours where it has the same table.
//!
//! Everything but [`load_study`] and [`Report::write_to`] is pure: [`build_report`] turns
//! a [`StudyData`] (hand-made in tests) into a [`Report`], and [`Report::files`] renders
//! its files as strings.
//!
//! Files: `data` (the input), `load` (reading it from the store), `metric` (the metric
//! names and accessors), `csv` (RFC 4180), `tables` (grouping, CSV tables, final and
//! runtime tables), `pairwise` (tests and critical differences), `curves` (bootstrap
//! bands), `svg` (drawings), `thesis` (the thesis's numbers), `render` (Markdown, HTML).

pub mod csv;
pub mod curves;
pub mod data;
pub mod load;
pub mod merge;
pub mod metric;
pub mod pairwise;
pub mod render;
pub mod svg;
pub mod tables;
#[cfg(test)]
mod tests;
pub mod thesis;

use std::path::{Path, PathBuf};

use elites_common::stats::StatsError;

use crate::storage::StoreError;
pub use curves::{CurveSet, Series};
pub use data::{RunData, StudyData, StudyInfo};
pub use load::load_study;
pub use merge::merge_previous;
pub use metric::Metric;
pub use pairwise::{EnvDiagram, PairTest};
pub use tables::{EnvGroup, FinalRow, RuntimeTable};

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// No study with this id.
    #[error("no study {study} in {} (see `elites studies`)", path.display())]
    UnknownStudy { study: String, path: PathBuf },
    /// No run of the study has committed a generation.
    #[error("study {study} has no committed generation yet (none of its {runs} runs has one)")]
    NoCommittedGeneration { study: String, runs: usize },
    /// `--metric` names no metric.
    #[error("unknown metric {name:?}; the metrics are {}", Metric::names())]
    UnknownMetric { name: String },
    /// `--generation` beyond a run's last committed generation.
    #[error(
        "generation {requested} is beyond run {run}'s last committed generation {last}; \
         choose a generation every run has committed"
    )]
    GenerationBeyond {
        requested: u64,
        run: String,
        last: u64,
    },
    /// A run's stored configuration cannot say its environment.
    #[error("run {run}: {reason}")]
    Config { run: String, reason: String },
    /// A statistic failed.
    #[error("{what}: {source}")]
    Stats { what: String, source: StatsError },
    /// Drawing failed.
    #[error("drawing the {what}: {reason}")]
    Plot { what: String, reason: String },
    /// Writing a file failed.
    #[error("writing {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An earlier report to merge is malformed or does not fit the study.
    #[error("{}, line {line}: {reason}", path.display())]
    Merge {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    /// Reading the store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// What to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReportOptions {
    /// The metric of the final table, the tests and the diagrams.
    pub metric: Metric,
    /// The generation compared (every run's); `None`: each run's last committed one.
    pub generation: Option<u64>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            metric: Metric::MaxFitness,
            generation: None,
        }
    }
}

/// A study's report, computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The study.
    pub study: StudyInfo,
    /// The compared metric.
    pub metric: Metric,
    /// `--generation`, if given.
    pub generation: Option<u64>,
    /// Runs reported (with a committed generation).
    pub runs: usize,
    /// Runs not finished (reported at their last committed generation), counting those
    /// not started.
    pub unfinished: usize,
    /// Planned runs without a committed generation (left out).
    pub not_started: usize,
    /// Unfinished runs left out on request (`--finished-only`).
    pub left_out_unfinished: usize,
    /// The distinct seeds.
    pub seeds: Vec<u64>,
    /// The reported generation of each run, smallest and largest.
    pub final_range: (u64, u64),
    /// `generations.csv`.
    pub generations_csv: String,
    /// `final.csv`.
    pub final_csv: String,
    /// The final-generation summary.
    pub final_rows: Vec<FinalRow>,
    /// The pairwise tests.
    pub tests: Vec<PairTest>,
    /// The critical-difference diagrams.
    pub diagrams: Vec<EnvDiagram>,
    /// The curves.
    pub curves: Vec<CurveSet>,
    /// The runtime table.
    pub runtime: RuntimeTable,
    /// Each reported environment's configured `env.name` (that of its first run), which
    /// the thesis's tables are matched on.
    pub env_names: Vec<(String, String)>,
}

/// Builds the report of `data`.
///
/// # Errors
/// [`ReportError::NoCommittedGeneration`] without runs, [`ReportError::GenerationBeyond`],
/// [`ReportError::Stats`].
pub fn build_report(data: &StudyData, options: &ReportOptions) -> Result<Report, ReportError> {
    if data.runs.is_empty() {
        return Err(ReportError::NoCommittedGeneration {
            study: data.info.study_id.clone(),
            runs: data.info.planned_runs,
        });
    }
    let finals = tables::final_generations(data, options.generation)?;
    let groups = tables::group_runs(data);
    let metric = options.metric;
    Ok(Report {
        study: data.info.clone(),
        metric,
        generation: options.generation,
        runs: data.runs.len(),
        unfinished: data.unfinished(),
        not_started: data.not_started,
        left_out_unfinished: data.left_out_unfinished,
        seeds: data.seeds(),
        final_range: (
            finals.iter().copied().min().unwrap_or(0),
            finals.iter().copied().max().unwrap_or(0),
        ),
        generations_csv: tables::generations_csv(data, &finals),
        final_csv: tables::final_csv(data, &finals),
        final_rows: tables::final_table(data, &groups, &finals, metric),
        tests: pairwise::pair_tests(data, &groups, &finals, metric)?,
        diagrams: pairwise::diagrams(data, &groups, &finals, metric)?,
        curves: curves::curves(data, &groups, &finals)?,
        runtime: tables::runtime_table(data, &groups, &finals),
        env_names: groups
            .iter()
            .filter_map(|g| {
                let first = g.descriptors.first()?.runs.first()?;
                Some((g.env.clone(), data.runs[*first].env_name.clone()))
            })
            .collect(),
    })
}

/// A file-name part from free text: ASCII letters, digits, `-`, `_` and `.` kept, anything
/// else `_`.
pub fn file_part(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Report {
    /// The configured `env.name` of reported environment `env` (`env` itself if unknown).
    pub fn env_name<'a>(&'a self, env: &'a str) -> &'a str {
        self.env_names
            .iter()
            .find(|(key, _)| key == env)
            .map_or(env, |(_, name)| name.as_str())
    }

    /// How the reported generation was chosen, for notes.
    pub fn generation_note(&self) -> String {
        match self.generation {
            Some(g) => format!("generation {g}"),
            None if self.final_range.0 == self.final_range.1 => {
                format!("last committed generation, {}", self.final_range.0)
            }
            None => format!(
                "last committed generation, {} to {}",
                self.final_range.0, self.final_range.1
            ),
        }
    }

    /// The header lines of the pages.
    pub fn summary_lines(&self) -> Vec<String> {
        let seeds = self
            .seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ");
        vec![
            format!("study: {} ({})", self.study.name, self.study.study_id),
            format!(
                "runs: {} planned, {} reported, {} unfinished (reported at their last \
                 committed generation), {} without a committed generation (left out), {} \
                 unfinished left out (--finished-only)",
                self.study.planned_runs,
                self.runs,
                self.unfinished - self.not_started,
                self.not_started,
                self.left_out_unfinished
            ),
            format!("seeds: {} ({seeds})", self.seeds.len()),
            format!("generations: {}", self.generation_note()),
            format!("metric: {}", self.metric),
        ]
    }

    /// Every drawing's title and file name, in page order.
    pub fn figures(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = self
            .diagrams
            .iter()
            .map(|d| {
                (
                    format!("Critical difference of {} in {}", self.metric, d.env),
                    format!("cd_{}.svg", file_part(&d.env)),
                )
            })
            .collect();
        out.extend(self.curves.iter().map(|c| {
            (
                format!("{} over generations in {}", c.metric, c.env),
                format!("curves_{}_{}.svg", file_part(&c.env), c.metric),
            )
        }));
        out
    }

    /// The drawings, as (file name, SVG), in [`Report::figures`] order.
    ///
    /// # Errors
    /// [`ReportError::Plot`].
    pub fn svgs(&self) -> Result<Vec<(String, String)>, ReportError> {
        let figures = self.figures();
        let drawings = self
            .diagrams
            .iter()
            .map(|d| svg::cd_svg(d, self.metric.name()))
            .chain(self.curves.iter().map(svg::curves_svg));
        figures
            .into_iter()
            .zip(drawings)
            .map(|((_, file), svg)| Ok((file, svg?)))
            .collect()
    }

    /// Every file of the report, as (file name, contents).
    ///
    /// # Errors
    /// [`ReportError::Plot`].
    pub fn files(&self) -> Result<Vec<(String, String)>, ReportError> {
        let svgs = self.svgs()?;
        let mut files = vec![
            ("generations.csv".to_owned(), self.generations_csv.clone()),
            ("final.csv".to_owned(), self.final_csv.clone()),
            ("tests.csv".to_owned(), pairwise::tests_csv(&self.tests)),
            ("runtime.csv".to_owned(), tables::runtime_csv(&self.runtime)),
            ("report.md".to_owned(), render::markdown(self)),
            ("index.html".to_owned(), render::html(self, &svgs)),
        ];
        files.extend(svgs);
        Ok(files)
    }

    /// Writes [`Report::files`] into `dir` (created if missing); returns the paths written.
    ///
    /// # Errors
    /// [`ReportError::Io`], [`ReportError::Plot`].
    pub fn write_to(&self, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut written = Vec::new();
        for (name, contents) in self.files()? {
            let path = dir.join(name);
            std::fs::write(&path, contents).map_err(|source| ReportError::Io {
                path: path.clone(),
                source,
            })?;
            written.push(path);
        }
        Ok(written)
    }
}
