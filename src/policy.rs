//! Policy files: `NAME.safetensors` (the actor's tensors under PyTorch-style names) beside
//! `NAME.toml` (what the network is, what it was trained on and how well it did). Loading
//! checks the format version, every name and every shape, and says what is wrong.

use crate::config::Config;
use crate::controller::Controller;
use crate::fsio::write_atomic;
use crate::memory::ScanMemory;
use crate::nn::io::{Loaded, named, serialize};
use crate::nn::{ActorCache, ActorKind, ActorNet, NetConfig};
use crate::sim::{Observation, RangeScale, SimConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const FORMAT_VERSION: u32 = 1;
pub const POLICY_DIR: &str = "policies";

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// Not the error's `source`: its text is part of this message, said once.
    #[error("{path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error("{path}: {what}")]
    Invalid { path: String, what: String },
}

fn invalid(path: &Path, what: impl Into<String>) -> PolicyError {
    PolicyError::Invalid {
        path: path.display().to_string(),
        what: what.into(),
    }
}

/// How well a policy did on an evaluation set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub map: String,
    pub episodes: u64,
    pub seed: u64,
    pub success: f64,
    pub collision: f64,
    pub timeout: f64,
    /// Training episode at which this actor was taken.
    pub at_episode: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    pub format_version: u32,
    pub network: ActorKind,
    pub beams: usize,
    pub obs_layout_version: u32,
    /// Degrees of heading change for action 1.0.
    pub action_scale_deg: f64,
    pub sizes: NetConfig,
    pub seed: u64,
    pub episodes_trained: u64,
    pub steps_trained: u64,
    pub updates: u64,
    pub wall_time_s: f64,
    #[serde(default)]
    pub evaluation: Option<EvalSummary>,
    /// Where the run was branched from a checkpoint (`train --fork`), oldest first: `config`
    /// is the fork's, and the episodes before each branch were trained under the parent's
    /// config with the changes undone. Not written when the run is no fork.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forks: Vec<crate::rl::fork::Fork>,
    /// The full merged configuration of the run.
    pub config: Config,
}

impl PolicyMeta {
    /// Reads the metadata beside `weights` (`STEM.toml`), checking its format version first
    /// so that a future format gets a clear message, then its fields.
    pub fn read(weights: &Path) -> Result<PolicyMeta, PolicyError> {
        let mpath = meta_path(weights);
        let bytes = crate::fsio::read_limited(
            &mpath,
            crate::fsio::POLICY_META_LIMIT,
            "a policy's metadata",
        )
        .map_err(|e| PolicyError::Io {
            path: format!(
                "{} (the policy's metadata, which must sit beside its weights)",
                mpath.display()
            ),
            err: e,
        })?;
        let text = String::from_utf8(bytes).map_err(|_| invalid(&mpath, "not UTF-8"))?;
        let line_of = |e: &toml::de::Error| {
            e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            })
        };
        let table = toml::from_str::<toml::Table>(&text).map_err(|e| {
            invalid(
                &mpath,
                format!("line {}: {}", line_of(&e), e.message().trim()),
            )
        })?;
        let version = match table.get("format_version") {
            Some(toml::Value::Integer(v)) => Some(*v),
            Some(other) => {
                return Err(invalid(
                    &mpath,
                    format!(
                        "format_version must be an integer, not {}",
                        crate::config::with_article(other.type_str())
                    ),
                ));
            }
            None => None,
        };
        match version {
            Some(v) if v == i64::from(FORMAT_VERSION) => {}
            Some(v) => {
                return Err(invalid(
                    &mpath,
                    format!("format version {v}, this navtui reads version {FORMAT_VERSION}"),
                ));
            }
            None => return Err(invalid(&mpath, "missing format_version")),
        }
        let meta: PolicyMeta = toml::from_str(&text).map_err(|e| {
            invalid(
                &mpath,
                format!("line {}: {}", line_of(&e), e.message().trim()),
            )
        })?;
        // The recorded config is checked like any other (a policy stating beams = 5000 or a
        // negative range is refused, not trusted).
        meta.config.validate().map_err(|e| invalid(&mpath, e))?;
        Ok(meta)
    }
}

/// An actor and what is known of it.
#[derive(Debug, Clone)]
pub struct Policy {
    pub meta: PolicyMeta,
    pub net: ActorNet,
    pub params: Vec<f32>,
}

/// Where `--policy X` may point, in order: a `.safetensors` path as given; a run's stem (what
/// `train --out` was given: `runs/exp4` → `runs/exp4.safetensors`); a bare name in `policies/`
/// first, then as a stem in the working directory.
fn candidates(name_or_path: &str) -> Vec<PathBuf> {
    let p = Path::new(name_or_path);
    let stem = crate::fsio::with_suffix(p, ".safetensors");
    if name_or_path.ends_with(".safetensors") {
        vec![p.to_path_buf()]
    } else if p.components().count() > 1 {
        vec![stem]
    } else {
        vec![
            Path::new(POLICY_DIR).join(format!("{name_or_path}.safetensors")),
            stem,
        ]
    }
}

/// The weights file `--policy X` names: the first candidate that exists (else the first).
pub fn resolve_path(name_or_path: &str) -> PathBuf {
    let c = candidates(name_or_path);
    c.iter().find(|p| p.exists()).unwrap_or(&c[0]).clone()
}

/// The policy names in `policies/`, sorted, for messages.
pub fn available() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(POLICY_DIR)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            let stem = n.strip_suffix(".safetensors")?;
            (!stem.ends_with(".last") && !stem.ends_with(".ckpt")).then(|| stem.to_string())
        })
        .collect();
    names.sort();
    names
}

fn meta_path(weights: &Path) -> PathBuf {
    weights.with_extension("toml")
}

impl Policy {
    /// Writes `STEM.safetensors` and `STEM.toml`, each atomically.
    pub fn save(&self, weights: &Path) -> Result<(), PolicyError> {
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |err| PolicyError::Io { path, err }
        };
        // Both files or neither: a metadata file that cannot be replaced must not leave new
        // weights beside the old metadata.
        let meta = meta_path(weights);
        for p in [weights, meta.as_path()] {
            crate::fsio::check_replaceable(p).map_err(io(p))?;
        }
        let mut md = BTreeMap::new();
        md.insert("format".to_string(), "navtui-policy".to_string());
        md.insert("format_version".to_string(), FORMAT_VERSION.to_string());
        md.insert("network".to_string(), self.meta.network.to_string());
        let bytes = serialize(&named("", &self.net.tensors(), &self.params), &md)
            .map_err(|e| invalid(weights, e))?;
        let toml = toml::to_string(&self.meta).map_err(|e| invalid(weights, e.to_string()))?;
        write_atomic(weights, &bytes).map_err(io(weights))?;
        write_atomic(&meta, toml.as_bytes()).map_err(io(&meta))
    }

    /// Loads a policy by name (from `policies/`) or path, checking it against `sim`.
    pub fn load(name_or_path: &str, sim: &SimConfig) -> Result<Policy, PolicyError> {
        let weights = resolve_path(name_or_path);
        if !weights.exists() {
            let tried: Vec<String> = candidates(name_or_path)
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            let names = available();
            return Err(PolicyError::Invalid {
                path: name_or_path.to_string(),
                what: format!(
                    "no such policy (tried {}); in {POLICY_DIR}/: {}",
                    tried.join(", "),
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            });
        }
        let mpath = meta_path(&weights);
        let meta = PolicyMeta::read(&weights)?;
        let trained = meta.config.sim.observation;
        match Observation::from_layout_version(meta.obs_layout_version) {
            None => {
                return Err(invalid(
                    &mpath,
                    format!(
                        "observation layout version {}, this navtui reads versions 1 (paper) and 2 (egocentric)",
                        meta.obs_layout_version
                    ),
                ));
            }
            Some(o) if o != trained => {
                return Err(invalid(
                    &mpath,
                    format!(
                        "obs_layout_version = {} contradicts its config's sim.observation = \"{}\" (layout {})",
                        meta.obs_layout_version,
                        trained.name(),
                        trained.layout_version()
                    ),
                ));
            }
            Some(_) => {}
        }
        // An egocentric policy reads a paper observation through a conversion; the other
        // way round the heading is missing.
        if trained.is_paper() && !sim.observation.is_paper() {
            return Err(invalid(
                &mpath,
                format!(
                    "trained on the paper observation, the simulator has sim.observation = \"{}\" (which does not hold the heading the paper's layout needs)",
                    sim.observation.name()
                ),
            ));
        }
        if meta.beams != meta.config.sim.beams {
            return Err(invalid(
                &mpath,
                format!(
                    "beams = {} contradicts its config's sim.beams = {}",
                    meta.beams, meta.config.sim.beams
                ),
            ));
        }
        if meta.beams != sim.beams {
            return Err(invalid(
                &mpath,
                format!(
                    "trained with {} beams, the simulator has {}",
                    meta.beams, sim.beams
                ),
            ));
        }
        // An action means "turn by this many degrees", and a range is a fraction of the
        // lidar's reach over its field of view: a policy run under other values sees and
        // steers in units it never learned.
        let c = &meta.config.sim;
        for (what, key, trained, now) in [
            (
                format!("a turn of {}° per action unit", meta.action_scale_deg),
                "sim.max_turn_deg",
                meta.action_scale_deg,
                sim.max_turn_deg,
            ),
            (
                format!("a lidar field of view of {}°", c.fov_deg),
                "sim.fov_deg",
                c.fov_deg,
                sim.fov_deg,
            ),
            (
                format!("a lidar range of {}", c.max_range),
                "sim.max_range",
                c.max_range,
                sim.max_range,
            ),
        ] {
            if trained != now {
                return Err(invalid(
                    &mpath,
                    format!("trained with {what}, the simulator has {key} = {now}"),
                ));
            }
        }
        meta.sizes.validate().map_err(|e| invalid(&mpath, e))?;
        // The networks' inputs are the sizes' (what the weights were built for) and the
        // config's (what the run collected): a file where they differ is not one run's.
        let net = &meta.config.train.net;
        if (meta.sizes.past_scans, meta.sizes.past_stride) != (net.past_scans, net.past_stride) {
            return Err(invalid(
                &mpath,
                format!(
                    "sizes.past_scans = {}, past_stride = {} contradict its config's train.net ({}, {})",
                    meta.sizes.past_scans, meta.sizes.past_stride, net.past_scans, net.past_stride
                ),
            ));
        }
        let net = ActorNet::new(meta.network, meta.beams, &meta.sizes);
        let bytes = crate::fsio::read_limited(&weights, crate::fsio::POLICY_LIMIT, "a policy")
            .map_err(|e| PolicyError::Io {
                path: weights.display().to_string(),
                err: e,
            })?;
        let file = Loaded::parse(&bytes).map_err(|e| invalid(&weights, e))?;
        let layout = net.tensors();
        let mut params = vec![0.0; net.n_params];
        file.read_layout("", &layout, &mut params)
            .map_err(|e| invalid(&weights, e))?;
        let expected: Vec<&str> = layout.iter().map(|t| t.name.as_str()).collect();
        if let Some(extra) = file
            .names()
            .iter()
            .find(|n| !expected.contains(&n.as_str()))
        {
            return Err(invalid(
                &weights,
                format!("unexpected tensor `{extra}` for a {} actor", meta.network),
            ));
        }
        // A NaN or inf weight would load quietly and drive into walls.
        if let Some(t) = layout.iter().find(|t| {
            !params[t.offset..t.offset + t.len]
                .iter()
                .all(|x| x.is_finite())
        }) {
            return Err(invalid(
                &weights,
                format!("tensor `{}` holds a non-finite value (NaN or inf)", t.name),
            ));
        }
        Ok(Policy { meta, net, params })
    }

    /// The noiseless actor as a controller for a simulator configured by `sim` (which
    /// [`Policy::load`] checked it can read).
    pub fn controller(&self, name: String, sim: &SimConfig) -> PolicyController {
        let mut c = PolicyController::new(name, self.net.clone(), self.params.clone());
        let trained = &self.meta.config.sim;
        let goal = (trained.observation != sim.observation).then_some(trained.observation);
        // Log gaps are measured from a body: another body (or scale) needs the conversion.
        let body = |c: &SimConfig| (c.agent_length, c.agent_width);
        let other_body = !trained.range_inputs.is_linear() && body(trained) != body(sim);
        let convert_ranges = trained.range_inputs != sim.range_inputs || other_body;
        // The trained scale on this simulator's beams and reach (which loading checked are
        // the trained ones) and the body it learned with: its inputs measured gaps from that.
        let ranges = convert_ranges.then(|| RangeConversion {
            from: RangeScale::of(sim),
            to: RangeScale::of(&SimConfig {
                range_inputs: trained.range_inputs,
                agent_length: trained.agent_length,
                agent_width: trained.agent_width,
                ..sim.clone()
            }),
        });
        if goal.is_some() || ranges.is_some() {
            c.convert = Some(Arc::new(Conversion {
                beams: sim.beams,
                goal,
                ranges,
            }));
            c.buf = vec![0.0; sim.beams + 3];
        }
        c
    }
}

/// A simulator's observation rewritten in the layouts an actor learned.
struct Conversion {
    beams: usize,
    /// The target inputs' layout the actor learned, when the simulator gives the paper's.
    goal: Option<Observation>,
    ranges: Option<RangeConversion>,
}

struct RangeConversion {
    from: RangeScale,
    to: RangeScale,
}

impl Conversion {
    fn apply(&self, obs: &[f32], out: &mut [f32]) {
        let n = self.beams;
        out.copy_from_slice(obs);
        if let Some(g) = self.goal {
            g.from_paper(&obs[n..n + 3], &mut out[n..n + 3]);
        }
        if let Some(r) = &self.ranges {
            for i in 0..n {
                out[i] = r.to.input(i, r.from.range(i, obs[i]));
            }
        }
    }
}

/// A trained actor as a controller: noiseless μ(s). The weights are shared between clones.
pub struct PolicyController {
    name: String,
    net: Arc<(ActorNet, Vec<f32>)>,
    cache: ActorCache,
    /// When the simulator's layouts are not the ones the actor learned.
    convert: Option<Arc<Conversion>>,
    buf: Vec<f32>,
    /// The earlier scans the actor reads (`past_scans` > 0 only), and whether the next
    /// observation starts an episode.
    memory: Option<ScanMemory>,
    fresh: bool,
}

impl PolicyController {
    pub fn new(name: String, net: ActorNet, params: Vec<f32>) -> PolicyController {
        let cache = net.cache(1);
        let memory = (net.past_scans > 0)
            .then(|| ScanMemory::new(net.beams, net.past_scans, net.past_stride));
        PolicyController {
            name,
            net: Arc::new((net, params)),
            cache,
            convert: None,
            buf: Vec::new(),
            memory,
            fresh: true,
        }
    }
}

impl Controller for PolicyController {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn act(&mut self, obs: &[f32]) -> f64 {
        let (net, p) = &*self.net;
        let obs = match &self.convert {
            Some(c) => {
                c.apply(obs, &mut self.buf);
                &self.buf
            }
            None => obs,
        };
        let fresh = std::mem::take(&mut self.fresh);
        let input = match &mut self.memory {
            Some(m) if fresh => m.start(obs),
            Some(m) => m.push(obs),
            None => obs,
        };
        f64::from(net.forward(p, input, 1, &mut self.cache)[0])
    }
    fn begin(&mut self, _env: &crate::sim::Env) {
        self.forget();
    }
    fn forget(&mut self) {
        self.fresh = true;
    }
    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(PolicyController {
            name: self.name.clone(),
            net: Arc::clone(&self.net),
            cache: self.net.0.cache(1),
            convert: self.convert.clone(),
            buf: self.buf.clone(),
            memory: self.memory.clone(),
            fresh: self.fresh,
        })
    }
}

pub fn load_controller(name: &str, sim: &SimConfig) -> anyhow::Result<Box<dyn Controller>> {
    let p = Policy::load(name, sim)?;
    Ok(Box::new(p.controller(format!("policy:{name}"), sim)))
}

/// One line on a listed policy for the load list: its actor, the episodes it trained and its
/// selection result, or why its metadata cannot be read.
pub fn about(dir: &Path, name: &str) -> String {
    match PolicyMeta::read(&dir.join(format!("{name}.safetensors"))) {
        Ok(m) => {
            use crate::sim::Observation;
            let obs = match Observation::from_layout_version(m.obs_layout_version) {
                Some(Observation::Paper) => "paper obs",
                Some(Observation::Egocentric) => "egocentric",
                None => "unknown observation",
            };
            let mut s = format!("{}, {} ep, {obs}", m.network, m.episodes_trained);
            if !m.config.sim.range_inputs.is_linear() {
                s.push_str(", log ranges");
            }
            if m.sizes.past_scans > 0 {
                s.push_str(&format!(
                    ", {} past scans {} apart",
                    m.sizes.past_scans, m.sizes.past_stride
                ));
            }
            if let Some(e) = &m.evaluation {
                s.push_str(&format!(", {:.0}% {}", 100.0 * e.success, e.map));
            }
            s
        }
        Err(_) => format!("unreadable: `navtui eval --policy {name}` says why"),
    }
}

/// What `policies/` holds: the names of the policies with both files.
pub fn list(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let stem = name.strip_suffix(".safetensors")?;
            (!stem.contains(".ckpt") && dir.join(format!("{stem}.toml")).exists())
                .then(|| stem.to_string())
        })
        .collect();
    names.sort();
    names
}
