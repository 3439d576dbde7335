//! What a report is built from: the study and, per planned run that committed a
//! generation, its labels, seed, environment and every committed generation. Hand-made
//! values of these types are all the report's computation needs (no database).

use crate::storage::GenerationRecord;

/// The axis whose label names the environment, when a plan has one.
pub const ENV_AXIS: &str = "env";
/// The axis whose label names the compared variant (the behavioural descriptor).
pub const DESCRIPTOR_AXIS: &str = "descriptor";

/// The study as the report's header shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyInfo {
    /// Its id.
    pub study_id: String,
    /// Its name (from the plan).
    pub name: String,
    /// Number of planned runs.
    pub planned_runs: usize,
}

/// One run of the study with its committed generations.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    /// Position in the study (run order).
    pub position: u64,
    /// Axis name and label of each axis, in axis order.
    pub labels: Vec<(String, String)>,
    /// The run seed.
    pub seed: u64,
    /// The run's id.
    pub run_id: String,
    /// The environment's name from the run's configuration (`env.name`).
    pub env_name: String,
    /// Whether the run has finished all its generations.
    pub finished: bool,
    /// Every committed generation, in order (at least one).
    pub generations: Vec<GenerationRecord>,
}

impl RunData {
    /// The label of axis `axis`, if the run has that axis.
    pub fn label(&self, axis: &str) -> Option<&str> {
        self.labels
            .iter()
            .find(|(name, _)| name == axis)
            .map(|(_, label)| label.as_str())
    }

    /// The environment the run is reported under: its `env` axis label if the plan has
    /// that axis, its configuration's `env.name` otherwise.
    pub fn env(&self) -> &str {
        self.label(ENV_AXIS).unwrap_or(&self.env_name)
    }

    /// The variant the run is compared as: its `descriptor` axis label if the plan has
    /// that axis, otherwise the labels of every axis but `env` joined by `" / "` (`"all"`
    /// for a plan without such axes).
    pub fn descriptor(&self) -> String {
        if let Some(label) = self.label(DESCRIPTOR_AXIS) {
            return label.to_owned();
        }
        let others: Vec<&str> = self
            .labels
            .iter()
            .filter(|(name, _)| name != ENV_AXIS)
            .map(|(_, label)| label.as_str())
            .collect();
        if others.is_empty() {
            "all".to_owned()
        } else {
            others.join(" / ")
        }
    }

    /// The record of generation `generation`, if committed.
    pub fn at(&self, generation: u64) -> Option<&GenerationRecord> {
        // Generations are committed in order from 0, so the index is the generation;
        // the search covers any other layout.
        let guess = usize::try_from(generation).ok();
        guess
            .and_then(|i| self.generations.get(i))
            .filter(|g| g.generation == generation)
            .or_else(|| self.generations.iter().find(|g| g.generation == generation))
    }

    /// The last committed generation's record.
    pub fn last(&self) -> Option<&GenerationRecord> {
        self.generations.last()
    }
}

/// A study's runs as read for a report.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyData {
    /// The study.
    pub info: StudyInfo,
    /// Runs with at least one committed generation, in run order.
    pub runs: Vec<RunData>,
    /// Planned runs with no committed generation yet (not created, or created and not
    /// past generation 0); they are left out of every table.
    pub not_started: usize,
    /// Unfinished runs left out on request ([`StudyData::keep_finished`]).
    pub left_out_unfinished: usize,
}

impl StudyData {
    /// The axis names, in axis order (the first run's; every run of a plan has the same).
    pub fn axes(&self) -> Vec<String> {
        let mut axes: Vec<String> = Vec::new();
        for run in &self.runs {
            for (name, _) in &run.labels {
                if !axes.contains(name) {
                    axes.push(name.clone());
                }
            }
        }
        axes
    }

    /// Leaves out the runs that have not finished; returns how many were left out.
    pub fn keep_finished(&mut self) -> usize {
        let before = self.runs.len();
        self.runs.retain(|r| r.finished);
        let dropped = before - self.runs.len();
        self.left_out_unfinished += dropped;
        dropped
    }

    /// Runs that have not finished (reported at their last committed generation),
    /// counting the planned runs that have not started.
    pub fn unfinished(&self) -> usize {
        self.runs.iter().filter(|r| !r.finished).count() + self.not_started
    }

    /// The distinct seeds, ascending.
    pub fn seeds(&self) -> Vec<u64> {
        let mut seeds: Vec<u64> = self.runs.iter().map(|r| r.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        seeds
    }
}
