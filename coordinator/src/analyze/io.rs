//! The files of `elites analyze`: matrices and point sets read from CSV (no header, one
//! row per line) or `.npy` by extension, and written as both; JSON and SVG outputs.

use crate::rollout::write_atomically;
use anyhow::{Context, bail};
use npyz::WriterBuilder;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Reads a 2-D array of numbers: `.npy` (a 2-D float or integer array) or CSV (no
/// header, comma-separated numbers, one row per line; rows of equal length).
pub fn read_rows(path: &Path) -> anyhow::Result<Vec<Vec<f64>>> {
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let bytes = std::fs::read(path).with_context(|| format!("cannot read `{}`", path.display()))?;
    let rows = if is_npy {
        npy_rows(&bytes)
    } else {
        csv_rows(&bytes)
    };
    rows.with_context(|| format!("`{}`", path.display()))
}

fn csv_rows(bytes: &[u8]) -> anyhow::Result<Vec<Vec<f64>>> {
    let text = std::str::from_utf8(bytes).context("is not UTF-8 text")?;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let row = line
            .split(',')
            .enumerate()
            .map(|(j, v)| {
                v.trim().parse::<f64>().map_err(|_| {
                    anyhow::anyhow!(
                        "line {}, column {}: `{}` is not a number (CSV without a header, \
                         one row per line)",
                        i + 1,
                        j + 1,
                        v.trim()
                    )
                })
            })
            .collect::<anyhow::Result<Vec<f64>>>()?;
        if let Some(first) = rows.first()
            && first.len() != row.len()
        {
            bail!(
                "line {} has {} values, the first row {}",
                i + 1,
                row.len(),
                first.len()
            );
        }
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("holds no rows");
    }
    Ok(rows)
}

fn npy_rows(bytes: &[u8]) -> anyhow::Result<Vec<Vec<f64>>> {
    let npy = npyz::NpyFile::new(bytes).context("is not an NPY file")?;
    let shape: Vec<u64> = npy.shape().to_vec();
    let [rows, cols] = shape[..] else {
        bail!("has shape {shape:?}; a 2-D array is expected");
    };
    if npy.order() != npyz::Order::C {
        bail!("is in Fortran order; save it in C order (numpy's default)");
    }
    let data = super::recorded::npy_numbers(npy)?;
    let cols = cols as usize;
    if rows == 0 || cols == 0 {
        bail!("is empty");
    }
    Ok(data.chunks_exact(cols).map(<[f64]>::to_vec).collect())
}

/// Writes `rows` as CSV (no header; shortest round-trip decimal form).
pub fn write_csv_rows(path: &Path, rows: &[Vec<f64>]) -> anyhow::Result<()> {
    let mut text = String::new();
    for row in rows {
        let line: Vec<String> = row.iter().map(|v| format!("{v:?}")).collect();
        text.push_str(&line.join(","));
        text.push('\n');
    }
    Ok(write_atomically(path, text.as_bytes())?)
}

/// Writes an `n × m` row-major `f64` array as `.npy`.
pub fn write_npy(path: &Path, rows: usize, cols: usize, data: &[f64]) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    {
        let mut writer = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(&[rows as u64, cols as u64])
            .writer(&mut bytes)
            .begin_nd()
            .context("cannot encode NPY")?;
        writer
            .extend(data.iter().copied())
            .context("cannot encode NPY")?;
        writer.finish().context("cannot encode NPY")?;
    }
    Ok(write_atomically(path, &bytes)?)
}

/// Writes `value` as pretty JSON.
pub fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let json = serde_json::to_vec_pretty(value).context("cannot encode JSON")?;
    Ok(write_atomically(path, &json)?)
}

/// Writes text (CSV tables, SVG).
pub fn write_text(path: &Path, text: &str) -> anyhow::Result<()> {
    Ok(write_atomically(path, text.as_bytes())?)
}

/// Creates `dir` (and its parents) if missing, and returns a joiner of file names in it.
pub fn output_dir(dir: &Path) -> anyhow::Result<impl Fn(&str) -> PathBuf + '_> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    Ok(move |name: &str| dir.join(name))
}
