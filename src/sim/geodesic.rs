//! The obstacle-aware distance to a target: an 8-connected Dijkstra over grid cells whose
//! centres are clear of obstacles by a little less than half the agent's width (so that no
//! passage the agent fits through is closed). The planner's heuristic reads it cell by cell;
//! the geodesic progress reward (`sim.reward.distance = "geodesic"`) reads it smoothed
//! ([`PathField::distance`]), so that driving round a wall's end towards a target behind it
//! is progress, and driving at the wall is not.
//!
//! The two differ in how faithful the grid must be ([`Fidelity`]): a heuristic may be
//! optimistic, a reward must not pay for a way through a wall. The reward's may also count
//! the cells near a wall longer (`sim.reward.geodesic_margin`), so that its shortest way
//! keeps a margin rather than grazing every corner.

use super::config::SimConfig;
use super::geometry::Vec2;
use super::grid::cells_near;
use super::world::World;
use crate::map::Obstacle;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Cell size of the grid (coarser on a large map, to stay within `GRID_BUDGET` cells).
const GRID_CELL: f64 = 5.0;
const GRID_BUDGET: f64 = 4_000_000.0;

/// The search's moves, in the order it tries them (the planner's plans depend on it only
/// through ties, which the distances do not).
const MOVES: [(i64, i64); 8] = [
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (-1, 1),
    (1, -1),
    (1, 1),
];

/// f64 with a total order, for heaps (the values are never NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ordered(pub f64);
impl Eq for Ordered {}
impl PartialOrd for Ordered {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Ordered {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// How the grid treats what is finer than its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fidelity {
    /// The planner's heuristic as its ceilings were measured: a diagonal move may pass
    /// between two blocked cells (through a wall thinner than ~4 units set at 45°, Env-3's
    /// diagonal one), and where cells are coarse next to the agent (`agent_width / 2` under a
    /// cell's half diagonal) every cell counts as free. It can only make the estimate low.
    Optimistic,
    /// The reward's: a diagonal move needs one of the two cells beside it free, a cell
    /// needs its centre outside every obstacle, and a position reads only the cells one
    /// such move from its own.
    Faithful,
}

#[derive(Debug, Clone)]
pub struct PathField {
    fidelity: Fidelity,
    cell: f64,
    cols: usize,
    rows: usize,
    free: Vec<bool>,
    /// A faithful grid's moves from each cell that cross an obstacle, a bit for each of
    /// `MOVES` (empty for an optimistic grid).
    walled: Vec<u8>,
    /// With `sim.reward.geodesic_margin` (a faithful grid only; empty at 0): how many times
    /// its length a way through each cell counts, 1 where the body's gap to every obstacle
    /// is at least the margin, up to 2 at contact.
    weight: Vec<f64>,
    margin: f64,
    dist: Vec<f64>,
    target: Vec2,
    target_cell: Option<usize>,
    /// Whether `dist` holds the distances to `target` over the free cells as they are (a
    /// training run keeps its target for `sim.target_redraw_every` episodes).
    solved: bool,
    /// Reused by every [`PathField::solve`], so that a new target costs no allocation once
    /// the heap has grown to the map's need.
    heap: BinaryHeap<(Reverse<Ordered>, usize)>,
}

impl PathField {
    /// The grid of `world`'s obstacles as they are now, with no target yet (every distance
    /// infinite until [`PathField::solve`]).
    pub fn new(world: &World, cfg: &SimConfig, fidelity: Fidelity) -> PathField {
        let cell = GRID_CELL.max((world.size[0] * world.size[1] / GRID_BUDGET).sqrt());
        let cols = (world.size[0] / cell).ceil().max(1.0) as usize;
        let rows = (world.size[1] / cell).ceil().max(1.0) as usize;
        let margin = match fidelity {
            Fidelity::Faithful => cfg.reward.geodesic_margin,
            Fidelity::Optimistic => 0.0,
        };
        let mut f = PathField {
            fidelity,
            cell,
            cols,
            rows,
            free: vec![false; rows * cols],
            walled: if fidelity == Fidelity::Faithful {
                vec![0; rows * cols]
            } else {
                Vec::new()
            },
            weight: if margin > 0.0 {
                vec![1.0; rows * cols]
            } else {
                Vec::new()
            },
            margin,
            dist: vec![f64::INFINITY; rows * cols],
            target: Vec2::new(0.0, 0.0),
            target_cell: None,
            solved: false,
            heap: BinaryHeap::new(),
        };
        f.mark_free(world, cfg);
        f
    }

    /// Re-marks the free cells for `world`'s obstacles (after its random ones changed).
    pub fn mark_free(&mut self, world: &World, cfg: &SimConfig) {
        self.solved = false;
        let mut need = cfg.agent_width / 2.0 - self.cell * std::f64::consts::FRAC_1_SQRT_2;
        if self.fidelity == Fidelity::Faithful {
            need = need.max(0.0);
        }
        // Free where the clearance (`World::clearance_at`) is above `need`: the border's
        // part for every cell, then each obstacle's over the cells round its bounds only, so
        // that the cost is the cells plus the obstacles' areas, not their product.
        for i in 0..self.free.len() {
            self.free[i] = world.border_clearance(self.center(i % self.cols, i / self.cols)) > need;
        }
        let faithful = self.fidelity == Fidelity::Faithful;
        if faithful {
            self.walled.fill(0);
        }
        // A faithful grid also marks the moves whose straight line crosses an obstacle too
        // thin for its cells: one under a move's length less the blocked margin either side
        // (4.1 units at the paper's sizes) can pass between two free centres unmarked. A
        // thicker one always blocks a cell of any move across it, and its corners are left as
        // the grid rounds them.
        let thin = self.cell * 2f64.sqrt() - 2.0 * need.max(0.0);
        for (k, shape) in world.shapes().iter().enumerate() {
            let thickness = match world.obstacles[k] {
                Obstacle::Rect { w, h, .. } => w.min(h),
                Obstacle::Circle { r, .. } => 2.0 * r,
            };
            let mark_moves = faithful && thickness < thin;
            let reach = need.max(0.0)
                + if mark_moves {
                    self.cell * 2f64.sqrt()
                } else {
                    0.0
                };
            let b = world.obstacles[k].bounds();
            let (is, js) = cells_near(b, reach, self.cell, self.cols, self.rows);
            for j in js {
                for i in is.clone() {
                    let (c, at) = (self.center(i, j), j * self.cols + i);
                    if self.free[at] && shape.distance_to_point(c) <= need {
                        self.free[at] = false;
                    }
                    if !mark_moves {
                        continue;
                    }
                    for (bit, (di, dj)) in MOVES.iter().enumerate() {
                        let (ni, nj) = (i as i64 + di, j as i64 + dj);
                        if ni < 0 || nj < 0 || ni >= self.cols as i64 || nj >= self.rows as i64 {
                            continue;
                        }
                        let to = self.center(ni as usize, nj as usize) - c;
                        let len = to.norm();
                        if shape.cast_ray(c, to * (1.0 / len), len).is_some() {
                            self.walled[at] |= 1 << bit;
                        }
                    }
                }
            }
        }
        if self.margin > 0.0 {
            self.weigh(world, cfg);
        }
    }

    /// The cells' weights for the margin: the centre's clearance (the border's, then each
    /// obstacle's over the cells it can come within the margin of) less the body's half
    /// width is its gap.
    fn weigh(&mut self, world: &World, cfg: &SimConfig) {
        let half = cfg.agent_width / 2.0;
        for i in 0..self.weight.len() {
            self.weight[i] = world.border_clearance(self.center(i % self.cols, i / self.cols));
        }
        for (k, shape) in world.shapes().iter().enumerate() {
            let b = world.obstacles[k].bounds();
            let (is, js) = cells_near(b, self.margin + half, self.cell, self.cols, self.rows);
            for j in js {
                for i in is.clone() {
                    let at = j * self.cols + i;
                    let c = shape.distance_to_point(self.center(i, j));
                    self.weight[at] = self.weight[at].min(c);
                }
            }
        }
        for w in &mut self.weight {
            let gap = (*w - half).max(0.0);
            *w = 1.0 + (1.0 - gap / self.margin).max(0.0);
        }
    }

    /// How many times its length a way through cell `k` counts (1 without a margin).
    fn weight_of(&self, k: usize) -> f64 {
        self.weight.get(k).copied().unwrap_or(1.0)
    }

    fn center(&self, i: usize, j: usize) -> Vec2 {
        Vec2::new((i as f64 + 0.5) * self.cell, (j as f64 + 0.5) * self.cell)
    }

    fn cell_of(&self, p: Vec2) -> Option<usize> {
        let (i, j) = ((p.x / self.cell).floor(), (p.y / self.cell).floor());
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.cols && (j as usize) < self.rows)
            .then(|| j as usize * self.cols + i as usize)
    }

    /// The distances of every cell to `target`, along free cells.
    pub fn solve(&mut self, target: Vec2) {
        if self.solved && target == self.target {
            return;
        }
        self.solved = true;
        let (cell, cols, rows) = (self.cell, self.cols, self.rows);
        self.dist.fill(f64::INFINITY);
        self.target = target;
        self.target_cell = self.cell_of(target);
        // Out of `self` for the loop (which reads the grid), back after it with its capacity.
        let mut heap = std::mem::take(&mut self.heap);
        heap.clear();
        if let Some(t) = self.target_cell {
            self.dist[t] = 0.0;
            heap.push((Reverse(Ordered(0.0)), t));
        }
        while let Some((Reverse(Ordered(d)), i)) = heap.pop() {
            if d > self.dist[i] {
                continue;
            }
            let (ci, cj) = ((i % cols) as i64, (i / cols) as i64);
            for (bit, &(di, dj)) in MOVES.iter().enumerate() {
                let (ni, nj) = (ci + di, cj + dj);
                if ni < 0 || nj < 0 || ni >= cols as i64 || nj >= rows as i64 {
                    continue;
                }
                let n = nj as usize * cols + ni as usize;
                if !self.free[n] || !self.move_open(i, bit, di, dj) {
                    continue;
                }
                let mut step = cell * if di != 0 && dj != 0 { 2f64.sqrt() } else { 1.0 };
                if !self.weight.is_empty() {
                    step *= 0.5 * (self.weight[i] + self.weight[n]);
                }
                let nd = d + step;
                if nd < self.dist[n] {
                    self.dist[n] = nd;
                    heap.push((Reverse(Ordered(nd)), n));
                }
            }
        }
        self.heap = heap;
    }

    /// Whether the move from cell `i` by `MOVES[bit]` = (`di`, `dj`) may be taken: always on
    /// an optimistic grid; on a faithful one, if its line crosses no obstacle and, for a
    /// diagonal, one of the two cells beside it is free. The move's end is on the grid.
    fn move_open(&self, i: usize, bit: usize, di: i64, dj: i64) -> bool {
        if self.fidelity == Fidelity::Optimistic {
            return true;
        }
        if self.walled[i] & (1 << bit) != 0 {
            return false;
        }
        if di == 0 || dj == 0 {
            return true;
        }
        let (ci, cj) = (i % self.cols, i / self.cols);
        let beside_x = cj * self.cols + (ci as i64 + di) as usize;
        let beside_y = (cj as i64 + dj) as usize * self.cols + ci;
        self.free[beside_x] || self.free[beside_y]
    }

    /// The distance of `p`'s cell (infinite off the map or where no free way leads): what
    /// the planner's heuristic reads.
    pub fn cell_distance(&self, p: Vec2) -> f64 {
        self.cell_of(p).map_or(f64::INFINITY, |k| self.dist[k])
    }

    /// The distance from `p` itself: over the 3 × 3 cells round `p`'s, the least of a cell's
    /// distance plus the straight line from `p` to its centre (the straight line to the
    /// target from the target's own cell). A cell's value alone would step by 5 units at
    /// every cell border, as much as a whole step of progress. Infinite where no cell near
    /// `p` has a way to the target.
    pub fn distance(&self, p: Vec2) -> f64 {
        // Clamped, so that a position far off the grid (or infinite) reads no cell rather
        // than overflowing.
        let (cols, rows) = (self.cols as i64, self.rows as i64);
        let fi = (p.x / self.cell).floor().clamp(-2.0, cols as f64 + 1.0) as i64;
        let fj = (p.y / self.cell).floor().clamp(-2.0, rows as f64 + 1.0) as i64;
        let own = (fi >= 0 && fj >= 0 && fi < cols && fj < rows)
            .then(|| fj as usize * self.cols + fi as usize);
        let mut best = f64::INFINITY;
        for j in fj - 1..=fj + 1 {
            for i in fi - 1..=fi + 1 {
                if i < 0 || j < 0 || i >= cols || j >= rows {
                    continue;
                }
                let k = j as usize * self.cols + i as usize;
                // A faithful grid reads a neighbour only along a move the search could take
                // from `p`'s own cell: not across a wall a cell thin.
                if self.fidelity == Fidelity::Faithful && Some(k) != own {
                    match own {
                        Some(o)
                            if self.free[k]
                                && self.move_open(o, move_bit(i - fi, j - fj), i - fi, j - fj) => {}
                        _ => continue,
                    }
                }
                let v = if Some(k) == self.target_cell {
                    (p - self.target).norm() * self.weight_of(k)
                } else {
                    self.dist[k]
                        + (p - self.center(i as usize, j as usize)).norm() * self.weight_of(k)
                };
                best = best.min(v);
            }
        }
        best
    }
}

/// The index in `MOVES` of the move (`di`, `dj`), not (0, 0).
fn move_bit(di: i64, dj: i64) -> usize {
    MOVES
        .iter()
        .position(|&m| m == (di, dj))
        .expect("a neighbour's move")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Map;

    fn world(obstacles: &str) -> World {
        let text = format!("name = \"t\"\nsize = [800.0, 800.0]\n{obstacles}");
        World::new(&Map::parse(&text, "test").unwrap())
    }

    /// The distance from `p` on a grid of `w` solved for the target `q`.
    fn across(w: &World, p: Vec2, q: Vec2, fidelity: Fidelity) -> f64 {
        let mut f = PathField::new(w, &SimConfig::default(), fidelity);
        f.solve(q);
        f.distance(p)
    }

    #[test]
    fn in_open_space_it_is_the_straight_line_within_the_grids_bias() {
        let w = world("");
        let mut f = PathField::new(&w, &SimConfig::default(), Fidelity::Faithful);
        let target = Vec2::new(400.0, 400.0);
        f.solve(target);
        for p in [
            Vec2::new(400.0, 402.0),
            Vec2::new(100.0, 400.0),
            Vec2::new(650.0, 130.0),
            Vec2::new(437.3, 611.9),
        ] {
            let (d, e) = (f.distance(p), (p - target).norm());
            // 8-connected moves overestimate an off-axis line by at most 8.2 % (22.5°), and
            // the last cell's straight line underestimates by at most a cell's diagonal.
            assert!(
                d >= e - 1e-9 && d <= 1.083 * e + 7.1,
                "{p:?}: {d} against {e}"
            );
        }
        assert_eq!(f.distance(Vec2::new(401.0, 403.0)), 10f64.sqrt());
    }

    #[test]
    fn behind_a_wall_it_is_the_way_round() {
        // A wall across x 100…700 at y 395…405; the target behind it.
        let w =
            world("[[obstacle]]\nshape = \"rect\"\nx = 100.0\ny = 395.0\nw = 600.0\nh = 10.0\n");
        let mut f = PathField::new(&w, &SimConfig::default(), Fidelity::Faithful);
        let target = Vec2::new(400.0, 500.0);
        f.solve(target);
        // Nearer the left end (in the middle the grid's asymmetry decides the side).
        let start = Vec2::new(300.0, 300.0);
        let d = f.distance(start);
        // Round the nearer end: at least start → corner → target.
        let round =
            (Vec2::new(100.0, 400.0) - start).norm() + (target - Vec2::new(100.0, 400.0)).norm();
        // The 8-connected grid adds up to 8 % on each leg, and the corner is rounded.
        assert!(d >= round && d <= 1.12 * round, "{d} against {round}");
        // A step at the wall makes little progress; a step along it towards an end makes
        // more, where the straight line says the opposite.
        let at_wall = d - f.distance(start + Vec2::new(0.0, 5.0));
        let along = d - f.distance(start + Vec2::new(-5.0, 0.0));
        assert!(along > 3.0 && at_wall < along, "{at_wall} {along}");
        let straight = |p: Vec2| (target - p).norm();
        assert!(straight(start + Vec2::new(-5.0, 0.0)) > straight(start));
        // Inside the wall no cell is free, and off the map nothing is.
        assert_eq!(f.cell_distance(Vec2::new(400.0, 400.0)), f64::INFINITY);
        assert_eq!(f.cell_distance(Vec2::new(-1.0, 400.0)), f64::INFINITY);
    }

    #[test]
    fn a_walled_in_target_leaves_every_way_infinite() {
        let w = world("[[obstacle]]\nshape = \"rect\"\nx = 0.0\ny = 395.0\nw = 800.0\nh = 10.0\n");
        let mut f = PathField::new(&w, &SimConfig::default(), Fidelity::Faithful);
        f.solve(Vec2::new(400.0, 500.0));
        assert!(f.distance(Vec2::new(400.0, 300.0)).is_infinite());
        assert!(f.distance(Vec2::new(400.0, 450.0)).is_finite());
    }

    #[test]
    fn a_faithful_grid_goes_round_a_thin_diagonal_wall_where_the_optimistic_one_goes_through() {
        // Env-3's 2-unit wall at 45°, 130 long, centred on (695, 561); two points 15 units
        // either side of its middle.
        let w = world(
            "[[obstacle]]\nshape = \"rect\"\nx = 630.0\ny = 560.0\nw = 130.0\nh = 2.0\nangle = 45.0\n",
        );
        let (centre, normal) = (
            Vec2::new(695.0, 561.0),
            Vec2::new(-1.0, 1.0) * std::f64::consts::FRAC_1_SQRT_2,
        );
        let (p, q) = (centre + normal * 15.0, centre - normal * 15.0);
        let round = 2.0 * (65.0f64 * 65.0 + 15.0 * 15.0).sqrt();
        let (faithful, optimistic) = (
            across(&w, p, q, Fidelity::Faithful),
            across(&w, p, q, Fidelity::Optimistic),
        );
        assert!(faithful >= 0.9 * round, "{faithful} against {round}");
        assert!(optimistic < 0.5 * round, "{optimistic}");
    }

    #[test]
    fn a_position_far_off_the_grid_reads_no_cell() {
        let mut f = PathField::new(&world(""), &SimConfig::default(), Fidelity::Faithful);
        f.solve(Vec2::new(400.0, 400.0));
        for p in [
            Vec2::new(f64::INFINITY, 400.0),
            Vec2::new(-1e300, 1e300),
            Vec2::new(f64::NAN, 0.0),
            Vec2::new(-2.0, 400.0),
        ] {
            assert!(f.distance(p).is_infinite(), "{p:?}");
        }
        assert!(f.distance(Vec2::new(2.0, 400.0)).is_finite());
    }

    #[test]
    fn a_margin_charges_the_cells_near_walls_and_leaves_the_open_as_it_was() {
        let w =
            world("[[obstacle]]\nshape = \"rect\"\nx = 100.0\ny = 395.0\nw = 600.0\nh = 10.0\n");
        let cfg = |margin: f64| {
            let mut c = SimConfig::default();
            c.reward.distance = super::super::config::ProgressDistance::Geodesic;
            c.reward.geodesic_margin = margin;
            c
        };
        let target = Vec2::new(400.0, 500.0);
        let solved = |margin: f64, fidelity: Fidelity| {
            let mut f = PathField::new(&w, &cfg(margin), fidelity);
            f.solve(target);
            f
        };
        let (plain, kept) = (
            solved(0.0, Fidelity::Faithful),
            solved(15.0, Fidelity::Faithful),
        );
        // Far from the wall, on the target's side, the way is the same.
        let open = Vec2::new(400.0, 600.0);
        assert_eq!(kept.distance(open), plain.distance(open));
        // Round the wall the way is longer, by at most what the margin's cells can add.
        let start = Vec2::new(300.0, 380.0);
        let (d0, d1) = (plain.distance(start), kept.distance(start));
        assert!(d1 > d0 + 5.0 && d1 < 2.0 * d0, "{d1} against {d0}");
        // Beside the wall (a 5-unit gap), a step away from it is paid more with the margin,
        // and a step towards it less.
        let step = |f: &PathField, by: Vec2| f.distance(start) - f.distance(start + by);
        let (away, towards) = (Vec2::new(0.0, -5.0), Vec2::new(0.0, 5.0));
        assert!(step(&kept, away) > step(&plain, away) + 1.0);
        assert!(step(&kept, towards) < step(&plain, towards) - 1.0);
        // A cell at contact counts twice its length; past the margin once.
        let (at_wall, clear) = (kept.cell_of(Vec2::new(400.0, 387.0)), kept.cell_of(open));
        assert!((kept.weight_of(at_wall.unwrap()) - 2.0).abs() < 0.25);
        assert_eq!(kept.weight_of(clear.unwrap()), 1.0);
        // The border is a wall too: the cell centred 7.5 from it has a 2.5-unit gap.
        let by_border = kept.cell_of(Vec2::new(7.0, 600.0)).unwrap();
        assert!(kept.free[by_border]);
        assert!((kept.weight_of(by_border) - (2.0 - 2.5 / 15.0)).abs() < 1e-12);
        // The planner's optimistic grid ignores it, bit for bit.
        let (a, b) = (
            solved(0.0, Fidelity::Optimistic),
            solved(15.0, Fidelity::Optimistic),
        );
        assert_eq!(a.dist, b.dist);
    }

    #[test]
    fn a_wall_between_two_rows_of_centres_is_gone_round() {
        // 2 units thick at y 404…406: the centres at y 402.5 and 407.5 are 1.5 from it, so
        // both are free, and only the move's line shows the wall between them.
        let w = world("[[obstacle]]\nshape = \"rect\"\nx = 50.0\ny = 404.0\nw = 700.0\nh = 2.0\n");
        let (p, q) = (Vec2::new(400.0, 390.0), Vec2::new(400.0, 420.0));
        let round = 2.0 * (350.0f64 * 350.0 + 15.0 * 15.0).sqrt();
        let (faithful, optimistic) = (
            across(&w, p, q, Fidelity::Faithful),
            across(&w, p, q, Fidelity::Optimistic),
        );
        assert!(faithful >= 0.95 * round, "{faithful} against {round}");
        assert!(optimistic < 40.0, "{optimistic}");
    }
}
