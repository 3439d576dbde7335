//! Fault-injection harness: spawns real `elites` and `elites-worker` processes on
//! loopback, reads their output, sends them signals.
//!
//! The test binary is multi-call: run as `e2e __elites ARGS` it is the `elites`
//! CLI, as `e2e __elites-worker ARGS` it is the worker CLI (both call the same entry
//! points as the installed binaries), so every process under test is the real code.

use anyhow::{Context, bail};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The argument that turns this binary into the `elites` CLI.
pub const AS_ELITES: &str = "__elites";
/// The argument that turns this binary into the `elites-worker` CLI.
pub const AS_WORKER: &str = "__elites-worker";

/// A small, fast run configuration for end-to-end tests.
pub fn small_config(generations: u64) -> String {
    format!(
        r#"
seed = 11
generations = {generations}
[env]
name = "point_maze"
episode_length = 100
[policy]
hidden = [8, 8]
[descriptor]
kind = "occupancy_l1"
occupancy_centroids = 32
occupancy_cvt_samples = 2000
[archive]
cells = 64
cvt_samples = 2000
[cvt]
max_iter = 50
[emitter]
batch_size = 32
initial_batch = 32
[lease]
timeout_ms = 1500
worker_timeout_ms = 3000
heartbeat_ms = 300
"#
    )
}

/// [`small_config`] with PGA-MAP-Elites on: a replay buffer smaller than one
/// generation's transitions (so the persisted window rolls every generation), small
/// critics and few steps.
pub fn small_pga_config(generations: u64) -> String {
    small_config(generations)
        + r#"
[pga]
enabled = true
replay_capacity = 2500
critic_hidden = [8, 8]
critic_steps = 20
pg_steps = 10
batch_size = 32
threads = 2
"#
}

/// A temporary directory with a config file in it.
pub struct Sandbox {
    dir: tempfile::TempDir,
}

impl Sandbox {
    /// A new sandbox holding `config.toml` with `config`.
    pub fn new(config: &str) -> anyhow::Result<Self> {
        let dir = tempfile::tempdir()?;
        std::fs::write(dir.path().join("config.toml"), config)?;
        Ok(Self { dir })
    }

    /// A path inside the sandbox.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// The config file.
    pub fn config(&self) -> PathBuf {
        self.path("config.toml")
    }
}

/// Output of a finished command.
#[derive(Debug)]
pub struct Output {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

fn exe() -> anyhow::Result<PathBuf> {
    std::env::current_exe().context("cannot find the test binary")
}

/// A command running the `elites` CLI.
pub fn elites_cmd(args: &[&str]) -> anyhow::Result<Command> {
    let mut c = Command::new(exe()?);
    c.arg(AS_ELITES).args(args).env("RUST_LOG", "info");
    Ok(c)
}

/// Runs `elites ARGS` to completion.
pub fn elites(args: &[&str], cwd: &Path) -> anyhow::Result<Output> {
    let out = elites_cmd(args)?.current_dir(cwd).output()?;
    Ok(Output {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    })
}

/// `elites status --db DB --json` (newest run) as JSON.
pub fn status_db(db: &Path, cwd: &Path) -> anyhow::Result<serde_json::Value> {
    let db = db.display().to_string();
    let out = elites(&["status", "--db", &db, "--json"], cwd)?;
    if out.code != Some(0) {
        bail!("status failed: {}", out.stderr);
    }
    Ok(serde_json::from_str(out.stdout.trim())?)
}

/// A running process whose stderr is collected; killed on drop.
pub struct Proc {
    child: Child,
    stderr: Arc<Mutex<String>>,
}

impl Proc {
    /// Spawns `command` with piped stderr.
    pub fn spawn(mut command: Command) -> anyhow::Result<Self> {
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()?;
        let stderr = Arc::new(Mutex::new(String::new()));
        if let Some(pipe) = child.stderr.take() {
            let sink = Arc::clone(&stderr);
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines() {
                    let Ok(line) = line else { break };
                    let mut s = sink.lock().unwrap_or_else(|e| e.into_inner());
                    s.push_str(&line);
                    s.push('\n');
                }
            });
        }
        Ok(Self { child, stderr })
    }

    /// A coordinator: `elites ARGS` (e.g. serve ... --listen 127.0.0.1:0).
    pub fn elites(args: &[&str], cwd: &Path) -> anyhow::Result<Self> {
        let mut c = elites_cmd(args)?;
        c.current_dir(cwd);
        Self::spawn(c)
    }

    /// A worker connected to `addr`.
    pub fn worker(addr: &str, threads: usize) -> anyhow::Result<Self> {
        let mut c = Command::new(exe()?);
        c.arg(AS_WORKER)
            .args(["--coordinator", addr, "--threads", &threads.to_string()])
            .env("RUST_LOG", "info");
        Self::spawn(c)
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// What the process wrote to stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Waits until stderr contains `needle`; returns the line that holds it.
    pub fn wait_for_line(&mut self, needle: &str, timeout: Duration) -> anyhow::Result<String> {
        let start = Instant::now();
        loop {
            if let Some(line) = self.stderr().lines().find(|l| l.contains(needle)) {
                return Ok(line.to_string());
            }
            if let Some(status) = self.child.try_wait()? {
                bail!(
                    "process exited ({status}) before printing `{needle}`:\n{}",
                    self.stderr()
                );
            }
            if start.elapsed() > timeout {
                bail!("timed out waiting for `{needle}`:\n{}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The gRPC address a coordinator started with `--listen 127.0.0.1:0` bound.
    pub fn grpc_addr(&mut self) -> anyhow::Result<String> {
        let line = self.wait_for_line("serving gRPC on ", Duration::from_secs(120))?;
        let rest = line
            .split("serving gRPC on ")
            .nth(1)
            .context("no address")?;
        let addr = rest.split_whitespace().next().context("no address")?;
        Ok(format!("http://{addr}"))
    }

    /// Sends `signal` (e.g. "KILL", "STOP", "CONT", "INT", "TERM").
    pub fn signal(&self, signal: &str) -> anyhow::Result<()> {
        let status = Command::new("kill")
            .args([&format!("-{signal}"), &self.pid().to_string()])
            .status()?;
        if !status.success() {
            bail!("kill -{signal} {} failed", self.pid());
        }
        Ok(())
    }

    /// The exit code if the process has exited (`Some(None)` when a signal ended it), `None`
    /// while it runs.
    pub fn exited(&mut self) -> anyhow::Result<Option<Option<i32>>> {
        Ok(self.child.try_wait()?.map(|status| status.code()))
    }

    /// Waits for the process to exit; returns its exit code.
    pub fn wait(&mut self, timeout: Duration) -> anyhow::Result<Option<i32>> {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status.code());
            }
            if start.elapsed() > timeout {
                bail!(
                    "process {} did not exit in {timeout:?}:\n{}",
                    self.pid(),
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits until the newest run in `db` has committed at least generation `g`.
pub fn wait_generation(
    db: &Path,
    cwd: &Path,
    g: u64,
    timeout: Duration,
) -> anyhow::Result<serde_json::Value> {
    let start = Instant::now();
    loop {
        if db.exists()
            && let Ok(s) = status_db(db, cwd)
            && s["generation"].as_u64().is_some_and(|x| x >= g)
        {
            return Ok(s);
        }
        if start.elapsed() > timeout {
            bail!("generation {g} not committed within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
