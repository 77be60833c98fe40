use clap::Parser;
use navtui::cli::{Cli, Command};
use navtui::headless;

fn run(cli: Cli) -> anyhow::Result<i32> {
    match &cli.command {
        Some(Command::Eval(args)) if args.no_ui => headless::eval(&cli.session, args).map(|_| 0),
        Some(Command::Train(args)) if args.no_ui => {
            match headless::train::train(&cli.session, args)? {
                headless::train::Ended::Interrupted => Ok(130),
                _ => Ok(0),
            }
        }
        Some(Command::Maps(args)) => headless::maps(args).map(|_| 0),
        _ => anyhow::bail!("the interactive session is not built yet: pass --no-ui"),
    }
}

fn main() {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(1);
        }
    }
}
