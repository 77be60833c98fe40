//! Simulator hot paths: one environment step (swept collision + 20-beam scan + reward +
//! observation) on Env-2, the scan alone, and a whole headless evaluation episode.

use criterion::{Criterion, criterion_group, criterion_main};
use navtui::controller::{Apf, Controller};
use navtui::map::Map;
use navtui::sim::{Drawer, Env, EpisodeSpec, SimConfig};
use std::hint::black_box;

fn episodes(map: &Map, cfg: &SimConfig, n: u64) -> Vec<EpisodeSpec> {
    let mut d = Drawer::new(map, cfg).unwrap();
    (0..n).map(|k| d.eval_episode(0, k).unwrap()).collect()
}

fn env_step(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let map = Map::resolve("env2").unwrap();
    let specs = episodes(&map, &cfg, 64);
    let mut apf = Apf::new(&cfg);
    // Precompute actions so the bench measures the simulator, not the controller: a gentle
    // weave that keeps episodes going for a while.
    let actions: Vec<f64> = (0..500).map(|t| ((t as f64) * 0.05).sin() * 0.6).collect();
    let mut k = 0;
    // The paper's range inputs, and the log scale's (20 logarithms more a step).
    let log = SimConfig {
        range_inputs: navtui::sim::RangeInputs::LogClearance,
        ..cfg.clone()
    };
    for (name, sim) in [
        ("env_step_env2", &cfg),
        ("env_step_env2_log_clearance", &log),
    ] {
        let mut env = Env::new(&map, sim);
        env.reset(&specs[0]);
        c.bench_function(name, |b| {
            b.iter(|| {
                let s = env.step(black_box(actions[env.steps() as usize % 500]));
                if s.done() {
                    k = (k + 1) % specs.len();
                    env.reset(&specs[k]);
                }
                black_box(s.reward)
            })
        });
    }
    let mut env = Env::new(&map, &cfg);
    env.reset(&specs[0]);
    c.bench_function("env_step_env2_apf", |b| {
        b.iter(|| {
            let a = apf.act(env.observation());
            let s = env.step(a);
            if s.done() {
                k = (k + 1) % specs.len();
                env.reset(&specs[k]);
            }
            black_box(s.reward)
        })
    });
}

fn lidar_scan(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let map = Map::resolve("env2").unwrap();
    let specs = episodes(&map, &cfg, 16);
    let mut env = Env::new(&map, &cfg);
    let mut k = 0;
    c.bench_function("reset_and_scan_env2", |b| {
        b.iter(|| {
            k = (k + 1) % specs.len();
            black_box(env.reset(&specs[k])[0])
        })
    });
}

fn draw(c: &mut Criterion) {
    let cfg = SimConfig::default();
    for name in ["env2", "random20"] {
        let map = Map::resolve(name).unwrap();
        let mut d = Drawer::new(&map, &cfg).unwrap();
        let mut k = 0;
        c.bench_function(&format!("eval_draw_{name}"), |b| {
            b.iter(|| {
                k += 1;
                black_box(d.eval_episode(0, k).unwrap())
            })
        });
    }
}

/// One planned episode on Env-2 (evaluation episode 10 of seed 0: solved, a typical search),
/// and one whose search fails and whose proof runs (episode 22: proven unsolvable).
fn planner(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let map = Map::resolve("env2").unwrap();
    let mut d = Drawer::new(&map, &cfg).unwrap();
    let mut env = Env::new(&map, &cfg);
    let mut p = navtui::planner::Planner::new(&cfg);
    let mut g = c.benchmark_group("planner");
    g.sample_size(20);
    for (label, k) in [("plan_env2_episode10", 10), ("prove_env2_episode22", 22)] {
        let spec = d.eval_episode(0, k).unwrap();
        g.bench_function(label, |b| {
            b.iter(|| {
                env.reset(&spec);
                p.begin(&env);
                black_box(p.verdict())
            })
        });
    }
    g.finish();
}

// No plots: criterion draws them with a font that headless machines (this project's CI and
// its bench machine) lack, and panics there; the numbers are the report.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = env_step, lidar_scan, draw, planner
}
criterion_main!(benches);
