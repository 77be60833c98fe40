//! The worker thread: owns the simulator, the agent and their RNGs, runs training or
//! evaluation, obeys typed commands, and publishes the latest snapshot into a latest-wins
//! slot. It never waits for the UI: at "max" speed it steps as fast as headless, publishing
//! at most ~60 snapshots a second.

use crate::config::Config;
use crate::controller::{self, Controller};
use crate::map::{self, Map, Obstacle};
use crate::memory::ScanMemory;
use crate::policy::Policy;
use crate::rl::run::{Outputs, RunLog, selection_lines};
use crate::rl::train::{EpisodeSummary, Trainer};
use crate::sim::{Drawer, Env, EpisodeSpec, Event, Pose, Vec2};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub mod history;
pub use history::Track;
use history::map_label;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Train,
    Eval,
}

/// Simulation speed: real time is 10 steps a second (dt = 0.1 s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Speed {
    RealTime,
    X2,
    X10,
    X100,
    Max,
}

impl Speed {
    pub const ALL: [Speed; 5] = [
        Speed::RealTime,
        Speed::X2,
        Speed::X10,
        Speed::X100,
        Speed::Max,
    ];

    pub fn steps_per_second(self) -> Option<f64> {
        match self {
            Speed::RealTime => Some(10.0),
            Speed::X2 => Some(20.0),
            Speed::X10 => Some(100.0),
            Speed::X100 => Some(1000.0),
            Speed::Max => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Speed::RealTime => "1x",
            Speed::X2 => "2x",
            Speed::X10 => "10x",
            Speed::X100 => "100x",
            Speed::Max => "max",
        }
    }

    pub fn faster(self) -> Speed {
        let i = Speed::ALL.iter().position(|s| *s == self).unwrap_or(0);
        Speed::ALL[(i + 1).min(Speed::ALL.len() - 1)]
    }

    pub fn slower(self) -> Speed {
        let i = Speed::ALL.iter().position(|s| *s == self).unwrap_or(0);
        Speed::ALL[i.saturating_sub(1)]
    }
}

/// What the UI asks of the worker.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    TogglePause,
    /// One step while paused.
    Step,
    NextEpisode,
    RestartEpisode,
    SetSpeed(Speed),
    /// A map by name or path.
    SetMap(String),
    ToggleMode,
    /// Save the running policy as `policies/NAME`.
    Save(String),
    /// Load `policies/NAME` (or a path) and evaluate it.
    Load(String),
    PlaceTarget(f64, f64),
    PlaceStart(f64, f64),
    /// Cycle the field overlay: off → steering → value (training only) → off.
    CycleField,
    Quit,
}

/// What the field overlay shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FieldKind {
    #[default]
    Off,
    /// The action μ(s) in [−1, 1] (positive: turn left).
    Steering,
    /// The critic's Q(s, μ(s)).
    Value,
}

/// The network's view of the map: what it would do (or how it values being) at each cell of
/// a grid, for the current target and the agent's heading. `values[j * nx + i]` is cell
/// (i, j) from the bottom-left; `None` where the agent does not fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub kind: FieldKind,
    pub nx: usize,
    pub ny: usize,
    pub values: Vec<Option<f32>>,
}

/// Cells of the field's grid along the map's longer side.
pub const FIELD_CELLS: usize = 32;
/// The field is recomputed at most this often.
const FIELD_EVERY: Duration = Duration::from_millis(250);

/// What the worker reports besides snapshots.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    Info(String),
    Error(String),
    Saved(PathBuf),
    Loaded(String),
    /// The worker stopped on an error or a panic; the session should end.
    Fatal(String),
}

/// Training numbers for the side panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrainView {
    /// "4 hierarchical + curriculum" style: the actor and the schedule's stages.
    pub run: String,
    /// The stage under way (0-based), the number of stages, and its map.
    pub stage: usize,
    pub stages: usize,
    pub stage_map: String,
    /// Episodes finished, of the run's total.
    pub episode: u64,
    pub episodes: u64,
    /// The last selection evaluation: episode, success, map.
    pub last_selection: Option<(u64, f64, String)>,
    /// Set once the run has had all its episodes.
    pub done: Option<String>,
    pub sigma: f64,
    /// The planner drives the episode under way (`train.demos`): no noise, no actor.
    pub demo: bool,
    pub critic_loss: Option<f64>,
    pub mean_q: Option<f64>,
    pub max_q: Option<f64>,
    pub replay_len: usize,
    pub replay_capacity: usize,
    pub updates: u64,
}

/// Everything the UI draws, as plain data.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub mode: Mode,
    pub paused: bool,
    pub speed: Speed,
    pub map_name: String,
    pub map_size: [f64; 2],
    pub obstacles: Vec<Obstacle>,
    pub pose: [f64; 3],
    pub agent_size: [f64; 2],
    pub start: [f64; 3],
    pub target: [f64; 2],
    pub reach_radius: f64,
    /// Laser hit points, in beam order.
    pub beams: Vec<[f64; 2]>,
    pub trail: Vec<[f64; 2]>,
    /// Trails of the last few episodes, oldest first.
    pub old_trails: Vec<Vec<[f64; 2]>>,
    pub controller: String,
    pub episode: u64,
    pub step: u32,
    pub ret: f64,
    /// `None` for the first half second after a change of mode, speed, map, driver or pause,
    /// while the new rate is measured (a window straddling the change would show neither).
    pub steps_per_second: Option<f64>,
    pub train: Option<TrainView>,
    /// The current mode's finished episodes; its last segment is the current map's.
    pub history: Track,
    pub field: Option<Field>,
}

pub struct WorkerConfig {
    pub cfg: Config,
    pub seed: u64,
    pub map: String,
    pub mode: Mode,
    pub policy: Option<String>,
    pub controller: Option<String>,
    pub policies_dir: PathBuf,
    pub speed: Speed,
    pub paused: bool,
    /// The live run's output stem (`navtui train --out`): its log, policies and checkpoints,
    /// the same files `train --no-ui` writes.
    pub out: Option<PathBuf>,
    /// `--force`: the run at `out` replaces the one there, whose files go once the new run
    /// is made (a session that cannot start must not have deleted it).
    pub replace: bool,
}

pub struct WorkerHandle {
    pub commands: Sender<Command>,
    pub reports: Receiver<Report>,
    pub slot: Arc<Mutex<Option<Snapshot>>>,
    pub thread: JoinHandle<()>,
}

/// The policy or controller that evaluation runs, and the policy itself when it is one
/// (so that it can be saved again).
struct Driver {
    ctrl: Box<dyn Controller>,
    policy: Option<Box<Policy>>,
}

impl Driver {
    fn of_policy(policy: Policy, name: String, sim: &crate::sim::SimConfig) -> Driver {
        let ctrl = policy.controller(name, sim);
        Driver {
            ctrl: Box::new(ctrl),
            policy: Some(Box::new(policy)),
        }
    }

    fn name(&self) -> String {
        self.ctrl.name()
    }

    fn controller(&mut self) -> &mut dyn Controller {
        self.ctrl.as_mut()
    }
}

struct Evaluator {
    drawer: Drawer,
    env: Env,
    k: u64,
    spec: EpisodeSpec,
    ret: f64,
    /// Whether the driver has seen this episode's start (`Controller::begin`).
    begun: bool,
}

const TRAILS_KEPT: usize = 5;

struct Worker {
    cfg: Config,
    seed: u64,
    policies_dir: PathBuf,
    mode: Mode,
    speed: Speed,
    paused: bool,
    map: Map,
    driver: Driver,
    evaluator: Evaluator,
    trainer: Option<Trainer>,
    out: Option<PathBuf>,
    replace: bool,
    /// The live run's files, open while it trains with an output stem.
    log: Option<RunLog>,
    /// "training done — …" once the run has had all its episodes.
    done: Option<String>,
    /// The last selection evaluation: episode, success, map.
    last_selection: Option<(u64, f64, String)>,
    field_kind: FieldKind,
    field: Option<(Instant, Field)>,
    /// Seconds spent in training steps, for the wall time a saved policy reports.
    train_seconds: f64,
    last_stats: Option<(f64, f64, f64)>,
    trail: Vec<[f64; 2]>,
    old_trails: VecDeque<Vec<[f64; 2]>>,
    /// Finished episodes, training's and evaluation's apart.
    tracks: [Track; 2],
    /// The rate's window: its start, the step count then, and the last window's rate.
    rate: (Instant, u64, Option<f64>),
    total_steps: u64,
    reports: Sender<Report>,
    slot: Arc<Mutex<Option<Snapshot>>>,
}

fn driver_for(w: &WorkerConfig) -> anyhow::Result<Driver> {
    if let Some(p) = &w.policy {
        let policy = Policy::load(p, &w.cfg.sim)?;
        return Ok(Driver::of_policy(policy, format!("policy:{p}"), &w.cfg.sim));
    }
    let name = w.controller.as_deref().unwrap_or("apf");
    controller::classical(name, &w.cfg.sim)
        .map(|ctrl| Driver { ctrl, policy: None })
        .ok_or_else(|| anyhow::anyhow!("unknown controller `{name}`"))
}

impl Evaluator {
    fn new(map: &Map, w: &Config) -> anyhow::Result<Evaluator> {
        let mut drawer = Drawer::new(map, &w.sim)?;
        let mut env = Env::new(map, &w.sim);
        let spec = drawer.eval_episode(0, 0)?;
        env.reset(&spec);
        Ok(Evaluator {
            drawer,
            env,
            k: 0,
            spec,
            ret: 0.0,
            begun: false,
        })
    }

    fn begin(&mut self, k: u64) -> anyhow::Result<()> {
        self.k = k;
        self.spec = self.drawer.eval_episode(0, k)?;
        self.env.reset(&self.spec);
        self.ret = 0.0;
        self.begun = false;
        Ok(())
    }

    fn restart(&mut self) {
        self.env.reset(&self.spec);
        self.ret = 0.0;
        self.begun = false;
    }
}

impl Worker {
    fn env(&self) -> &Env {
        match (&self.mode, &self.trainer) {
            (Mode::Train, Some(t)) => t.env(),
            _ => &self.evaluator.env,
        }
    }

    fn trainer(&mut self) -> anyhow::Result<&mut Trainer> {
        if self.trainer.is_none() {
            // The run's own schedule (stages, curriculum): the run `train --no-ui` makes.
            let t = Trainer::new(self.cfg.clone(), self.seed)?;
            if let Some(stem) = &self.out {
                let out = Outputs { stem: stem.clone() };
                if std::mem::take(&mut self.replace) {
                    out.remove_existing()?;
                }
                self.log = Some(RunLog::open(&t, out)?);
            }
            self.trainer = Some(t);
        }
        Ok(self.trainer.as_mut().expect("just made"))
    }

    /// `label` names what the episode ran on (its segment).
    fn end_episode(&mut self, event: Event, ret: f64, steps: u32, label: &str) {
        let x = match (self.mode, &self.trainer) {
            (Mode::Train, Some(t)) => t.episode,
            _ => self.tracks[1].count() + 1,
        };
        let track = self.track();
        track.enter(label);
        track.push(x, ret, event, steps);
        let trail = std::mem::take(&mut self.trail);
        self.old_trails.push_back(trail);
        if self.old_trails.len() > TRAILS_KEPT {
            self.old_trails.pop_front();
        }
        self.trail.push(self.pos());
    }

    /// The current mode's track.
    fn track(&mut self) -> &mut Track {
        &mut self.tracks[usize::from(self.mode == Mode::Eval)]
    }

    /// What the current mode's episodes are on: the stage's map while training, the chosen
    /// map in eval mode.
    fn segment_label(&self) -> String {
        match (self.mode, &self.trainer) {
            (Mode::Train, Some(t)) => map_label(&t.stage_name(t.current_stage())).to_string(),
            _ => map_label(&self.map.name).to_string(),
        }
    }

    fn pos(&self) -> [f64; 2] {
        let p = self.env().pose();
        [p.pos.x, p.pos.y]
    }

    /// One simulation step in the current mode.
    fn step(&mut self) -> anyhow::Result<()> {
        self.total_steps += 1;
        match self.mode {
            Mode::Train => {
                if self.done.is_some() {
                    self.paused = true;
                    return Ok(());
                }
                let started = Instant::now();
                let t = self.trainer()?;
                let summary = t.step()?;
                self.train_seconds += started.elapsed().as_secs_f64();
                if let Some(s) = summary {
                    self.last_stats = s
                        .critic_loss
                        .zip(s.mean_q)
                        .zip(s.max_q)
                        .map(|((l, m), x)| (l, m, x));
                    // The trail of the finished episode ends at its last pose.
                    let p = self.trainer.as_ref().expect("training").env().pose();
                    self.trail.push([p.pos.x, p.pos.y]);
                    self.end_episode(s.event, s.ret, s.steps, map_label(&s.map));
                    self.trail.clear();
                    self.after_training_episode(&s)?;
                } else {
                    self.trail.push(self.pos());
                }
            }
            Mode::Eval => {
                let e = &mut self.evaluator;
                if e.env.is_done() {
                    let k = e.k + 1;
                    e.begin(k)?;
                    self.trail.clear();
                }
                if !self.evaluator.begun {
                    self.driver.controller().begin(&self.evaluator.env);
                    self.evaluator.begun = true;
                }
                let obs = self.evaluator.env.observation();
                let a = self.driver.controller().act(obs);
                let e = &mut self.evaluator;
                let s = e
                    .env
                    .step(if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) });
                e.ret += s.reward;
                let ret = e.ret;
                self.trail.push(self.pos());
                if s.done() {
                    let (steps, label) = (self.evaluator.env.steps(), self.segment_label());
                    self.end_episode(s.event, ret, steps, &label);
                    self.trail.pop();
                }
            }
        }
        Ok(())
    }

    /// What `train --no-ui` does after an episode: the log row, a selection when due (the
    /// best actor saved), a checkpoint when due, and the end of the run.
    fn after_training_episode(&mut self, s: &EpisodeSummary) -> anyhow::Result<()> {
        let seconds = self.train_seconds;
        let t = self.trainer.as_mut().expect("training");
        let selection = match self.log.as_mut() {
            Some(log) => log.episode_done(t, s, seconds)?,
            None if t.selection_due() => Some(t.select(seconds)?),
            None => None,
        };
        if let Some(sel) = selection {
            let r = &sel.report;
            self.last_selection = Some((t.episode, r.success, r.map.clone()));
            for line in selection_lines(t.episode, &sel) {
                self.report(Report::Info(line));
            }
        }
        let t = self.trainer.as_ref().expect("training");
        if t.finished() {
            if let Some(log) = self.log.as_mut() {
                log.close(t, seconds)?;
            }
            let done = match &t.best {
                Some(b) => format!(
                    "training done — best at episode {}: {:.1} % on {}",
                    b.episode,
                    100.0 * b.report.success,
                    b.report.map
                ),
                None => format!("training done after {} episodes", t.episode),
            };
            self.report(Report::Info(done.clone()));
            self.done = Some(done);
            self.paused = true;
        }
        Ok(())
    }

    fn cycle_field(&mut self) -> anyhow::Result<()> {
        let training = self.mode == Mode::Train && self.trainer.is_some();
        self.field_kind = match self.field_kind {
            FieldKind::Off if self.driver.name() == "planner" && !training => anyhow::bail!(
                "the field shows what a policy or controller does from its observation; the planner plans from the whole map"
            ),
            FieldKind::Off => FieldKind::Steering,
            FieldKind::Steering if training => FieldKind::Value,
            _ => FieldKind::Off,
        };
        self.field = None;
        Ok(())
    }

    /// The field for the current target and heading, recomputed at most every
    /// [`FIELD_EVERY`] (the worker keeps stepping between).
    fn field(&mut self) -> Option<Field> {
        if self.field_kind == FieldKind::Off {
            return None;
        }
        if let Some((at, f)) = &self.field
            && at.elapsed() < FIELD_EVERY
        {
            return Some(f.clone());
        }
        let kind = match (self.field_kind, self.mode) {
            (FieldKind::Value, Mode::Eval) => FieldKind::Steering,
            (k, _) => k,
        };
        let heading = self.env().pose().heading;
        let env = self.env().clone();
        let [w, h] = env.world().size;
        let cell = w.max(h) / FIELD_CELLS as f64;
        let (nx, ny) = (
            ((w / cell).ceil() as usize).max(1),
            ((h / cell).ceil() as usize).max(1),
        );
        let clearance = env.config().clearance();
        let mut lidar = env.lidar().clone();
        let mut ranges = vec![0.0; env.config().beams];
        let mut obs = vec![0.0; env.observation().len()];
        let mut ctrl = self.driver.ctrl.clone_box();
        // A network that reads earlier scans is asked as at an episode's start: each
        // position's own scan stands in for them.
        let net = self.trainer.as_ref().map(|t| &t.cfg.train.net);
        let mut memory =
            net.map(|n| ScanMemory::new(env.config().beams, n.past_scans, n.past_stride));
        let mut values = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let pos = Vec2::new((i as f64 + 0.5) * cell, (j as f64 + 0.5) * cell);
                if env.world().clearance_at(pos) <= clearance {
                    values.push(None);
                    continue;
                }
                env.observe_at(&Pose { pos, heading }, &mut lidar, &mut ranges, &mut obs);
                let v = match (self.mode, self.trainer.as_mut(), memory.as_mut()) {
                    (Mode::Train, Some(t), Some(m)) => {
                        let (a, q) = t.agent.act_and_value(m.start(&obs));
                        if kind == FieldKind::Value { q } else { a }
                    }
                    _ => {
                        ctrl.forget();
                        ctrl.act(&obs) as f32
                    }
                };
                values.push(Some(v));
            }
        }
        let f = Field {
            kind,
            nx,
            ny,
            values,
        };
        self.field = Some((Instant::now(), f.clone()));
        Some(f)
    }

    fn report(&self, r: Report) {
        let _ = self.reports.send(r);
    }

    fn set_map(&mut self, name: &str) -> anyhow::Result<()> {
        let map = Map::resolve(name)?;
        self.evaluator = Evaluator::new(&map, &self.cfg)?;
        if let Some(t) = self.trainer.as_mut() {
            t.set_map(map.clone())?;
        }
        self.map = map;
        self.trail.clear();
        self.old_trails.clear();
        Ok(())
    }

    fn save(&mut self, name: &str) -> anyhow::Result<PathBuf> {
        let path = self.policies_dir.join(format!("{name}.safetensors"));
        let policy = match (self.mode, &self.trainer, &self.driver.policy) {
            (Mode::Train, Some(t), _) | (_, Some(t), None) => {
                t.to_policy(t.actor_params().to_vec(), self.train_seconds, false)
            }
            (_, _, Some(p)) => (**p).clone(),
            (_, None, None) => anyhow::bail!(
                "`{}` is a classical controller, not a policy: nothing to save",
                self.driver.name()
            ),
        };
        policy.save(&path)?;
        Ok(path)
    }

    fn load(&mut self, name: &str) -> anyhow::Result<()> {
        let arg = if name.contains('/') || name.ends_with(".safetensors") {
            name.to_string()
        } else {
            self.policies_dir
                .join(format!("{name}.safetensors"))
                .to_string_lossy()
                .into_owned()
        };
        let policy = Policy::load(&arg, &self.cfg.sim)?;
        self.driver = Driver::of_policy(policy, format!("policy:{name}"), &self.cfg.sim);
        self.mode = Mode::Eval;
        // Another driver: its numbers start afresh, even on the same map.
        let label = self.segment_label();
        self.tracks[1].restart(&label);
        let k = self.evaluator.k;
        self.evaluator.begin(k)?;
        self.trail.clear();
        Ok(())
    }

    fn place(&mut self, target: Option<Vec2>, start: Option<Vec2>) -> anyhow::Result<()> {
        if self.mode != Mode::Eval {
            anyhow::bail!("placing the target or start works in eval mode (press e)");
        }
        let e = &mut self.evaluator;
        let p = target.or(start).expect("one of them");
        if e.env.world().clearance_at(p) <= self.cfg.sim.clearance() {
            anyhow::bail!("({:.0}, {:.0}) is not free space for the agent", p.x, p.y);
        }
        if let Some(t) = target {
            e.spec.target = t;
        }
        if let Some(s) = start {
            e.spec.start = Pose {
                pos: s,
                heading: e.spec.start.heading,
            };
        }
        e.restart();
        self.trail.clear();
        Ok(())
    }

    /// Carries out one command; `Ok(false)` means quit.
    fn obey(&mut self, c: Command) -> anyhow::Result<bool> {
        let changes_rate = match &c {
            Command::SetSpeed(s) => *s != self.speed,
            Command::TogglePause | Command::SetMap(_) | Command::ToggleMode | Command::Load(_) => {
                true
            }
            _ => false,
        };
        if changes_rate {
            self.rate = (Instant::now(), self.total_steps, None);
        }
        let result: anyhow::Result<()> = match c {
            Command::Quit => return Ok(false),
            Command::TogglePause => {
                self.paused = !self.paused;
                Ok(())
            }
            Command::Step => {
                self.paused = true;
                self.step()
            }
            Command::NextEpisode => {
                match self.mode {
                    Mode::Train => {
                        if let Some(t) = self.trainer.as_mut() {
                            t.abandon_episode();
                        }
                    }
                    Mode::Eval => {
                        let k = self.evaluator.k + 1;
                        self.evaluator.begin(k)?;
                    }
                }
                self.trail.clear();
                Ok(())
            }
            Command::RestartEpisode => {
                if self.mode == Mode::Eval {
                    self.evaluator.restart();
                    self.trail.clear();
                    Ok(())
                } else {
                    Err(anyhow::anyhow!(
                        "restart works in eval mode; training episodes run once"
                    ))
                }
            }
            Command::SetSpeed(s) => {
                self.speed = s;
                Ok(())
            }
            Command::SetMap(name) => self.set_map(&name),
            Command::ToggleMode => {
                self.mode = match self.mode {
                    Mode::Train => {
                        // Evaluate what training has learned so far, noiselessly.
                        if let Some(t) = &self.trainer {
                            let policy =
                                t.to_policy(t.actor_params().to_vec(), self.train_seconds, false);
                            self.driver =
                                Driver::of_policy(policy, "training actor".into(), &self.cfg.sim);
                            let label = map_label(&self.map.name).to_string();
                            self.tracks[1].restart(&label);
                        }
                        let k = self.evaluator.k;
                        self.evaluator.begin(k)?;
                        Mode::Eval
                    }
                    Mode::Eval => {
                        self.trainer()?;
                        Mode::Train
                    }
                };
                self.trail.clear();
                Ok(())
            }
            Command::Save(name) => self.save(&name).map(|p| self.report(Report::Saved(p))),
            Command::Load(name) => self.load(&name).map(|_| self.report(Report::Loaded(name))),
            Command::CycleField => self.cycle_field(),
            Command::PlaceTarget(x, y) => self.place(Some(Vec2::new(x, y)), None),
            Command::PlaceStart(x, y) => self.place(None, Some(Vec2::new(x, y))),
        };
        if let Err(e) = result {
            self.report(Report::Error(format!("{e:#}")));
        }
        Ok(true)
    }

    fn snapshot(&mut self) -> Snapshot {
        let now = Instant::now();
        let (t0, s0, rate) = self.rate;
        let dt = now.duration_since(t0).as_secs_f64();
        if dt >= 0.5 {
            self.rate = (
                now,
                self.total_steps,
                Some((self.total_steps - s0) as f64 / dt),
            );
        }
        let field = self.field();
        // A map switched to (or a stage begun) shows its own, still empty, numbers at once.
        let label = self.segment_label();
        self.track().enter(&label);
        let history = self.track().clone();
        let env = self.env();
        let pose = env.pose();
        let cfg = env.config();
        let beams = env
            .lidar()
            .relative_angles()
            .zip(env.ranges())
            .map(|(a, r)| {
                let h = pose.heading + a;
                [pose.pos.x + r * h.cos(), pose.pos.y + r * h.sin()]
            })
            .collect();
        let start = env.start();
        let (controller, train, episode, ret) = match (self.mode, &self.trainer) {
            (Mode::Train, Some(t)) => {
                let (ret, sigma) = t.episode_progress();
                (
                    if t.demonstrating() {
                        "planner (demonstration)".to_string()
                    } else {
                        format!(
                            "{} {} actor",
                            t.cfg.train.algo.name().to_uppercase(),
                            t.cfg.train.actor
                        )
                    },
                    Some(TrainView {
                        run: format!(
                            "{} {}, {} stage{}",
                            t.cfg.train.algo.name().to_uppercase(),
                            t.cfg.train.actor,
                            t.n_stages(),
                            if t.n_stages() == 1 { "" } else { "s" }
                        ),
                        stage: t.current_stage(),
                        stages: t.n_stages(),
                        stage_map: t.stage_name(t.current_stage()),
                        episode: t.episode,
                        episodes: t.total_episodes(),
                        last_selection: self.last_selection.clone(),
                        done: self.done.clone(),
                        sigma,
                        demo: t.demonstrating(),
                        critic_loss: self.last_stats.map(|s| s.0),
                        mean_q: self.last_stats.map(|s| s.1),
                        max_q: self.last_stats.map(|s| s.2),
                        replay_len: t.replay.len,
                        replay_capacity: t.replay.capacity,
                        updates: t.updates,
                    }),
                    t.episode,
                    ret,
                )
            }
            _ => (
                self.driver.name(),
                None,
                self.evaluator.k,
                self.evaluator.ret,
            ),
        };
        let env = self.env();
        Snapshot {
            field,
            mode: self.mode,
            paused: self.paused,
            speed: self.speed,
            map_name: match (self.mode, &self.trainer) {
                (Mode::Train, Some(t)) => t.stage_map(t.current_stage()).name.clone(),
                _ => self.map.name.clone(),
            },
            map_size: env.world().size,
            obstacles: env.world().obstacles.clone(),
            pose: [pose.pos.x, pose.pos.y, pose.heading],
            agent_size: [cfg.agent_length, cfg.agent_width],
            start: [start.pos.x, start.pos.y, start.heading],
            target: [env.target().x, env.target().y],
            reach_radius: cfg.reach_radius,
            beams,
            trail: self.trail.clone(),
            old_trails: self.old_trails.iter().cloned().collect(),
            controller,
            episode,
            step: env.steps(),
            ret,
            steps_per_second: rate,
            train,
            history,
        }
    }

    fn publish(&mut self) {
        let s = self.snapshot();
        *self.slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(s);
    }

    fn run(&mut self, commands: &Receiver<Command>) -> anyhow::Result<()> {
        const PUBLISH_EVERY: Duration = Duration::from_millis(16);
        let mut last_publish = Instant::now() - PUBLISH_EVERY;
        let mut next_step = Instant::now();
        loop {
            // Commands first; while paused, wait for one (briefly, to keep publishing).
            let mut changed = false;
            loop {
                let c = if self.paused {
                    match commands.recv_timeout(Duration::from_millis(50)) {
                        Ok(c) => Some(c),
                        Err(RecvTimeoutError::Timeout) => None,
                        Err(RecvTimeoutError::Disconnected) => return Ok(()),
                    }
                } else {
                    match commands.try_recv() {
                        Ok(c) => Some(c),
                        Err(std::sync::mpsc::TryRecvError::Empty) => None,
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => return Ok(()),
                    }
                };
                let Some(c) = c else { break };
                changed = true;
                if !self.obey(c)? {
                    return Ok(());
                }
                if !self.paused {
                    break;
                }
            }
            if !self.paused {
                if let Some(rate) = self.speed.steps_per_second() {
                    let now = Instant::now();
                    if now < next_step {
                        std::thread::sleep((next_step - now).min(Duration::from_millis(20)));
                        if Instant::now() < next_step {
                            continue;
                        }
                    }
                    next_step = next_step.max(now - Duration::from_millis(200))
                        + Duration::from_secs_f64(1.0 / rate);
                }
                self.step()?;
                changed = true;
            }
            if changed && (self.paused || last_publish.elapsed() >= PUBLISH_EVERY) {
                self.publish();
                last_publish = Instant::now();
            }
        }
    }
}

/// Starts the worker. It publishes a first snapshot before taking commands.
pub fn spawn(w: WorkerConfig) -> anyhow::Result<WorkerHandle> {
    let map = Map::resolve(&w.map)?;
    let driver = driver_for(&w)?;
    let evaluator = Evaluator::new(&map, &w.cfg)?;
    let (ctx, crx) = channel();
    let (rtx, rrx) = channel();
    let slot = Arc::new(Mutex::new(None));
    let mut worker = Worker {
        cfg: w.cfg,
        seed: w.seed,
        policies_dir: w.policies_dir,
        mode: Mode::Eval,
        speed: w.speed,
        paused: w.paused,
        map,
        driver,
        evaluator,
        trainer: None,
        out: w.out,
        replace: w.replace,
        log: None,
        done: None,
        last_selection: None,
        field_kind: FieldKind::Off,
        field: None,
        train_seconds: 0.0,
        last_stats: None,
        trail: Vec::new(),
        old_trails: VecDeque::new(),
        tracks: Default::default(),
        rate: (Instant::now(), 0, None),
        total_steps: 0,
        reports: rtx.clone(),
        slot: Arc::clone(&slot),
    };
    if w.mode == Mode::Train {
        worker.trainer()?;
        worker.mode = Mode::Train;
    }
    worker.trail.push(worker.pos());
    worker.publish();
    let thread = std::thread::Builder::new()
        .name("navtui-worker".into())
        .spawn(move || {
            let outcome =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| worker.run(&crx)));
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    let _ = rtx.send(Report::Fatal(format!("{e:#}")));
                }
                Err(p) => {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_else(|| "unknown panic".into());
                    let _ = rtx.send(Report::Fatal(format!("worker panicked: {msg}")));
                }
            }
        })?;
    Ok(WorkerHandle {
        commands: ctx,
        reports: rrx,
        slot,
        thread,
    })
}

/// The names `1`–`5` switch to.
pub fn bundled_map(i: usize) -> Option<&'static str> {
    map::BUNDLED.get(i).map(|(n, _)| *n)
}
