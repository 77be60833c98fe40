//! Study reports: Table 2 from evaluation reports over seeds (Markdown and JSON), training
//! success curves from CSV logs, and (in [`plot`]) the pictures.

pub mod plot;

use crate::eval::MapReport;
use serde::{Deserialize, Serialize};

/// One finished run of a study, with the evaluation of its selected actor.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub experiment: u8,
    pub seed: u64,
    pub selected_at: Option<u64>,
    pub episodes: u64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub curriculum_switch: Option<u64>,
    /// (episode, success over the window ending there).
    pub curve: Vec<(u64, f64)>,
    pub reports: Vec<MapReport>,
}

/// Training success over the last `window` episodes after every episode of a training log.
pub fn success_curve(csv: &str, window: usize) -> anyhow::Result<Vec<(u64, f64)>> {
    let mut lines = csv.lines();
    let header = lines.next().unwrap_or_default();
    if header != crate::rl::train::CSV_HEADER {
        anyhow::bail!(
            "line 1: not a training log (its header is not `{}`)",
            crate::rl::train::CSV_HEADER
        );
    }
    let mut wins = std::collections::VecDeque::with_capacity(window);
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let fields = crate::csv::fields(line)
            .ok_or_else(|| anyhow::anyhow!("line {}: a quoted field is malformed", i + 2))?;
        let outcome: &str = fields
            .get(5)
            .ok_or_else(|| anyhow::anyhow!("line {}: fewer than 6 fields", i + 2))?;
        let Some(event) = crate::rl::train::outcome_event(outcome) else {
            let [a, b, c] = crate::rl::train::LOGGED_ENDINGS.map(crate::rl::train::outcome_word);
            anyhow::bail!(
                "line {}: outcome `{}` is not {a}, {b} or {c}",
                i + 2,
                outcome.escape_debug()
            );
        };
        wins.push_back(event == crate::sim::Event::Reach);
        if wins.len() > window {
            wins.pop_front();
        }
        let s = wins.iter().filter(|w| **w).count() as f64 / wins.len() as f64;
        out.push((i as u64 + 1, s));
    }
    if out.is_empty() {
        anyhow::bail!("holds no episode (only its header)");
    }
    Ok(out)
}

/// A line of the curves picture: mean over seeds with its min–max band.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub label: String,
    /// (episode, mean, min, max), success as a fraction.
    pub points: Vec<(f64, f64, f64, f64)>,
    /// Episode the curriculum switches stage, marked on the picture.
    pub switch: Option<u64>,
}

/// Points kept per curve (a picture needs no more).
const CURVE_POINTS: usize = 800;

fn thin<T: Copy>(v: &[T]) -> Vec<T> {
    let step = v.len().div_ceil(CURVE_POINTS).max(1);
    let mut out: Vec<T> = v.iter().step_by(step).copied().collect();
    if let Some(last) = v.last()
        && !(v.len() - 1).is_multiple_of(step)
    {
        out.push(*last);
    }
    out
}

pub fn single_curve(label: &str, curve: &[(u64, f64)]) -> Curve {
    Curve {
        label: label.to_string(),
        points: thin(curve)
            .iter()
            .map(|&(e, s)| (e as f64, s, s, s))
            .collect(),
        switch: None,
    }
}

/// One curve per experiment: mean, min and max over its seeds at every episode they all
/// reached.
pub fn experiment_curves(results: &[RunResult]) -> Vec<Curve> {
    let mut out = Vec::new();
    for e in experiments(results) {
        let runs: Vec<&RunResult> = results.iter().filter(|r| r.experiment == e).collect();
        let len = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
        let pts: Vec<(f64, f64, f64, f64)> = (0..len)
            .map(|i| {
                let v: Vec<f64> = runs.iter().map(|r| r.curve[i].1).collect();
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (runs[0].curve[i].0 as f64, mean, lo, hi)
            })
            .collect();
        out.push(Curve {
            label: format!("{} ({} seeds)", experiment_label(e), runs.len()),
            points: thin(&pts),
            switch: runs[0].curriculum_switch,
        });
    }
    out
}

fn experiments(results: &[RunResult]) -> Vec<u8> {
    let mut e: Vec<u8> = results.iter().map(|r| r.experiment).collect();
    e.sort_unstable();
    e.dedup();
    e
}

pub fn experiment_label(e: u8) -> &'static str {
    match e {
        1 => "1 flat + simple",
        2 => "2 hierarchical + simple",
        3 => "3 flat + curriculum",
        4 => "4 hierarchical + curriculum",
        _ => "5 navtui's recipe",
    }
}

/// Mean, sample standard deviation (none for one value) and the values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub mean: f64,
    pub sd: Option<f64>,
    pub values: Vec<f64>,
}

impl Stat {
    fn of(values: Vec<f64>) -> Stat {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n.max(1.0);
        let sd = (values.len() > 1)
            .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Stat { mean, sd, values }
    }
    fn pct(&self) -> String {
        match self.sd {
            Some(sd) => format!("{:.1} ± {:.1}", 100.0 * self.mean, 100.0 * sd),
            None => format!("{:.1}", 100.0 * self.mean),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapStat {
    pub map: String,
    pub episodes: u64,
    pub success: Stat,
    pub collision: Stat,
    pub timeout: Stat,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedRow {
    pub seed: u64,
    pub selected_at: Option<u64>,
    pub episodes: u64,
    pub steps: u64,
    pub wall_time_s: f64,
    /// Per map: success, collision, timeout.
    pub maps: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentRow {
    pub experiment: u8,
    pub label: String,
    pub maps: Vec<MapStat>,
    pub seeds: Vec<SeedRow>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineRow {
    pub controller: String,
    pub maps: Vec<MapReport>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperRow {
    pub experiment: u8,
    /// Success (%) on Env-1..Env-4 and random20 as the paper reports it (none: not reported).
    pub success_pct: Vec<Option<f64>>,
}

/// Each experiment's row of `results`, mean ± sd over its seeds, labelled by `label`.
fn rows(
    results: &[RunResult],
    maps: &[String],
    label: &dyn Fn(u8) -> String,
) -> Vec<ExperimentRow> {
    experiments(results)
        .into_iter()
        .map(|e| {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.experiment == e).collect();
            let stat = |i: usize, f: &dyn Fn(&MapReport) -> f64| {
                Stat::of(runs.iter().map(|r| f(&r.reports[i])).collect())
            };
            ExperimentRow {
                experiment: e,
                label: label(e),
                maps: (0..maps.len())
                    .map(|i| MapStat {
                        map: maps[i].clone(),
                        episodes: runs[0].reports[i].episodes,
                        success: stat(i, &|m| m.success),
                        collision: stat(i, &|m| m.collision),
                        timeout: stat(i, &|m| m.timeout),
                    })
                    .collect(),
                seeds: runs
                    .iter()
                    .map(|r| SeedRow {
                        seed: r.seed,
                        selected_at: r.selected_at,
                        episodes: r.episodes,
                        steps: r.steps,
                        wall_time_s: r.wall_time_s,
                        maps: r
                            .reports
                            .iter()
                            .map(|m| [m.success, m.collision, m.timeout])
                            .collect(),
                    })
                    .collect(),
            }
        })
        .collect()
}

/// The study's Table 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table2 {
    pub maps: Vec<String>,
    pub experiments: Vec<ExperimentRow>,
    pub baselines: Vec<BaselineRow>,
    /// The paper's Table 2 (and its random20 figure), for comparison.
    pub paper: Vec<PaperRow>,
    /// The ensembles of the runs trained with `train.shadow_actors`: each run's best ensemble
    /// of its actor and its shadows, as the experiments' rows are of its best actor.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ensembles: Vec<ExperimentRow>,
}

fn paper() -> Vec<PaperRow> {
    let row = |experiment, v: [Option<f64>; 5]| PaperRow {
        experiment,
        success_pct: v.to_vec(),
    };
    let z = Some(0.0);
    vec![
        row(1, [z, z, z, z, None]),
        row(2, [Some(89.4), Some(83.8), Some(77.0), Some(74.4), None]),
        row(3, [z, z, z, z, None]),
        row(
            4,
            [Some(93.1), Some(86.8), Some(84.5), Some(75.3), Some(81.4)],
        ),
    ]
}

impl Table2 {
    /// The table of the runs' selected actors (`results`), their ensembles (`ensembles`, runs
    /// with shadow actors only) and the controllers without learning.
    pub fn build(
        results: &[RunResult],
        ensembles: &[RunResult],
        baselines: &[(String, Vec<MapReport>)],
    ) -> Table2 {
        let maps: Vec<String> = results
            .first()
            .map(|r| r.reports.iter().map(|m| m.map.clone()).collect())
            .unwrap_or_default();
        Table2 {
            experiments: rows(results, &maps, &|e| experiment_label(e).to_string()),
            ensembles: rows(ensembles, &maps, &|e| {
                format!("{}, ensemble with its shadow actors", experiment_label(e))
            }),
            maps,
            baselines: baselines
                .iter()
                .map(|(c, m)| BaselineRow {
                    controller: c.clone(),
                    maps: m.clone(),
                })
                .collect(),
            paper: paper(),
        }
    }

    /// The best run: the experiment with the highest mean success over the maps, and its
    /// seed with the highest.
    pub fn best_run(&self) -> Option<(u8, u64)> {
        let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let e = self.experiments.iter().max_by(|a, b| {
            let f =
                |x: &ExperimentRow| avg(&x.maps.iter().map(|m| m.success.mean).collect::<Vec<_>>());
            f(a).total_cmp(&f(b))
        })?;
        let s = e.seeds.iter().max_by(|a, b| {
            let f = |x: &SeedRow| avg(&x.maps.iter().map(|m| m[0]).collect::<Vec<_>>());
            f(a).total_cmp(&f(b))
        })?;
        Some((e.experiment, s.seed))
    }

    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let head = |first: &str, extra: &[&str]| {
            let mut h = format!("| {first} |");
            for x in extra {
                h += &format!(" {x} |");
            }
            let cols = 1 + extra.len();
            h + "\n|" + &"---|".repeat(cols) + "\n"
        };
        let maps: Vec<&str> = self.maps.iter().map(String::as_str).collect();
        s += "Success ratio (%) of each experiment's selected actor on the paper's protocol \
(`navtui eval --no-ui --map all --seed 0`): mean ± sample standard deviation over seeds \
(the per-seed values are in the second table).\n\n";
        let mut cols = vec!["seeds", "selected at episode"];
        cols.extend(&maps);
        s += &head("experiment", &cols);
        for e in self.experiments.iter().chain(&self.ensembles) {
            let sel: Vec<String> = e
                .seeds
                .iter()
                .map(|r| r.selected_at.map_or("-".into(), |x| x.to_string()))
                .collect();
            s += &format!("| {} | {} | {} |", e.label, e.seeds.len(), sel.join(", "));
            for m in &e.maps {
                s += &format!(" {} |", m.success.pct());
            }
            s += "\n";
        }
        for b in &self.baselines {
            match b.controller.as_str() {
                "planner" => {
                    s += "| planner ceiling (privileged: sees the map; solved – 100 − unsolvable) | – | – |";
                    for m in &b.maps {
                        let c = m.ceiling.unwrap_or(crate::eval::Ceiling {
                            solved: 0,
                            unsolvable: 0,
                            undecided: m.episodes,
                        });
                        let n = m.episodes.max(1) as f64;
                        s += &format!(
                            " {:.1}–{:.1} |",
                            100.0 * c.solved as f64 / n,
                            100.0 - 100.0 * c.unsolvable as f64 / n
                        );
                    }
                }
                name => {
                    s += &format!("| `{name}` controller (no learning) | – | – |");
                    for m in &b.maps {
                        s += &format!(" {:.1} |", 100.0 * m.success);
                    }
                }
            }
            s += "\n";
        }
        for p in &self.paper {
            s += &format!(
                "| paper, experiment {} | – | 40 000 episodes |",
                p.experiment
            );
            for i in 0..maps.len() {
                s += &match p.success_pct.get(i).copied().flatten() {
                    Some(v) => format!(" {v:.1} |"),
                    None => " – |".to_string(),
                };
            }
            s += "\n";
        }
        s += "\nCollision and timeout (%) of the same actors, mean ± sd over seeds:\n\n";
        s += &head("experiment", &maps);
        for e in self.experiments.iter().chain(&self.ensembles) {
            s += &format!("| {} |", e.label);
            for m in &e.maps {
                s += &format!(" {} / {} |", m.collision.pct(), m.timeout.pct());
            }
            s += "\n";
        }
        s += "\nPer seed: success / collision / timeout (%) on each map, the episode the actor \
was selected at, and the run's training episodes, steps and wall time.\n\n";
        let mut cols = vec!["selected at", "episodes", "steps", "wall time (s)"];
        cols.extend(&maps);
        s += &head("run", &cols);
        let ensembles = self.ensembles.iter().map(|e| (e, " ensemble"));
        for (e, what) in self.experiments.iter().map(|e| (e, "")).chain(ensembles) {
            for r in &e.seeds {
                s += &format!(
                    "| exp{}-seed{}{what} | {} | {} | {} | {:.0} |",
                    e.experiment,
                    r.seed,
                    r.selected_at.map_or("-".into(), |x| x.to_string()),
                    r.episodes,
                    r.steps,
                    r.wall_time_s
                );
                for m in &r.maps {
                    s += &format!(
                        " {:.1} / {:.1} / {:.1} |",
                        100.0 * m[0],
                        100.0 * m[1],
                        100.0 * m[2]
                    );
                }
                s += "\n";
            }
        }
        if let Some(p) = self.baselines.iter().find(|b| b.controller == "planner") {
            s += "\nThe planner's verdicts per map (solved: a plan the simulator played to the \
target; unsolvable: proven that no action sequence avoids collision or comes within reach; \
undecided: search budgets hit):\n\n";
            s += &head("map", &["episodes", "solved", "unsolvable", "undecided"]);
            for m in &p.maps {
                if let Some(c) = m.ceiling {
                    s += &format!(
                        "| {} | {} | {} | {} | {} |\n",
                        m.map, m.episodes, c.solved, c.unsolvable, c.undecided
                    );
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn success_curve_is_a_moving_window_and_refuses_other_files() {
        let h = crate::rl::train::CSV_HEADER;
        let row = |o: &str| format!("0,0,Env-2,10,1.0,{o},0,0,0,0.3,0\n");
        let csv = format!("{h}\n{}{}{}", row("reach"), row("collision"), row("reach"));
        let c = success_curve(&csv, 2).unwrap();
        assert_eq!(c, vec![(1, 1.0), (2, 0.5), (3, 0.5)]);
        assert!(
            success_curve("a,b\n", 2)
                .unwrap_err()
                .to_string()
                .contains("line 1")
        );
        let bad = format!("{h}\n{}", row("flew"));
        assert!(
            success_curve(&bad, 2)
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
    }

    #[test]
    fn stats_use_the_sample_deviation() {
        let s = Stat::of(vec![0.5, 0.7]);
        assert!((s.mean - 0.6).abs() < 1e-12);
        assert!((s.sd.unwrap() - 0.1414213562).abs() < 1e-9);
        assert_eq!(Stat::of(vec![0.5]).sd, None);
        assert_eq!(Stat::of(vec![0.5, 0.7]).pct(), "60.0 ± 14.1");
    }

    #[test]
    fn thinning_keeps_the_ends() {
        let v: Vec<u32> = (0..2001).collect();
        let t = thin(&v);
        assert!(t.len() <= CURVE_POINTS + 1);
        assert_eq!((t[0], *t.last().unwrap()), (0, 2000));
    }
}
