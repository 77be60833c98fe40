//! Shapes and the three queries the simulator needs: ray casts (the laser), point distances
//! (free-space draws and the occupancy grid) and oriented-box intersection (collision).
//! Naming follows parry: `cast_ray` returns `Option<f64>` (time of impact along a unit
//! direction, `None` for no hit within `max_toi`), a ray starting inside a solid hits at 0.

use crate::map::Obstacle;

pub type Vec2 = nalgebra::Vector2<f64>;

/// An oriented box: centre, half extents along its own axes, and its x axis `(cos, sin)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    pub center: Vec2,
    pub half: Vec2,
    pub axis: Vec2,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vec2,
    pub radius: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Obb(Obb),
    Circle(Circle),
}

impl Obb {
    pub fn new(center: Vec2, half: Vec2, angle: f64) -> Obb {
        let (s, c) = angle.sin_cos();
        Obb {
            center,
            half,
            axis: Vec2::new(c, s),
        }
    }

    #[inline]
    fn axis_y(&self) -> Vec2 {
        Vec2::new(-self.axis.y, self.axis.x)
    }

    #[inline]
    fn local_point(&self, p: Vec2) -> Vec2 {
        let d = p - self.center;
        Vec2::new(d.dot(&self.axis), d.dot(&self.axis_y()))
    }

    pub fn corners(&self) -> [Vec2; 4] {
        let ex = self.axis * self.half.x;
        let ey = self.axis_y() * self.half.y;
        [
            self.center - ex - ey,
            self.center + ex - ey,
            self.center + ex + ey,
            self.center - ex + ey,
        ]
    }

    /// Radius of the circle around the centre that contains the box.
    pub fn bounding_radius(&self) -> f64 {
        self.half.norm()
    }

    /// Half-length of the box's projection on the unit axis `n`.
    #[inline]
    fn projected_radius(&self, n: Vec2) -> f64 {
        self.half.x * self.axis.dot(&n).abs() + self.half.y * self.axis_y().dot(&n).abs()
    }

    /// Separating-axis test; touching counts as intersecting.
    pub fn intersects_obb(&self, other: &Obb) -> bool {
        let d = other.center - self.center;
        for n in [self.axis, self.axis_y(), other.axis, other.axis_y()] {
            if d.dot(&n).abs() > self.projected_radius(n) + other.projected_radius(n) {
                return false;
            }
        }
        true
    }

    pub fn intersects_circle(&self, c: &Circle) -> bool {
        self.distance_to_point(c.center) <= c.radius
    }

    /// Distance from `p` to the box (0 inside).
    pub fn distance_to_point(&self, p: Vec2) -> f64 {
        let l = self.local_point(p);
        let dx = (l.x.abs() - self.half.x).max(0.0);
        let dy = (l.y.abs() - self.half.y).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }

    pub fn cast_ray(&self, origin: Vec2, dir: Vec2, max_toi: f64) -> Option<f64> {
        let o = self.local_point(origin);
        let d = Vec2::new(dir.dot(&self.axis), dir.dot(&self.axis_y()));
        let (mut t0, mut t1) = (0.0f64, max_toi);
        for i in 0..2 {
            let (oi, di, hi) = (o[i], d[i], self.half[i]);
            if di.abs() < 1e-12 {
                // Parallel to this slab: inside it for every t, or never.
                if oi.abs() > hi {
                    return None;
                }
            } else {
                let inv = 1.0 / di;
                let (mut a, mut b) = ((-hi - oi) * inv, (hi - oi) * inv);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                t0 = t0.max(a);
                t1 = t1.min(b);
                if t0 > t1 {
                    return None;
                }
            }
        }
        Some(t0)
    }
}

impl Circle {
    pub fn distance_to_point(&self, p: Vec2) -> f64 {
        ((p - self.center).norm() - self.radius).max(0.0)
    }

    pub fn cast_ray(&self, origin: Vec2, dir: Vec2, max_toi: f64) -> Option<f64> {
        let oc = origin - self.center;
        let c = oc.norm_squared() - self.radius * self.radius;
        if c <= 0.0 {
            return Some(0.0);
        }
        let b = oc.dot(&dir);
        if b >= 0.0 {
            return None;
        }
        let disc = b * b - c;
        if disc < 0.0 {
            return None;
        }
        let t = -b - disc.sqrt();
        (t <= max_toi).then_some(t)
    }
}

impl Shape {
    pub fn from_obstacle(o: &Obstacle) -> Shape {
        match *o {
            Obstacle::Rect { x, y, w, h, angle } => Shape::Obb(Obb::new(
                Vec2::new(x + w / 2.0, y + h / 2.0),
                Vec2::new(w / 2.0, h / 2.0),
                angle.to_radians(),
            )),
            Obstacle::Circle { x, y, r } => Shape::Circle(Circle {
                center: Vec2::new(x, y),
                radius: r,
            }),
        }
    }

    pub fn center(&self) -> Vec2 {
        match self {
            Shape::Obb(b) => b.center,
            Shape::Circle(c) => c.center,
        }
    }

    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Obb(b) => b.bounding_radius(),
            Shape::Circle(c) => c.radius,
        }
    }

    pub fn cast_ray(&self, origin: Vec2, dir: Vec2, max_toi: f64) -> Option<f64> {
        match self {
            Shape::Obb(b) => b.cast_ray(origin, dir, max_toi),
            Shape::Circle(c) => c.cast_ray(origin, dir, max_toi),
        }
    }

    pub fn distance_to_point(&self, p: Vec2) -> f64 {
        match self {
            Shape::Obb(b) => b.distance_to_point(p),
            Shape::Circle(c) => c.distance_to_point(p),
        }
    }

    pub fn intersects_obb(&self, obb: &Obb) -> bool {
        match self {
            Shape::Obb(b) => b.intersects_obb(obb),
            Shape::Circle(c) => obb.intersects_circle(c),
        }
    }
}

/// Distance a ray travels from `origin` (inside the box `[0, w] x [0, h]`) to the box's border.
pub fn cast_ray_to_border(size: [f64; 2], origin: Vec2, dir: Vec2) -> f64 {
    let mut t = f64::INFINITY;
    for i in 0..2 {
        if dir[i] > 1e-12 {
            t = t.min((size[i] - origin[i]) / dir[i]);
        } else if dir[i] < -1e-12 {
            t = t.min(-origin[i] / dir[i]);
        }
    }
    t.max(0.0)
}

/// Whether the box pokes out of (or touches) the map border.
pub fn obb_leaves_map(obb: &Obb, size: [f64; 2]) -> bool {
    let ex = obb.projected_radius(Vec2::new(1.0, 0.0));
    let ey = obb.projected_radius(Vec2::new(0.0, 1.0));
    obb.center.x - ex <= 0.0
        || obb.center.y - ey <= 0.0
        || obb.center.x + ex >= size[0]
        || obb.center.y + ey >= size[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(a: f64) -> Vec2 {
        Vec2::new(a.cos(), a.sin())
    }

    fn square() -> Obb {
        Obb::new(Vec2::new(10.0, 0.0), Vec2::new(2.0, 2.0), 0.0)
    }

    #[test]
    fn ray_hits_box_face() {
        let t = square().cast_ray(Vec2::zeros(), unit(0.0), 100.0).unwrap();
        assert!((t - 8.0).abs() < 1e-12);
    }

    #[test]
    fn ray_misses_box() {
        assert_eq!(square().cast_ray(Vec2::zeros(), unit(1.0), 100.0), None);
        assert_eq!(square().cast_ray(Vec2::zeros(), unit(0.0), 7.9), None);
        assert_eq!(
            square().cast_ray(Vec2::zeros(), unit(std::f64::consts::PI), 100.0),
            None
        );
    }

    #[test]
    fn grazing_corner_counts_as_hit() {
        // Ray along y = 2 touches the top face exactly.
        let t = square()
            .cast_ray(Vec2::new(0.0, 2.0), unit(0.0), 100.0)
            .unwrap();
        assert!((t - 8.0).abs() < 1e-12);
        assert_eq!(
            square().cast_ray(Vec2::new(0.0, 2.0 + 1e-9), unit(0.0), 100.0),
            None
        );
    }

    #[test]
    fn ray_parallel_to_wall_outside_misses() {
        let wall = Obb::new(Vec2::new(0.0, 5.0), Vec2::new(50.0, 0.5), 0.0);
        assert_eq!(wall.cast_ray(Vec2::zeros(), unit(0.0), 150.0), None);
        let t = wall
            .cast_ray(Vec2::zeros(), unit(std::f64::consts::FRAC_PI_2), 150.0)
            .unwrap();
        assert!((t - 4.5).abs() < 1e-12);
    }

    #[test]
    fn ray_from_inside_hits_at_zero() {
        assert_eq!(
            square().cast_ray(Vec2::new(10.0, 0.0), unit(0.3), 5.0),
            Some(0.0)
        );
    }

    #[test]
    fn ray_hits_rotated_box_corner_first() {
        // A 45-degree diamond whose left corner sits at x = 10 - 2*sqrt(2).
        let d = Obb::new(
            Vec2::new(10.0, 0.0),
            Vec2::new(2.0, 2.0),
            std::f64::consts::FRAC_PI_4,
        );
        let t = d.cast_ray(Vec2::zeros(), unit(0.0), 100.0).unwrap();
        assert!((t - (10.0 - 2.0 * 2f64.sqrt())).abs() < 1e-9);
    }

    #[test]
    fn ray_hits_circle() {
        let c = Circle {
            center: Vec2::new(10.0, 0.0),
            radius: 3.0,
        };
        assert!((c.cast_ray(Vec2::zeros(), unit(0.0), 100.0).unwrap() - 7.0).abs() < 1e-12);
        assert_eq!(c.cast_ray(Vec2::zeros(), unit(1.0), 100.0), None);
        assert_eq!(c.cast_ray(Vec2::zeros(), unit(0.0), 6.0), None);
        // Tangent ray.
        let t = c.cast_ray(Vec2::new(0.0, 3.0), unit(0.0), 100.0).unwrap();
        assert!((t - 10.0).abs() < 1e-6);
    }

    #[test]
    fn border_distance() {
        let t = cast_ray_to_border(
            [800.0, 800.0],
            Vec2::new(100.0, 400.0),
            unit(std::f64::consts::PI),
        );
        assert!((t - 100.0).abs() < 1e-9);
        let t = cast_ray_to_border(
            [800.0, 800.0],
            Vec2::new(700.0, 700.0),
            unit(std::f64::consts::FRAC_PI_4),
        );
        assert!((t - 100.0 * 2f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn rotated_boxes_collide_only_when_overlapping() {
        let agent = Obb::new(
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 5.0),
            std::f64::consts::FRAC_PI_4,
        );
        // Axis-aligned tests would say the bounding boxes overlap; SAT says no.
        let far_corner = Obb::new(Vec2::new(9.0, -9.0), Vec2::new(2.0, 2.0), 0.0);
        assert!(!agent.intersects_obb(&far_corner));
        let on_axis = Obb::new(Vec2::new(8.0, 8.0), Vec2::new(2.0, 2.0), 0.0);
        assert!(agent.intersects_obb(&on_axis));
    }

    #[test]
    fn leaving_the_map() {
        let inside = Obb::new(Vec2::new(20.0, 20.0), Vec2::new(10.0, 5.0), 0.0);
        assert!(!obb_leaves_map(&inside, [800.0, 800.0]));
        let rotated = Obb::new(Vec2::new(11.0, 20.0), Vec2::new(10.0, 5.0), 0.3);
        assert!(obb_leaves_map(&rotated, [800.0, 800.0]));
    }
}
