//! `elites`: run, serve, resume and inspect quality-diversity runs.

fn main() -> std::process::ExitCode {
    elites_coordinator::cli::main_with_args(std::env::args_os())
}
