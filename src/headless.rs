//! The `--no-ui` runs: evaluation reports (table or JSON), training, and map drawings.

pub mod reproduce;
pub mod train;

use crate::cli::{EvalArgs, MapsArgs, SessionArgs};
use crate::config::Config;
use crate::controller::{self, Controller};
use crate::eval::{self, MapReport};
use crate::map::{self, Map};
use crate::mapgen::MapSource;
use crate::sim::{Vec2, world::World};
use anyhow::{Context, bail};
use std::io::Write;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, OnceLock};

/// The maps `--map` names, with their default episode counts. `all` is env1–env4 (500 each)
/// and random20 (1000), the paper's Table 2 protocol; `gen:KIND` is 500 episodes, each on
/// its own generated map.
pub fn resolve_maps(arg: &str) -> anyhow::Result<Vec<(MapSource, u64)>> {
    if arg == "all" {
        return map::BUNDLED
            .iter()
            .map(|(name, _)| {
                let n = if *name == "random20" { 1000 } else { 500 };
                Ok((MapSource::Fixed(Map::resolve(name)?), n))
            })
            .collect();
    }
    Ok(vec![(MapSource::resolve(arg)?, 500)])
}

/// The controller `--controller` or `--policy` names (`--policy` wins when both are given is
/// refused as ambiguous).
pub fn resolve_controller(
    session: &SessionArgs,
    cfg: &Config,
) -> anyhow::Result<Box<dyn Controller>> {
    match (&session.controller, &session.policy) {
        (Some(_), Some(_)) => bail!("give either --controller or --policy, not both"),
        (_, Some(policy)) => crate::policy::load_controller(policy, &cfg.sim),
        (name, None) => {
            let name = name.as_deref().unwrap_or("apf");
            controller::classical(name, &cfg.sim).with_context(|| {
                format!(
                    "unknown controller `{name}` (known: {})",
                    controller::CLASSICAL.join(", ")
                )
            })
        }
    }
}

/// Members an ensemble takes at most: each is a whole actor evaluated every step.
pub const MAX_ENSEMBLE: usize = 16;

/// The controller `--ensemble P1,P2,...` names: the mean of the policies' actions.
fn ensemble(
    list: &str,
    session: &SessionArgs,
    cfg: &Config,
) -> anyhow::Result<Box<dyn Controller>> {
    if session.policy.is_some() || session.controller.is_some() {
        bail!("give --ensemble alone: it names its policies, --policy and --controller name one");
    }
    let names: Vec<&str> = list.split(',').map(str::trim).collect();
    if !(2..=MAX_ENSEMBLE).contains(&names.len()) {
        bail!(
            "--ensemble takes 2 to {MAX_ENSEMBLE} policies, comma-separated; got {}",
            names.len()
        );
    }
    if let Some(i) = names.iter().position(|n| n.is_empty()) {
        bail!("--ensemble: policy {} of the list is empty", i + 1);
    }
    let members = names
        .iter()
        .map(|n| crate::policy::load_controller(n, &cfg.sim))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Box::new(controller::Ensemble::new(members)))
}

/// Episodes per map an evaluation takes at most: each keeps a small result for the report
/// (tens of bytes), so this bounds its memory to a few hundred MB.
pub const MAX_EVAL_EPISODES: u64 = 10_000_000;

pub fn eval(session: &SessionArgs, args: &EvalArgs) -> anyhow::Result<()> {
    if let Some(n) = args.episodes
        && !(1..=MAX_EVAL_EPISODES).contains(&n)
    {
        anyhow::bail!("--episodes must be between 1 and {MAX_EVAL_EPISODES} per map, not {n}");
    }
    if let Some(key) = session
        .files
        .set
        .iter()
        .map(|kv| kv.split_once('=').map_or(kv.as_str(), |(k, _)| k).trim())
        .find(|k| k.starts_with("train.") || *k == "train")
    {
        // An evaluation trains nothing: the value would be read, checked and ignored.
        bail!("eval --no-ui does not use train.* (--set {key}): it evaluates, it does not train");
    }
    let cfg = Config::load_with_overrides(session.files.config.as_deref(), &session.files.set)?;
    let maps = resolve_maps(session.map.as_deref().unwrap_or("env1"))?;
    let ctrl = match &args.ensemble {
        Some(list) => ensemble(list, session, &cfg)?,
        None => resolve_controller(session, &cfg)?,
    };
    // Set before the trace is made, so that a signal after that finds it (one in the
    // microseconds between its creation and `writing` leaves it, empty).
    let guard = args
        .trace
        .as_ref()
        .map(|_| TraceGuard::install())
        .transpose()?;
    let mut trace = match (&args.trace, &guard) {
        (Some(p), Some(g)) => {
            let (file, created) = open_trace(p)?;
            if created {
                g.writing(p);
            }
            Some(Named {
                inner: std::io::BufWriter::new(file),
                path: p.display().to_string(),
            })
        }
        _ => None,
    };
    let started = std::time::Instant::now();
    let t: Option<&mut dyn Write> = trace.as_mut().map(|w| w as &mut dyn Write);
    let reports = evaluate_maps(
        &maps,
        &cfg.sim,
        ctrl.as_ref(),
        args.episodes,
        args.seed.unwrap_or(0),
        t,
    )
    .and_then(|r| match trace.take() {
        Some(mut w) => w.flush().map(|()| r).map_err(Into::into),
        None => Ok(r),
    });
    let reports = match reports {
        Ok(r) => r,
        Err(e) => {
            // A trace this command created and could not finish would be refused by the
            // same command run again: it goes with the failure.
            if let Some(g) = &guard {
                g.finish(false);
            }
            return Err(e);
        }
    };
    if let Some(g) = &guard {
        g.finish(true);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if args.json {
        let doc = report_json(
            &ctrl.name(),
            args.seed.unwrap_or(0),
            &cfg.sim.reward,
            &reports,
        );
        writeln!(out, "{}", serde_json::to_string_pretty(&doc)?)?;
    } else {
        write!(out, "{}", table(&reports))?;
    }
    crate::say!("evaluated in {elapsed:.2} s");
    Ok(())
}

/// The trace file, and whether this call created it. A trace never replaces a file (it could
/// be the very map or policy this evaluation reads), nor one a link points to; a device or
/// pipe (/dev/stdout, a FIFO) is written to. `create_new` makes the check and the creation
/// one step (and refuses a link, dangling or not, to a file that does not exist yet).
fn open_trace(p: &std::path::Path) -> anyhow::Result<(std::fs::File, bool)> {
    let exists = || {
        anyhow::anyhow!(
            "{}: exists; a trace never replaces a file (remove it or name another)",
            p.display()
        )
    };
    let open = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open(p)
            .with_context(|| format!("{}: cannot open", p.display()))
    };
    // A descriptor the caller opened (`--trace /dev/fd/3 3>t.jsonl`, /dev/stdout
    // redirected to a file) is written to whatever it leads to: the shell made it. The
    // standard ones are shared, not opened again: a second opening of a file would write
    // from its start, over what the command prints there.
    use std::os::fd::AsFd;
    let standard = match p.to_str() {
        Some("/dev/stdout") => Some(std::io::stdout().as_fd().try_clone_to_owned()),
        Some("/dev/stderr") => Some(std::io::stderr().as_fd().try_clone_to_owned()),
        _ => None,
    };
    if let Some(fd) = standard {
        let fd = fd.with_context(|| format!("{}: cannot open", p.display()))?;
        return Ok((std::fs::File::from(fd), false));
    }
    if ["/dev/fd/", "/proc/self/fd/"]
        .iter()
        .any(|s| p.as_os_str().to_string_lossy().starts_with(s))
    {
        return Ok((open()?, false));
    }
    match std::fs::metadata(p) {
        Ok(m) if m.is_file() => Err(exists()),
        Ok(m) if m.is_dir() => bail!("{}: is a directory", p.display()),
        Ok(_) => {
            let f = open()?;
            // A file put there since the check is not written over either.
            if f.metadata().is_ok_and(|m| m.is_file()) {
                return Err(exists());
            }
            Ok((f, false))
        }
        Err(_) => match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(p)
        {
            Ok(f) => Ok((f, true)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(exists()),
            Err(e) => Err(e).with_context(|| format!("{}: cannot create", p.display())),
        },
    }
}

/// A stop signal during an evaluation (Ctrl-C, SIGTERM, SIGHUP: `crate::signals`) removes the trace it was writing: a part of one would be taken
/// for the whole (and refused by the same command run again). One state, changed only by
/// compare-and-swap, so the handler and the finishing evaluation never both act: a whole
/// trace is never removed, an interrupted one never reported.
struct TraceGuard {
    shared: Arc<(AtomicU8, OnceLock<std::path::PathBuf>)>,
}

impl TraceGuard {
    /// No trace of ours (not made yet, or a device the shell opened).
    const IDLE: u8 = 0;
    const WRITING: u8 = 1;
    const WHOLE: u8 = 2;
    const INTERRUPTED: u8 = 3;

    fn install() -> anyhow::Result<TraceGuard> {
        let shared = Arc::new((AtomicU8::new(Self::IDLE), OnceLock::new()));
        let theirs = Arc::clone(&shared);
        // The eval takes no other watch: what fails here is the process, not a second handler.
        let installed = crate::signals::watch(move |stop| {
            let (state, path) = &*theirs;
            let ours = state.compare_exchange(
                Self::WRITING,
                Self::INTERRUPTED,
                Ordering::SeqCst,
                Ordering::SeqCst,
            );
            if let (Ok(_), Some(p)) = (ours, path.get()) {
                let _ = std::fs::remove_file(p);
                crate::say!(
                    "\ninterrupted{}: the unfinished trace is removed",
                    stop.by()
                );
            }
            std::process::exit(stop.exit_code());
        });
        installed?;
        Ok(TraceGuard { shared })
    }

    /// The trace at `p` is this command's, being written.
    fn writing(&self, p: &std::path::Path) {
        let _ = self.shared.1.set(p.to_path_buf());
        self.shared.0.store(Self::WRITING, Ordering::SeqCst);
    }

    /// The evaluation is over: a `whole` trace is left to the user (Ctrl-C no longer touches
    /// it), an unfinished one of ours removed. If a signal came first, its handler is
    /// removing the trace and ends the process: wait.
    fn finish(&self, whole: bool) {
        let (state, path) = &*self.shared;
        let to = if whole { Self::WHOLE } else { Self::IDLE };
        match state.compare_exchange(Self::WRITING, to, Ordering::SeqCst, Ordering::SeqCst) {
            Ok(_) if !whole => {
                if let Some(p) = path.get() {
                    let _ = std::fs::remove_file(p);
                }
            }
            Ok(_) | Err(Self::IDLE) => {}
            Err(_) => {
                // Bounded: should that thread have died, the process still ends as the
                // signal asked.
                std::thread::sleep(std::time::Duration::from_secs(5));
                std::process::exit(crate::signals::exit_code());
            }
        }
    }
}

/// A writer whose errors name its file (`--trace /dev/full` said only "No space left on
/// device").
struct Named<W> {
    inner: W,
    path: String,
}

impl<W: Write> Write for Named<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let path = &self.path;
        self.inner
            .write(buf)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{path}: writing the trace: {e}")))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let path = &self.path;
        self.inner
            .flush()
            .map_err(|e| std::io::Error::new(e.kind(), format!("{path}: writing the trace: {e}")))
    }
}

/// Evaluates `ctrl` on each map (`episodes` per map, else the map's protocol count).
pub fn evaluate_maps(
    maps: &[(MapSource, u64)],
    sim: &crate::sim::SimConfig,
    ctrl: &dyn Controller,
    episodes: Option<u64>,
    seed: u64,
    mut trace: Option<&mut dyn Write>,
) -> anyhow::Result<Vec<MapReport>> {
    let mut reports = Vec::new();
    // A bar on a terminal (a large --episodes runs a while), nothing otherwise.
    let total: u64 = maps.iter().map(|(_, d)| episodes.unwrap_or(*d)).sum();
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} episodes  {msg}  eta {eta}")
            .expect("a valid template"),
    );
    for (map, default_n) in maps {
        let n = episodes.unwrap_or(*default_n);
        bar.set_message(map.name());
        let t: Option<&mut dyn Write> = trace.as_mut().map(|w| &mut **w as &mut dyn Write);
        reports.push(eval::evaluate_source(map, sim, ctrl, n, seed, t, &|k| {
            bar.inc(k)
        })?);
    }
    bar.finish_and_clear();
    Ok(reports)
}

/// The `eval --json` document.
pub fn report_json(
    controller: &str,
    seed: u64,
    reward: &crate::sim::RewardConfig,
    reports: &[MapReport],
) -> serde_json::Value {
    serde_json::json!({
        "navtui": env!("CARGO_PKG_VERSION"),
        "controller": controller,
        "seed": seed,
        "reward": eval::reward_json(reward),
        "maps": reports,
    })
}

fn pct(x: f64) -> String {
    format!("{:.1}%", 100.0 * x)
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

pub fn table(reports: &[MapReport]) -> String {
    // As wide as the longest name (map names are at most 64 characters).
    let w = reports
        .iter()
        .map(|r| r.map.chars().count())
        .max()
        .unwrap_or(0)
        .max(10);
    let mut s = format!(
        "{:<w$} {:>8} {:>8} {:>9} {:>8} {:>10} {:>10} {:>10}\n",
        "map",
        "episodes",
        "success",
        "collision",
        "timeout",
        "mean_steps",
        "mean_path",
        "path_ratio"
    );
    for r in reports {
        s += &format!(
            "{:<w$} {:>8} {:>8} {:>9} {:>8} {:>10} {:>10} {:>10}\n",
            r.map,
            r.episodes,
            pct(r.success),
            pct(r.collision),
            pct(r.timeout),
            opt(r.mean_steps, 1),
            opt(r.mean_path_length, 1),
            opt(r.path_ratio, 3)
        );
    }
    s
}

/// Draws a map as text: `#` obstacle, `+` border, `.` free. Rows are half as many as columns
/// because a terminal cell is about twice as tall as it is wide.
pub fn render_map(map: &Map, random: &[crate::map::Obstacle], cols: usize) -> String {
    let mut world = World::new(map);
    world.set_random(random);
    let cols = cols.max(4);
    let rows = (cols / 2).max(2);
    let (cw, ch) = (map.size[0] / cols as f64, map.size[1] / rows as f64);
    let mut s = String::new();
    s += &format!("+{}+\n", "-".repeat(cols));
    for j in (0..rows).rev() {
        s.push('|');
        for i in 0..cols {
            // Supersampled, so that walls thinner than a cell stay visible.
            // At most 4 × 4 samples a cell: on a 100 000-unit map a sample every 3 units
            // took minutes (walls thinner than a quarter cell may then be missed).
            let (sx, sy) = (
                ((cw / 3.0).ceil() as usize).clamp(1, 4),
                ((ch / 3.0).ceil() as usize).clamp(1, 4),
            );
            let hit = (0..sx * sy).any(|n| {
                let p = Vec2::new(
                    (i as f64 + (n % sx) as f64 / sx as f64) * cw,
                    (j as f64 + (n / sx) as f64 / sy as f64) * ch,
                );
                world
                    .shapes()
                    .iter()
                    .any(|sh| sh.distance_to_point(p) <= 1.5)
            });
            s.push(if hit { '#' } else { ' ' });
        }
        s += "|\n";
    }
    s += &format!("+{}+\n", "-".repeat(cols));
    s
}

pub fn maps(args: &MapsArgs) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if let Some(crate::cli::MapsCommand::Generate(g)) = &args.action {
        let map = crate::mapgen::generate(g.kind, g.seed, &Default::default())
            .map_err(anyhow::Error::msg)?;
        let text = crate::mapgen::to_toml(
            &map,
            &format!(
                "navtui maps generate --kind {} --seed {} ({} obstacles, checked solvable)",
                g.kind.name(),
                g.seed,
                map.obstacles.len()
            ),
        );
        match &g.out {
            Some(path) => {
                if !g.force && std::fs::symlink_metadata(path).is_ok() {
                    bail!("{}: exists (give --force to replace it)", path.display());
                }
                crate::fsio::write_atomic(path, text.as_bytes())
                    .with_context(|| format!("{}: cannot write", path.display()))?;
                crate::say!(
                    "wrote {} ({} obstacles)",
                    path.display(),
                    map.obstacles.len()
                );
            }
            None => out.write_all(text.as_bytes())?,
        }
        return Ok(());
    }
    match &args.name {
        Some(name) => {
            let m = Map::resolve(name)?;
            writeln!(out, "{} ({} x {})", m.name, m.size[0], m.size[1])?;
            // Random obstacles as evaluation episode 0 of seed 0 places them.
            let random = match m.random {
                Some(_) => {
                    crate::sim::Drawer::new(&m, &Default::default())?
                        .eval_episode(0, 0)?
                        .random
                }
                None => Vec::new(),
            };
            write!(out, "{}", render_map(&m, &random, usize::from(args.width)))?;
            if let Some(r) = m.random {
                writeln!(
                    out,
                    "{} random {} x {} squares, drawn anew every episode (shown: episode 0, seed 0)",
                    r.count, r.size, r.size
                )?;
            }
        }
        None => {
            for (name, _) in map::BUNDLED {
                let m = Map::resolve(name)?;
                writeln!(
                    out,
                    "{name:<10} {:<10} {} obstacles",
                    m.name,
                    m.obstacles.len()
                )?;
            }
        }
    }
    Ok(())
}
