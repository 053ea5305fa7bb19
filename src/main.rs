use clap::Parser;

fn main() -> std::process::ExitCode {
    agvuav::cli::run(agvuav::cli::Cli::parse())
}
