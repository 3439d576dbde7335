//! `elites-worker`: rolls out policies for an elites coordinator.

fn main() -> std::process::ExitCode {
    elites_worker::cli::main_with_args(std::env::args_os())
}
