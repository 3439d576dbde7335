//! End-to-end tests of the gRPC services as clients see them: live status queries, and
//! results that a worker forges or garbles being rejected.

use super::*;

pub fn status_over_grpc() -> anyhow::Result<()> {
    let served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    wait_generation(&served.db(), &served.sb.path(""), 1, LONG)?;
    let out = elites(
        &["status", "--addr", &served.addr, "--json"],
        &served.sb.path(""),
    )?;
    ensure!(out.code == Some(0), "status --addr failed: {}", out.stderr);
    let s: serde_json::Value = serde_json::from_str(out.stdout.trim())?;
    for key in [
        "run_id",
        "state",
        "generation",
        "generations_total",
        "coverage",
        "qd_score",
        "max_fitness",
        "solved",
        "archive_digest",
    ] {
        ensure!(s.get(key).is_some(), "key {key} missing from {s}");
    }
    ensure!(s["state"] == "running");
    ensure!(s["connected_workers"].as_u64() == Some(1), "{s}");
    // PointMaze projects onto its final positions: the four projected figures are numbers.
    for key in [
        "projected_coverage",
        "projected_qd_score",
        "accumulated_projected_coverage",
        "accumulated_projected_qd_score",
    ] {
        ensure!(s[key].is_f64(), "key {key} is not a number in {s}");
    }
    ensure!(s["solved"].is_boolean());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        use elites_proto::v1 as pb;
        let channel = tonic::transport::Endpoint::from_shared(served.addr.clone())?
            .connect()
            .await?;
        let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
        let h = health
            .check(tonic_health::pb::HealthCheckRequest {
                service: "elites.v1.WorkerService".into(),
            })
            .await?
            .into_inner();
        ensure!(h.status == tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
        use tonic_reflection::pb::v1::{
            ServerReflectionRequest, server_reflection_client::ServerReflectionClient,
            server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
        };
        let mut reflection = ServerReflectionClient::new(channel.clone());
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut replies = reflection
            .server_reflection_info(tokio_stream::iter(vec![request]))
            .await?
            .into_inner();
        let reply = replies.message().await?.context("no reflection reply")?;
        let Some(MessageResponse::ListServicesResponse(list)) = reply.message_response else {
            bail!("unexpected reflection reply");
        };
        let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
        for wanted in [
            "elites.v1.WorkerService",
            "elites.v1.StatusService",
            "grpc.health.v1.Health",
        ] {
            ensure!(
                names.iter().any(|n| n == wanted),
                "reflection lists {names:?}, not {wanted}"
            );
        }
        let mut status = pb::status_service_client::StatusServiceClient::new(channel);
        let st = status
            .get_run_status(pb::GetRunStatusRequest::default())
            .await?
            .into_inner();
        match (st.projected_coverage, st.accumulated_projected_coverage) {
            (Some(p), Some(a)) => ensure!(0.0 < p && p <= a, "projected {p}, accumulated {a}"),
            other => bail!("projected coverage missing from the gRPC status: {other:?}"),
        }
        let mut stream = status
            .stream_elites(pb::StreamElitesRequest {
                run_id: st.run_id.clone(),
                include_genome: true,
            })
            .await?
            .into_inner();
        let mut n = 0u64;
        let mut first_cell = None;
        while let Some(e) = stream.message().await? {
            ensure!(!e.genome.is_empty() && !e.descriptor.is_empty());
            ensure!(
                e.projected.len() == 8,
                "φ′ of cell {}: {:?}",
                e.cell,
                e.projected
            );
            first_cell.get_or_insert(e.cell);
            n += 1;
        }
        ensure!(n > 0, "no elites streamed");
        let cell = first_cell.context("no cell")?;
        let e = status
            .get_elite(pb::GetEliteRequest {
                run_id: st.run_id.clone(),
                cell,
            })
            .await?
            .into_inner();
        ensure!(e.cell == cell && !e.genome.is_empty());
        let missing = status
            .get_run_status(pb::GetRunStatusRequest {
                run_id: "nope".into(),
            })
            .await;
        ensure!(matches!(missing, Err(s) if s.code() == tonic::Code::NotFound));
        Ok::<_, anyhow::Error>(())
    })?;
    let runs = elites(
        &["runs", "--db", &served.db().display().to_string()],
        &served.sb.path(""),
    )?;
    ensure!(
        runs.code == Some(0) && runs.stdout.contains("point_maze"),
        "{}",
        runs.stdout
    );
    Ok(())
}

pub fn bad_results_are_rejected() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let served = Served::start(&[])?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        use elites_proto::v1::{self as pb, worker_service_client::WorkerServiceClient};
        use elites_proto::{PROTOCOL_VERSION, f32s_to_bytes};
        let mut c = WorkerServiceClient::connect(served.addr.clone()).await?;
        let wrong = c
            .register(pb::RegisterRequest {
                protocol_version: PROTOCOL_VERSION + 1,
                ..Default::default()
            })
            .await;
        ensure!(matches!(wrong, Err(s) if s.code() == tonic::Code::FailedPrecondition));
        let id = c
            .register(pb::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                hostname: "prober".into(),
                threads: 1,
            })
            .await?
            .into_inner()
            .worker_id;
        let task = loop {
            let reply = c
                .poll_work(pb::PollRequest {
                    worker_id: id,
                    protocol_version: PROTOCOL_VERSION,
                    free_slots: 1,
                })
                .await?
                .into_inner();
            if let Some(t) = reply.tasks.into_iter().next() {
                break t;
            }
        };
        let spec = c
            .get_evaluation_spec(pb::GetEvaluationSpecRequest {
                spec_hash: task.spec_hash.clone(),
            })
            .await?
            .into_inner();
        let dim = spec.occupancy_centroids.len() / 4 / spec.occupancy_dim.max(1) as usize;
        let report =
            |fitness: f32, descriptor: Vec<f32>, run: &str, index: u32| pb::ReportRequest {
                worker_id: id,
                protocol_version: PROTOCOL_VERSION,
                results: vec![pb::TaskResult {
                    run_id: run.to_string(),
                    generation: task.generation,
                    index,
                    attempt: task.attempt,
                    outcome: Some(pb::task_result::Outcome::Evaluation(pb::Evaluation {
                        fitness,
                        descriptor: f32s_to_bytes(&descriptor),
                        projected: Vec::new(),
                        reached_goal: Some(false),
                        steps: 1,
                        transitions: Vec::new(),
                    })),
                }],
            };
        let cases = [
            (
                "wrong dimensions",
                report(-1.0, vec![0.5; dim + 1], &task.run_id, task.index),
                tonic::Code::InvalidArgument,
            ),
            (
                "NaN fitness",
                report(f32::NAN, vec![0.0; dim], &task.run_id, task.index),
                tonic::Code::InvalidArgument,
            ),
            (
                "NaN descriptor",
                report(-1.0, vec![f32::NAN; dim], &task.run_id, task.index),
                tonic::Code::InvalidArgument,
            ),
            (
                "unknown task",
                report(-1.0, vec![0.0; dim], &task.run_id, 10_000),
                tonic::Code::NotFound,
            ),
            (
                "unknown run",
                report(-1.0, vec![0.0; dim], "no-such-run", task.index),
                tonic::Code::NotFound,
            ),
        ];
        for (what, request, code) in cases {
            match c.report_results(request).await {
                Err(s) if s.code() == code => {}
                other => bail!("{what}: expected {code:?}, got {other:?}"),
            }
        }
        Ok(())
    })?;
    // Real workers finish the run; the rejected results changed nothing.
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 1)?;
    let digest = served.finish()?;
    ensure!(
        digest == reference,
        "after bad results: {digest}, reference {reference}"
    );
    Ok(())
}
