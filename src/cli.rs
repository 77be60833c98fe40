//! Command-line types (clap only; the work happens in `headless` and `ui`).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "navtui",
    version,
    about = "Deep-RL navigation simulator and policy playground",
    after_help = "Without a command, opens the interactive session. Its flags (--map, --policy, --controller, --config, --set, --mouse) may also come after `eval` (--config, --set and --mouse after `train`, --config and --set after `reproduce`); a flag given both before and after the command is refused."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Flags of the interactive session (a bare `navtui`, `eval` and `train`). Only the commands
/// that use them parse them, so each command's help lists its own flags; given before the
/// subcommand (`navtui --map env2 eval`), they are the top level's, and [`Cli::session`]
/// joins the two.
#[derive(Debug, Args, Clone, Default)]
pub struct SessionArgs {
    /// Map: env1..env4, random20 or a map TOML file (default env1); eval --no-ui also takes
    /// gen:rooms|clutter|corridors|mixed (a generated map each episode) and all (the five
    /// bundled maps). Not train's: its stages name its maps.
    #[arg(long)]
    pub map: Option<String>,
    /// A policy: a name in policies/, a run's --out stem, or a path to its .safetensors file.
    /// Without it or --controller, the session runs policies/default if there is one (else
    /// apf), and eval --no-ui runs apf. Not train's.
    #[arg(long)]
    pub policy: Option<String>,
    /// A classical controller: straight, apf (eval --no-ui's default) or planner (privileged:
    /// it sees the whole map). Not with --policy; not train's.
    #[arg(long)]
    pub controller: Option<String>,
    #[command(flatten)]
    pub files: ConfigArgs,
    /// Enable the mouse in the interactive session (not with --no-ui): left click places the
    /// target, right click the start.
    #[arg(long)]
    pub mouse: bool,
}

/// The config a command reads: a file, then single values.
#[derive(Debug, Args, Clone, Default)]
pub struct ConfigArgs {
    /// A TOML config overriding [sim] and [train] defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one config value, applied after the file and the other flags, e.g.
    /// `--set train.ddpg.actor_lr=3e-5` (repeatable; the value is TOML, a bare word a string).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl Cli {
    /// The session flags the command line gives, before the subcommand and after it (a flag
    /// given in both places is refused: which one would win is a guess).
    pub fn session(&self) -> Result<SessionArgs, String> {
        let top = &self.session;
        let sub = match &self.command {
            Some(Command::Eval(a)) => a.session.clone(),
            // Its stages name its maps and it drives its own actor: no --map, --policy,
            // --controller after it (before it, they are refused by the mode's check).
            Some(Command::Train(a)) => SessionArgs {
                files: a.files.clone(),
                mouse: a.mouse,
                ..SessionArgs::default()
            },
            Some(Command::Reproduce(a)) => SessionArgs {
                files: a.files.clone(),
                ..SessionArgs::default()
            },
            _ => return Ok(top.clone()),
        };
        let twice = [
            ("--map", top.map.is_some() && sub.map.is_some()),
            ("--policy", top.policy.is_some() && sub.policy.is_some()),
            (
                "--controller",
                top.controller.is_some() && sub.controller.is_some(),
            ),
            (
                "--config",
                top.files.config.is_some() && sub.files.config.is_some(),
            ),
            ("--mouse", top.mouse && sub.mouse),
        ];
        if let Some((flag, _)) = twice.iter().find(|(_, both)| *both) {
            return Err(format!(
                "{flag} is given both before and after the subcommand: give it once"
            ));
        }
        Ok(SessionArgs {
            map: top.map.clone().or(sub.map),
            policy: top.policy.clone().or(sub.policy),
            controller: top.controller.clone().or(sub.controller),
            files: ConfigArgs {
                config: top.files.config.clone().or(sub.files.config),
                // In the order they were typed: a later --set of a key wins.
                set: top.files.set.iter().cloned().chain(sub.files.set).collect(),
            },
            mouse: top.mouse || sub.mouse,
        })
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Evaluate a controller or policy on the fixed episode sets.
    Eval(EvalArgs),
    /// Train a policy (DDPG).
    Train(TrainArgs),
    /// List the bundled maps or draw one as text.
    Maps(MapsArgs),
    /// What this build and machine offer (version, AMX-BF16 for `--precision bf16`).
    Info,
    /// Train the paper's experiments over several seeds, evaluate them, and write Table 2
    /// (Markdown and JSON) with its pictures.
    Reproduce(ReproduceArgs),
    /// Draw training curves (CSV logs) or evaluation traces as PNG or SVG.
    Plot(PlotArgs),
}

#[derive(Debug, Args, Clone)]
pub struct ReproduceArgs {
    /// Accepted for symmetry with train and eval: reproduce is always headless.
    #[arg(long)]
    pub no_ui: bool,
    /// The study's directory: runs DIR/expE-seedS.*, evaluations, tables, pictures.
    #[arg(long)]
    pub out: PathBuf,
    /// Experiments (1-4: the paper's; 5: navtui's recipe), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [1u8, 2, 3, 4],
          value_parser = clap::value_parser!(u8).range(1..=5))]
    pub experiments: Vec<u8>,
    /// Seeds, comma-separated (each at most 2^63 − 1).
    #[arg(long, value_delimiter = ',', default_values_t = [1u64, 2, 3],
          value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub seeds: Vec<u64>,
    /// Episodes per run (as `train --episodes`; default the paper's 40 000).
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Runs trained at once (default: the number of cores). With fewer runs than cores,
    /// each uses `--threads2` (same results).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Evaluation episodes per map (default the paper's protocol: 500, and 1 000 on
    /// random20).
    #[arg(long)]
    pub eval_episodes: Option<u64>,
    /// Print the runs as `navtui train` commands, one per line, and do nothing else.
    #[arg(long, conflicts_with = "collect")]
    pub plan: bool,
    /// Train nothing: evaluate and tabulate the finished runs DIR holds.
    #[arg(long)]
    pub collect: bool,
    /// Add the held-out generated maps (`gen:mixed`, 500 episodes each on its own map, seed
    /// 0) as a column: maps no run trained or was selected on.
    #[arg(long)]
    pub held_out: bool,
    #[command(flatten)]
    pub files: ConfigArgs,
}

#[derive(Debug, Args, Clone)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: PlotWhat,
}

#[derive(Debug, Subcommand, Clone)]
pub enum PlotWhat {
    /// Training success over the last N episodes against episode, one line per CSV log.
    Curves {
        /// Training logs (OUT.csv of `navtui train`).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// The picture: .png or .svg.
        #[arg(short = 'o', long)]
        out: PathBuf,
        /// Episodes in the moving window.
        #[arg(long, default_value_t = 100)]
        window: usize,
        /// Replace an existing picture at --out.
        #[arg(long)]
        force: bool,
    },
    /// The paths of an evaluation trace (`eval --trace`) drawn on its map.
    Trace {
        /// A trace file (JSON lines).
        file: PathBuf,
        /// The picture: .png or .svg.
        #[arg(short = 'o', long)]
        out: PathBuf,
        /// Episodes drawn (the first N of the trace).
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Replace an existing picture at --out.
        #[arg(long)]
        force: bool,
    },
}

#[derive(Debug, Args, Clone)]
pub struct EvalArgs {
    /// Run headless and print a report instead of opening the session.
    #[arg(long)]
    pub no_ui: bool,
    /// Episodes per map (default 500; 1000 for random20 under --map all). With --no-ui.
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Seed of the episode sets (default 0: the protocol's, which the README's tables use).
    /// With --no-ui.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print one JSON document instead of the table. With --no-ui.
    #[arg(long)]
    pub json: bool,
    /// Write every episode and step as JSON lines to this file. With --no-ui.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Steer by the mean of several policies' actions: 2 to 16 of them, comma-separated,
    /// each as --policy takes it (`default,runs/a,runs/b.safetensors`). With --no-ui; not
    /// with --policy or --controller.
    #[arg(long, value_name = "P1,P2,...")]
    pub ensemble: Option<String>,
    /// Parsed here; the commands read them through [`Cli::session`].
    #[command(flatten)]
    pub session: SessionArgs,
}

#[derive(Debug, Args, Clone)]
pub struct TrainArgs {
    /// Train headless (a progress bar and log lines) instead of in the live session.
    #[arg(long)]
    pub no_ui: bool,
    /// Preset: the paper's 1 flat+simple, 2 hierarchical+simple, 3 flat+curriculum,
    /// 4 hierarchical+curriculum; 5 navtui's recipe (4 with the changes the README's study
    /// measured to help: egocentric observation, a larger replay memory, a last stage of
    /// Env-2 and generated maps taking turns, a new map every episode, γ 0.97, a collision
    /// reward of −5, progress measured along the way round the obstacles; see README).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
    pub experiment: Option<u8>,
    /// Seeds everything (default 1; at most 2^63 − 1, so that files can record it).
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub seed: Option<u64>,
    /// Output stem: writes OUT.safetensors, OUT.toml, OUT.csv, OUT.ckpt.* (default
    /// policies/expE-seedS, or policies/expx-seedS without --experiment).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Total episodes over all stages (scales the schedule; default the paper's 40 000).
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Continue from a checkpoint (OUT.ckpt.safetensors).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Branch a new run (--out) from a checkpoint (a stage's end, `train.stage_checkpoints`):
    /// its state and log, and its config with --set's changes to what comes after it.
    #[arg(long)]
    pub fork: Option<PathBuf>,
    /// Use a second thread inside each DDPG update (same results, faster).
    #[arg(long)]
    pub threads2: bool,
    /// The update's arithmetic: f32 (the paper's, the default) or bf16 (the CPU's AMX
    /// matrix unit, f32 accumulation; see `navtui info`). Sets train.precision.
    #[arg(long, value_parser = ["f32", "bf16"])]
    pub precision: Option<String>,
    /// Stop (with a checkpoint) after this many episodes of this invocation; --resume goes on.
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// Replace an existing run with the same --out stem (without it, that is refused).
    #[arg(long)]
    pub force: bool,
    /// Parsed here; the commands read them through [`Cli::session`].
    #[command(flatten)]
    pub files: ConfigArgs,
    /// Enable the mouse in the live run (not with --no-ui).
    #[arg(long)]
    pub mouse: bool,
}

#[derive(Debug, Args, Clone)]
#[command(args_conflicts_with_subcommands = true)]
pub struct MapsArgs {
    #[command(subcommand)]
    pub action: Option<MapsCommand>,
    /// Draw this map (a name or a file) as text.
    pub name: Option<String>,
    /// Columns of the drawing (rows are half as many: terminal cells are tall).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u16).range(4..=1000))]
    pub width: u16,
}

#[derive(Debug, Subcommand, Clone)]
pub enum MapsCommand {
    /// Write a procedurally generated map (checked solvable) as a map file.
    Generate(GenerateArgs),
}

#[derive(Debug, Args, Clone)]
pub struct GenerateArgs {
    /// rooms: walls with doors; clutter: scattered blocks and discs; corridors: long walls
    /// with gaps; mixed: one of the three, chosen by the seed.
    #[arg(long, value_enum)]
    pub kind: crate::mapgen::Kind,
    /// Seed of the generator: the same kind and seed give the same map.
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub seed: u64,
    /// The map file to write (refused if it exists, unless --force); without it, the map is
    /// printed.
    #[arg(short = 'o', long)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
}

/// "`command` does not use …" for the flags `given` (flag, whether it was) outside `uses`.
fn refuse(command: &str, given: &[(&str, bool)], uses: &[&str]) -> Result<(), String> {
    let unused: Vec<&str> = given
        .iter()
        .filter(|(flag, on)| *on && !uses.contains(flag))
        .map(|(flag, _)| *flag)
        .collect();
    if unused.is_empty() {
        Ok(())
    } else {
        Err(format!("{command} does not use {}", unused.join(", ")))
    }
}

impl SessionArgs {
    /// Refuses the session flags that `command` has no use for (given before a subcommand,
    /// they are parsed whatever it is): given, they would be silently ignored.
    pub fn refuse_unused(&self, command: &str, uses: &[&str]) -> Result<(), String> {
        let given = [
            ("--map", self.map.is_some()),
            ("--policy", self.policy.is_some()),
            ("--controller", self.controller.is_some()),
            ("--config", self.files.config.is_some()),
            ("--set", !self.files.set.is_empty()),
            ("--mouse", self.mouse),
        ];
        refuse(command, &given, uses)
    }
}

impl EvalArgs {
    /// Refuses the report's flags, which only `--no-ui` uses: the interactive session would
    /// ignore them.
    pub fn refuse_report_flags(&self) -> Result<(), String> {
        let given = [
            ("--episodes", self.episodes.is_some()),
            ("--seed", self.seed.is_some()),
            ("--json", self.json),
            ("--trace", self.trace.is_some()),
            ("--ensemble", self.ensemble.is_some()),
        ];
        refuse(
            "eval without --no-ui (the interactive session, which runs until you quit)",
            &given,
            &[],
        )
        .map_err(|e| format!("{e}: add --no-ui for a report"))
    }
}
