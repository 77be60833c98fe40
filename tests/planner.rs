//! The privileged planner: its verdicts on starts made for the purpose, and its plans
//! played through the real environment (library and `eval --trace`).

use navtui::controller::Controller;
use navtui::map::Map;
use navtui::planner::{Planner, Verdict};
use navtui::sim::agent::Pose;
use navtui::sim::geometry::Vec2;
use navtui::sim::{Env, EpisodeSpec, Event, SimConfig};
use std::process::Command;

/// One wall, x 100–110, y 200–600, on an empty 800 × 800 map.
const WALL: &str = r#"
name = "wall"
size = [800, 800]
[[obstacle]]
shape = "rect"
x = 100
y = 200
w = 10
h = 400
"#;

fn episode(start: (f64, f64, f64), target: (f64, f64)) -> (Env, Planner, EpisodeSpec) {
    let map = Map::parse(WALL, "wall.toml").unwrap();
    let cfg = SimConfig::default();
    let mut env = Env::new(&map, &cfg);
    let spec = EpisodeSpec {
        start: Pose {
            pos: Vec2::new(start.0, start.1),
            heading: start.2,
        },
        target: Vec2::new(target.0, target.1),
        random: Vec::new(),
    };
    env.reset(&spec);
    let mut p = Planner::new(&cfg);
    p.begin(&env);
    (env, p, spec)
}

#[test]
fn a_start_facing_a_wall_inside_the_turning_radius_is_unsolvable() {
    let cfg = SimConfig::default();
    let radius = cfg.step_length() / cfg.max_turn_deg.to_radians();
    // The wall's face is 20 units ahead of the centre (10 of the bumper): far less than the
    // turning radius (~48), and the wall reaches 200 units to either side.
    assert!(20.0 < radius);
    let (_, p, _) = episode((80.0, 400.0, 0.0), (30.0, 100.0));
    assert_eq!(p.verdict(), Some(Verdict::Unsolvable));
    // Every steering value tried, held or alternated, collides: the verdict agrees with
    // the environment.
    let map = Map::parse(WALL, "wall.toml").unwrap();
    for a in [-1.0, -0.5, 0.0, 0.5, 1.0] {
        let mut env = Env::new(&map, &cfg);
        let (_, _, spec) = episode((80.0, 400.0, 0.0), (30.0, 100.0));
        env.reset(&spec);
        let ended = loop {
            let s = env.step(a);
            if s.done() {
                break s.event;
            }
        };
        assert_eq!(ended, Event::Collision, "action {a}");
    }
}

#[test]
fn an_open_start_is_solved_and_its_plan_reaches_the_target() {
    // Facing away from the target, with the wall between: the plan has to turn and go round.
    let (mut env, mut p, _) = episode((300.0, 400.0, 0.0), (40.0, 400.0));
    assert_eq!(p.verdict(), Some(Verdict::Solved));
    let plan = p.plan().to_vec();
    assert!(!plan.is_empty() && plan.len() <= 500);
    let mut last = Event::None;
    for _ in 0..plan.len() {
        let a = p.act(env.observation());
        let s = env.step(a);
        last = s.event;
        if s.done() {
            break;
        }
    }
    assert_eq!(last, Event::Reach);
    assert_eq!(env.steps() as usize, plan.len());
}

#[test]
fn planner_successes_replayed_through_eval_trace_all_reach() {
    let dir = std::env::temp_dir().join(format!("navtui-planner-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("t.jsonl");
    let doc = planner_eval(
        &[
            "--map",
            "env2",
            "--episodes",
            "12",
            "--seed",
            "0",
            "--trace",
        ],
        &trace,
    );
    let m = &doc["maps"][0];
    let c = &m["ceiling"];
    let (solved, unsolvable, undecided) = (
        c["solved"].as_u64().unwrap(),
        c["unsolvable"].as_u64().unwrap(),
        c["undecided"].as_u64().unwrap(),
    );
    assert_eq!(solved + unsolvable + undecided, 12);
    assert!(solved >= 8, "{c}");
    // Every episode's last step in the trace: reaches are exactly the solved ones.
    let mut last_event = std::collections::BTreeMap::new();
    for line in std::fs::read_to_string(&trace).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["type"] == "step" {
            last_event.insert(v["episode"].as_u64().unwrap(), v["event"].clone());
        }
    }
    let reached = last_event.values().filter(|e| *e == "reach").count() as u64;
    assert_eq!(last_event.len(), 12);
    assert_eq!(reached, solved);
    assert_eq!(m["success"].as_f64().unwrap(), solved as f64 / 12.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_planners_plans_are_the_ones_measured_before_its_grid_was_shared() {
    // Env-3 (its 2-unit diagonal wall is where the heuristic's optimistic grid differs from
    // the reward's faithful one), 12 episodes of seed 3: the plans' total steps as the
    // binary before `sim/geodesic.rs` (ffef696) gave them.
    let doc = planner_eval(&["--map", "env3", "--episodes", "12", "--seed", "3"], "");
    let m = &doc["maps"][0];
    assert_eq!(m["ceiling"]["solved"], 12, "{m}");
    assert_eq!(m["mean_steps"].as_f64().unwrap() * 12.0, 1328.0, "{m}");
}

/// `navtui eval --no-ui --controller planner --json ARGS [PATH]`'s report (PATH, when not
/// empty, after the last argument, as `--trace` takes it).
fn planner_eval(args: &[&str], path: impl AsRef<std::ffi::OsStr>) -> serde_json::Value {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_navtui"));
    cmd.args(["eval", "--no-ui", "--controller", "planner", "--json"])
        .args(args);
    if !path.as_ref().is_empty() {
        cmd.arg(path);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
