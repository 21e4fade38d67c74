use clap::Parser;
use gaitplan::cli::{Cli, Command};

fn main() {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Plan(args) => gaitplan::cli::plan::run(&args),
        Command::Sweep(args) => gaitplan::cli::sweep::run(&args),
        Command::Gateway(args) => gaitplan::gateway::run(args).into(),
        Command::Serve(args) => match gaitplan::service::run_serve(args) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("gaitplan serve: {e:#}");
                1
            }
        },
        Command::Openapi => {
            print!("{}", gaitplan::service::openapi_json());
            0
        }
    };
    std::process::exit(code);
}
