use clap::Parser;
use navtui::cli::{Cli, Command, SessionArgs, TrainArgs};
use navtui::config::Config;
use navtui::headless;
use navtui::worker::{Mode, Speed, WorkerConfig};

fn run(cli: Cli) -> anyhow::Result<i32> {
    let session = cli.session().map_err(anyhow::Error::msg)?;
    let unused = |command: &str, uses: &[&str]| {
        session
            .refuse_unused(command, uses)
            .map_err(anyhow::Error::msg)
    };
    match &cli.command {
        Some(Command::Eval(a)) if a.no_ui => unused(
            "eval --no-ui",
            &["--map", "--policy", "--controller", "--config", "--set"],
        )?,
        Some(Command::Eval(a)) => a.refuse_report_flags().map_err(anyhow::Error::msg)?,
        Some(Command::Train(a)) if a.no_ui => unused("train --no-ui", &["--config", "--set"])?,
        // Its stages name its maps, and it drives its own actor.
        Some(Command::Train(_)) => {
            unused("train without --no-ui", &["--config", "--set", "--mouse"])?
        }
        Some(Command::Maps(_)) => unused("maps", &[])?,
        Some(Command::Info) => unused("info", &[])?,
        _ => {}
    }
    match &cli.command {
        Some(Command::Eval(args)) if args.no_ui => headless::eval(&session, args).map(|_| 0),
        Some(Command::Train(args)) if args.no_ui => match headless::train::train(&session, args)? {
            headless::train::Ended::Interrupted => Ok(navtui::signals::exit_code()),
            _ => Ok(0),
        },
        Some(Command::Maps(args)) => headless::maps(args).map(|_| 0),
        Some(Command::Reproduce(args)) => headless::reproduce::reproduce(&session, args),
        Some(Command::Plot(args)) => headless::reproduce::plot(&session, args).map(|_| 0),
        Some(Command::Info) => {
            println!("navtui {}", env!("CARGO_PKG_VERSION"));
            println!("{}", navtui::nn::amx::describe());
            Ok(0)
        }
        Some(Command::Train(args)) => open_session(&session, Mode::Train, Some(args)),
        Some(Command::Eval(_)) | None => open_session(&session, Mode::Eval, None),
    }
}

/// Opens the interactive session: on Env-1 with the bundled default policy if there is
/// one (else `apf`) unless the flags say otherwise.
fn open_session(s: &SessionArgs, mode: Mode, train: Option<&TrainArgs>) -> anyhow::Result<i32> {
    let mut cfg =
        Config::load_with_experiment(s.files.config.as_deref(), train.and_then(|t| t.experiment))?;
    let mut seed = 0;
    let mut out = None;
    if let Some(t) = train {
        if t.resume.is_some() || t.fork.is_some() || t.stop_after.is_some() {
            anyhow::bail!("--resume, --fork and --stop-after are for headless runs: add --no-ui");
        }
        if let Some(stem) = &t.out {
            // The live run writes what `train --no-ui --out` would, and as carefully.
            headless::train::check_stem(stem)?;
            out = Some(headless::train::claim(stem.clone(), t.force)?.stem);
        } else if t.force {
            anyhow::bail!("--force replaces an existing run at --out: give --out");
        }
        if let Some(e) = t.episodes {
            cfg.train.episodes = e;
        }
        cfg.train.parallel_update |= t.threads2;
        if let Some(p) = &t.precision {
            cfg.train.precision = headless::train::precision(p)?;
        }
        seed = t.seed.unwrap_or(1);
    }
    let cfg = cfg.with_sets(&s.files.set)?;
    check_session_flags(s, &cfg)?;
    if mode == Mode::Train && cfg.train.precision == navtui::nn::Precision::Bf16 {
        // Refused here, before the terminal is taken over, not later in the worker.
        navtui::nn::amx::support()
            .map_err(|e| anyhow::anyhow!("train.precision = \"bf16\" needs AMX-BF16: {e}"))?;
    }
    let default_policy =
        std::path::Path::new(navtui::policy::POLICY_DIR).join("default.safetensors");
    let policy = match (&s.policy, &s.controller) {
        (Some(p), _) => Some(p.clone()),
        // A training run drives its own actor: the default policy (which might not fit
        // the run's world) is not loaded for it.
        (None, None) if mode == Mode::Eval && default_policy.exists() => {
            Some("default".to_string())
        }
        _ => None,
    };
    if s.policy.is_none() && policy.is_some() {
        // Checked here, as a named one is, so that a world it does not fit (`--set
        // sim.beams=30`) is said before the terminal is taken over, with the way round.
        navtui::policy::load_controller("default", &cfg.sim).map_err(|e| {
            anyhow::anyhow!(
                "{e:#}\n(policies/default is the session's policy when none is named: name another with --policy, or a controller with --controller)"
            )
        })?;
    }
    let w = WorkerConfig {
        cfg,
        seed,
        map: s.map.clone().unwrap_or_else(|| "env1".into()),
        mode,
        policy,
        controller: s.controller.clone(),
        policies_dir: navtui::policy::POLICY_DIR.into(),
        speed: Speed::RealTime,
        paused: false,
        out,
        replace: train.is_some_and(|t| t.force),
    };
    // Checked last, after every flag and file, so that those errors come first. Exit 2: a
    // usage error, like clap's.
    use std::io::IsTerminal;
    let dumb = std::env::var("TERM").is_ok_and(|t| t == "dumb");
    if dumb || !(std::io::stdout().is_terminal() && std::io::stdin().is_terminal()) {
        navtui::say!(
            "error: the interactive session needs a terminal (stdin and stdout, TERM not dumb); for a headless run add --no-ui"
        );
        return Ok(2);
    }
    navtui::ui::run(w, s.mouse)?;
    Ok(navtui::signals::received().map_or(0, navtui::signals::Stop::exit_code))
}

/// The session's map, policy and controller, checked before the terminal is needed (the
/// worker loads them again once it runs).
fn check_session_flags(s: &SessionArgs, cfg: &Config) -> anyhow::Result<()> {
    if let Some(m) = &s.map {
        if m == "all" || m.starts_with("gen:") {
            anyhow::bail!(
                "--map {m}: the session shows one map (env1..env4, random20 or a map file); `all` and `gen:KIND` are for eval --no-ui"
            );
        }
        navtui::map::Map::resolve(m)?;
    }
    // The headless evaluation's own check: both given, an unknown name, a policy that
    // does not load.
    headless::resolve_controller(s, cfg)?;
    Ok(())
}

/// `text` with control characters (but line breaks and tabs) escaped: error messages quote
/// paths, names and values from the command line and from files, and an escape sequence in
/// one must not drive the user's terminal.
fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() && c != '\n' && c != '\t' {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn main() {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => std::process::exit(code),
        // A reader that went away (`navtui maps env1 | head -1`) is not an error of ours.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            std::process::exit(0)
        }
        Err(e) => {
            navtui::say!("error: {}", printable(&format!("{e:#}")));
            std::process::exit(1);
        }
    }
}
