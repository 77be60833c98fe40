//! The path-existence check behind episode draws: an occupancy grid of the obstacles inflated
//! by the agent's half-width, searched breadth-first (4-connected, so no corner is cut).

use super::geometry::Vec2;
use super::world::World;
use std::collections::VecDeque;

#[derive(Debug, Clone)]
pub struct Grid {
    cell: f64,
    nx: usize,
    ny: usize,
    inflate: f64,
    blocked_static: Vec<bool>,
    blocked: Vec<bool>,
    seen: Vec<u32>,
    stamp: u32,
    queue: VecDeque<u32>,
}

/// The columns and rows of a grid of `cell`-sized cells (`nx` × `ny`) whose centres may lie
/// within `margin` of `bounds` (min x, min y, max x, max y), with a cell to spare.
pub(super) fn cells_near(
    bounds: [f64; 4],
    margin: f64,
    cell: f64,
    nx: usize,
    ny: usize,
) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let lo = |v: f64| ((v - margin) / cell - 0.5).floor().max(0.0) as usize;
    let hi = |v: f64, n: usize| (((v + margin) / cell).ceil() as usize).min(n);
    (
        lo(bounds[0])..hi(bounds[2], nx),
        lo(bounds[1])..hi(bounds[3], ny),
    )
}

impl Grid {
    /// Builds the grid of `world`'s current obstacles (call [`Grid::rebuild`] after random
    /// obstacles change; the obstacles present now are the static ones).
    pub fn new(world: &World, cell: f64, inflate: f64) -> Grid {
        let nx = (world.size[0] / cell).ceil() as usize;
        let ny = (world.size[1] / cell).ceil() as usize;
        let mut g = Grid {
            cell,
            nx,
            ny,
            inflate,
            blocked_static: vec![false; nx * ny],
            blocked: vec![false; nx * ny],
            seen: vec![0; nx * ny],
            stamp: 0,
            queue: VecDeque::with_capacity(nx * ny),
        };
        for j in 0..ny {
            for i in 0..nx {
                g.blocked_static[j * nx + i] = world.border_clearance(g.center(i, j)) <= inflate;
            }
        }
        g.rasterize(world, 0..world.obstacles.len(), true);
        g.blocked.copy_from_slice(&g.blocked_static);
        g
    }

    fn center(&self, i: usize, j: usize) -> Vec2 {
        Vec2::new((i as f64 + 0.5) * self.cell, (j as f64 + 0.5) * self.cell)
    }

    fn rasterize(&mut self, world: &World, range: std::ops::Range<usize>, into_static: bool) {
        for k in range {
            let b = world.obstacles[k].bounds();
            let shape = &world.shapes()[k];
            let (is, js) = cells_near(b, self.inflate, self.cell, self.nx, self.ny);
            for j in js {
                for i in is.clone() {
                    if shape.distance_to_point(self.center(i, j)) <= self.inflate {
                        let grid = if into_static {
                            &mut self.blocked_static
                        } else {
                            &mut self.blocked
                        };
                        grid[j * self.nx + i] = true;
                    }
                }
            }
        }
    }

    /// Re-marks the grid for `world`, whose first `n_static` obstacles are the ones the grid
    /// was built with.
    pub fn rebuild(&mut self, world: &World, n_static: usize) {
        self.blocked.copy_from_slice(&self.blocked_static);
        self.rasterize(world, n_static..world.obstacles.len(), false);
    }

    fn index(&self, p: Vec2) -> Option<u32> {
        let i = (p.x / self.cell).floor();
        let j = (p.y / self.cell).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return None;
        }
        Some((j as usize * self.nx + i as usize) as u32)
    }

    pub fn free_cells(&self) -> usize {
        self.blocked.iter().filter(|b| !**b).count()
    }

    /// For each of `points`, whether a collision-free path joins it to `a` (one flood fill).
    pub fn reachable(&mut self, a: Vec2, points: &[Vec2]) -> Vec<bool> {
        let Some(s) = self.index(a).filter(|s| !self.blocked[*s as usize]) else {
            return vec![false; points.len()];
        };
        self.flood(s, None);
        points
            .iter()
            .map(|p| {
                self.index(*p)
                    .is_some_and(|i| self.seen[i as usize] == self.stamp)
            })
            .collect()
    }

    /// Whether a collision-free path for the inflated agent joins `a` and `b`.
    pub fn connected(&mut self, a: Vec2, b: Vec2) -> bool {
        let (Some(s), Some(t)) = (self.index(a), self.index(b)) else {
            return false;
        };
        if self.blocked[s as usize] || self.blocked[t as usize] {
            return false;
        }
        self.flood(s, Some(t))
    }

    /// Breadth-first search from the free cell `s` over free cells (4-connected), marking
    /// what it reaches with a new stamp; true as soon as it reaches `stop`.
    fn flood(&mut self, s: u32, stop: Option<u32>) -> bool {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.seen.fill(0);
            self.stamp = 1;
        }
        self.queue.clear();
        self.queue.push_back(s);
        self.seen[s as usize] = self.stamp;
        let nx = self.nx as u32;
        let n = (self.nx * self.ny) as u32;
        while let Some(c) = self.queue.pop_front() {
            if Some(c) == stop {
                return true;
            }
            let x = c % nx;
            let next = [
                (x > 0).then(|| c - 1),
                (x + 1 < nx).then(|| c + 1),
                (c >= nx).then(|| c - nx),
                (c + nx < n).then(|| c + nx),
            ];
            for m in next.into_iter().flatten() {
                let m_us = m as usize;
                if !self.blocked[m_us] && self.seen[m_us] != self.stamp {
                    self.seen[m_us] = self.stamp;
                    self.queue.push_back(m);
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Map;

    #[test]
    fn a_full_wall_disconnects_and_a_gap_reconnects() {
        let wall = Map::parse(
            "name = \"w\"\n[[obstacle]]\nshape = \"rect\"\nx = 0.0\ny = 395.0\nw = 800.0\nh = 10.0\n",
            "w.toml",
        )
        .unwrap();
        let world = World::new(&wall);
        let mut g = Grid::new(&world, 5.0, 5.0);
        assert!(!g.connected(Vec2::new(400.0, 100.0), Vec2::new(400.0, 700.0)));
        assert!(g.connected(Vec2::new(100.0, 100.0), Vec2::new(700.0, 100.0)));

        let gap = Map::parse(
            "name = \"g\"\n[[obstacle]]\nshape = \"rect\"\nx = 0.0\ny = 395.0\nw = 380.0\nh = 10.0\n\
             [[obstacle]]\nshape = \"rect\"\nx = 420.0\ny = 395.0\nw = 380.0\nh = 10.0\n",
            "g.toml",
        )
        .unwrap();
        let world = World::new(&gap);
        let mut g = Grid::new(&world, 5.0, 5.0);
        assert!(g.connected(Vec2::new(400.0, 100.0), Vec2::new(400.0, 700.0)));
    }
}
