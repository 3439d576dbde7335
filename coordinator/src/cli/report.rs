//! `elites report`: reads a study, builds its report and writes the files.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};

use crate::report::{Metric, ReportOptions, build_report, load_study, merge_previous};
use crate::storage::Store;

/// What `elites report` was asked.
#[derive(Debug)]
pub(super) struct ReportRequest {
    pub db: PathBuf,
    pub study: String,
    pub out: PathBuf,
    pub metric: String,
    pub generation: Option<u64>,
    pub merge: bool,
    pub finished_only: bool,
}

/// `elites report --db F --study ID --out DIR [--metric M] [--generation G] [--merge]
/// [--finished-only]`.
pub(super) async fn execute(request: ReportRequest) -> anyhow::Result<ExitCode> {
    let metric = Metric::parse(&request.metric).context("--metric")?;
    let store = Store::open_existing(&request.db)
        .await
        .with_context(|| format!("opening {}", request.db.display()))?;
    let data = load_study(&store, &request.study).await;
    store.close().await;
    let mut data = data.with_context(|| format!("reading study {}", request.study))?;
    // Before merging, so that a finished run of the earlier report replaces an unfinished
    // one of the study.
    if request.finished_only {
        data.keep_finished();
    }
    if request.merge {
        let previous = request.out.join("generations.csv");
        match std::fs::read_to_string(&previous) {
            Ok(text) => {
                let added = merge_previous(&mut data, &text, &previous)
                    .context("--merge: reading the earlier report")?;
                eprintln!(
                    "merged {added} runs of {} that study {} does not have",
                    previous.display(),
                    request.study
                );
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => eprintln!(
                "--merge: {} does not exist yet, nothing to merge",
                previous.display()
            ),
            Err(e) => {
                return Err(e).with_context(|| format!("--merge: reading {}", previous.display()));
            }
        }
    }
    if request.finished_only {
        data.keep_finished();
        if data.runs.is_empty() {
            bail!(
                "--finished-only: no run of study {} has finished yet ({} left out)",
                request.study,
                data.left_out_unfinished
            );
        }
    }
    let report = build_report(
        &data,
        &ReportOptions {
            metric,
            generation: request.generation,
        },
    )
    .with_context(|| format!("reporting study {}", request.study))?;
    let written = report
        .write_to(&request.out)
        .with_context(|| format!("writing the report into {}", request.out.display()))?;
    println!(
        "study {} ({}): {} runs reported, {} files in {}",
        report.study.name,
        report.study.study_id,
        report.runs,
        written.len(),
        request.out.display()
    );
    let in_flight = report.unfinished - report.not_started;
    if in_flight > 0 {
        println!(
            "note: {in_flight} runs are unfinished; they are reported at their last committed \
             generation (--finished-only leaves them out)"
        );
    }
    if report.left_out_unfinished > 0 {
        println!(
            "note: {} unfinished runs left out (--finished-only)",
            report.left_out_unfinished
        );
    }
    if report.not_started > 0 {
        println!(
            "note: {} planned runs have no committed generation yet and are left out",
            report.not_started
        );
    }
    Ok(ExitCode::SUCCESS)
}
