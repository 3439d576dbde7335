//! End-to-end tests: real coordinator and worker processes on loopback, with faults
//! injected (SIGKILL, SIGSTOP, SIGINT, malformed results, foreign databases).
//!
//! Run with `cargo test -p elites-tests` (part of `cargo test --workspace`).

mod analysis;
mod harness;
mod prober;
mod reliability;
mod studies;

use anyhow::{Context, bail, ensure};
use harness::{
    AS_ELITES, AS_WORKER, Proc, Sandbox, elites, small_config, small_pga_config, status_db,
    wait_generation,
};
use libtest_mimic::{Arguments, Failed, Trial};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const GENERATIONS: u64 = 40;
const LONG: Duration = Duration::from_secs(180);

fn main() -> std::process::ExitCode {
    let mut args = std::env::args_os();
    let _program = args.next();
    let first = args.next();
    match first.as_ref().and_then(|a| a.to_str()) {
        Some(AS_ELITES) => {
            return elites_coordinator::cli::main_with_args(
                std::iter::once("elites".into()).chain(args),
            );
        }
        Some(AS_WORKER) => {
            return elites_worker::cli::main_with_args(
                std::iter::once("elites-worker".into()).chain(args),
            );
        }
        _ => {}
    }
    let mut tests = vec![
        trial(
            "policy_failures_keep_the_run_going_identically",
            reliability::policy_failures_keep_the_run_going_identically,
        ),
        trial(
            "exhausted_task_stops_the_run_with_an_error",
            reliability::exhausted_task_stops_the_run_with_an_error,
        ),
        trial(
            "a_bad_result_does_not_discard_the_good_ones",
            reliability::a_bad_result_does_not_discard_the_good_ones,
        ),
        trial(
            "large_genomes_reach_remote_workers",
            reliability::large_genomes_reach_remote_workers,
        ),
        trial(
            "ant_maze_reports_beyond_4_mib_arrive_whole",
            reliability::ant_maze_reports_beyond_4_mib_arrive_whole,
        ),
        trial(
            "hostile_text_stays_out_of_the_log",
            reliability::hostile_text_stays_out_of_the_log,
        ),
        trial(
            "leases_are_capped_per_worker",
            reliability::leases_are_capped_per_worker,
        ),
        trial(
            "out_of_range_integers_are_refused_by_key",
            reliability::out_of_range_integers_are_refused_by_key,
        ),
        trial(
            "study_runs_match_their_solo_runs_after_a_kill_and_resume",
            studies::study_runs_match_their_solo_runs_after_a_kill_and_resume,
        ),
        trial("bad_plans_store_nothing", studies::bad_plans_store_nothing),
        trial(
            "every_analysis_of_a_cart_pole_population_with_one_and_two_threads",
            analysis::every_analysis_of_a_cart_pole_population_with_one_and_two_threads,
        ),
        trial(
            "dns_runs_are_worker_independent_and_resume_bit_for_bit",
            dns_runs_are_worker_independent_and_resume_bit_for_bit,
        ),
        trial(
            "embedded_and_remote_workers_agree",
            embedded_and_remote_workers_agree,
        ),
        trial(
            "every_descriptor_runs_point_maze",
            every_descriptor_runs_point_maze,
        ),
        trial(
            "rapier_environments_agree_across_workers",
            rapier_environments_agree_across_workers,
        ),
        trial(
            "pga_embedded_and_remote_workers_agree",
            pga_embedded_and_remote_workers_agree,
        ),
        trial(
            "pga_coordinator_sigkill_then_resume_keeps_digest",
            pga_coordinator_sigkill_then_resume_keeps_digest,
        ),
        trial("worker_sigkill_keeps_digest", worker_sigkill_keeps_digest),
        trial("worker_sigstop_keeps_digest", worker_sigstop_keeps_digest),
        trial(
            "coordinator_sigkill_then_resume_keeps_digest",
            coordinator_sigkill_then_resume_keeps_digest,
        ),
        trial(
            "sigint_then_resume_keeps_digest",
            sigint_then_resume_keeps_digest,
        ),
        trial(
            "workers_reconnect_to_a_restarted_coordinator",
            workers_reconnect_to_a_restarted_coordinator,
        ),
        trial("status_over_grpc", status_over_grpc),
        trial("bad_results_are_rejected", bad_results_are_rejected),
        trial("bad_config_changes_nothing", bad_config_changes_nothing),
        trial("foreign_database_is_refused", foreign_database_is_refused),
        trial("unknown_run_is_an_error", unknown_run_is_an_error),
        trial(
            "concurrent_runs_create_one_database",
            concurrent_runs_create_one_database,
        ),
        trial(
            "concurrent_resumes_let_one_proceed",
            concurrent_resumes_let_one_proceed,
        ),
        trial(
            "refused_starts_leave_no_running_run",
            refused_starts_leave_no_running_run,
        ),
        trial(
            "forced_resume_stops_the_live_coordinator",
            forced_resume_stops_the_live_coordinator,
        ),
    ];
    // One smoke test per plan shipped in studies/, with its number of runs.
    for (file, runs) in [
        ("point_maze.toml", 70),
        ("walker2d.toml", 70),
        ("ant_trap.toml", 70),
        ("ant_maze.toml", 70),
        ("square_maze.toml", 1800),
        ("dns.toml", 80),
    ] {
        let name = format!(
            "shipped_plan_{}_starts_and_resumes",
            file.trim_end_matches(".toml")
        );
        tests.push(Trial::test(name, move || {
            studies::shipped_plan_starts_and_resumes(file, runs)
                .map_err(|e| Failed::from(format!("{e:#}")))
        }));
    }
    libtest_mimic::run(&Arguments::from_args(), tests).exit_code()
}

fn trial(name: &'static str, f: fn() -> anyhow::Result<()>) -> Trial {
    Trial::test(name, move || {
        f().map_err(|e| Failed::from(format!("{e:#}")))
    })
}

/// Which test configuration a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Algo {
    /// CVT-MAP-Elites with Iso+LineDD.
    MapElites,
    /// PGA-MAP-Elites.
    Pga,
    /// PGA-MAP-Elites over a dominated-novelty population smaller than a batch.
    Dns,
}

impl Algo {
    fn config(self, generations: u64) -> String {
        match self {
            Algo::MapElites => small_config(generations),
            Algo::Pga => small_pga_config(generations),
            Algo::Dns => {
                small_pga_config(generations).replace("[archive]\n", "[archive]\nkind = \"dns\"\n")
                    + "[dns]\npopulation = 24\n"
            }
        }
    }
}

/// The digest of an uninterrupted run with one embedded worker: the reference.
fn reference_digest() -> anyhow::Result<String> {
    static DIGEST: OnceLock<Result<String, String>> = OnceLock::new();
    DIGEST
        .get_or_init(|| run_embedded(1, Algo::MapElites, &[]).map_err(|e| format!("{e:#}")))
        .clone()
        .map_err(anyhow::Error::msg)
}

/// The reference digest of the PGA test configuration.
fn pga_reference_digest() -> anyhow::Result<String> {
    static DIGEST: OnceLock<Result<String, String>> = OnceLock::new();
    DIGEST
        .get_or_init(|| run_embedded(1, Algo::Pga, &[]).map_err(|e| format!("{e:#}")))
        .clone()
        .map_err(anyhow::Error::msg)
}

fn run_embedded(workers: usize, algo: Algo, extra: &[&str]) -> anyhow::Result<String> {
    run_embedded_config(&algo.config(GENERATIONS), algo, workers, extra)
}

/// Runs `config` (of `GENERATIONS` generations) with embedded workers and returns its
/// digest.
fn run_embedded_config(
    config: &str,
    algo: Algo,
    workers: usize,
    extra: &[&str],
) -> anyhow::Result<String> {
    let s = embedded_status(config, workers, extra)?;
    ensure!(
        s["generation"].as_u64() == Some(GENERATIONS - 1),
        "generation {}",
        s["generation"]
    );
    if algo == Algo::Pga {
        check_learner_status(&s)?;
    }
    digest_of(&s)
}

/// Runs `config` to the end with `workers` embedded workers and `extra` arguments;
/// returns its final status.
fn embedded_status(
    config: &str,
    workers: usize,
    extra: &[&str],
) -> anyhow::Result<serde_json::Value> {
    let sb = Sandbox::new(config)?;
    let db = sb.path("run.sqlite");
    let config = sb.config().display().to_string();
    let db_arg = db.display().to_string();
    let workers = workers.to_string();
    let mut args = vec![
        "run",
        "--config",
        &config,
        "--db",
        &db_arg,
        "--workers",
        &workers,
    ];
    args.extend_from_slice(extra);
    let out = elites(&args, &sb.path(""))?;
    ensure!(
        out.code == Some(0),
        "run failed ({:?}): {}\n{}",
        out.code,
        out.stdout,
        out.stderr
    );
    let s = status_db(&db, &sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    Ok(s)
}

/// The status of a PGA run shows its learner's figures.
fn check_learner_status(s: &serde_json::Value) -> anyhow::Result<()> {
    let l = &s["learner"];
    ensure!(l.is_object(), "no learner figures in {s}");
    ensure!(l["replay_capacity"] == 2500, "{l}");
    ensure!(l["replay_size"] == 2500, "the buffer should be full: {l}");
    ensure!(
        l["critic_steps"].as_u64() == Some(20 * (GENERATIONS - 1)),
        "critic steps {l}"
    );
    ensure!(l["critic_loss"].as_f64().is_some_and(f64::is_finite), "{l}");
    ensure!(l["mean_q"].as_f64().is_some_and(f64::is_finite), "{l}");
    ensure!(
        l["greedy_fitness"].as_f64().is_some_and(f64::is_finite),
        "{l}"
    );
    Ok(())
}

fn digest_of(s: &serde_json::Value) -> anyhow::Result<String> {
    let d = s["archive_digest"]
        .as_str()
        .context("no archive_digest")?
        .to_string();
    ensure!(
        d.len() == 64
            && d.chars()
                .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())
    );
    Ok(d)
}

struct Served {
    sb: Sandbox,
    coordinator: Proc,
    addr: String,
}

impl Served {
    fn db(&self) -> std::path::PathBuf {
        self.sb.path("runs.sqlite")
    }

    fn start(extra: &[&str]) -> anyhow::Result<Self> {
        Self::start_with(Algo::MapElites, extra)
    }

    fn start_with(algo: Algo, extra: &[&str]) -> anyhow::Result<Self> {
        Self::start_config(&algo.config(GENERATIONS), extra)
    }

    fn start_config(config: &str, extra: &[&str]) -> anyhow::Result<Self> {
        let sb = Sandbox::new(config)?;
        let config = sb.config().display().to_string();
        let db = sb.path("runs.sqlite").display().to_string();
        let mut args = vec![
            "serve",
            "--config",
            &config,
            "--db",
            &db,
            "--listen",
            "127.0.0.1:0",
        ];
        args.extend_from_slice(extra);
        let mut coordinator = Proc::elites(&args, &sb.path(""))?;
        let addr = coordinator.grpc_addr()?;
        Ok(Self {
            sb,
            coordinator,
            addr,
        })
    }

    fn finish(mut self) -> anyhow::Result<String> {
        let code = self.coordinator.wait(LONG)?;
        ensure!(
            code == Some(0),
            "coordinator exited with {code:?}:\n{}",
            self.coordinator.stderr()
        );
        let s = status_db(&self.db(), &self.sb.path(""))?;
        ensure!(s["state"] == "finished", "state {}", s["state"]);
        digest_of(&s)
    }
}

fn slow_worker(addr: &str, delay_ms: u64) -> anyhow::Result<Proc> {
    let mut c = std::process::Command::new(std::env::current_exe()?);
    c.arg(AS_WORKER)
        .args([
            "--coordinator",
            addr,
            "--threads",
            "1",
            "--delay-ms",
            &delay_ms.to_string(),
            "--max-backoff-ms",
            "200",
        ])
        .env("RUST_LOG", "info");
    Proc::spawn(c)
}

/// PGA-MAP-Elites gives the same archive with 1 or 2 embedded workers, 1 or 2 learner
/// threads, and remote workers.
fn pga_embedded_and_remote_workers_agree() -> anyhow::Result<()> {
    let one = pga_reference_digest()?;
    let two = run_embedded(2, Algo::Pga, &["--set", "pga.threads=1"])?;
    ensure!(
        one == two,
        "1 worker: {one}, 2 workers and 1 learner thread: {two}"
    );
    let plain = reference_digest()?;
    ensure!(one != plain, "PGA and MAP-Elites runs should differ");
    let served = Served::start_with(Algo::Pga, &[])?;
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 2)?;
    let remote = served.finish()?;
    ensure!(one == remote, "embedded: {one}, remote workers: {remote}");
    Ok(())
}

/// The Rapier environments give the same archive with one embedded worker and with two
/// remote worker processes: an episode of (environment, genome, seed) is the same on
/// every worker, descriptors included (the ant trap with brax's contact block in its
/// observation, as the thesis configs have it).
fn rapier_environments_agree_across_workers() -> anyhow::Result<()> {
    for (env, kind, extra) in [
        ("ant_trap", "final_xy", "\ncontact_forces = true"),
        ("ant_uni", "feet_contact", ""),
        ("walker2d_uni", "feet_contact", ""),
    ] {
        let config = small_config(GENERATIONS)
            .replace(
                "name = \"point_maze\"\nepisode_length = 100",
                &format!("name = \"{env}\"\nepisode_length = 40{extra}"),
            )
            .replace("kind = \"occupancy_l1\"", &format!("kind = \"{kind}\""));
        ensure!(config.contains(env) && config.contains(kind), "{config}");
        let one = run_embedded_config(&config, Algo::MapElites, 1, &[])?;
        let served = Served::start_config(&config, &[])?;
        let _w1 = Proc::worker(&served.addr, 1)?;
        let _w2 = Proc::worker(&served.addr, 2)?;
        let remote = served.finish()?;
        ensure!(
            one == remote,
            "{env}: embedded: {one}, remote workers: {remote}"
        );
    }
    Ok(())
}

/// `elites run` completes PointMaze with every descriptor, each reproducibly.
fn every_descriptor_runs_point_maze() -> anyhow::Result<()> {
    for kind in [
        "occupancy_l1",
        "occupancy_sinkhorn",
        "final_xy",
        "last_state_action",
        "snapshots",
        "signature",
        "random",
    ] {
        let config = small_config(GENERATIONS)
            .replace("kind = \"occupancy_l1\"", &format!("kind = \"{kind}\""));
        let one = run_embedded_config(&config, Algo::MapElites, 1, &[])
            .with_context(|| format!("descriptor {kind}"))?;
        let two = run_embedded_config(&config, Algo::MapElites, 2, &[])?;
        ensure!(one == two, "{kind}: 1 worker {one}, 2 workers {two}");
    }
    Ok(())
}

fn embedded_and_remote_workers_agree() -> anyhow::Result<()> {
    let one = reference_digest()?;
    let two = run_embedded(2, Algo::MapElites, &[])?;
    ensure!(one == two, "1 worker: {one}, 2 workers: {two}");
    let served = Served::start(&[])?;
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 2)?;
    let remote = served.finish()?;
    ensure!(one == remote, "embedded: {one}, remote workers: {remote}");
    Ok(())
}

/// Runs the test config on `serve` with two slow workers, applies `fault` to one of
/// them after generation 3, and checks the final digest against the reference.
fn worker_fault_keeps_digest(
    what: &str,
    fault: impl FnOnce(&Proc) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let served = Served::start(&[])?;
    let victim = slow_worker(&served.addr, 3)?;
    let _other = slow_worker(&served.addr, 3)?;
    wait_generation(&served.db(), &served.sb.path(""), 3, LONG)?;
    fault(&victim)?;
    let digest = served.finish()?;
    ensure!(
        digest == reference,
        "after {what} of a worker: {digest}, reference {reference}"
    );
    Ok(())
}

fn worker_sigkill_keeps_digest() -> anyhow::Result<()> {
    worker_fault_keeps_digest("SIGKILL", |w| w.signal("KILL"))
}

fn worker_sigstop_keeps_digest() -> anyhow::Result<()> {
    worker_fault_keeps_digest("SIGSTOP", |w| {
        w.signal("STOP")?;
        // Longer than the lease (1.5 s) and worker (3 s) timeouts of the test config.
        std::thread::sleep(Duration::from_millis(4_000));
        w.signal("CONT")
    })
}

/// A dominated-novelty run gives the same population with 1 or 2 embedded workers and
/// with remote workers, through a coordinator SIGKILL and resume; it has no coverage.
fn dns_runs_are_worker_independent_and_resume_bit_for_bit() -> anyhow::Result<()> {
    let s = embedded_status(&Algo::Dns.config(GENERATIONS), 1, &[])?;
    ensure!(s["coverage"].is_null(), "a population has no coverage: {s}");
    ensure!(s["cells"] == 24 && s["filled"] == 24, "{s}");
    ensure!(
        s["projected_coverage"].as_f64().is_some_and(|c| c > 0.0),
        "{s}"
    );
    check_learner_status(&s)?;
    let one = digest_of(&s)?;
    let two = run_embedded(2, Algo::Dns, &[])?;
    ensure!(one == two, "1 worker: {one}, 2 workers: {two}");
    let served = Served::start_with(Algo::Dns, &[])?;
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 2)?;
    let remote = served.finish()?;
    ensure!(one == remote, "embedded: {one}, remote workers: {remote}");
    sigkill_then_resume(Algo::Dns, &one)
}

fn coordinator_sigkill_then_resume_keeps_digest() -> anyhow::Result<()> {
    sigkill_then_resume(Algo::MapElites, &reference_digest()?)
}

fn pga_coordinator_sigkill_then_resume_keeps_digest() -> anyhow::Result<()> {
    sigkill_then_resume(Algo::Pga, &pga_reference_digest()?)
}

/// Kills the coordinator of a served run with SIGKILL mid-run, resumes it, and checks
/// the final digest against `reference`.
fn sigkill_then_resume(algo: Algo, reference: &str) -> anyhow::Result<()> {
    let mut served = Served::start_with(algo, &[])?;
    let mut w1 = slow_worker(&served.addr, 4)?;
    let mut w2 = slow_worker(&served.addr, 4)?;
    let before = wait_generation(&served.db(), &served.sb.path(""), 6, LONG)?;
    served.coordinator.signal("KILL")?;
    served.coordinator.wait(LONG)?;
    let seen = before["generation"].as_u64().context("generation")?;
    let after = status_db(&served.db(), &served.sb.path(""))?;
    let committed = after["generation"].as_u64().context("generation")?;
    ensure!(
        committed >= seen,
        "committed generation went back from {seen} to {committed}"
    );
    ensure!(
        committed < GENERATIONS - 1,
        "the run finished before it was killed; the test proves nothing"
    );
    ensure!(after["state"] != "finished");
    w1.signal("KILL")?;
    w2.signal("KILL")?;
    let _ = (w1.wait(LONG), w2.wait(LONG));
    let run_id = after["run_id"].as_str().context("run_id")?.to_string();
    let db = served.db().display().to_string();
    // The killed coordinator's heartbeat is recent: resuming needs --force.
    let refused = elites(
        &["resume", "--db", &db, "--run", &run_id, "--workers", "2"],
        &served.sb.path(""),
    )?;
    ensure!(
        refused.code != Some(0),
        "resume of a live-looking run should be refused"
    );
    ensure!(refused.stderr.contains("--force"), "{}", refused.stderr);
    let out = elites(
        &[
            "resume",
            "--db",
            &db,
            "--run",
            &run_id,
            "--workers",
            "2",
            "--force",
        ],
        &served.sb.path(""),
    )?;
    ensure!(
        out.code == Some(0),
        "resume failed: {}\n{}",
        out.stdout,
        out.stderr
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "finished");
    let digest = digest_of(&s)?;
    ensure!(
        digest == reference,
        "resumed: {digest}, reference {reference}"
    );
    if algo == Algo::Pga {
        check_learner_status(&s)?;
    }
    Ok(())
}

fn sigint_then_resume_keeps_digest() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    let mut served = served;
    wait_generation(&served.db(), &served.sb.path(""), 2, LONG)?;
    served.coordinator.signal("INT")?;
    let code = served.coordinator.wait(LONG)?;
    ensure!(
        code == Some(130),
        "interrupted run should exit with 130, got {code:?}"
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "interrupted", "state {}", s["state"]);
    let run_id = s["run_id"].as_str().context("run_id")?.to_string();
    let db = served.db().display().to_string();
    let out = elites(
        &["resume", "--db", &db, "--run", &run_id, "--workers", "1"],
        &served.sb.path(""),
    )?;
    ensure!(
        out.code == Some(0),
        "resume failed: {}\n{}",
        out.stdout,
        out.stderr
    );
    let digest = digest_of(&status_db(&served.db(), &served.sb.path(""))?)?;
    ensure!(
        digest == reference,
        "resumed after SIGINT: {digest}, reference {reference}"
    );
    let again = elites(
        &["resume", "--db", &db, "--run", &run_id],
        &served.sb.path(""),
    )?;
    ensure!(
        again.code == Some(0) && again.stdout.contains("already finished"),
        "{}",
        again.stdout
    );
    Ok(())
}

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn workers_reconnect_to_a_restarted_coordinator() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let sb = Sandbox::new(&small_config(GENERATIONS))?;
    let listen = format!("127.0.0.1:{}", free_port()?);
    let config = sb.config().display().to_string();
    let db = sb.path("runs.sqlite");
    let dbs = db.display().to_string();
    let mut first = Proc::elites(
        &[
            "serve", "--config", &config, "--db", &dbs, "--listen", &listen,
        ],
        &sb.path(""),
    )?;
    let addr = first.grpc_addr()?;
    // Slow enough that the resumed part of the run outlasts the workers' backoff.
    let mut w1 = slow_worker(&addr, 10)?;
    let mut w2 = slow_worker(&addr, 10)?;
    let seen = wait_generation(&db, &sb.path(""), 4, LONG)?;
    first.signal("KILL")?;
    first.wait(LONG)?;
    let run_id = seen["run_id"].as_str().context("run_id")?.to_string();
    std::thread::sleep(Duration::from_millis(500));
    let mut second = Proc::elites(
        &[
            "resume", "--db", &dbs, "--run", &run_id, "--listen", &listen, "--force",
        ],
        &sb.path(""),
    )?;
    let code = second.wait(LONG)?;
    ensure!(
        code == Some(0),
        "resumed coordinator exited with {code:?}:\n{}",
        second.stderr()
    );
    let digest = digest_of(&status_db(&db, &sb.path(""))?)?;
    ensure!(
        digest == reference,
        "after a coordinator restart: {digest}, reference {reference}"
    );
    for w in [&mut w1, &mut w2] {
        let registrations = w.stderr().matches("registered").count();
        ensure!(
            registrations >= 2,
            "worker did not register again:\n{}\nresumed coordinator:\n{}",
            w.stderr(),
            second.stderr()
        );
        ensure!(
            w.wait(Duration::from_millis(1)).is_err(),
            "worker exited instead of reconnecting"
        );
    }
    // Workers drain and exit on SIGTERM.
    w1.signal("TERM")?;
    ensure!(
        w1.wait(Duration::from_secs(20))? == Some(0),
        "{}",
        w1.stderr()
    );
    Ok(())
}

fn status_over_grpc() -> anyhow::Result<()> {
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

fn bad_results_are_rejected() -> anyhow::Result<()> {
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

fn bad_config_changes_nothing() -> anyhow::Result<()> {
    reference_digest()?;
    let sb = Sandbox::new(&small_config(3))?;
    let db = sb.path("keep.sqlite");
    let dbs = db.display().to_string();
    let config = sb.config().display().to_string();
    let out = elites(
        &["run", "--config", &config, "--db", &dbs, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "{}", out.stderr);
    let snapshot = || -> anyhow::Result<(Vec<u8>, Option<Vec<u8>>)> {
        let wal = sb.path("keep.sqlite-wal");
        Ok((
            std::fs::read(&db)?,
            wal.exists().then(|| std::fs::read(&wal)).transpose()?,
        ))
    };
    let before = snapshot()?;
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--set".into(), "emitter.iso_sigmaa=0.1".into()],
            "emitter.iso_sigmaa",
        ),
        (
            vec!["--set".into(), "archive.cells=0".into()],
            "archive.cells",
        ),
        (vec!["--set".into(), "env.name=moon".into()], "env.name"),
        (
            vec!["--set".into(), "policy.hidden=oops".into()],
            "policy.hidden",
        ),
    ];
    for (extra, key) in cases {
        let mut args = vec!["run", "--config", &config, "--db", &dbs, "--workers", "1"];
        args.extend(extra.iter().map(String::as_str));
        let out = elites(&args, &sb.path(""))?;
        ensure!(
            out.code == Some(1),
            "{extra:?} should fail, got {:?}",
            out.code
        );
        ensure!(
            out.stderr.contains(key),
            "error for {extra:?} does not name `{key}`: {}",
            out.stderr
        );
    }
    std::fs::write(
        sb.path("bad.toml"),
        "[emitter]\nbatch_size = 128\nunknown_key = 1\n",
    )?;
    let bad = sb.path("bad.toml").display().to_string();
    let out = elites(&["run", "--config", &bad, "--db", &dbs], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("emitter.unknown_key"),
        "{}",
        out.stderr
    );
    std::fs::write(sb.path("broken.toml"), "[emitter\n")?;
    let broken = sb.path("broken.toml").display().to_string();
    let out = elites(&["run", "--config", &broken, "--db", &dbs], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("not valid TOML"),
        "{}",
        out.stderr
    );
    ensure!(snapshot()? == before, "the database changed");
    let runs = elites(&["runs", "--db", &dbs, "--json"], &sb.path(""))?;
    let list: serde_json::Value = serde_json::from_str(runs.stdout.trim())?;
    ensure!(list.as_array().map(Vec::len) == Some(1), "{list}");
    Ok(())
}

fn foreign_database_is_refused() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_config(2))?;
    let path = sb.path("notes.sqlite");
    std::fs::write(&path, "these are my notes, not a database\n")?;
    let before = std::fs::read(&path)?;
    let p = path.display().to_string();
    let config = sb.config().display().to_string();
    for args in [
        vec!["run", "--config", &config, "--db", &p, "--workers", "1"],
        vec!["status", "--db", &p],
        vec!["runs", "--db", &p],
        vec!["resume", "--db", &p, "--run", "x"],
    ] {
        let out = elites(&args, &sb.path(""))?;
        ensure!(out.code == Some(1), "{args:?}: {:?}", out.code);
        ensure!(
            out.stderr.contains("not an elites database"),
            "{args:?}: {}",
            out.stderr
        );
    }
    ensure!(std::fs::read(&path)? == before, "the foreign file changed");
    let missing = sb.path("missing.sqlite");
    let out = elites(
        &["status", "--db", &missing.display().to_string()],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(1) && !missing.exists(), "{}", out.stderr);
    Ok(())
}

fn unknown_run_is_an_error() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_config(2))?;
    let db = sb.path("r.sqlite").display().to_string();
    let config = sb.config().display().to_string();
    let run = |extra: &[&str]| -> anyhow::Result<serde_json::Value> {
        let mut args = vec!["run", "--config", &config, "--db", &db, "--workers", "1"];
        args.extend_from_slice(extra);
        let out = elites(&args, &sb.path(""))?;
        ensure!(out.code == Some(0), "{}", out.stderr);
        status_db(&sb.path("r.sqlite"), &sb.path(""))
    };
    let a = run(&[])?;
    // --seed and --generations override the file; another seed gives another archive.
    let b = run(&["--seed", "5", "--generations", "3"])?;
    ensure!(
        b["seed"] == 5 && b["generations_total"] == 3 && b["generation"] == 2,
        "{b}"
    );
    ensure!(
        a["archive_digest"] != b["archive_digest"],
        "different seeds gave the same archive"
    );
    let out = elites(&["status", "--db", &db, "--run", "r-nope"], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("r-nope"),
        "{}",
        out.stderr
    );
    let out = elites(&["resume", "--db", &db, "--run", "r-nope"], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("r-nope"),
        "{}",
        out.stderr
    );
    Ok(())
}

/// The runs of `db` as `(run_id, state)`, from `elites runs --db DB --json`.
fn listed_runs(
    db: &std::path::Path,
    cwd: &std::path::Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let out = elites(&["runs", "--db", &db.display().to_string(), "--json"], cwd)?;
    ensure!(out.code == Some(0), "runs failed: {}", out.stderr);
    let list: serde_json::Value = serde_json::from_str(out.stdout.trim())?;
    list.as_array()
        .context("runs --json is not an array")?
        .iter()
        .map(|r| {
            Ok((
                r["run_id"].as_str().context("run_id")?.to_string(),
                r["state"].as_str().context("state")?.to_string(),
            ))
        })
        .collect()
}

/// Sets the archive digest recorded with the last committed generation of `run`, as a
/// damaged database would have it; returns the digest it replaced.
fn set_latest_digest(db: &std::path::Path, run: &str, digest: &str) -> anyhow::Result<String> {
    use sqlx::Connection;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let options = sqlx::sqlite::SqliteConnectOptions::new().filename(db);
        let mut conn = sqlx::SqliteConnection::connect_with(&options).await?;
        let latest = "run_id = ?1 AND generation = \
                      (SELECT last_generation FROM runs WHERE run_id = ?1)";
        let old: String = sqlx::query_scalar(&format!(
            "SELECT archive_digest FROM generations WHERE {latest}"
        ))
        .bind(run)
        .fetch_one(&mut conn)
        .await?;
        sqlx::query(&format!(
            "UPDATE generations SET archive_digest = ?2 WHERE {latest}"
        ))
        .bind(run)
        .bind(digest)
        .execute(&mut conn)
        .await?;
        conn.close().await?;
        Ok(old)
    })
}

/// Several `elites run` started at the same moment on one new database file all succeed:
/// one creates the schema, the others wait for it and use it.
fn concurrent_runs_create_one_database() -> anyhow::Result<()> {
    const PROCESSES: usize = 4;
    const TRIES: usize = 3;
    for attempt in 0..TRIES {
        let sb = Sandbox::new(&small_config(3))?;
        let db = sb.path("shared.sqlite");
        let dbs = db.display().to_string();
        let config = sb.config().display().to_string();
        let args = [
            "run",
            "--config",
            &config,
            "--db",
            &dbs,
            "--workers",
            "1",
            "--quiet",
        ];
        let mut runs = (0..PROCESSES)
            .map(|_| Proc::elites(&args, &sb.path("")))
            .collect::<anyhow::Result<Vec<_>>>()?;
        for run in &mut runs {
            let code = run.wait(LONG)?;
            ensure!(
                code == Some(0),
                "try {attempt}: a concurrent run exited with {code:?}:\n{}",
                run.stderr()
            );
        }
        let listed = listed_runs(&db, &sb.path(""))?;
        ensure!(
            listed.len() == PROCESSES && listed.iter().all(|(_, state)| state == "finished"),
            "try {attempt}: {listed:?}"
        );
    }
    Ok(())
}

/// Interrupts a served run of the test configuration after generation 2 with SIGINT;
/// returns its sandbox (database `runs.sqlite`) and run id.
fn interrupted_run() -> anyhow::Result<(Sandbox, String)> {
    let mut served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    wait_generation(&served.db(), &served.sb.path(""), 2, LONG)?;
    served.coordinator.signal("INT")?;
    let code = served.coordinator.wait(LONG)?;
    ensure!(code == Some(130), "interrupted run exited with {code:?}");
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "interrupted", "state {}", s["state"]);
    let run_id = s["run_id"].as_str().context("run_id")?.to_string();
    Ok((served.sb, run_id))
}

/// Two `elites resume` of one interrupted run at the same moment: exactly one claims and
/// continues the run, the other refuses; the run ends as an uninterrupted one would.
fn concurrent_resumes_let_one_proceed() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let (sb, run_id) = interrupted_run()?;
    let db = sb.path("runs.sqlite");
    let dbs = db.display().to_string();
    // Remote workers only: the run cannot advance until the test gives it a worker, so the
    // loser's claim certainly meets a live run.
    let args = [
        "resume",
        "--db",
        &dbs,
        "--run",
        &run_id,
        "--listen",
        "127.0.0.1:0",
        "--workers",
        "0",
        "--quiet",
    ];
    let mut a = Proc::elites(&args, &sb.path(""))?;
    let mut b = Proc::elites(&args, &sb.path(""))?;
    let started = Instant::now();
    let (mut winner, mut loser) = loop {
        let serving = |p: &Proc| p.stderr().contains("serving gRPC on ");
        let (a_serving, b_serving) = (serving(&a), serving(&b));
        ensure!(
            !(a_serving && b_serving),
            "both resumes started the run:\n{}\n---\n{}",
            a.stderr(),
            b.stderr()
        );
        match (a.exited()?, b.exited()?) {
            (Some(_), Some(_)) => {
                bail!("both resumes exited:\n{}\n---\n{}", a.stderr(), b.stderr())
            }
            (Some(_), None) if b_serving => break (b, a),
            (None, Some(_)) if a_serving => break (a, b),
            _ => {}
        }
        ensure!(
            started.elapsed() < LONG,
            "no resume won:\n{}\n---\n{}",
            a.stderr(),
            b.stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let code = loser.wait(LONG)?;
    let refusal = loser.stderr();
    ensure!(
        code == Some(1),
        "the refused resume exited with {code:?}:\n{refusal}"
    );
    for needle in [run_id.as_str(), "heartbeat", "--force"] {
        ensure!(
            refusal.contains(needle),
            "the refusal does not say `{needle}`:\n{refusal}"
        );
    }
    let addr = winner.grpc_addr()?;
    let _w = Proc::worker(&addr, 2)?;
    let code = winner.wait(LONG)?;
    ensure!(
        code == Some(0),
        "the resumed run exited with {code:?}:\n{}",
        winner.stderr()
    );
    let s = status_db(&db, &sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    let digest = digest_of(&s)?;
    ensure!(
        digest == reference,
        "after concurrent resumes: {digest}, reference {reference}"
    );
    Ok(())
}

/// Starts that cannot go ahead (no workers at all, a listen address in use) fail before
/// they create or claim a run: no new run appears and an interrupted run stays interrupted.
fn refused_starts_leave_no_running_run() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let (sb, run_id) = interrupted_run()?;
    let db = sb.path("runs.sqlite");
    let dbs = db.display().to_string();
    std::fs::write(sb.path("new.toml"), small_config(GENERATIONS))?;
    let config = sb.path("new.toml").display().to_string();
    let before = listed_runs(&db, &sb.path(""))?;
    ensure!(
        before == vec![(run_id.clone(), "interrupted".to_string())],
        "{before:?}"
    );
    let taken = std::net::TcpListener::bind("127.0.0.1:0")?;
    let busy = taken.local_addr()?.to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["run", "--config", &config, "--db", &dbs, "--workers", "0"],
            "no workers",
        ),
        (
            vec![
                "serve", "--config", &config, "--db", &dbs, "--listen", &busy,
            ],
            "cannot listen on",
        ),
        (
            vec![
                "run",
                "--config",
                &config,
                "--db",
                &dbs,
                "--workers",
                "1",
                "--listen",
                &busy,
            ],
            "cannot listen on",
        ),
        (
            vec!["resume", "--db", &dbs, "--run", &run_id, "--workers", "0"],
            "no workers",
        ),
        (
            vec!["resume", "--db", &dbs, "--run", &run_id, "--listen", &busy],
            "cannot listen on",
        ),
    ];
    for (args, needle) in cases {
        let out = elites(&args, &sb.path(""))?;
        ensure!(
            out.code == Some(1),
            "{args:?} exited with {:?}:\n{}",
            out.code,
            out.stderr
        );
        ensure!(
            out.stderr.contains(needle),
            "{args:?} does not say `{needle}`:\n{}",
            out.stderr
        );
        let after = listed_runs(&db, &sb.path(""))?;
        ensure!(after == before, "{args:?} left the runs {after:?}");
    }
    drop(taken);

    // A resume that fails after its claim (here: the stored archive no longer matches its
    // recorded digest) releases the run again.
    let recorded = set_latest_digest(&db, &run_id, "tampered")?;
    let out = elites(
        &["resume", "--db", &dbs, "--run", &run_id, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("inconsistent"),
        "resume of an inconsistent run exited with {:?}:\n{}",
        out.code,
        out.stderr
    );
    let after = listed_runs(&db, &sb.path(""))?;
    ensure!(after == before, "the failed resume left the runs {after:?}");
    set_latest_digest(&db, &run_id, &recorded)?;

    // Nothing is left claimed: a plain resume continues the run.
    let out = elites(
        &["resume", "--db", &dbs, "--run", &run_id, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "resume failed:\n{}", out.stderr);
    let digest = digest_of(&status_db(&db, &sb.path(""))?)?;
    ensure!(
        digest == reference,
        "resumed after refused starts: {digest}, reference {reference}"
    );
    Ok(())
}

/// `resume --force` of a live run takes it over: the coordinator that advanced it notices at
/// its next write, stops with an error and leaves the run alone; the new one finishes it.
fn forced_resume_stops_the_live_coordinator() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let mut served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    let seen = wait_generation(&served.db(), &served.sb.path(""), 2, LONG)?;
    let run_id = seen["run_id"].as_str().context("run_id")?.to_string();
    let db = served.db().display().to_string();
    let mut taker = Proc::elites(
        &[
            "resume",
            "--db",
            &db,
            "--run",
            &run_id,
            "--workers",
            "1",
            "--force",
            "--quiet",
        ],
        &served.sb.path(""),
    )?;
    let code = served.coordinator.wait(LONG)?;
    let stopped = served.coordinator.stderr();
    ensure!(
        code == Some(1),
        "the coordinator that lost the run exited with {code:?}:\n{stopped}"
    );
    ensure!(
        stopped.contains(&run_id) && stopped.contains("no longer owned by this process"),
        "{stopped}"
    );
    let code = taker.wait(LONG)?;
    ensure!(
        code == Some(0),
        "the forced resume exited with {code:?}:\n{}",
        taker.stderr()
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    let digest = digest_of(&s)?;
    ensure!(
        digest == reference,
        "after a forced takeover: {digest}, reference {reference}"
    );
    Ok(())
}
