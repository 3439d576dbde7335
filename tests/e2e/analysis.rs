//! End-to-end test of `elites analyze`: a small CartPole CVT-MAP-Elites run, 12 of its
//! elites as a population, every subcommand, every output file parsed, and the same
//! bytes with one and with two threads.

use crate::harness::{Sandbox, elites};
use anyhow::{Context, ensure};
use std::path::Path;

/// A CartPole run small enough for CI: a few generations of a small archive.
const CART_POLE: &str = r#"
seed = 5
generations = 12

[env]
name = "cart_pole"
episode_length = 200

[policy]
hidden = [8, 8]

[descriptor]
kind = "occupancy_l1"
occupancy_centroids = 64
occupancy_cvt_samples = 4000

[archive]
cells = 120
cvt_samples = 4000

[emitter]
batch_size = 64
initial_batch = 64
"#;

/// Runs `elites ARGS` in `dir` and fails with its stderr unless it exits 0.
fn ok(args: &[&str], dir: &Path) -> anyhow::Result<String> {
    let out = elites(args, dir)?;
    ensure!(
        out.code == Some(0),
        "elites {} failed ({:?}): {}",
        args.join(" "),
        out.code,
        out.stderr
    );
    Ok(out.stdout)
}

fn json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{} missing", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))
}

/// Rows of a headerless numeric CSV.
fn numbers(path: &Path) -> anyhow::Result<Vec<Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{} missing", path.display()))?;
    text.lines()
        .map(|l| {
            l.split(',')
                .map(|v| {
                    v.parse::<f64>()
                        .with_context(|| format!("`{v}` in {}", path.display()))
                })
                .collect()
        })
        .collect()
}

fn svg(path: &Path) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{} missing", path.display()))?;
    ensure!(
        text.contains("<svg") && text.contains("</svg>"),
        "{} is not SVG",
        path.display()
    );
    Ok(())
}

/// Every analysis of 12 elites, with `threads` threads, into `out`.
fn analyse(dir: &Path, out: &str, threads: &str) -> anyhow::Result<()> {
    let pop = ["--db", "cp.sqlite", "--top", "12"];
    let t = ["--threads", threads];
    for metric in [
        "snapshots:20",
        "last",
        "signature:3",
        "ot",
        "dtw",
        "fastdtw:1",
        "occupancy_l1",
        "occupancy_sinkhorn",
    ] {
        let d = format!("{out}/distances_{}", metric.replace(':', "_"));
        let mut args = vec!["analyze", "distances", "--metric", metric];
        args.extend(pop);
        args.extend(["--episodes", "4", "--aggregate", "2", "--out", &d]);
        args.extend(t);
        ok(&args, dir)?;
        let base = dir.join(&d);
        let m = numbers(&base.join("distances.csv"))?;
        ensure!(
            m.len() == 24 && m.iter().all(|r| r.len() == 24),
            "{metric}: not 24 x 24"
        );
        for (i, row) in m.iter().enumerate() {
            ensure!(row[i] == 0.0, "{metric}: diagonal");
            for (j, v) in row.iter().enumerate() {
                ensure!(
                    *v == m[j][i] && *v >= 0.0,
                    "{metric}: not a distance matrix"
                );
            }
        }
        ensure!(numbers(&base.join("policy_distances.csv"))?.len() == 12);
        ensure!(std::fs::metadata(base.join("distances.npy"))?.len() > 24 * 24 * 8);
        let summary = json(&base.join("distances.json"))?;
        ensure!(summary["averages"]["different_policies_same_seeds"]["pairs"] == 66 * 2);
        svg(&base.join("distances.svg"))?;
    }
    let ot = format!("{out}/distances_ot");
    ok(
        &[
            "analyze",
            "mds",
            "--matrix",
            &format!("{ot}/distances.npy"),
            "--labels",
            &format!("{ot}/samples.csv"),
            "--out",
            &format!("{out}/mds"),
            "--threads",
            threads,
        ],
        dir,
    )?;
    let e = numbers(&dir.join(format!("{out}/mds/embedding.csv")))?;
    ensure!(
        e.len() == 24 && e.iter().all(|r| r.len() == 2),
        "embedding shape"
    );
    let stress = json(&dir.join(format!("{out}/mds/stress.json")))?;
    let s = stress["normalized_stress"]
        .as_f64()
        .context("normalized_stress")?;
    let s1 = stress["stress1"].as_f64().context("stress1")?;
    ensure!((s1 * s1 - s).abs() < 1e-12 && stress["band"].is_string());
    svg(&dir.join(format!("{out}/mds/mds.svg")))?;

    let mut args = vec!["analyze", "robustness", "--out"];
    let rb = format!("{out}/robustness");
    args.push(&rb);
    args.extend(pop);
    args.extend(t);
    ok(&args, dir)?;
    let r = json(&dir.join(format!("{rb}/robustness.json")))?;
    let scores = r["policies"].as_array().context("policies")?;
    ensure!(scores.len() == 12);
    let joint = r["joint_robustness"].as_f64().context("joint")?;
    for p in scores {
        let score = p["score"].as_f64().context("score")?;
        ensure!(
            (0.0..=joint).contains(&score),
            "a policy above the joint score"
        );
    }
    ensure!(joint <= 400.0 * 500.0);
    svg(&dir.join(format!("{rb}/robustness.svg")))?;
    svg(&dir.join(format!("{rb}/robustness_11.svg")))?;

    let fps = format!("{out}/fps");
    let mut args = vec![
        "analyze",
        "fps",
        "--metric",
        "signature:3",
        "--episodes",
        "4",
        "--size",
        "4",
        "--random",
        "100",
        "--out",
        &fps,
    ];
    args.extend(pop);
    args.extend(t);
    ok(&args, dir)?;
    let f = json(&dir.join(format!("{fps}/fps.json")))?;
    let order = f["order"].as_array().context("order")?;
    ensure!(order.len() == 4 && f["radii"][0].is_null() && f["radii"][3].is_number());
    let table = std::fs::read_to_string(dir.join(format!("{fps}/fps.csv")))?;
    ensure!(table.contains("FPS,4,") && table.contains("full population,12,"));
    svg(&dir.join(format!("{fps}/fps.svg")))?;

    let sep = format!("{out}/separation");
    let mut args = vec![
        "analyze",
        "separation",
        "--metrics",
        "last,ot",
        "--aggregates",
        "1,2",
        "--samples",
        "3",
        "--out",
        &sep,
    ];
    args.extend(["--db", "cp.sqlite", "--top", "5"]);
    args.extend(t);
    ok(&args, dir)?;
    let table = json(&dir.join(format!("{sep}/separation.json")))?;
    ensure!(table["table"].as_array().map(Vec::len) == Some(4));
    let pairs = std::fs::read_to_string(dir.join(format!("{sep}/separation.csv")))?;
    ensure!(
        pairs.lines().count() == 1 + 4 * 10,
        "one row per pair, metric and aggregate"
    );
    svg(&dir.join(format!("{sep}/separation.svg")))?;

    let cmp = format!("{out}/compare");
    ok(
        &[
            "analyze",
            "compare",
            "--csv",
            &format!("{sep}/separation.csv"),
            "--group",
            "metric",
            "--value",
            "normalized_stress",
            "--out",
            &cmp,
        ],
        dir,
    )?;
    ensure!(
        json(&dir.join(format!("{cmp}/compare.json")))?["groups"]
            .as_array()
            .map(Vec::len)
            == Some(2)
    );
    svg(&dir.join(format!("{cmp}/compare.svg")))?;
    Ok(())
}

/// Every file under `dir`, relative path and bytes, sorted.
fn files(dir: &Path) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d)? {
            let p = entry?.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let name = p.strip_prefix(dir)?.display().to_string();
                out.push((name, std::fs::read(&p)?));
            }
        }
    }
    out.sort();
    Ok(out)
}

pub fn every_analysis_of_a_cart_pole_population_with_one_and_two_threads() -> anyhow::Result<()> {
    let sb = Sandbox::new(CART_POLE)?;
    let dir = sb.path("");
    ok(
        &[
            "run",
            "--config",
            "config.toml",
            "--db",
            "cp.sqlite",
            "--quiet",
        ],
        &dir,
    )?;
    analyse(&dir, "one", "1")?;
    analyse(&dir, "two", "2")?;
    let (one, two) = (files(&dir.join("one"))?, files(&dir.join("two"))?);
    ensure!(
        one.len() == two.len() && one.len() > 40,
        "{} and {} files",
        one.len(),
        two.len()
    );
    for ((a, x), (b, y)) in one.iter().zip(&two) {
        // compare.json names its input file, which is under `one/` or `two/`.
        ensure!(a == b, "{a} and {b}");
        ensure!(
            x == y || a.ends_with("compare.json"),
            "{a} differs between one and two threads"
        );
    }
    // Bad requests name what is wrong and write nothing.
    let out = elites(
        &[
            "analyze",
            "distances",
            "--db",
            "cp.sqlite",
            "--metric",
            "wasserstein",
            "--out",
            "bad",
        ],
        &dir,
    )?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("unknown metric `wasserstein`"),
        "{}",
        out.stderr
    );
    let out = elites(
        &[
            "analyze",
            "distances",
            "--db",
            "cp.sqlite",
            "--top",
            "9999",
            "--metric",
            "last",
            "--out",
            "bad",
        ],
        &dir,
    )?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("fewer than --top 9999"),
        "{}",
        out.stderr
    );
    ensure!(
        !dir.join("bad").exists(),
        "a failed analysis wrote its directory"
    );
    Ok(())
}
