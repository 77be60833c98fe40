//! The privileged `planner` controller: it sees the whole map (every obstacle, the exact
//! pose and target), which no learned actor does, and so bounds what is possible on an
//! episode set.
//!
//! At the start of an episode it searches over the simulator's own step and collision rules
//! (the very calls `Env::step` makes) with a hybrid A*: states are exact poses, a few
//! steering values are tried from each, states are merged by (x, y, heading) cell, and the
//! heuristic is a grid search's obstacle-aware distance to the target. A plan it finds is a
//! sequence of actions that the real environment then plays, so a success it reports is one
//! the simulator agrees with.
//!
//! When the search finds nothing, a second, sound search tries to prove that nothing can be
//! found: it propagates an over-approximation of every pose reachable under any action in
//! [-1, 1] (cells of poses, each grown by the worst case of a step), and drops a cell only
//! where every pose in it collides under every action. If that set runs out before any of it
//! comes within reach of the target, the episode is unsolvable by any controller. Otherwise
//! (budgets hit) it is undecided. So, per episode set:
//! solved / total ≤ ceiling ≤ 1 − unsolvable / total.

use crate::controller::Controller;
use crate::sim::agent::{Pose, sweep_bound, sweep_touches, wrap_angle};
use crate::sim::geodesic::{Fidelity, Ordered, PathField};
use crate::sim::geometry::Vec2;
use crate::sim::world::World;
use crate::sim::{Env, SimConfig};
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashSet, VecDeque};
use std::f64::consts::PI;

/// What the planner established about one episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// A plan was found (and the environment plays it).
    Solved,
    /// Proven: every action sequence collides or never comes within reach of the target.
    Unsolvable,
    /// Neither, within the search budgets.
    Undecided,
}

/// Steering values the search tries from every state.
const ACTIONS: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
/// States the search expands at most per episode, and cells the proof visits, on a map of
/// up to `BUDGET_SHAPES` obstacles; on a map with more, the budgets shrink in proportion, so
/// that an episode's work (each state tests every obstacle) stays bounded, deterministically.
const SEARCH_BUDGET: usize = 150_000;
const PROOF_BUDGET: usize = 150_000;
const BUDGET_SHAPES: usize = 40;

/// `budget` scaled down for a map with `shapes` obstacles.
fn scaled(budget: usize, shapes: usize) -> usize {
    (budget * BUDGET_SHAPES / shapes.max(BUDGET_SHAPES)).max(1)
}
/// Cell sizes of the search's state merging.
const MERGE_CELL: f64 = 2.5;
const MERGE_HEADINGS: usize = 120;
/// Weight of the heuristic (> 1 trades optimality for speed: the planner wants a plan, not
/// the shortest).
const HEURISTIC_WEIGHT: f64 = 2.0;
/// Cells of the proof: position and heading.
const PROOF_CELL: f64 = 2.0;
const PROOF_HEADINGS: usize = 240;

#[derive(Debug, Clone)]
pub struct Planner {
    cfg: SimConfig,
    plan: Vec<f64>,
    next: usize,
    verdict: Option<Verdict>,
    /// Search statistics of the last episode (expanded states, proof cells).
    pub expanded: usize,
    pub proof_cells: usize,
}

impl Planner {
    pub fn new(cfg: &SimConfig) -> Planner {
        Planner {
            cfg: cfg.clone(),
            plan: Vec::new(),
            next: 0,
            verdict: None,
            expanded: 0,
            proof_cells: 0,
        }
    }

    /// The plan for the episode `env` was just reset to.
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// `begin` without the proof when the search finds nothing (training's demonstrations
    /// need a plan, not a verdict on its absence): whether `env`'s episode has a plan, which
    /// `act` then plays. The verdict is `Solved` or none.
    pub fn search_only(&mut self, env: &Env) -> bool {
        let world = env.world();
        let (start, target) = (env.pose(), env.target());
        let h = Heuristic::new(world, target, &self.cfg);
        let (plan, expanded) = search(world, start, target, &self.cfg, &h);
        self.expanded = expanded;
        self.proof_cells = 0;
        self.next = 0;
        self.verdict = None;
        match plan {
            Some(p) => {
                self.plan = p;
                self.verdict = Some(Verdict::Solved);
                true
            }
            None => {
                self.plan.clear();
                false
            }
        }
    }
}

impl Controller for Planner {
    fn name(&self) -> String {
        "planner".into()
    }

    fn begin(&mut self, env: &Env) {
        if !self.search_only(env) {
            let (proven, cells) =
                prove_unsolvable(env.world(), env.pose(), env.target(), &self.cfg);
            self.proof_cells = cells;
            self.verdict = Some(if proven {
                Verdict::Unsolvable
            } else {
                Verdict::Undecided
            });
        }
    }

    fn act(&mut self, _obs: &[f32]) -> f64 {
        // Past the plan (none found): straight on, the episode is lost anyway.
        let a = self.plan.get(self.next).copied().unwrap_or(0.0);
        self.next += 1;
        a
    }

    fn verdict(&self) -> Option<Verdict> {
        self.verdict
    }

    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

/// The grid search's obstacle-aware distance ([`PathField`]) in steps.
struct Heuristic(PathField);

impl Heuristic {
    fn new(world: &World, target: Vec2, cfg: &SimConfig) -> Heuristic {
        let mut f = PathField::new(world, cfg, Fidelity::Optimistic);
        f.solve(target);
        Heuristic(f)
    }

    /// Steps still needed from `p` (infinite where the grid finds no way).
    fn steps(&self, p: Vec2, cfg: &SimConfig) -> f64 {
        (self.0.cell_distance(p) - cfg.reach_radius).max(0.0) / cfg.step_length()
    }
}

/// One step exactly as `Env::step` takes it: the next pose, whether it collides, whether
/// it reaches the target (reaching wins over colliding, as there). `near`: the shapes within
/// `sweep_bound` of the pose.
fn step(
    world: &World,
    pose: &Pose,
    a: f64,
    target: Vec2,
    cfg: &SimConfig,
    near: &[u32],
) -> (Pose, bool, bool) {
    let next = pose.stepped(a, cfg);
    let collided = sweep_touches(pose, &next, cfg, |b| world.touches(b, near));
    let reached = (target - next.pos).norm() <= cfg.reach_radius;
    (next, collided, reached)
}

struct Node {
    pose: Pose,
    steps: u32,
    parent: u32,
    action: u8,
}

fn merge_key(p: &Pose) -> (i64, i64, i64) {
    let h = ((wrap_angle(p.heading) + PI) / (2.0 * PI) * MERGE_HEADINGS as f64).floor() as i64;
    (
        (p.pos.x / MERGE_CELL).floor() as i64,
        (p.pos.y / MERGE_CELL).floor() as i64,
        h.rem_euclid(MERGE_HEADINGS as i64),
    )
}

/// Hybrid A* from `start`: a plan (actions) that reaches the target within the step limit,
/// and the number of states expanded.
fn search(
    world: &World,
    start: Pose,
    target: Vec2,
    cfg: &SimConfig,
    h: &Heuristic,
) -> (Option<Vec<f64>>, usize) {
    let mut nodes = vec![Node {
        pose: start,
        steps: 0,
        parent: u32::MAX,
        action: 0,
    }];
    let mut seen: HashSet<(i64, i64, i64)> = HashSet::new();
    seen.insert(merge_key(&start));
    let mut open = BinaryHeap::new();
    open.push((Reverse(Ordered(h.steps(start.pos, cfg))), 0u32));
    let mut near = Vec::new();
    let mut expanded = 0;
    while let Some((_, i)) = open.pop() {
        if expanded >= scaled(SEARCH_BUDGET, world.shapes().len()) {
            break;
        }
        expanded += 1;
        let (pose, steps) = (nodes[i as usize].pose, nodes[i as usize].steps);
        if steps >= cfg.max_steps {
            continue;
        }
        world.near(pose.pos, sweep_bound(cfg), &mut near);
        for (k, &a) in ACTIONS.iter().enumerate() {
            let (next, collided, reached) = step(world, &pose, a, target, cfg, &near);
            if reached {
                let mut plan = vec![a];
                let mut j = i;
                while j != 0 {
                    let n = &nodes[j as usize];
                    plan.push(ACTIONS[n.action as usize]);
                    j = n.parent;
                }
                plan.reverse();
                return (Some(plan), expanded);
            }
            if collided || steps + 1 >= cfg.max_steps || !seen.insert(merge_key(&next)) {
                continue;
            }
            // The grid's distance is a guide, not a bound (its cells are coarse and its
            // clearance rule approximate), so it prunes nothing: a pose the grid calls
            // blocked, right beside an obstacle, gets the straight-line distance, doubled.
            let hs = match h.steps(next.pos, cfg) {
                g if g.is_finite() => g,
                _ => {
                    2.0 * ((target - next.pos).norm() - cfg.reach_radius).max(0.0)
                        / cfg.step_length()
                }
            };
            nodes.push(Node {
                pose: next,
                steps: steps + 1,
                parent: i,
                action: k as u8,
            });
            let f = f64::from(steps + 1) + HEURISTIC_WEIGHT * hs;
            open.push((Reverse(Ordered(f)), (nodes.len() - 1) as u32));
        }
    }
    (None, expanded)
}

/// A cell of the proof: poses with position in [x0, x0 + PROOF_CELL) × [y0, …) and heading
/// in bin `hb` of PROOF_HEADINGS.
type Cell = (i64, i64, i64);

/// The sound over-approximation described in the module docs. Returns whether the episode is
/// proven unsolvable, and how many cells it visited.
fn prove_unsolvable(world: &World, start: Pose, target: Vec2, cfg: &SimConfig) -> (bool, usize) {
    let bin = 2.0 * PI / PROOF_HEADINGS as f64;
    let theta = cfg.max_turn_deg.to_radians();
    let step_len = cfg.step_length();
    let r = PROOF_CELL * std::f64::consts::FRAC_1_SQRT_2;
    let phi = bin / 2.0 + theta;
    let surely_collides = |c: Vec2, h: f64| core_collides(world, c, h, r, phi, cfg);
    // Successors of a set of poses (position box, heading interval) under any action.
    let successors = |x: [f64; 2], y: [f64; 2], hl: f64, hh: f64, out: &mut Vec<Cell>| {
        let (lo, hi) = (hl - theta, hh + theta);
        let (cmin, cmax, smin, smax) = trig_range(lo, hi);
        let nx = [x[0] + step_len * cmin, x[1] + step_len * cmax];
        let ny = [y[0] + step_len * smin, y[1] + step_len * smax];
        let ix = (nx[0] / PROOF_CELL).floor() as i64..=(nx[1] / PROOF_CELL).floor() as i64;
        let iy = (ny[0] / PROOF_CELL).floor() as i64..=(ny[1] / PROOF_CELL).floor() as i64;
        let hb0 = ((lo + PI) / bin).floor() as i64;
        let hb1 = ((hi + PI) / bin).floor() as i64;
        out.clear();
        for i in ix {
            for j in iy.clone() {
                for hb in hb0..=hb1 {
                    out.push((i, j, hb.rem_euclid(PROOF_HEADINGS as i64)));
                }
            }
        }
    };
    let could_reach = |x: [f64; 2], y: [f64; 2]| -> bool {
        // Nearest point of the successor box to the target.
        let px = target.x.clamp(x[0] - step_len, x[1] + step_len);
        let py = target.y.clamp(y[0] - step_len, y[1] + step_len);
        (Vec2::new(px, py) - target).norm() <= cfg.reach_radius
    };
    let outside = |i: i64, j: i64| -> bool {
        let (x0, y0) = (i as f64 * PROOF_CELL, j as f64 * PROOF_CELL);
        x0 + PROOF_CELL <= 0.0
            || y0 + PROOF_CELL <= 0.0
            || x0 >= world.size[0]
            || y0 >= world.size[1]
    };
    let mut seen: HashSet<Cell> = HashSet::new();
    let mut queue: VecDeque<Cell> = VecDeque::new();
    let mut succ = Vec::new();
    // The start is one exact pose: its successors from a zero-size box.
    let p = [start.pos.x, start.pos.x];
    let q = [start.pos.y, start.pos.y];
    if could_reach(p, q) {
        return (false, 0);
    }
    // From the exact start pose, every action's swept box contains the segment around the
    // start heading (a tighter φ of θ alone).
    successors(p, q, start.heading, start.heading, &mut succ);
    if !core_collides(world, start.pos, start.heading, 0.0, theta, cfg) {
        for &c in &succ {
            if !outside(c.0, c.1) && seen.insert(c) {
                queue.push_back(c);
            }
        }
    }
    while let Some((i, j, hb)) = queue.pop_front() {
        if seen.len() > scaled(PROOF_BUDGET, world.shapes().len()) {
            return (false, seen.len());
        }
        let x = [i as f64 * PROOF_CELL, (i + 1) as f64 * PROOF_CELL];
        let y = [j as f64 * PROOF_CELL, (j + 1) as f64 * PROOF_CELL];
        let hl = -PI + hb as f64 * bin;
        let c = Vec2::new(x[0] + PROOF_CELL / 2.0, y[0] + PROOF_CELL / 2.0);
        if could_reach(x, y) {
            return (false, seen.len());
        }
        if surely_collides(c, hl + bin / 2.0) {
            continue;
        }
        successors(x, y, hl, hl + bin, &mut succ);
        for &s in &succ {
            if !outside(s.0, s.1) && seen.insert(s) {
                queue.push_back(s);
            }
        }
    }
    (true, seen.len())
}

/// Whether every pose within `r` of `c`, with heading within `phi` of `h` once the step's
/// turn is taken, collides on its next step whatever the action. The final box of a step
/// spans [-L/2, L/2 + step] along the new heading and ±W/2 across it; a point at (a, b) in
/// the frame of (c, h) lies inside every such box when
/// |a| + |b|·sin φ ≤ (L/2 + step or L/2) − r and |a|·sin φ + |b| ≤ W/2 − r.
/// If an obstacle (or the outside of the map) holds such a point, every box meets it.
/// Sampled on the region's outline and centre line every half unit: a miss only makes the
/// proof weaker, never wrong.
fn core_collides(world: &World, c: Vec2, h: f64, r: f64, phi: f64, cfg: &SimConfig) -> bool {
    let (half_l, half_w) = (cfg.agent_length / 2.0, cfg.agent_width / 2.0);
    let sp = phi.sin();
    let (side, ahead, behind) = (half_w - r, half_l + cfg.step_length() - r, half_l - r);
    if side <= 0.0 || behind <= 0.0 {
        return false;
    }
    // Nothing within the region's reach: no sampling needed.
    let reach = ahead.max(behind) + side;
    let border =
        c.x.min(c.y)
            .min(world.size[0] - c.x)
            .min(world.size[1] - c.y);
    if border > reach && world.clearance_at(c) > reach {
        return false;
    }
    let u = Vec2::new(h.cos(), h.sin());
    let n = Vec2::new(-u.y, u.x);
    // Largest |b| at along-offset a.
    let b_max = |a: f64| -> f64 {
        let lim = if a >= 0.0 { ahead } else { behind };
        ((side - a.abs() * sp).min((lim - a.abs()) / sp.max(1e-9))).max(-1.0)
    };
    let a_lo = -behind.min(side / sp.max(1e-9));
    let a_hi = ahead.min(side / sp.max(1e-9));
    let steps = ((a_hi - a_lo) / 0.5).ceil().max(1.0) as usize;
    let hit = |q: Vec2| -> bool {
        q.x <= 0.0
            || q.y <= 0.0
            || q.x >= world.size[0]
            || q.y >= world.size[1]
            || world.shapes().iter().any(|s| s.distance_to_point(q) == 0.0)
    };
    for i in 0..=steps {
        let a = a_lo + (a_hi - a_lo) * i as f64 / steps as f64;
        let b = b_max(a);
        if b < 0.0 {
            continue;
        }
        let p = c + a * u;
        if hit(p) || hit(p + b * n) || hit(p - b * n) {
            return true;
        }
        // The ends of the region: its cross-section, every half unit.
        if i == 0 || i == steps {
            let m = (b / 0.5).ceil() as usize;
            for j in 1..m {
                let t = b * j as f64 / m as f64;
                if hit(p + t * n) || hit(p - t * n) {
                    return true;
                }
            }
        }
    }
    false
}

/// Minimum and maximum of cos and sin over the heading interval [lo, hi].
fn trig_range(lo: f64, hi: f64) -> (f64, f64, f64, f64) {
    let (mut cmin, mut cmax) = (lo.cos().min(hi.cos()), lo.cos().max(hi.cos()));
    let (mut smin, mut smax) = (lo.sin().min(hi.sin()), lo.sin().max(hi.sin()));
    // Extremes inside the interval: cos at multiples of π, sin at π/2 + multiples of π.
    let k0 = (lo / (PI / 2.0)).ceil() as i64;
    let k1 = (hi / (PI / 2.0)).floor() as i64;
    for k in k0..=k1 {
        match k.rem_euclid(4) {
            0 => cmax = 1.0,
            1 => smax = 1.0,
            2 => cmin = -1.0,
            _ => smin = -1.0,
        }
    }
    (cmin, cmax, smin, smax)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trig_ranges_include_interior_extremes() {
        let (cmin, cmax, smin, smax) = trig_range(-0.1, 0.1);
        assert_eq!(cmax, 1.0);
        assert!((cmin - 0.1f64.cos()).abs() < 1e-12);
        assert!((smin + 0.1f64.sin()).abs() < 1e-12 && (smax - 0.1f64.sin()).abs() < 1e-12);
        let (_, _, _, smax) = trig_range(1.5, 1.7);
        assert_eq!(smax, 1.0);
        let (cmin, ..) = trig_range(3.0, 3.3);
        assert_eq!(cmin, -1.0);
        let (.., smin, _) = trig_range(-1.7, -1.5);
        assert_eq!(smin, -1.0);
    }
}
