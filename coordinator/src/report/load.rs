//! Reading a study and its runs' generations from the store.

use crate::storage::{RunState, Store, StoreError};

use super::ReportError;
use super::data::{RunData, StudyData, StudyInfo};

/// Reads study `study_id` and every committed generation of its runs.
///
/// # Errors
/// [`ReportError::UnknownStudy`], [`ReportError::NoCommittedGeneration`] when no run of
/// the study has committed a generation, [`ReportError::Config`] for a run configuration
/// without `env.name`, and store errors.
pub async fn load_study(store: &Store, study_id: &str) -> Result<StudyData, ReportError> {
    let study = match store.study(study_id).await {
        Ok(study) => study,
        Err(StoreError::Invalid { .. }) => {
            return Err(ReportError::UnknownStudy {
                study: study_id.to_owned(),
                path: store.path().to_path_buf(),
            });
        }
        Err(e) => return Err(e.into()),
    };
    let mut runs = Vec::new();
    let mut not_started = 0;
    for planned in &study.runs {
        let Some(run_id) = planned.run_id.as_deref() else {
            not_started += 1;
            continue;
        };
        let generations = store.generations(run_id).await?;
        if generations.is_empty() {
            not_started += 1;
            continue;
        }
        let summary = store.run_summary(run_id).await?;
        runs.push(RunData {
            position: planned.position,
            labels: planned.labels.clone(),
            seed: planned.seed,
            run_id: run_id.to_owned(),
            env_name: env_name(run_id, &summary.config_toml)?,
            finished: summary.state == RunState::Finished,
            generations,
        });
    }
    if runs.is_empty() {
        return Err(ReportError::NoCommittedGeneration {
            study: study_id.to_owned(),
            runs: study.runs.len(),
        });
    }
    Ok(StudyData {
        info: StudyInfo {
            study_id: study.study_id,
            name: study.name,
            planned_runs: study.runs.len(),
        },
        runs,
        not_started,
        left_out_unfinished: 0,
    })
}

/// `env.name` of a run configuration.
pub fn env_name(run_id: &str, config_toml: &str) -> Result<String, ReportError> {
    let config_error = |reason: String| ReportError::Config {
        run: run_id.to_owned(),
        reason,
    };
    let value: toml::Table = config_toml
        .parse()
        .map_err(|e: toml::de::Error| config_error(format!("stored configuration: {e}")))?;
    value
        .get("env")
        .and_then(|env| env.get("name"))
        .and_then(toml::Value::as_str)
        .map(str::to_owned)
        .ok_or_else(|| config_error("stored configuration has no env.name".to_owned()))
}
