use clap::Parser;
use navtui::cli::{Cli, Command};
use navtui::headless;

fn run(cli: Cli) -> anyhow::Result<()> {
    match &cli.command {
        Some(Command::Eval(args)) if args.no_ui => headless::eval(&cli.session, args),
        Some(Command::Maps(args)) => headless::maps(args),
        _ => anyhow::bail!("the interactive session is not built yet: pass --no-ui"),
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
