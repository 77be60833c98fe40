//! The simulator through its library API: collision along the step, observation layout,
//! episode draws, and property tests.

use navtui::map::Map;
use navtui::sim::agent::Pose;
use navtui::sim::{Drawer, Env, EpisodeSpec, Event, SimConfig, Vec2};
use proptest::prelude::*;

fn map(body: &str) -> Map {
    Map::parse(&format!("name = \"t\"\n{body}"), "t.toml").unwrap()
}

fn spec(x: f64, y: f64, heading: f64, target: (f64, f64)) -> EpisodeSpec {
    EpisodeSpec {
        start: Pose {
            pos: Vec2::new(x, y),
            heading,
        },
        target: Vec2::new(target.0, target.1),
        random: vec![],
    }
}

fn rect(x: f64, y: f64, w: f64, h: f64, angle: f64) -> String {
    format!("[[obstacle]]\nshape = \"rect\"\nx = {x}\ny = {y}\nw = {w}\nh = {h}\nangle = {angle}\n")
}

#[test]
fn thin_barrier_is_never_crossed() {
    // A 1-unit wall across the map at x = 400; drive straight at it from several offsets.
    let m = map(&rect(400.0, 0.0, 1.0, 800.0, 0.0));
    let cfg = SimConfig::default();
    for offset in [0.0, 0.5, 1.3, 2.5, 3.7, 4.9] {
        let mut env = Env::new(&m, &cfg);
        env.reset(&spec(300.0 + offset, 400.0, 0.0, (700.0, 400.0)));
        let end = loop {
            let s = env.step(0.0);
            if s.done() {
                break s;
            }
        };
        assert_eq!(end.event, Event::Collision, "offset {offset}");
        assert!(env.pose().pos.x + 10.0 < 401.0 + 5.0, "offset {offset}");
        assert!(env.pose().pos.x < 400.0, "offset {offset}: centre crossed");
    }
}

#[test]
fn collision_detected_mid_rotation() {
    // A tiny obstacle where only the turning rear corner passes: neither the start pose nor
    // the end pose (nor the move) touches it, but the turn in between does.
    let cfg = SimConfig::default();
    let c = Vec2::new(400.0, 400.0);
    let (h0, h1) = (0.0f64, 6f64.to_radians());
    let corner = |h: f64| c + nalgebra::Rotation2::new(h) * Vec2::new(-10.0, -5.0);
    let mid_arc = c + (corner(h0) + corner(h1) - 2.0 * c).normalize() * 125f64.sqrt();
    let side = 0.3;
    let m = map(&rect(
        mid_arc.x - side / 2.0,
        mid_arc.y - side / 2.0,
        side,
        side,
        0.0,
    ));
    let start = Pose {
        pos: c,
        heading: h0,
    };
    let end = start.stepped(1.0, &cfg);
    let world = navtui::sim::world::World::new(&m);
    let shape = world.shapes()[0];
    assert!(!shape.intersects_obb(&start.footprint(&cfg)));
    assert!(!shape.intersects_obb(&end.footprint(&cfg)));
    let rotated_in_place = Pose {
        pos: c,
        heading: h1,
    };
    assert!(!shape.intersects_obb(&rotated_in_place.footprint(&cfg)));
    let mut env = Env::new(&m, &cfg);
    env.reset(&spec(c.x, c.y, h0, (700.0, 700.0)));
    assert_eq!(env.step(1.0).event, Event::Collision);
}

#[test]
fn rotated_agent_collides_by_its_corner() {
    // A block inside the agent's bounding circle but clear of its rectangle when the agent
    // points up; at 45 degrees the agent's corner reaches into the block.
    let cfg = SimConfig::default();
    let free = map(&rect(411.0, 389.0, 20.0, 4.0, 0.0));
    let mut env = Env::new(&free, &cfg);
    env.reset(&spec(
        400.0,
        400.0,
        std::f64::consts::FRAC_PI_2,
        (400.0, 700.0),
    ));
    assert_eq!(env.step(0.0).event, Event::None);
    let touching = map(&rect(404.0, 398.0, 20.0, 4.0, 0.0));
    let mut env = Env::new(&touching, &cfg);
    env.reset(&spec(
        400.0,
        400.0,
        std::f64::consts::FRAC_PI_4,
        (400.0, 700.0),
    ));
    assert_eq!(env.step(0.0).event, Event::Collision);
}

#[test]
fn leaving_the_map_is_a_collision() {
    let m = map("");
    let cfg = SimConfig::default();
    let mut env = Env::new(&m, &cfg);
    env.reset(&spec(50.0, 400.0, std::f64::consts::PI, (700.0, 400.0)));
    let mut steps = 0;
    let end = loop {
        steps += 1;
        let s = env.step(0.0);
        if s.done() {
            break s;
        }
    };
    assert_eq!(end.event, Event::Collision);
    assert!(end.terminated && !end.truncated);
    // Rear edge reaches x = 0 when the centre is at 10: after 8 steps (centre at 10).
    assert_eq!(steps, 8);
}

#[test]
fn reach_and_timeout_flags() {
    let m = map("");
    let cfg = SimConfig::default();
    let mut env = Env::new(&m, &cfg);
    env.reset(&spec(100.0, 400.0, 0.0, (150.0, 400.0)));
    let mut last = None;
    for _ in 0..6 {
        last = Some(env.step(0.0));
        if last.unwrap().done() {
            break;
        }
    }
    let s = last.unwrap();
    assert_eq!(
        (s.event, s.terminated, s.truncated),
        (Event::Reach, true, false)
    );
    assert_eq!(env.steps(), 6); // distance 50 - 6 * 5 = 20 <= reach radius
    assert_eq!(s.reward, 1.0);

    let cfg = SimConfig {
        max_steps: 30,
        ..SimConfig::default()
    };
    let mut env = Env::new(&m, &cfg);
    env.reset(&spec(400.0, 400.0, 0.0, (400.0, 700.0)));
    let mut n = 0;
    let s = loop {
        n += 1;
        // Circle: full left turn keeps it inside the map.
        let s = env.step(1.0);
        if s.done() {
            break s;
        }
    };
    assert_eq!(n, 30);
    assert_eq!(
        (s.event, s.terminated, s.truncated),
        (Event::Timeout, false, true)
    );
}

#[test]
fn the_proximity_cost_is_paid_beside_a_wall_and_only_when_asked_for() {
    // Driving along x at y = 400 beside a wall whose face is at y = 414: 14 above the centre,
    // 9 above the body's side, so the laser's clearance is 9 (the beam at +90 degrees).
    let m = map(&rect(0.0, 414.0, 800.0, 10.0, 0.0));
    let paper = SimConfig::default();
    let cost = SimConfig {
        reward: navtui::sim::config::RewardConfig {
            r_proximity: -0.2,
            ..paper.reward.clone()
        },
        ..paper.clone()
    };
    let run = |cfg: &SimConfig| {
        let mut env = Env::new(&m, cfg);
        env.reset(&spec(100.0, 400.0, 0.0, (700.0, 400.0)));
        (env.step(0.0), env.observation().to_vec())
    };
    let ((a, obs_a), (b, obs_b)) = (run(&paper), run(&cost));
    assert_eq!(obs_a, obs_b, "the cost changes no observation");
    // The paper's 5 units closer: 0.11; less 0.2 * (1 - 9 / 20).
    assert!((a.reward - 0.11).abs() < 1e-12, "{}", a.reward);
    assert!(
        (b.reward - (0.11 - 0.2 * (1.0 - 9.0 / 20.0))).abs() < 1e-9,
        "{}",
        b.reward
    );
    // The cost reads the laser at the pose after the step: a wall whose face is at x = 130,
    // straight ahead of a centre at x = 100, is 20 from the body before the step (no cost)
    // and 15 after it, which the two beams nearest ahead (at ±90/19 degrees) see as
    // 15 / cos(90/19 degrees).
    let ahead = map(&rect(130.0, 300.0, 10.0, 200.0, 0.0));
    let mut env = Env::new(&ahead, &cost);
    env.reset(&spec(100.0, 400.0, 0.0, (100.0, 200.0)));
    let r = env.step(0.0).reward;
    // The target is 200 below: 5 units along x leave the distance at sqrt(200^2 + 5^2).
    let shaping = -0.1 * ((200.0f64 * 200.0 + 25.0).sqrt() - 200.0) / 5.0;
    let gap = 15.0 / (90.0f64 / 19.0).to_radians().cos();
    assert!(
        (r - (shaping - 0.2 * (1.0 - gap / 20.0))).abs() < 1e-9,
        "{r}"
    );
    // Out in the open it costs nothing.
    let open = map("");
    let mut env = Env::new(&open, &cost);
    env.reset(&spec(100.0, 400.0, 0.0, (700.0, 400.0)));
    assert!((env.step(0.0).reward - 0.11).abs() < 1e-12);
}

#[test]
fn the_geodesic_progress_pays_for_the_way_round_a_wall_and_only_when_asked_for() {
    // A wall across x 100…700 at y 395…405, the target behind it at (400, 500); the vehicle
    // at (300, 300), nearer the wall's left end.
    let wall = rect(100.0, 395.0, 600.0, 10.0, 0.0);
    let m = map(&wall);
    let paper = SimConfig::default();
    let geodesic = SimConfig {
        reward: navtui::sim::config::RewardConfig {
            distance: navtui::sim::ProgressDistance::Geodesic,
            ..paper.reward.clone()
        },
        ..paper.clone()
    };
    let first = |cfg: &SimConfig, m: &Map, s: &EpisodeSpec| {
        let mut env = Env::new(m, cfg);
        env.reset(s);
        let step = env.step(0.0);
        (step, env.observation().to_vec(), env.distance())
    };
    let left = spec(300.0, 300.0, std::f64::consts::PI, (400.0, 500.0));
    let at_wall = spec(300.0, 300.0, std::f64::consts::FRAC_PI_2, (400.0, 500.0));
    let (a, obs_a, d_a) = first(&paper, &m, &left);
    let (b, obs_b, d_b) = first(&geodesic, &m, &left);
    assert_eq!(
        (obs_a, d_a),
        (obs_b, d_b),
        "the observation and the reach are unchanged"
    );
    // Towards the left end the straight line grows (λ1 < 0 of a positive change) while the
    // way round shrinks by nearly the whole step (λ2 of 4.5…5 units, over 5).
    assert!(a.reward < 0.0, "{}", a.reward);
    assert!(
        b.reward > 0.11 * 0.9 && b.reward <= 0.11 + 1e-12,
        "{}",
        b.reward
    );
    // Straight at the wall the straight line pays most of a step (the target is 26.6° off
    // the heading: 0.11 · cos); the way round much less.
    let (a, _, _) = first(&paper, &m, &at_wall);
    let (b, _, _) = first(&geodesic, &m, &at_wall);
    assert!(
        (a.reward - 0.11 * (2.0f64 / 5.0f64.sqrt())).abs() < 2e-3,
        "{}",
        a.reward
    );
    assert!(
        b.reward > 0.0 && b.reward < 0.6 * a.reward,
        "{} {}",
        b.reward,
        a.reward
    );
    // In the open both distances are the straight line, to the grid's bias.
    let (a, _, _) = first(&paper, &map(""), &left);
    let (b, _, _) = first(&geodesic, &map(""), &left);
    assert!(
        (a.reward - b.reward).abs() < 0.02,
        "{} {}",
        a.reward,
        b.reward
    );

    // Random obstacles re-mark the grid: the same wall as an episode's random obstacle
    // changes the way exactly as the static one, and the next episode without it is open
    // again.
    let random_wall = navtui::map::Obstacle::Rect {
        x: 100.0,
        y: 395.0,
        w: 600.0,
        h: 10.0,
        angle: 0.0,
    };
    let (static_wall, _, _) = first(&geodesic, &m, &left);
    // One Env over episodes with and without a random obstacle: the first step's reward.
    let with_random = |env: &mut Env, s: &EpisodeSpec, random: Vec<navtui::map::Obstacle>| {
        env.reset(&EpisodeSpec {
            random,
            ..s.clone()
        });
        env.step(0.0).reward
    };
    let mut env = Env::new(&map(""), &geodesic);
    assert_eq!(
        with_random(&mut env, &left, vec![random_wall]),
        static_wall.reward
    );
    assert_eq!(with_random(&mut env, &left, vec![]), b.reward);

    // An environment kept over episodes with one target (training redraws it every
    // `target_redraw_every` episodes), then another, pays what a new one would.
    let mut kept = Env::new(&m, &geodesic);
    for (x, heading, target) in [
        (300.0, 3.0, (400.0, 500.0)),
        (500.0, 0.5, (400.0, 500.0)),
        (250.0, 1.5, (400.0, 500.0)),
        (250.0, 1.5, (600.0, 700.0)),
    ] {
        let s = spec(x, 300.0, heading, target);
        kept.reset(&s);
        let r: Vec<f64> = (0..5).map(|_| kept.step(0.3).reward).collect();
        let mut fresh = Env::new(&m, &geodesic);
        fresh.reset(&s);
        let f: Vec<f64> = (0..5).map(|_| fresh.step(0.3).reward).collect();
        assert_eq!(r, f);
    }

    // With a margin, a step beside the wall (its end 5 units off) away from it is paid more than
    // without, and an episode's random wall weighs the cells beside it only while it stands.
    let margin = SimConfig {
        reward: navtui::sim::config::RewardConfig {
            geodesic_margin: 15.0,
            ..geodesic.reward.clone()
        },
        ..geodesic.clone()
    };
    let away = spec(300.0, 380.0, -std::f64::consts::FRAC_PI_2, (400.0, 500.0));
    let (plain, _, _) = first(&geodesic, &m, &away);
    let (kept_off, _, _) = first(&margin, &m, &away);
    assert!(
        kept_off.reward > plain.reward + 0.02,
        "{} {}",
        kept_off.reward,
        plain.reward
    );
    let (open, _, _) = first(&margin, &map(""), &away);
    let mut env = Env::new(&map(""), &margin);
    assert_eq!(
        with_random(&mut env, &away, vec![random_wall]),
        kept_off.reward
    );
    assert_eq!(with_random(&mut env, &away, vec![]), open.reward);
}

#[test]
fn observation_layout_v1() {
    let m = map(&rect(500.0, 0.0, 10.0, 800.0, 0.0));
    let cfg = SimConfig::default();
    let mut env = Env::new(&m, &cfg);
    let h = 3.0 * std::f64::consts::FRAC_PI_4;
    let obs = env.reset(&spec(450.0, 300.0, h, (650.0, 100.0))).to_vec();
    assert_eq!(obs.len(), 23);
    assert!(obs[..20].iter().all(|r| (0.0..=1.0).contains(r)));
    assert_eq!(obs[20], (200.0f64 / 800.0) as f32);
    assert_eq!(obs[21], (-200.0f64 / 800.0) as f32);
    assert_eq!(obs[22], (h / std::f64::consts::PI) as f32);
    // Beam 0 points at heading - 90 degrees = 45 degrees: toward the wall at x = 500.
    let expect = 50.0 / std::f64::consts::FRAC_PI_4.cos();
    assert!(
        (f64::from(obs[0]) * 150.0 - expect).abs() < 1e-3,
        "{}",
        obs[0]
    );
}

#[test]
fn log_clearance_range_inputs_read_the_gap_from_the_body() {
    // Beside the wall of the proximity test (its face 14 above the centre): the beam at +90
    // degrees sees a gap of 9 from the body's side, ln(1.9) / ln(1 + 145 / 10) on the log
    // scale, 14 / 150 on the paper's; the target inputs are the same in both.
    let m = map(&rect(0.0, 414.0, 800.0, 10.0, 0.0));
    let paper = SimConfig::default();
    let log = SimConfig {
        range_inputs: navtui::sim::RangeInputs::LogClearance,
        ..paper.clone()
    };
    let obs = |cfg: &SimConfig| {
        let mut env = Env::new(&m, cfg);
        env.reset(&spec(100.0, 400.0, 0.0, (700.0, 400.0))).to_vec()
    };
    let (a, b) = (obs(&paper), obs(&log));
    assert_eq!(a[20..], b[20..]);
    assert!((f64::from(a[19]) - 14.0 / 150.0).abs() < 1e-7, "{}", a[19]);
    let want = 1.9f64.ln() / 15.5f64.ln();
    assert!(
        (f64::from(b[19]) - want).abs() < 1e-6,
        "{} vs {want}",
        b[19]
    );
    // Straight ahead (between beams 9 and 10) is open: the border, 700 away, past the reach.
    assert_eq!((a[9], b[9]), (1.0, 1.0));
    assert!(b[..20].iter().all(|x| (0.0..=1.0).contains(x)));
}

#[test]
fn eval_draws_are_valid_and_pure() {
    let cfg = SimConfig::default();
    for name in ["env1", "env2", "env3", "env4", "random20"] {
        let m = Map::resolve(name).unwrap();
        let mut d = Drawer::new(&m, &cfg).unwrap();
        // Drawn in the opposite order by another drawer: the same episodes.
        let mut other = Drawer::new(&m, &cfg).unwrap();
        let mut reversed: Vec<EpisodeSpec> = (0..30)
            .rev()
            .map(|k| other.eval_episode(0, k).unwrap())
            .collect();
        reversed.reverse();
        for k in 0..30 {
            let s = d.eval_episode(0, k).unwrap();
            assert_eq!(s, reversed[k as usize]);
            assert!((s.target - s.start.pos).norm() >= 100.0);
            let mut world = navtui::sim::world::World::new(&m);
            world.set_random(&s.random);
            assert!(world.clearance_at(s.start.pos) > cfg.clearance());
            assert!(world.clearance_at(s.target) > cfg.clearance());
            assert_eq!(s.random.len(), if name == "random20" { 20 } else { 0 });
        }
        assert_ne!(d.eval_episode(0, 1).unwrap(), d.eval_episode(0, 2).unwrap());
        assert_ne!(d.eval_episode(0, 1).unwrap(), d.eval_episode(1, 1).unwrap());
    }
}

#[test]
fn training_target_changes_every_30_episodes() {
    let cfg = SimConfig::default();
    let m = Map::resolve("env2").unwrap();
    let mut d = Drawer::new(&m, &cfg).unwrap();
    let eps: Vec<EpisodeSpec> = (0..61).map(|k| d.train_episode(3, k).unwrap()).collect();
    let targets: Vec<Vec2> = eps.iter().map(|e| e.target).collect();
    assert!(targets[..30].iter().all(|t| *t == targets[0]));
    assert!(targets[30..60].iter().all(|t| *t == targets[30]));
    assert_ne!(targets[0], targets[30]);
    assert_ne!(targets[60], targets[30]);
    assert_ne!(eps[0].start, eps[1].start);
}

#[test]
fn a_hard_start_is_beside_an_obstacle_in_the_straight_drive_to_the_target() {
    // A wall from (390, 200) to (400, 600), a block far off; the clearance every start has
    // is 11.18, and the gap 20 beyond it reaches 31.18 from the wall.
    let m = map(&format!(
        "{}{}",
        rect(390.0, 200.0, 10.0, 400.0, 0.0),
        rect(500.0, 690.0, 20.0, 20.0, 0.0)
    ));
    let cfg = SimConfig::default();
    let mut d = Drawer::new(&m, &cfg).unwrap();
    let p = Vec2::new;
    // Heading up the map, along the wall.
    let up = |x, y| Pose {
        pos: p(x, y),
        heading: std::f64::consts::FRAC_PI_2,
    };
    for (start, target, hard, why) in [
        (
            up(370.0, 400.0),
            p(500.0, 400.0),
            true,
            "beside the wall, the target behind it",
        ),
        (
            up(370.0, 400.0),
            p(370.0, 150.0),
            false,
            "beside the wall, the target in the open",
        ),
        (
            up(300.0, 400.0),
            p(500.0, 400.0),
            false,
            "90 from the wall: not beside it",
        ),
        (
            up(362.0, 400.0),
            p(500.0, 400.0),
            true,
            "28 from the wall's face: inside the gap",
        ),
        (
            up(355.0, 400.0),
            p(500.0, 400.0),
            false,
            "35 from the wall's face: beyond the gap",
        ),
        // The centre line clears the wall's end by 3; the body's side (5 off it) does not.
        (
            up(370.0, 603.0),
            p(500.0, 603.0),
            true,
            "the body's side would clip the wall's end",
        ),
        (
            up(370.0, 610.0),
            p(500.0, 610.0),
            false,
            "the whole body clears the wall's end",
        ),
        // Beside the map's border, nothing between: the border never hides a target.
        (up(20.0, 400.0), p(20.0, 100.0), false, "along the border"),
        (
            up(20.0, 700.0),
            p(700.0, 700.0),
            false,
            "beside the border, the block far off in the way",
        ),
        (
            up(370.0, 400.0),
            p(370.0, 400.0),
            false,
            "the target on the start",
        ),
        (
            up(382.0, 400.0),
            p(500.0, 400.0),
            false,
            "8 from the wall: no start clears less than 11.18",
        ),
        // Facing the wall 20 off, the body's front 10 from it: no turn gets away in time.
        (
            Pose {
                pos: p(370.0, 400.0),
                heading: 0.0,
            },
            p(500.0, 400.0),
            false,
            "facing the wall, too close to turn away",
        ),
        (
            Pose {
                pos: p(370.0, 400.0),
                heading: std::f64::consts::PI,
            },
            p(500.0, 400.0),
            true,
            "its back to the wall",
        ),
    ] {
        assert_eq!(d.is_hard_start(start, target), hard, "{why}");
    }
    // A wider gap takes the 35 too.
    let wide = SimConfig {
        hard_start_gap: 30.0,
        ..SimConfig::default()
    };
    let mut d = Drawer::new(&m, &wide).unwrap();
    assert!(d.is_hard_start(up(355.0, 400.0), p(500.0, 400.0)));
}

#[test]
fn hard_starts_replace_their_share_of_the_training_starts_and_nothing_else() {
    // A target every 4 episodes: 20 targets a map to find hard starts for.
    let share = |hard_starts| SimConfig {
        hard_starts,
        target_redraw_every: 4,
        ..SimConfig::default()
    };
    let generated = (0..3).map(|s| {
        let m = navtui::mapgen::generate(navtui::mapgen::Kind::Mixed, s, &SimConfig::default());
        m.unwrap()
    });
    let bundled = ["env1", "env2", "env3", "env4", "random20"].map(|n| Map::resolve(n).unwrap());
    for m in bundled.into_iter().chain(generated) {
        let name = m.name.clone();
        let draws = |cfg: &SimConfig| {
            let mut d = Drawer::new(&m, cfg).unwrap();
            (0..80)
                .map(|k| {
                    let s = d.train_episode(4, k).unwrap();
                    let hard = d.is_hard_start(s.start, s.target);
                    (s, hard)
                })
                .collect::<Vec<_>>()
        };
        let (plain, half, all) = (draws(&share(0.0)), draws(&share(0.5)), draws(&share(1.0)));
        let count = |v: &[(EpisodeSpec, bool)]| v.iter().filter(|(_, h)| *h).count();
        // Every episode of the option hard (the bundled maps all have such starts near every
        // target), about half at 0.5, and by chance a few of the plain ones (0-9 of 80).
        assert_eq!(count(&all), all.len(), "{name}");
        let (n_half, n_plain) = (count(&half), count(&plain));
        // The README quotes these (`--nocapture` shows them).
        eprintln!(
            "{name}: hard starts of 80: {n_plain} plain, {n_half} at 0.5, {} at 1",
            count(&all)
        );
        assert!(
            (25..=60).contains(&n_half),
            "{name}: {n_half} of 80 hard at 0.5"
        );
        assert!(n_plain <= 16, "{name}: {n_plain} of 80 plain starts hard");
        for k in 0..80 {
            let ((p, _), (h, _), (a, _)) = (&plain[k], &half[k], &all[k]);
            // The targets and random obstacles are the plain draw's; a start is the plain
            // one's wherever the coin (its own stream) said plain.
            assert_eq!((h.target, &h.random), (p.target, &p.random), "{name} {k}");
            assert_eq!((a.target, &a.random), (p.target, &p.random), "{name} {k}");
            // The coin, recomputed: plain episodes start exactly as without the option.
            let key = navtui::seed::hash_str(&m.name);
            use rand::RngExt as _;
            let coin = navtui::seed::rng(4, navtui::seed::Stream::TrainHardStart, key, k as u64);
            if coin.clone().random::<f64>() >= 0.5 {
                assert_eq!(h.start, p.start, "{name} {k}");
            } else {
                assert_eq!(h.start, a.start, "{name} {k}");
            }
            let mut world = navtui::sim::world::World::new(&m);
            world.set_random(&a.random);
            assert!(world.clearance_at(a.start.pos) > SimConfig::default().clearance());
            assert!((a.target - a.start.pos).norm() >= 100.0);
        }
        assert!(
            plain
                .iter()
                .zip(&half)
                .any(|((p, _), (h, _))| p.start != h.start)
        );
        // Pure: drawn in reverse order by another drawer, the same episodes.
        let mut other = Drawer::new(&m, &share(0.5)).unwrap();
        for k in (0..80).rev() {
            assert_eq!(other.train_episode(4, k).unwrap(), half[k as usize].0);
        }
    }
    // On a map with nothing to start beside, a hard training episode starts as a plain one
    // would; evaluation draws are never hard.
    type Draw = fn(&mut Drawer, u64) -> Result<EpisodeSpec, navtui::sim::DrawError>;
    let train: Draw = |d, k| d.train_episode(4, k);
    let eval: Draw = |d, k| d.eval_episode(0, k);
    for (m, draw) in [(map(""), train), (Map::resolve("env3").unwrap(), eval)] {
        let mut plain = Drawer::new(&m, &share(0.0)).unwrap();
        let mut hard = Drawer::new(&m, &share(1.0)).unwrap();
        for k in 0..10 {
            assert_eq!(draw(&mut hard, k).unwrap(), draw(&mut plain, k).unwrap());
        }
    }
}

#[test]
fn a_walled_off_map_is_a_clear_error_not_a_hang() {
    // Two pockets too small for a 100-unit start-target distance.
    let m = Map::parse(
        &format!(
            "name = \"cells\"\nsize = [90.0, 90.0]\n{}",
            rect(40.0, 0.0, 10.0, 90.0, 0.0)
        ),
        "cells.toml",
    )
    .unwrap();
    let cfg = SimConfig {
        max_draw_tries: 2000,
        ..SimConfig::default()
    };
    let mut d = Drawer::new(&m, &cfg).unwrap();
    let e = d.eval_episode(0, 0).unwrap_err().to_string();
    assert!(
        e.contains("cells.toml") && e.contains("no valid start/target pair"),
        "{e}"
    );
}

/// One step from (x, y, h) with action `a` beside one rectangle (offset, size, angle), against
/// 400 poses sampled along the turn and 400 along the move: whether some pose overlaps it by
/// more than the sweep's tolerance (the footprint shrunk by twice it still touches), whether
/// some pose comes within 0.02 of it (grown by that: samples are at most 0.0125 units apart,
/// a move of 5 over 400), and whether `Env::step` reports a collision; `None` when the start
/// already touches it.
fn step_against_dense_sampling(
    x: f64,
    y: f64,
    h: f64,
    a: f64,
    obstacle: (f64, f64, f64, f64, f64),
) -> Option<(bool, bool, bool)> {
    use navtui::sim::agent::SWEEP_TOLERANCE;
    use navtui::sim::geometry::Obb;
    let (ox, oy, ow, oh, oa) = obstacle;
    let m = map(&rect(x + ox, y + oy, ow, oh, oa));
    let cfg = SimConfig::default();
    let start = Pose {
        pos: Vec2::new(x, y),
        heading: h,
    };
    let world = navtui::sim::world::World::new(&m);
    let shape = world.shapes()[0];
    if shape.intersects_obb(&start.footprint(&cfg)) {
        return None;
    }
    let end = start.stepped(a, &cfg);
    let turn = navtui::sim::agent::wrap_angle(end.heading - start.heading);
    let half = Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0);
    let grown = |p: &Pose, by: f64| Obb::new(p.pos, half + Vec2::new(by, by), p.heading);
    let (mut dense, mut loose) = (false, false);
    for i in 0..=400 {
        let f = i as f64 / 400.0;
        let rot = Pose {
            pos: start.pos,
            heading: start.heading + turn * f,
        };
        let mov = Pose {
            pos: start.pos + (end.pos - start.pos) * f,
            heading: end.heading,
        };
        for p in [rot, mov] {
            dense |= shape.intersects_obb(&grown(&p, -2.0 * SWEEP_TOLERANCE));
            loose |= shape.intersects_obb(&grown(&p, 0.02));
        }
    }
    let mut env = Env::new(&m, &cfg);
    env.reset(&EpisodeSpec {
        start,
        target: Vec2::new(10_000.0, 0.0),
        random: vec![],
    });
    Some((dense, loose, env.step(a).event == Event::Collision))
}

#[test]
fn a_corner_grazing_between_turn_samples_collides() {
    // Found by a random proptest seed in session 17: a thin rectangle's corner reaches into the
    // footprint only between the headings the turn used to be sampled at (a fifth of the turn
    // apart), 0.05 units deep; the bisecting sweep finds it.
    let (dense, _, got) = step_against_dense_sampling(
        100.0,
        100.0,
        -1.1482398232070126,
        -0.9911730310278072,
        (
            0.297922467171459,
            12.684070162315157,
            4.841666174350507,
            1.0078536959847997,
            46.85298321882946,
        ),
    )
    .unwrap();
    assert!(dense && got);
}

proptest! {
    // A fixed seed, as every test here: the same cases on every run.
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(17),
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_disc_grazing_a_corner_mid_turn_collides(
        x in 100.0f64..700.0, y in 100.0f64..700.0, h in -3.0f64..3.0,
        a in prop_oneof![-1.0f64..-0.3, 0.3f64..1.0], f in 0.02f64..0.98, corner in 0usize..4,
        depth in 0.01f64..0.05, r in 0.02f64..0.3,
    ) {
        // A small disc reaching `depth` along the diagonal into one corner of the body at the
        // heading a fraction `f` through the turn: between any fixed samples of the turn, so
        // the sweep must find it (the fixed samples, 1.2 degrees apart, missed such a disc).
        let cfg = SimConfig::default();
        let start = Pose { pos: Vec2::new(x, y), heading: h };
        let end = start.stepped(a, &cfg);
        let turn = navtui::sim::agent::wrap_angle(end.heading - h);
        let at = Pose { pos: start.pos, heading: h + turn * f };
        let c = at.footprint(&cfg).corners()[corner];
        let centre = c + (c - start.pos).normalize() * (r - depth);
        let m = map(&format!(
            "[[obstacle]]\nshape = \"circle\"\nx = {}\ny = {}\nr = {r}\n",
            centre.x, centre.y
        ));
        let world = navtui::sim::world::World::new(&m);
        let disc = world.shapes()[0];
        prop_assume!(!disc.intersects_obb(&start.footprint(&cfg)));
        prop_assert!(disc.intersects_obb(&at.footprint(&cfg)));
        let mut env = Env::new(&m, &cfg);
        env.reset(&EpisodeSpec { start, target: Vec2::new(10_000.0, 0.0), random: vec![] });
        prop_assert_eq!(env.step(a).event, Event::Collision);
    }

    #[test]
    fn ranges_stay_in_bounds(map_i in 0usize..5, k in 0u64..40, actions in prop::collection::vec(-2.0f64..2.0, 1..60)) {
        let name = ["env1", "env2", "env3", "env4", "random20"][map_i];
        let m = Map::resolve(name).unwrap();
        let cfg = SimConfig::default();
        let mut d = Drawer::new(&m, &cfg).unwrap();
        let mut env = Env::new(&m, &cfg);
        env.reset(&d.eval_episode(5, k).unwrap());
        for a in actions {
            let s = env.step(a);
            for r in env.ranges() {
                prop_assert!(r.is_finite() && (0.0..=150.0).contains(r), "{r}");
            }
            prop_assert!(env.observation().iter().all(|o| o.is_finite()));
            prop_assert!(s.reward.is_finite());
            if s.done() { break; }
        }
    }

    #[test]
    fn no_missed_collision_against_dense_sampling(
        x in 100.0f64..700.0, y in 100.0f64..700.0, h in -3.0f64..3.0, a in -1.0f64..1.0,
        ox in -25.0f64..25.0, oy in -25.0f64..25.0, ow in 0.5f64..6.0, oh in 0.5f64..6.0, oa in 0.0f64..90.0,
    ) {
        let r = step_against_dense_sampling(x, y, h, a, (ox, oy, ow, oh, oa));
        prop_assume!(r.is_some());
        let (dense, loose, got) = r.unwrap();
        prop_assert!(!dense || got, "overlapping by more than the tolerance, the step did not collide");
        prop_assert!(!got || loose, "the step collided where no pose comes near");
    }
}
