//! `elites status`, `elites runs` and `elites config`: a run's status, live over gRPC or
//! from the database, the list of a database's runs, and a configuration resolved.

use super::{RunsArgs, StatusArgs};
use crate::config::RunConfig;
use crate::driver::unix_ms;
use crate::status::{StatusReport, report_from_summary};
use crate::storage::Store;
use anyhow::{Context, bail};
use elites_proto::v1 as pb;
use elites_proto::v1::status_service_client::StatusServiceClient;
use std::process::ExitCode;

pub(super) async fn status(a: StatusArgs) -> anyhow::Result<ExitCode> {
    let report = if let Some(addr) = a.source.addr {
        let mut client = StatusServiceClient::connect(addr.clone())
            .await
            .with_context(|| format!("cannot reach the coordinator at {addr}"))?;
        let reply = client
            .get_run_status(pb::GetRunStatusRequest {
                run_id: a.run.clone().unwrap_or_default(),
            })
            .await
            .map_err(|s| anyhow::anyhow!("{}", s.message()))?;
        StatusReport::from(reply.into_inner())
    } else if let Some(db) = a.source.db {
        let store = Store::open_existing(&db).await?;
        let summary = match a.run {
            Some(run) => store.run_summary(&run).await?,
            None => match store.list_runs().await?.pop() {
                Some(s) => s,
                None => bail!("{} holds no run yet", db.display()),
            },
        };
        store.close().await;
        if a.config {
            let origin = format!("config stored with run {}", summary.run_id);
            return config(
                &RunConfig::parse_stored(&summary.config_toml, &origin, &[])?,
                a.json,
            );
        }
        report_from_summary(&summary, unix_ms())
    } else {
        bail!("give --addr URL or --db FILE");
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.render());
    }
    Ok(ExitCode::SUCCESS)
}

pub(super) async fn runs(a: RunsArgs) -> anyhow::Result<ExitCode> {
    let store = Store::open_existing(&a.db).await?;
    let summaries = store.list_runs().await?;
    let studies = store.run_studies().await?;
    store.close().await;
    let now = unix_ms();
    let reports: Vec<StatusReport> = summaries
        .iter()
        .map(|s| report_from_summary(s, now))
        .collect();
    if a.json {
        // Each status, with the study the run belongs to and its axis labels (null and {}
        // for runs outside studies).
        let mut out = Vec::with_capacity(reports.len());
        for r in &reports {
            let mut value = serde_json::to_value(r)?;
            if let serde_json::Value::Object(map) = &mut value {
                let study = studies.get(&r.run_id);
                map.insert(
                    "study_id".into(),
                    study.map_or(serde_json::Value::Null, |s| s.study_id.clone().into()),
                );
                let labels: serde_json::Map<String, serde_json::Value> = study
                    .map(|s| {
                        s.labels
                            .iter()
                            .map(|(axis, label)| (axis.clone(), label.clone().into()))
                            .collect()
                    })
                    .unwrap_or_default();
                map.insert("labels".into(), serde_json::Value::Object(labels));
            }
            out.push(value);
        }
        println!("{}", serde_json::to_string(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    if reports.is_empty() {
        println!("no runs in {}", a.db.display());
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<14} {:<12} {:<14} {:>12} {:>9} {:>12} {:>12}  environment/descriptor",
        "run", "state", "generation", "evaluations", "coverage", "qd score", "max fitness"
    );
    for r in reports {
        let generation = format!(
            "{}/{}",
            r.generation
                .map_or_else(|| "-".into(), |g| (g + 1).to_string()),
            r.generations_total
        );
        println!(
            "{:<14} {:<12} {:<14} {:>12} {:>9} {:>12.2} {:>12}  {}/{}",
            r.run_id,
            r.state,
            generation,
            r.evaluations,
            super::percent(r.coverage, 2),
            r.qd_score,
            r.max_fitness
                .map_or_else(|| "-".into(), |m| format!("{m:.4}")),
            r.environment,
            r.descriptor
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Prints `config` resolved, with its derived sizes: TOML, or JSON with `json`.
pub(super) fn config(config: &RunConfig, json: bool) -> anyhow::Result<ExitCode> {
    let resolved = config.resolved()?;
    if json {
        println!("{}", resolved.to_json()?);
    } else {
        print!("{}", resolved.to_toml()?);
    }
    Ok(ExitCode::SUCCESS)
}
