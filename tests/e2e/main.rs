//! End-to-end tests: real coordinator and worker processes on loopback, with faults
//! injected (SIGKILL, SIGSTOP, SIGINT, malformed results, foreign databases).
//!
//! Run with `cargo test -p elites-tests` (part of `cargo test --workspace`).

mod analysis;
mod harness;
mod prober;
mod refusals;
mod reliability;
mod service;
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
        trial("status_over_grpc", service::status_over_grpc),
        trial(
            "bad_results_are_rejected",
            service::bad_results_are_rejected,
        ),
        trial(
            "bad_config_changes_nothing",
            refusals::bad_config_changes_nothing,
        ),
        trial(
            "foreign_database_is_refused",
            refusals::foreign_database_is_refused,
        ),
        trial("unknown_run_is_an_error", refusals::unknown_run_is_an_error),
        trial(
            "concurrent_runs_create_one_database",
            refusals::concurrent_runs_create_one_database,
        ),
        trial(
            "concurrent_resumes_let_one_proceed",
            refusals::concurrent_resumes_let_one_proceed,
        ),
        trial(
            "refused_starts_leave_no_running_run",
            refusals::refused_starts_leave_no_running_run,
        ),
        trial(
            "forced_resume_stops_the_live_coordinator",
            refusals::forced_resume_stops_the_live_coordinator,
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
