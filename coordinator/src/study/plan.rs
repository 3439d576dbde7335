//! Study plans: a base configuration, seeds and axes whose Cartesian product is the study's
//! runs, each an ordinary run configuration.
//!
//! ```toml
//! name = "point-maze-descriptors"
//! base = "../configs/point_maze_pga.toml"
//! seeds = [0, 1, 2]                # or seeds = { from = 0, to = 10 } (to excluded)
//! set = { generations = 2000 }     # overrides for every run
//!
//! [[axis.env]]
//! label = "PointMaze"
//! config = "../configs/point_maze_pga.toml"   # replaces the base for this value
//!
//! [[axis.descriptor]]
//! label = "Random BD"
//! set = { "descriptor.kind" = "random", "descriptor.random_dim" = 1 }
//!
//! [axis.maze]                      # an axis over the values of one key, labelled by them
//! key = "env.maze_seed"
//! values = { from = 0, to = 100 }  # or values = [3, 5, 8]
//! ```
//!
//! Paths are relative to the plan file. A run's overrides are applied in this order: the
//! plan's `set`, each axis value's `set` (axes in the order the plan names them), the seed,
//! then the command line's `--set`. Runs are ordered by axis values (the first axis
//! slowest), then by seed. The seed comes only from `seeds`: a `set` of `seed` is refused.

use crate::config::{ConfigError, RunConfig};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Errors of reading a plan; each names the place in the plan.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The plan or a config it names cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The plan is not valid TOML or has unknown or missing keys.
    #[error("plan {path}: {message}")]
    Syntax {
        /// The plan file.
        path: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A part of the plan is wrong.
    #[error("plan {path}, {place}: {problem}")]
    Invalid {
        /// The plan file.
        path: String,
        /// Where (`seeds`, `axis.descriptor[1] ("Random BD")`, ...).
        place: String,
        /// What is wrong.
        problem: String,
    },
    /// A `--runs` selection is malformed or names no run of the plan.
    #[error("--runs {spec}: {problem}")]
    Runs {
        /// The selection as given.
        spec: String,
        /// What is wrong.
        problem: String,
    },
    /// A run of the plan is not a valid configuration.
    #[error("plan {path}, {place}")]
    Config {
        /// The plan file.
        path: String,
        /// Which overrides or run.
        place: String,
        /// Why.
        #[source]
        source: ConfigError,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlan {
    name: String,
    base: Option<String>,
    seeds: RawSeeds,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    axis: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawSeeds {
    List(Vec<u64>),
    Range { from: u64, to: u64 },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawValue {
    label: String,
    config: Option<String>,
    #[serde(default)]
    set: toml::Table,
}

/// One value of an axis.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisValue {
    /// Its label in reports.
    pub label: String,
    /// A config replacing the base for this value.
    pub config: Option<PathBuf>,
    /// Its overrides, `KEY=VALUE`.
    pub set: Vec<String>,
}

/// One axis of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Its name (`env`, `descriptor`, ...).
    pub name: String,
    /// Its values, in plan order.
    pub values: Vec<AxisValue>,
}

/// One run of a study.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Its position in the study (0-based, in run order).
    pub position: usize,
    /// Axis name and label of each axis, in axis order.
    pub labels: Vec<(String, String)>,
    /// Its seed.
    pub seed: u64,
    /// Its configuration, validated.
    pub config: RunConfig,
}

/// A plan, expanded into its runs.
#[derive(Debug, Clone)]
pub struct StudyPlan {
    /// The study's name.
    pub name: String,
    /// The plan text as read.
    pub text: String,
    /// The axes.
    pub axes: Vec<Axis>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The runs, in run order.
    pub runs: Vec<PlannedRun>,
}

/// The most runs one plan may have.
pub const MAX_RUNS: usize = 100_000;

impl StudyPlan {
    /// Reads the plan at `path` and validates every run, with `cli_sets` (`KEY=VALUE`)
    /// applied to every run after the plan's own overrides.
    pub fn load(path: &Path, cli_sets: &[String]) -> Result<Self, PlanError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read {
            path: shown.clone(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &shown, dir, cli_sets)
    }

    /// [`StudyPlan::load`] of plan text `text` named `origin`, its paths relative to `dir`.
    pub fn parse(
        text: &str,
        origin: &str,
        dir: &Path,
        cli_sets: &[String],
    ) -> Result<Self, PlanError> {
        let invalid = |place: &str, problem: String| PlanError::Invalid {
            path: origin.to_owned(),
            place: place.to_owned(),
            problem,
        };
        let raw: RawPlan = toml::from_str(text).map_err(|e| PlanError::Syntax {
            path: origin.to_owned(),
            message: e.to_string(),
        })?;
        if raw.name.trim().is_empty() {
            return Err(invalid("name", "is empty".into()));
        }
        let seeds = match raw.seeds {
            RawSeeds::List(list) => list,
            RawSeeds::Range { from, to } => {
                if to <= from {
                    return Err(invalid(
                        "seeds",
                        format!("{{ from = {from}, to = {to} }} is empty (to is excluded)"),
                    ));
                }
                if to - from > MAX_RUNS as u64 {
                    return Err(invalid("seeds", format!("more than {MAX_RUNS} seeds")));
                }
                (from..to).collect()
            }
        };
        if seeds.is_empty() {
            return Err(invalid("seeds", "is empty".into()));
        }
        for (i, s) in seeds.iter().enumerate() {
            if seeds[..i].contains(s) {
                return Err(invalid("seeds", format!("seed {s} is given twice")));
            }
        }
        let plan_set = flatten_set(&raw.set, "set").map_err(|p| invalid("set", p))?;
        let mut axes = Vec::new();
        for (name, value) in &raw.axis {
            let place = format!("axis.{name}");
            if let toml::Value::Table(range) = value {
                let values = range_axis(range).map_err(|p| invalid(&place, p))?;
                axes.push(Axis {
                    name: name.clone(),
                    values,
                });
                continue;
            }
            let toml::Value::Array(values) = value else {
                return Err(invalid(
                    &place,
                    "must be an array of tables ([[axis.NAME]] with label, config, set) or a \
                     table { key, values }"
                        .into(),
                ));
            };
            if values.is_empty() {
                return Err(invalid(&place, "has no values".into()));
            }
            let mut parsed: Vec<AxisValue> = Vec::new();
            for (i, v) in values.iter().enumerate() {
                let at = format!("{place}[{i}]");
                let raw: RawValue = v
                    .clone()
                    .try_into()
                    .map_err(|e: toml::de::Error| invalid(&at, e.message().to_owned()))?;
                let at = format!("{at} ({:?})", raw.label);
                if raw.label.trim().is_empty() {
                    return Err(invalid(&at, "the label is empty".into()));
                }
                if parsed.iter().any(|p| p.label == raw.label) {
                    return Err(invalid(&at, "the label is used twice in this axis".into()));
                }
                let set = flatten_set(&raw.set, "set").map_err(|p| invalid(&at, p))?;
                parsed.push(AxisValue {
                    label: raw.label,
                    config: raw.config.map(|c| dir.join(c)),
                    set,
                });
            }
            axes.push(Axis {
                name: name.clone(),
                values: parsed,
            });
        }
        if let Some(bad) = cli_sets.iter().find(|s| is_seed(s)) {
            return Err(invalid(
                "--set",
                format!("{bad:?}: the seeds are the plan's `seeds`"),
            ));
        }
        let base = raw.base.map(|b| dir.join(b));
        let combinations: usize = axes.iter().map(|a| a.values.len()).product();
        let total = combinations.saturating_mul(seeds.len());
        if total > MAX_RUNS {
            return Err(invalid(
                "axis",
                format!("the plan has {total} runs, more than {MAX_RUNS}"),
            ));
        }
        let config_error = |place: String, source| PlanError::Config {
            path: origin.to_owned(),
            place,
            source,
        };
        let read = |path: &Path| {
            std::fs::read_to_string(path).map_err(|source| PlanError::Read {
                path: path.display().to_string(),
                source,
            })
        };
        // Each override on its own first, so that a bad key is named where it is written.
        let base_text = base.as_deref().map(read).transpose()?;
        let base_origin = base.as_ref().map(|b| b.display().to_string());
        let parse = |text: Option<&str>, origin: Option<&str>, sets: &[String]| {
            RunConfig::parse(text.unwrap_or(""), origin.unwrap_or("(defaults)"), sets)
        };
        parse(base_text.as_deref(), base_origin.as_deref(), &plan_set)
            .map_err(|e| config_error("set".into(), e))?;
        parse(base_text.as_deref(), base_origin.as_deref(), cli_sets)
            .map_err(|e| config_error("--set".into(), e))?;
        let mut value_texts = Vec::new();
        for axis in &axes {
            let mut texts = Vec::new();
            for v in &axis.values {
                let own = v.config.as_deref().map(read).transpose()?;
                texts.push(own.map(|t| {
                    (
                        t,
                        v.config
                            .as_ref()
                            .map(|c| c.display().to_string())
                            .unwrap_or_default(),
                    )
                }));
            }
            value_texts.push(texts);
        }
        let mut runs = Vec::with_capacity(total);
        let mut index = vec![0usize; axes.len()];
        for _ in 0..combinations {
            let mut sets = plan_set.clone();
            let mut labels = Vec::with_capacity(axes.len());
            let mut own: Option<(&str, &str, &str)> = None;
            for (a, axis) in axes.iter().enumerate() {
                let v = &axis.values[index[a]];
                labels.push((axis.name.clone(), v.label.clone()));
                sets.extend(v.set.iter().cloned());
                if let Some((t, o)) = &value_texts[a][index[a]] {
                    if let Some((_, _, first)) = own {
                        return Err(invalid(
                            &format!("axis.{}[{}] ({:?})", axis.name, index[a], v.label),
                            format!(
                                "replaces the base config, and so does the value of axis {first}: \
                                 at most one axis value of a run may give a config"
                            ),
                        ));
                    }
                    own = Some((t.as_str(), o.as_str(), axis.name.as_str()));
                }
            }
            let (t, o) = match own {
                Some((t, o, _)) => (Some(t), Some(o)),
                None => (base_text.as_deref(), base_origin.as_deref()),
            };
            for &seed in &seeds {
                let mut all = sets.clone();
                all.push(format!("seed={seed}"));
                all.extend(cli_sets.iter().cloned());
                let config = parse(t, o, &all).map_err(|e| {
                    // Name where the key that failed is written: an axis value of this run,
                    // the plan's `set` or the command line.
                    let key = e.config_key().map(str::to_owned);
                    let sets_key = |set: &[String]| {
                        key.as_deref().is_some_and(|k| {
                            set.iter()
                                .any(|s| s.split_once('=').is_some_and(|(sk, _)| sk.trim() == k))
                        })
                    };
                    let mut place = None;
                    for (a, axis) in axes.iter().enumerate() {
                        let v = &axis.values[index[a]];
                        if sets_key(&v.set) {
                            place =
                                Some(format!("axis.{}[{}] ({:?})", axis.name, index[a], v.label));
                        }
                    }
                    if sets_key(cli_sets) {
                        place = Some("--set".to_owned());
                    }
                    let place = place.or_else(|| sets_key(&plan_set).then(|| "set".to_owned()));
                    let run = format!("run {} (seed {seed})", describe(&labels));
                    let place = match place {
                        Some(p) => format!("{p}, in {run}"),
                        None => run,
                    };
                    config_error(place, e)
                })?;
                runs.push(PlannedRun {
                    position: runs.len(),
                    labels: labels.clone(),
                    seed,
                    config,
                });
            }
            // Next combination: the last axis fastest.
            for a in (0..axes.len()).rev() {
                index[a] += 1;
                if index[a] < axes[a].values.len() {
                    break;
                }
                index[a] = 0;
            }
        }
        Ok(Self {
            name: raw.name,
            text: text.to_owned(),
            axes,
            seeds,
            runs,
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRangeAxis {
    key: String,
    values: RawRangeValues,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawRangeValues {
    List(Vec<toml::Value>),
    Range { from: i64, to: i64 },
}

/// The values of an axis written as `{ key = "env.maze_seed", values = { from = 0, to =
/// 100 } }` (or `values = [...]`): one value per number, labelled by it, setting `key`.
fn range_axis(table: &toml::Table) -> Result<Vec<AxisValue>, String> {
    let raw: RawRangeAxis = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_owned())?;
    if raw.key.trim() == "seed" {
        return Err("may not set the seed: the seeds are the plan's `seeds`".into());
    }
    let values: Vec<toml::Value> = match raw.values {
        RawRangeValues::List(list) => list,
        RawRangeValues::Range { from, to } => {
            if to <= from {
                return Err(format!(
                    "values {{ from = {from}, to = {to} }} is empty (to is excluded)"
                ));
            }
            if (to - from) as u64 > MAX_RUNS as u64 {
                return Err(format!("more than {MAX_RUNS} values"));
            }
            (from..to).map(toml::Value::Integer).collect()
        }
    };
    if values.is_empty() {
        return Err("has no values".into());
    }
    let mut out: Vec<AxisValue> = Vec::with_capacity(values.len());
    for v in values {
        let label = match &v {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        if out.iter().any(|o| o.label == label) {
            return Err(format!("value {label} is given twice"));
        }
        out.push(AxisValue {
            set: vec![format!("{}={v}", raw.key.trim())],
            label,
            config: None,
        });
    }
    Ok(out)
}

/// `axis=label, axis=label` of a run's labels.
pub fn describe(labels: &[(String, String)]) -> String {
    if labels.is_empty() {
        return "(no axes)".into();
    }
    labels
        .iter()
        .map(|(a, l)| format!("{a}={l}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl StudyPlan {
    /// Keeps only the runs at the positions `spec` names (0-based, in run order): a
    /// comma-separated list of positions `P` and half-open ranges `A..B`, e.g. `0..10,60`.
    /// The runs kept keep their positions. A position beyond the plan, an empty range or
    /// an empty selection is refused.
    pub fn select_runs(&mut self, spec: &str) -> Result<(), PlanError> {
        let error = |problem: String| PlanError::Runs {
            spec: spec.to_owned(),
            problem,
        };
        let total = self.runs.len();
        let number = |text: &str| -> Result<usize, PlanError> {
            text.trim().parse::<usize>().map_err(|_| {
                error(format!(
                    "`{}` is not a run position (a number from 0)",
                    text.trim()
                ))
            })
        };
        let mut keep = vec![false; total];
        for part in spec.split(',') {
            let (from, to) = match part.split_once("..") {
                Some((a, b)) => (number(a)?, number(b)?),
                None => {
                    let p = number(part)?;
                    (p, p + 1)
                }
            };
            if from >= to {
                return Err(error(format!("the range {from}..{to} is empty")));
            }
            if to > total {
                return Err(error(format!(
                    "the plan has {total} runs (positions 0 to {}), `{}` goes beyond",
                    total.saturating_sub(1),
                    part.trim()
                )));
            }
            keep[from..to].fill(true);
        }
        self.runs.retain(|r| keep[r.position]);
        Ok(())
    }
}

/// Whether a `KEY=VALUE` override sets the seed.
fn is_seed(set: &str) -> bool {
    set.split_once('=').is_some_and(|(k, _)| k.trim() == "seed")
}

/// The `KEY=VALUE` overrides of a `set` table: nested tables become dotted keys, values
/// are written as TOML (strings quoted), so that they parse back as they were.
fn flatten_set(table: &toml::Table, place: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    flatten_into(table, "", &mut out);
    if let Some(bad) = out.iter().find(|s| is_seed(s)) {
        return Err(format!(
            "{place} may not set the seed ({bad}): the seeds are the plan's `seeds`"
        ));
    }
    Ok(out)
}

fn flatten_into(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let key = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(inner) => flatten_into(inner, &key, out),
            other => out.push(format!("{key}={other}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"
name = "pm"
seeds = [0, 1]
set = { generations = 3, "archive.cells" = 10, archive = { cvt_samples = 100 } }

[[axis.descriptor]]
label = "Final xy"
set = { "descriptor.kind" = "final_xy" }

[[axis.descriptor]]
label = "Random BD"
set = { descriptor = { kind = "random", random_dim = 2 } }

[[axis.emitter]]
label = "small"
set = { "emitter.iso_sigma" = 0.01 }
"#;

    fn parse(text: &str, cli: &[&str]) -> Result<StudyPlan, PlanError> {
        let cli: Vec<String> = cli.iter().map(|s| s.to_string()).collect();
        StudyPlan::parse(text, "plan.toml", Path::new("."), &cli)
    }

    #[test]
    fn runs_are_the_product_of_axes_and_seeds_in_order() {
        let plan = parse(PLAN, &["emitter.batch_size=8"]).unwrap();
        assert_eq!(plan.name, "pm");
        assert_eq!(plan.runs.len(), 4);
        let got: Vec<_> = plan
            .runs
            .iter()
            .map(|r| (describe(&r.labels), r.seed))
            .collect();
        assert_eq!(
            got,
            vec![
                ("descriptor=Final xy, emitter=small".to_string(), 0),
                ("descriptor=Final xy, emitter=small".to_string(), 1),
                ("descriptor=Random BD, emitter=small".to_string(), 0),
                ("descriptor=Random BD, emitter=small".to_string(), 1),
            ]
        );
        let r = &plan.runs[3];
        assert_eq!(r.config.seed, 1);
        assert_eq!(r.config.generations, 3);
        assert_eq!(
            (r.config.archive.cells, r.config.archive.cvt_samples),
            (10, 100)
        );
        assert_eq!(r.config.descriptor.random_dim, 2);
        assert_eq!(r.config.emitter.iso_sigma, 0.01);
        assert_eq!(r.config.emitter.batch_size, 8);
        assert!(plan.runs.iter().enumerate().all(|(i, r)| r.position == i));
    }

    #[test]
    fn a_selection_keeps_the_named_runs_with_their_positions() {
        let text = "name = \"s\"\nseeds = { from = 0, to = 5 }\n\
            [[axis.descriptor]]\nlabel = \"a\"\n[[axis.descriptor]]\nlabel = \"b\"\n";
        let mut plan = parse(text, &[]).unwrap();
        assert_eq!(plan.runs.len(), 10);
        plan.select_runs("1..3, 7,9").unwrap();
        let kept: Vec<(usize, u64)> = plan.runs.iter().map(|r| (r.position, r.seed)).collect();
        assert_eq!(kept, vec![(1, 1), (2, 2), (7, 2), (9, 4)]);
        for (spec, says) in [
            ("3..3", "empty"),
            ("8..11", "the plan has 10 runs"),
            ("10", "the plan has 10 runs"),
            ("x", "`x` is not a run position"),
            ("1..", "`` is not a run position"),
            ("", "`` is not a run position"),
        ] {
            let mut plan = parse(text, &[]).unwrap();
            let message = plan.select_runs(spec).unwrap_err().to_string();
            assert!(message.contains(says), "{spec}: {message}");
        }
    }

    #[test]
    fn seed_ranges_exclude_their_end() {
        let text = PLAN.replace("seeds = [0, 1]", "seeds = { from = 5, to = 8 }");
        assert_eq!(parse(&text, &[]).unwrap().seeds, vec![5, 6, 7]);
    }

    fn error(text: &str, cli: &[&str]) -> String {
        let e = parse(text, cli).unwrap_err();
        let mut s = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(inner) = source {
            s.push_str(": ");
            s.push_str(&inner.to_string());
            source = inner.source();
        }
        s
    }

    #[test]
    fn bad_plans_are_refused_naming_the_place() {
        let cases = [
            (
                PLAN.replace("label = \"small\"", "lable = \"small\""),
                "axis.emitter[0]",
            ),
            (
                PLAN.replace(
                    "\"emitter.iso_sigma\" = 0.01",
                    "\"emitter.iso_sigmaa\" = 0.01",
                ),
                "axis.emitter[0] (\"small\")",
            ),
            (
                "name = \"x\"\nseeds = [0]\naxis = { emitter = [] }\n".to_string(),
                "axis.emitter: has no values",
            ),
            (
                PLAN.replace("seeds = [0, 1]", "seeds = []"),
                "seeds: is empty",
            ),
            (
                PLAN.replace("seeds = [0, 1]", "seeds = [3, 3]"),
                "seed 3 is given twice",
            ),
            (
                PLAN.replace("seeds = [0, 1]", "seeds = { from = 2, to = 2 }"),
                "seeds",
            ),
            (
                PLAN.replace("generations = 3", "generations = 3, seed = 4"),
                "may not set the seed",
            ),
            (
                PLAN.replace("label = \"Random BD\"", "label = \"Final xy\""),
                "used twice",
            ),
            (
                PLAN.replace("name = \"pm\"", "nam = \"pm\""),
                "unknown field",
            ),
            (
                PLAN.replace("\"archive.cells\" = 10", "\"archive.cells\" = -1"),
                "plan plan.toml, set",
            ),
        ];
        for (text, needle) in cases {
            let e = error(&text, &[]);
            assert!(e.contains(needle), "expected {needle:?} in {e:?}");
        }
        assert!(error(PLAN, &["seed=3"]).contains("--set"));
        assert!(error(PLAN, &["nope.key=1"]).contains("--set"));
        let missing = "name = \"x\"\nbase = \"no/such.toml\"\nseeds = [0]\n";
        assert!(error(missing, &[]).contains("no/such.toml"));
    }

    /// Every plan shipped in `studies/` loads, with the thesis's grid and budget.
    #[test]
    fn shipped_plans_load_with_the_thesis_grid() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies");
        for (file, runs) in [
            ("point_maze.toml", 70),
            ("walker2d.toml", 70),
            ("ant_trap.toml", 70),
            ("ant_maze.toml", 70),
            ("square_maze.toml", 1800),
        ] {
            let plan = StudyPlan::load(&dir.join(file), &[]).unwrap();
            assert_eq!(plan.runs.len(), runs, "{file}");
            assert!(
                plan.runs.iter().all(|r| r.config.generations == 2000),
                "{file}"
            );
            assert!(plan.runs.iter().all(|r| r.config.pga.enabled), "{file}");
            let kinds: std::collections::BTreeSet<_> = plan
                .runs
                .iter()
                .map(|r| format!("{:?}", r.config.descriptor.kind))
                .collect();
            assert!(kinds.len() >= 6, "{file}: {kinds:?}");
            if file.starts_with("ant") {
                assert!(
                    plan.runs
                        .iter()
                        .all(|r| r.config.env.contact_forces == Some(true))
                );
                assert!(
                    plan.runs
                        .iter()
                        .all(|r| r.config.descriptor.signature_depth == Some(2))
                );
            }
            // Generation overrides on the command line apply to every run.
            let short = StudyPlan::load(&dir.join(file), &["generations=2".into()]).unwrap();
            assert!(
                short.runs.iter().all(|r| r.config.generations == 2),
                "{file}"
            );
        }
        // DNS against CVT-MAP-Elites: half the runs each, N = 200 and k = 5.
        let plan = StudyPlan::load(&dir.join("dns.toml"), &[]).unwrap();
        assert_eq!(plan.runs.len(), 80);
        let dns: Vec<_> = plan
            .runs
            .iter()
            .filter(|r| r.config.archive.kind == crate::config::ArchiveKind::Dns)
            .collect();
        assert_eq!(dns.len(), 40);
        assert!(dns.iter().all(|r| r.config.dns.params().population == 200
            && r.config.dns.params().k == 5
            && r.config.generations == 2000));
    }

    #[test]
    fn an_axis_may_range_over_the_values_of_one_key() {
        let text = "name = \"x\"\nseeds = [0]\nset = { \"env.name\" = \"square_maze\", \"archive.cvt_samples\" = 100, \"archive.cells\" = 10 }\n[axis.size]\nkey = \"env.maze_size\"\nvalues = [6, 8]\n[axis.maze]\nkey = \"env.maze_seed\"\nvalues = { from = 3, to = 6 }\n";
        let plan = parse(text, &[]).unwrap();
        assert_eq!(plan.runs.len(), 6);
        let r = &plan.runs[5];
        assert_eq!(describe(&r.labels), "size=8, maze=5");
        assert_eq!(
            (r.config.env.maze_size, r.config.env.maze_seed),
            (Some(8), Some(5))
        );
        let bad = text.replace("from = 3, to = 6", "from = 3, to = 3");
        assert!(error(&bad, &[]).contains("axis.maze: values"));
        let seed = text.replace("key = \"env.maze_seed\"", "key = \"seed\"");
        assert!(error(&seed, &[]).contains("may not set the seed"));
    }

    #[test]
    fn an_axis_value_may_replace_the_base_config() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("maze.toml"),
            "[env]\nname = \"square_maze\"\n[archive]\ncells = 12\ncvt_samples = 100\n",
        )
        .unwrap();
        let text = "name = \"x\"\nseeds = [0]\n[[axis.env]]\nlabel = \"Maze\"\nconfig = \"maze.toml\"\n[[axis.env]]\nlabel = \"Point\"\nset = { \"archive.cells\" = 11, \"archive.cvt_samples\" = 100 }\n";
        let plan = StudyPlan::parse(text, "p", dir.path(), &[]).unwrap();
        assert_eq!(plan.runs[0].config.env.name, "square_maze");
        assert_eq!(plan.runs[0].config.archive.cells, 12);
        assert_eq!(plan.runs[1].config.env.name, "point_maze");
        // Two axes both replacing the base are refused.
        let two = format!("{text}[[axis.other]]\nlabel = \"o\"\nconfig = \"maze.toml\"\n");
        let e = StudyPlan::parse(&two, "p", dir.path(), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("at most one axis value"), "{e}");
    }
}
