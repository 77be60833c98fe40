//! Runs a controller on a map's fixed evaluation episodes, in parallel, and reports the
//! paper's measures. Episodes run in chunks on rayon and are gathered in episode order, so
//! results and traces are identical for any thread count.

use crate::controller::Controller;
use crate::map::{Map, Obstacle};
use crate::mapgen::MapSource;
use crate::planner::Verdict;
use crate::sim::{Drawer, Env, EpisodeSpec, Event, RewardConfig, SimConfig};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeResult {
    pub event: Event,
    pub steps: u32,
    pub path_length: f64,
    /// Start-to-target straight-line distance.
    pub straight: f64,
    pub ret: f64,
    /// The planner's verdict on the episode, for a privileged controller.
    pub verdict: Option<Verdict>,
}

/// What the planner established about an episode set: the ceiling of any controller's
/// success lies in [solved, 1 − unsolvable] / episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Ceiling {
    pub solved: u64,
    pub unsolvable: u64,
    pub undecided: u64,
}

/// Per-map summary. Ratios are in [0, 1]; means over successful episodes are `null` in JSON
/// when no episode succeeded.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct MapReport {
    pub map: String,
    pub controller: String,
    pub episodes: u64,
    pub seed: u64,
    pub success: f64,
    pub collision: f64,
    pub timeout: f64,
    pub mean_steps: Option<f64>,
    pub mean_path_length: Option<f64>,
    pub path_ratio: Option<f64>,
    pub mean_return: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ceiling: Option<Ceiling>,
}

impl MapReport {
    /// One report for several episode sets evaluated apart, as if their episodes were one
    /// set: rates over all episodes, the per-success means over all successes.
    pub fn merged(map: &str, parts: &[MapReport]) -> MapReport {
        let episodes: u64 = parts.iter().map(|r| r.episodes).sum();
        let n = episodes.max(1) as f64;
        // Rates come back as counts first, so that the same outcomes split differently
        // between the parts give the same bits (a selection compares them with `>`).
        let count = |rate: f64, r: &MapReport| (rate * r.episodes as f64).round();
        let rate =
            |f: &dyn Fn(&MapReport) -> f64| parts.iter().map(|r| count(f(r), r)).sum::<f64>() / n;
        let total_wins: f64 = parts.iter().map(|r| count(r.success, r)).sum();
        let over_wins = |f: &dyn Fn(&MapReport) -> Option<f64>| {
            (total_wins > 0.0).then(|| {
                parts
                    .iter()
                    .filter_map(|r| f(r).map(|v| v * count(r.success, r)))
                    .sum::<f64>()
                    / total_wins
            })
        };
        MapReport {
            map: map.to_string(),
            controller: parts
                .first()
                .map_or_else(String::new, |r| r.controller.clone()),
            episodes,
            seed: parts.first().map_or(0, |r| r.seed),
            success: rate(&|r| r.success),
            collision: rate(&|r| r.collision),
            timeout: rate(&|r| r.timeout),
            mean_steps: over_wins(&|r| r.mean_steps),
            mean_path_length: over_wins(&|r| r.mean_path_length),
            path_ratio: over_wins(&|r| r.path_ratio),
            mean_return: parts
                .iter()
                .map(|r| r.mean_return * r.episodes as f64)
                .sum::<f64>()
                / n,
            ceiling: parts.iter().try_fold(
                Ceiling {
                    solved: 0,
                    unsolvable: 0,
                    undecided: 0,
                },
                |a, r| {
                    r.ceiling.map(|c| Ceiling {
                        solved: a.solved + c.solved,
                        unsolvable: a.unsolvable + c.unsolvable,
                        undecided: a.undecided + c.undecided,
                    })
                },
            ),
        }
    }

    pub fn from_results(
        map: &str,
        controller: &str,
        seed: u64,
        results: &[EpisodeResult],
    ) -> MapReport {
        let n = results.len().max(1) as f64;
        let ratio = |e: Event| results.iter().filter(|r| r.event == e).count() as f64 / n;
        let wins: Vec<&EpisodeResult> =
            results.iter().filter(|r| r.event == Event::Reach).collect();
        let mean = |f: &dyn Fn(&EpisodeResult) -> f64| {
            (!wins.is_empty()).then(|| wins.iter().map(|r| f(r)).sum::<f64>() / wins.len() as f64)
        };
        MapReport {
            map: map.to_string(),
            controller: controller.to_string(),
            episodes: results.len() as u64,
            seed,
            success: ratio(Event::Reach),
            collision: ratio(Event::Collision),
            timeout: ratio(Event::Timeout),
            mean_steps: mean(&|r| f64::from(r.steps)),
            mean_path_length: mean(&|r| r.path_length),
            path_ratio: mean(&|r| r.path_length / r.straight),
            mean_return: results.iter().map(|r| r.ret).sum::<f64>() / n,
            ceiling: results.iter().any(|r| r.verdict.is_some()).then(|| {
                let count = |v| results.iter().filter(|r| r.verdict == Some(v)).count() as u64;
                Ceiling {
                    solved: count(Verdict::Solved),
                    unsolvable: count(Verdict::Unsolvable),
                    undecided: count(Verdict::Undecided),
                }
            }),
        }
    }
}

#[derive(Serialize)]
struct EpisodeLine<'a> {
    r#type: &'static str,
    map: &'a str,
    episode: u64,
    seed: u64,
    size: [f64; 2],
    start: [f64; 3],
    target: [f64; 2],
    /// The layouts `obs` is in: the target inputs' and the ranges'.
    obs_layout: ObsLayout,
    /// The reward every `reward` of the episode follows (the command's, not a policy's).
    reward: &'a serde_json::Value,
    obs: &'a [f32],
    obstacles: &'a [Obstacle],
}

#[derive(Serialize)]
struct ObsLayout {
    target: &'static str,
    ranges: &'static str,
}

#[derive(Serialize)]
struct StepLine<'a> {
    r#type: &'static str,
    episode: u64,
    t: u32,
    pose: [f64; 3],
    action: f64,
    obs: &'a [f32],
    reward: f64,
    event: Event,
}

/// The reward a report's `mean_return` and a trace's `reward` follow, every key named: files
/// leave out the options beyond the paper at their off value, but a reader of a report should
/// not have to know those values to tell which reward it was.
pub fn reward_json(r: &RewardConfig) -> serde_json::Value {
    let mut v = serde_json::to_value(r).expect("a reward config is plain numbers and names");
    v["distance"] = serde_json::to_value(r.distance).expect("a name");
    v["geodesic_margin"] = r.geodesic_margin.into();
    v["r_proximity"] = r.r_proximity.into();
    v["proximity_range"] = r.proximity_range.into();
    v
}

/// Plays one episode to its end. With `trace`, appends its JSON lines.
pub fn run_episode(
    env: &mut Env,
    spec: &EpisodeSpec,
    ctrl: &mut dyn Controller,
    trace: Option<(&mut Vec<u8>, &str, u64, u64)>,
) -> EpisodeResult {
    let mut trace = trace;
    env.reset(spec);
    ctrl.begin(env);
    if let Some((out, map, seed, k)) = trace.as_mut() {
        let reward = reward_json(&env.config().reward);
        let line = EpisodeLine {
            r#type: "episode",
            map,
            episode: *k,
            seed: *seed,
            size: env.world().size,
            start: [spec.start.pos.x, spec.start.pos.y, spec.start.heading],
            target: [spec.target.x, spec.target.y],
            obs_layout: ObsLayout {
                target: env.config().observation.name(),
                ranges: env.config().range_inputs.name(),
            },
            reward: &reward,
            obs: env.observation(),
            obstacles: &env.world().obstacles,
        };
        serde_json::to_writer(&mut **out, &line).expect("writing to memory");
        out.push(b'\n');
    }
    let mut ret = 0.0;
    loop {
        let a = ctrl.act(env.observation());
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        let step = env.step(a);
        ret += step.reward;
        if let Some((out, _, _, k)) = trace.as_mut() {
            let pose = env.pose();
            let line = StepLine {
                r#type: "step",
                episode: *k,
                t: env.steps(),
                pose: [pose.pos.x, pose.pos.y, pose.heading],
                action: a,
                obs: env.observation(),
                reward: step.reward,
                event: step.event,
            };
            serde_json::to_writer(&mut **out, &line).expect("writing to memory");
            out.push(b'\n');
        }
        if step.done() {
            return EpisodeResult {
                event: step.event,
                steps: env.steps(),
                path_length: env.path_length(),
                straight: (spec.target - spec.start.pos).norm(),
                ret,
                verdict: ctrl.verdict(),
            };
        }
    }
}

/// Episodes per parallel chunk: bounds the trace held in memory.
const CHUNK: u64 = 128;

/// Evaluates `ctrl` on episodes `0..episodes` of `map` under `seed`.
pub fn evaluate(
    map: &Map,
    cfg: &SimConfig,
    ctrl: &dyn Controller,
    episodes: u64,
    seed: u64,
    trace: Option<&mut dyn Write>,
) -> anyhow::Result<MapReport> {
    evaluate_with(map, cfg, ctrl, episodes, seed, trace, &|_| {})
}

/// `evaluate`, telling `done` how many episodes each finished chunk held (for a progress
/// display).
pub fn evaluate_with(
    map: &Map,
    cfg: &SimConfig,
    ctrl: &dyn Controller,
    episodes: u64,
    seed: u64,
    trace: Option<&mut dyn Write>,
    done: &dyn Fn(u64),
) -> anyhow::Result<MapReport> {
    let drawer = Drawer::new(map, cfg)?;
    let env = Env::new(map, cfg);
    let results = run_chunks(
        episodes,
        || (drawer.clone(), env.clone(), ctrl.clone_box()),
        |(drawer, env, ctrl), k, buf| {
            let spec = drawer.eval_episode(seed, k)?;
            let t = buf.map(|b| (b, map.name.as_str(), seed, k));
            Ok(run_episode(env, &spec, ctrl.as_mut(), t))
        },
        trace,
        done,
    )?;
    Ok(MapReport::from_results(
        &map.name,
        &ctrl.name(),
        seed,
        &results,
    ))
}

/// Evaluates `ctrl` on `episodes` episodes of `src`: a map's fixed set, or for a generator
/// episode 0 of its own generated map per episode (map k's seed drawn from `seed` and k).
pub fn evaluate_source(
    src: &MapSource,
    cfg: &SimConfig,
    ctrl: &dyn Controller,
    episodes: u64,
    seed: u64,
    trace: Option<&mut dyn Write>,
    done: &dyn Fn(u64),
) -> anyhow::Result<MapReport> {
    let kind = match src {
        MapSource::Fixed(map) => return evaluate_with(map, cfg, ctrl, episodes, seed, trace, done),
        MapSource::Generated(kind) => *kind,
    };
    let results = run_chunks(
        episodes,
        || ctrl.clone_box(),
        |ctrl, k, buf| {
            let map = crate::mapgen::generate(kind, MapSource::eval_map_seed(kind, seed, k), cfg)
                .map_err(anyhow::Error::msg)?;
            let spec = Drawer::new(&map, cfg)?.eval_episode(seed, 0)?;
            let mut env = Env::new(&map, cfg);
            let t = buf.map(|b| (b, map.name.as_str(), seed, k));
            Ok(run_episode(&mut env, &spec, ctrl.as_mut(), t))
        },
        trace,
        done,
    )?;
    Ok(MapReport::from_results(
        &src.name(),
        &ctrl.name(),
        seed,
        &results,
    ))
}

/// Plays episodes `0..episodes` in parallel chunks, each worker with its own `init()` state,
/// and gathers results (and trace lines) in episode order.
fn run_chunks<S>(
    episodes: u64,
    init: impl Fn() -> S + Sync + Send,
    play: impl Fn(&mut S, u64, Option<&mut Vec<u8>>) -> anyhow::Result<EpisodeResult> + Sync + Send,
    mut trace: Option<&mut dyn Write>,
    done: &dyn Fn(u64),
) -> anyhow::Result<Vec<EpisodeResult>> {
    let tracing = trace.is_some();
    // Grown as episodes finish, never reserved up front from a number given from outside.
    let mut results = Vec::with_capacity(episodes.min(CHUNK) as usize);
    let mut start = 0;
    while start < episodes {
        let end = (start + CHUNK).min(episodes);
        let chunk: Vec<anyhow::Result<(EpisodeResult, Vec<u8>)>> = (start..end)
            .into_par_iter()
            .map_init(&init, |state, k| {
                let mut buf = Vec::new();
                let r = play(state, k, tracing.then_some(&mut buf))?;
                Ok((r, buf))
            })
            .collect();
        for r in chunk {
            let (res, buf) = r?;
            if let Some(w) = trace.as_mut() {
                w.write_all(&buf)?;
            }
            results.push(res);
        }
        done(end - start);
        start = end;
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(episodes: u64, success: f64, steps: Option<f64>, solved: u64) -> MapReport {
        MapReport {
            map: "m".into(),
            controller: "c".into(),
            episodes,
            seed: 7,
            success,
            collision: 1.0 - success,
            timeout: 0.0,
            mean_steps: steps,
            mean_path_length: steps.map(|s| 2.0 * s),
            path_ratio: steps.map(|_| 1.5),
            mean_return: success,
            ceiling: Some(Ceiling {
                solved,
                unsolvable: 1,
                undecided: 0,
            }),
        }
    }

    #[test]
    fn merged_reports_weigh_rates_by_episodes_and_means_by_successes() {
        // 100 episodes at 50 % (50 wins, 100 steps each), 300 at 10 % (30 wins, 20 steps).
        let m = MapReport::merged(
            "a+b",
            &[
                part(100, 0.5, Some(100.0), 90),
                part(300, 0.1, Some(20.0), 250),
            ],
        );
        assert_eq!((m.map.as_str(), m.episodes, m.seed), ("a+b", 400, 7));
        assert!((m.success - 80.0 / 400.0).abs() < 1e-12);
        assert!((m.collision - 320.0 / 400.0).abs() < 1e-12);
        let steps = (50.0 * 100.0 + 30.0 * 20.0) / 80.0;
        assert!((m.mean_steps.unwrap() - steps).abs() < 1e-9);
        assert!((m.mean_path_length.unwrap() - 2.0 * steps).abs() < 1e-9);
        assert!((m.path_ratio.unwrap() - 1.5).abs() < 1e-12);
        let c = m.ceiling.unwrap();
        assert_eq!((c.solved, c.unsolvable, c.undecided), (340, 2, 0));
        // The same 15 wins in 200 episodes, split 1 + 14 or 0 + 15: the same bits.
        let a = MapReport::merged(
            "x",
            &[part(100, 0.01, Some(1.0), 0), part(100, 0.14, Some(1.0), 0)],
        );
        let b = MapReport::merged(
            "x",
            &[part(100, 0.0, None, 0), part(100, 0.15, Some(1.0), 0)],
        );
        assert_eq!(a.success, b.success);
        assert_eq!(a.success, 15.0 / 200.0);
        // No successes anywhere: no per-success means; a part without a ceiling: none.
        let mut none = part(10, 0.0, None, 0);
        none.ceiling = None;
        let m = MapReport::merged("a+b", &[part(10, 0.0, None, 3), none]);
        assert_eq!((m.mean_steps, m.ceiling), (None, None));
        assert_eq!(m.success, 0.0);
    }
}
