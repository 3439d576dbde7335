//! Episodes recorded by any tool, read from JSON or NPZ (the formats are in the README).
//!
//! JSON: one episode object `{"observations": [[…], …], "actions": [[…], …]}` (what
//! `elites rollout` writes, whose other keys are ignored), an array of them, or
//! `{"label": "…", "episodes": [ … ]}`. NPZ (`numpy.savez` or `savez_compressed`):
//! `observations` of shape `(T + 1, ds)` and `actions` `(T, da)` for one episode, or
//! `(E, T + 1, ds)` and `(E, T, da)` for `E` episodes padded to a common `T`, with
//! `lengths` `(E,)` giving each episode's steps. `observations` holds `s_0 … s_T`; with
//! only `T` rows (no state after the last action) the last row stands for `s_T`.

use anyhow::{Context, bail};
use elites_common::rollout::Episode;
use serde::Deserialize;
use std::io::Read;
use std::path::Path;

/// The episodes of one recorded policy.
#[derive(Debug, Clone)]
pub struct RecordedFile {
    /// The file's own label, if it names one.
    pub label: Option<String>,
    /// The episodes, in file order.
    pub episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct JsonEpisode {
    observations: Vec<Vec<f32>>,
    actions: Vec<Vec<f32>>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum JsonFile {
    Labelled {
        label: Option<String>,
        episodes: Vec<JsonEpisode>,
    },
    One(JsonEpisode),
    Many(Vec<JsonEpisode>),
}

/// Reads a recorded file, by extension: `.npz`, otherwise JSON.
pub fn read(path: &Path) -> anyhow::Result<RecordedFile> {
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let file = if is_npz {
        read_npz(path)
    } else {
        read_json(path)
    };
    let file = file.with_context(|| format!("recorded episodes `{}`", path.display()))?;
    if file.episodes.is_empty() {
        bail!("`{}` holds no episode", path.display());
    }
    Ok(file)
}

fn read_json(path: &Path) -> anyhow::Result<RecordedFile> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read `{}`", path.display()))?;
    let parsed: JsonFile = serde_json::from_slice(&bytes).context(
        "is not an episode object with `observations` and `actions`, an array of them, or \
         {\"label\": …, \"episodes\": […]}",
    )?;
    let (label, episodes) = match parsed {
        JsonFile::Labelled { label, episodes } => (label, episodes),
        JsonFile::One(e) => (None, vec![e]),
        JsonFile::Many(es) => (None, es),
    };
    let episodes = episodes
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let rows = |v: &[Vec<f32>], what: &str| -> anyhow::Result<(usize, Vec<f32>)> {
                let dim = v.first().map_or(0, Vec::len);
                if let Some(bad) = v.iter().position(|r| r.len() != dim) {
                    bail!(
                        "episode {i}: row {bad} of `{what}` has {} values, row 0 {dim}",
                        v[bad].len()
                    );
                }
                Ok((dim, v.concat()))
            };
            let (ds, obs) = rows(&e.observations, "observations")?;
            let (da, act) = rows(&e.actions, "actions")?;
            episode(obs, ds, act, da, e.actions.len()).with_context(|| format!("episode {i}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(RecordedFile { label, episodes })
}

/// An episode of `steps` steps from flat observations (`steps + 1` or `steps` rows of
/// `ds`) and actions (`steps` rows of `da`).
fn episode(
    mut observations: Vec<f32>,
    ds: usize,
    mut actions: Vec<f32>,
    da: usize,
    steps: usize,
) -> anyhow::Result<Episode> {
    if steps == 0 {
        bail!("has no steps");
    }
    if ds == 0 || da == 0 {
        bail!("has observations or actions of no values");
    }
    if actions.len() != steps * da {
        bail!(
            "has {} action values, not {steps} rows of {da}",
            actions.len()
        );
    }
    let rows = observations.len() / ds;
    if !observations.len().is_multiple_of(ds) || !(rows == steps || rows == steps + 1) {
        bail!(
            "has {} observation rows for {steps} actions; expected {} (s_0 … s_T) or {steps}",
            rows,
            steps + 1
        );
    }
    if let Some(i) = observations
        .iter()
        .chain(&actions)
        .position(|v| !v.is_finite())
    {
        bail!("holds a value that is not finite (at flat position {i})");
    }
    let final_observation = if rows == steps + 1 {
        observations.split_off(steps * ds)
    } else {
        observations[(steps - 1) * ds..].to_vec()
    };
    actions.truncate(steps * da);
    Ok(Episode {
        obs_dim: ds,
        action_dim: da,
        feet: 0,
        observations,
        actions,
        rewards: vec![0.0; steps],
        dones: vec![false; steps],
        feet_contact: Vec::new(),
        final_observation,
        final_position: None,
        last_step_position: None,
        reached_goal: None,
    })
}

/// One array of an NPZ archive, as `f64`, with its shape.
struct Array {
    shape: Vec<usize>,
    data: Vec<f64>,
}

fn read_npz(path: &Path) -> anyhow::Result<RecordedFile> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open `{}`", path.display()))?;
    let mut archive = zip::ZipArchive::new(file).context("is not an NPZ (ZIP) archive")?;
    let mut array = |name: &str| -> anyhow::Result<Option<Array>> {
        let mut member = match archive.by_name(&format!("{name}.npy")) {
            Ok(m) => m,
            Err(zip::result::ZipError::FileNotFound) => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("array `{name}`")),
        };
        let mut bytes = Vec::new();
        member
            .read_to_end(&mut bytes)
            .with_context(|| format!("cannot read array `{name}`"))?;
        let npy =
            npyz::NpyFile::new(&bytes[..]).with_context(|| format!("array `{name}` is not NPY"))?;
        let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
        let data = npy_numbers(npy).with_context(|| format!("array `{name}`"))?;
        Ok(Some(Array { shape, data }))
    };
    let observations = array("observations")?.context("has no `observations` array")?;
    let actions = array("actions")?.context("has no `actions` array")?;
    let lengths = array("lengths")?;
    let to_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    match (observations.shape.as_slice(), actions.shape.as_slice()) {
        ([rows, ds], [steps, da]) => {
            let e = episode(
                to_f32(&observations.data),
                *ds,
                to_f32(&actions.data),
                *da,
                *steps,
            )
            .with_context(|| format!("observations {rows} x {ds}, actions {steps} x {da}"))?;
            Ok(RecordedFile {
                label: None,
                episodes: vec![e],
            })
        }
        ([e_obs, rows, ds], [e_act, steps, da]) => {
            if e_obs != e_act {
                bail!("`observations` has {e_obs} episodes, `actions` {e_act}");
            }
            let lengths: Vec<usize> = match lengths {
                None => vec![*steps; *e_act],
                Some(l) => {
                    if l.shape != [*e_act] {
                        bail!("`lengths` has shape {:?}, not ({e_act},)", l.shape);
                    }
                    l.data
                        .iter()
                        .map(|&v| {
                            if v >= 1.0 && v.fract() == 0.0 && v as usize <= *steps {
                                Ok(v as usize)
                            } else {
                                bail!("`lengths` holds {v}; lengths are integers from 1 to {steps}")
                            }
                        })
                        .collect::<anyhow::Result<_>>()?
                }
            };
            let padded_rows = *rows;
            let episodes = lengths
                .iter()
                .enumerate()
                .map(|(i, &len)| {
                    let obs_rows = if padded_rows == *steps + 1 {
                        len + 1
                    } else {
                        len
                    };
                    let o = &observations.data[i * padded_rows * ds..][..obs_rows * ds];
                    let a = &actions.data[i * steps * da..][..len * da];
                    episode(to_f32(o), *ds, to_f32(a), *da, len)
                        .with_context(|| format!("episode {i}"))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Ok(RecordedFile {
                label: None,
                episodes,
            })
        }
        (o, a) => bail!(
            "`observations` has shape {o:?} and `actions` {a:?}; expected (T+1, ds) and (T, da), \
             or (E, T+1, ds) and (E, T, da)"
        ),
    }
}

/// The values of a numeric NPY array as `f64` (floats and integers of any width).
pub(super) fn npy_numbers(npy: npyz::NpyFile<&[u8]>) -> anyhow::Result<Vec<f64>> {
    use npyz::{DType, TypeChar};
    let DType::Plain(ty) = npy.dtype() else {
        bail!("is not a plain numeric array");
    };
    let collect = |r: Result<Vec<f64>, std::io::Error>| r.context("cannot decode the values");
    match (ty.type_char(), ty.size_field()) {
        (TypeChar::Float, 4) => collect(
            npy.into_vec::<f32>()
                .map(|v| v.into_iter().map(f64::from).collect()),
        ),
        (TypeChar::Float, 8) => collect(npy.into_vec::<f64>()),
        (TypeChar::Int, 4) => collect(
            npy.into_vec::<i32>()
                .map(|v| v.into_iter().map(f64::from).collect()),
        ),
        (TypeChar::Int, 8) => collect(
            npy.into_vec::<i64>()
                .map(|v| v.into_iter().map(|x| x as f64).collect()),
        ),
        (TypeChar::Uint, 4) => collect(
            npy.into_vec::<u32>()
                .map(|v| v.into_iter().map(f64::from).collect()),
        ),
        (TypeChar::Uint, 8) => collect(
            npy.into_vec::<u64>()
                .map(|v| v.into_iter().map(|x| x as f64).collect()),
        ),
        (c, s) => bail!("has element type {c:?} of {s} bytes; expected float32/64 or int32/64"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npyz::WriterBuilder;
    use std::io::Write;

    fn npy(shape: &[u64], data: &[f64]) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        w.extend(data.iter().copied()).unwrap();
        w.finish().unwrap();
        bytes
    }

    fn npz(path: &Path, arrays: &[(&str, Vec<u8>)], method: zip::CompressionMethod) {
        let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
        let options = zip::write::SimpleFileOptions::default().compression_method(method);
        for (name, bytes) in arrays {
            z.start_file(format!("{name}.npy"), options).unwrap();
            z.write_all(bytes).unwrap();
        }
        z.finish().unwrap();
    }

    #[test]
    fn npz_recordings_of_one_or_several_padded_episodes_read_back() {
        let dir = tempfile::tempdir().unwrap();
        // One episode: 3 steps, states of 2 values, actions of 1.
        let one = dir.path().join("one.npz");
        let obs: Vec<f64> = (0..8).map(f64::from).collect();
        npz(
            &one,
            &[
                ("observations", npy(&[4, 2], &obs)),
                ("actions", npy(&[3, 1], &[0.5, -0.5, 1.0])),
            ],
            zip::CompressionMethod::Stored,
        );
        let f = read(&one).unwrap();
        assert_eq!(f.episodes.len(), 1);
        let e = &f.episodes[0];
        assert_eq!((e.len(), e.obs_dim, e.action_dim), (3, 2, 1));
        assert_eq!(e.observations, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(e.final_observation, vec![6.0, 7.0]);
        // Two padded episodes of 3 and 2 steps, deflated as savez_compressed writes them.
        let two = dir.path().join("two.npz");
        let obs: Vec<f64> = (0..16).map(f64::from).collect();
        let act: Vec<f64> = (0..6).map(f64::from).collect();
        npz(
            &two,
            &[
                ("observations", npy(&[2, 4, 2], &obs)),
                ("actions", npy(&[2, 3, 1], &act)),
                ("lengths", npy(&[2], &[3.0, 2.0])),
            ],
            zip::CompressionMethod::Deflated,
        );
        let f = read(&two).unwrap();
        assert_eq!(f.episodes.len(), 2);
        assert_eq!(f.episodes[1].len(), 2);
        assert_eq!(f.episodes[1].observations, vec![8.0, 9.0, 10.0, 11.0]);
        assert_eq!(f.episodes[1].final_observation, vec![12.0, 13.0]);
        assert_eq!(f.episodes[1].actions, vec![3.0, 4.0]);
        // Bad lengths and a missing array are explained.
        let bad = dir.path().join("bad.npz");
        npz(
            &bad,
            &[
                ("observations", npy(&[2, 4, 2], &obs)),
                ("actions", npy(&[2, 3, 1], &act)),
                ("lengths", npy(&[2], &[3.0, 7.0])),
            ],
            zip::CompressionMethod::Stored,
        );
        let e = format!("{:#}", read(&bad).unwrap_err());
        assert!(e.contains("lengths"), "{e}");
        let missing = dir.path().join("missing.npz");
        npz(
            &missing,
            &[("observations", npy(&[4, 2], &obs[..8]))],
            zip::CompressionMethod::Stored,
        );
        let e = format!("{:#}", read(&missing).unwrap_err());
        assert!(e.contains("`actions`"), "{e}");
    }

    #[test]
    fn json_recordings_take_every_documented_shape() {
        let dir = tempfile::tempdir().unwrap();
        let episode = r#"{"observations": [[0, 1], [2, 3], [4, 5]], "actions": [[1], [-1]], "rewards": [1, 1]}"#;
        for (name, text, count, label) in [
            ("one.json", episode.to_owned(), 1, None),
            ("many.json", format!("[{episode}, {episode}]"), 2, None),
            (
                "labelled.json",
                format!(r#"{{"label": "PPO 0", "episodes": [{episode}]}}"#),
                1,
                Some("PPO 0"),
            ),
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            let f = read(&path).unwrap();
            assert_eq!(f.episodes.len(), count, "{name}");
            assert_eq!(f.label.as_deref(), label);
            assert_eq!(f.episodes[0].final_observation, vec![4.0, 5.0]);
        }
        let ragged = dir.path().join("ragged.json");
        std::fs::write(
            &ragged,
            r#"{"observations": [[0, 1], [2]], "actions": [[1]]}"#,
        )
        .unwrap();
        let e = format!("{:#}", read(&ragged).unwrap_err());
        assert!(e.contains("row 1"), "{e}");
    }
}
