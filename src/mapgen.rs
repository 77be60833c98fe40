//! Procedural maps: rooms (walls with doors), clutter (scattered blocks and discs) and
//! corridors (long walls with gaps), 800 × 800 like the paper's. A map is a pure function of
//! its kind and seed, and is kept only when the episodes' own path test finds it solvable:
//! start/target pairs draw on it, and the free space is essentially one piece (no large
//! pocket the agent could be started in without a way out).
//!
//! `gen:KIND` names a generator wherever a map is expected by training and evaluation: a
//! training stage gets a new map every `train.gen_every` episodes, an evaluation a new map for
//! every episode ([`MapSource`]).

use crate::map::{Map, Obstacle};
use crate::seed::{self, Stream};
use crate::sim::{Drawer, SimConfig, Vec2};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub const SIZE: f64 = 800.0;
/// Wall thickness.
const WALL: f64 = 8.0;
/// Narrowest door or gap: wider than the agent's turning circle's radius (5 units a step at
/// 6° a step turn on a radius of ~48), so that a gap can be driven through, not only fitted.
const MIN_GAP: f64 = 70.0;
/// Generation attempts before giving up (each a new draw of the same seed's stream).
const ATTEMPTS: u64 = 64;
/// Share of sampled free points that must lie in the largest connected piece of free space.
const CONNECTED_SHARE: f64 = 0.9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Rooms,
    Clutter,
    Corridors,
    /// One of the three, chosen by the seed.
    Mixed,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Rooms, Kind::Clutter, Kind::Corridors, Kind::Mixed];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Rooms => "rooms",
            Kind::Clutter => "clutter",
            Kind::Corridors => "corridors",
            Kind::Mixed => "mixed",
        }
    }

    fn key(self) -> u64 {
        self as u64 + 1
    }

    /// `gen:KIND` → the kind; `None` for a name that is not a generator's.
    pub fn parse_source(name: &str) -> Option<Result<Kind, String>> {
        let kind = name.strip_prefix("gen:")?;
        Some(
            Kind::ALL
                .into_iter()
                .find(|k| k.name() == kind)
                .ok_or_else(|| {
                    format!(
                        "unknown map generator `{kind}` (known: gen:rooms, gen:clutter, gen:corridors, gen:mixed)"
                    )
                }),
        )
    }
}

/// The map `kind` and `seed` make (checked solvable under `cfg`).
pub fn generate(kind: Kind, seed: u64, cfg: &SimConfig) -> Result<Map, String> {
    let concrete = match kind {
        Kind::Mixed => {
            let mut rng = seed::rng(seed, Stream::MapGen, Kind::Mixed.key(), u64::MAX);
            [Kind::Rooms, Kind::Clutter, Kind::Corridors][rng.random_range(0..3)]
        }
        k => k,
    };
    for attempt in 0..ATTEMPTS {
        let mut rng = seed::rng(seed, Stream::MapGen, kind.key(), attempt);
        let obstacles = match concrete {
            Kind::Rooms => rooms(&mut rng),
            Kind::Clutter => clutter(&mut rng),
            _ => corridors(&mut rng),
        };
        let map = Map {
            name: format!("gen:{}#{seed}", kind.name()),
            source: format!("<generated {} seed {seed}>", kind.name()),
            size: [SIZE, SIZE],
            obstacles,
            random: None,
        };
        if solvable(&map, cfg, seed) {
            return Ok(map);
        }
    }
    Err(format!(
        "gen:{} seed {seed}: no solvable map in {ATTEMPTS} attempts",
        kind.name()
    ))
}

/// The episodes' own tests: a drawer accepts the map and draws start/target pairs on it, and
/// 90 % of sampled free points share one connected piece of free space.
pub fn solvable(map: &Map, cfg: &SimConfig, seed: u64) -> bool {
    let Ok(mut drawer) = Drawer::new(map, cfg) else {
        return false;
    };
    if (0..4).any(|k| drawer.eval_episode(seed, k).is_err()) {
        return false;
    }
    // The drawer's own world and path grid (a generated map has no random obstacles).
    let mut rng = seed::rng(seed, Stream::MapGen, 0, 0);
    let r = cfg.clearance();
    let points: Vec<Vec2> = (0..2000)
        .map(|_| Vec2::new(rng.random_range(r..SIZE - r), rng.random_range(r..SIZE - r)))
        .filter(|p| drawer.world().clearance_at(*p) > r)
        .take(24)
        .collect();
    if points.len() < 24 {
        return false;
    }
    // The largest piece of free space, one flood fill per piece the points fall in.
    let mut counted = vec![false; points.len()];
    let mut best = 0;
    for i in 0..points.len() {
        if counted[i] {
            continue;
        }
        let reach = drawer.reachable(points[i], &points);
        let size = reach.iter().filter(|r| **r).count();
        for (c, r) in counted.iter_mut().zip(&reach) {
            *c |= *r;
        }
        counted[i] = true;
        best = best.max(size);
    }
    best as f64 >= CONNECTED_SHARE * points.len() as f64
}

fn rect(x: f64, y: f64, w: f64, h: f64) -> Obstacle {
    Obstacle::Rect {
        x,
        y,
        w,
        h,
        angle: 0.0,
    }
}

/// A wall from `a` to `b` along one axis (horizontal when `horizontal`), at cross coordinate
/// `at`, with a gap of `gap` width starting at `gap_at` (none when `gap` is 0).
fn wall_with_gap(
    horizontal: bool,
    at: f64,
    a: f64,
    b: f64,
    gap_at: f64,
    gap: f64,
) -> Vec<Obstacle> {
    let mut out = Vec::new();
    let mut piece = |from: f64, to: f64| {
        if to - from > 1.0 {
            out.push(if horizontal {
                rect(from, at - WALL / 2.0, to - from, WALL)
            } else {
                rect(at - WALL / 2.0, from, WALL, to - from)
            });
        }
    };
    if gap > 0.0 {
        piece(a, gap_at);
        piece(gap_at + gap, b);
    } else {
        piece(a, b);
    }
    out
}

/// A few blocks and discs in the box (x0, y0)–(x1, y1), at least `space` apart from each other
/// and from the box's sides.
fn scatter(
    rng: &mut ChaCha8Rng,
    n: usize,
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    space: f64,
) -> Vec<Obstacle> {
    let mut placed: Vec<(Vec2, f64)> = Vec::new();
    let mut out = Vec::new();
    for _ in 0..n * 30 {
        if out.len() >= n {
            break;
        }
        let disc = rng.random_bool(0.4);
        let (w, h): (f64, f64) = (rng.random_range(16.0..60.0), rng.random_range(16.0..60.0));
        let r = if disc {
            rng.random_range(10.0..32.0)
        } else {
            (w * w + h * h).sqrt() / 2.0
        };
        let (lo_x, hi_x) = (x0 + r + space, x1 - r - space);
        let (lo_y, hi_y) = (y0 + r + space, y1 - r - space);
        if lo_x >= hi_x || lo_y >= hi_y {
            continue;
        }
        let c = Vec2::new(rng.random_range(lo_x..hi_x), rng.random_range(lo_y..hi_y));
        if placed.iter().any(|(p, q)| (p - c).norm() < r + q + space) {
            continue;
        }
        placed.push((c, r));
        out.push(if disc {
            Obstacle::Circle { x: c.x, y: c.y, r }
        } else {
            Obstacle::Rect {
                x: c.x - w / 2.0,
                y: c.y - h / 2.0,
                w,
                h,
                angle: rng.random_range(0.0..180.0),
            }
        });
    }
    out
}

/// A grid of 2–3 × 2–3 rooms: the inner walls on jittered lines, each wall between two
/// neighbouring rooms with one door, a block or two in some rooms.
fn rooms(rng: &mut ChaCha8Rng) -> Vec<Obstacle> {
    let cols = rng.random_range(2..=3usize);
    let rows = rng.random_range(2..=3usize);
    let lines = |rng: &mut ChaCha8Rng, n: usize| -> Vec<f64> {
        let mut v = vec![0.0];
        for i in 1..n {
            let base = SIZE * i as f64 / n as f64;
            v.push(base + rng.random_range(-40.0..40.0));
        }
        v.push(SIZE);
        v
    };
    let (xs, ys) = (lines(rng, cols), lines(rng, rows));
    let mut out = Vec::new();
    let door = |rng: &mut ChaCha8Rng, a: f64, b: f64| -> (f64, f64) {
        let gap = rng.random_range(MIN_GAP..110.0).min(b - a - 40.0);
        (rng.random_range(a + 20.0..b - 20.0 - gap), gap)
    };
    // Vertical walls at the inner xs, one segment per row, each with a door.
    for x in &xs[1..cols] {
        for j in 0..rows {
            let (a, b) = (ys[j], ys[j + 1]);
            let (at, gap) = door(rng, a, b);
            out.extend(wall_with_gap(false, *x, a, b, at, gap));
        }
    }
    for y in &ys[1..rows] {
        for i in 0..cols {
            let (a, b) = (xs[i], xs[i + 1]);
            let (at, gap) = door(rng, a, b);
            out.extend(wall_with_gap(true, *y, a, b, at, gap));
        }
    }
    for i in 0..cols {
        for j in 0..rows {
            let n = rng.random_range(0..=2usize);
            out.extend(scatter(rng, n, xs[i], ys[j], xs[i + 1], ys[j + 1], 45.0));
        }
    }
    out
}

/// 14–26 blocks (any angle) and discs over the whole map, with passages between them.
fn clutter(rng: &mut ChaCha8Rng) -> Vec<Obstacle> {
    let n = rng.random_range(14..=26usize);
    scatter(rng, n, 0.0, 0.0, SIZE, SIZE, 40.0)
}

/// 2–4 long walls across the map (all horizontal or all vertical), each with one or two gaps,
/// and a few blocks between them.
fn corridors(rng: &mut ChaCha8Rng) -> Vec<Obstacle> {
    let horizontal = rng.random_bool(0.5);
    let n = rng.random_range(2..=4usize);
    let mut out = Vec::new();
    let spacing = SIZE / (n + 1) as f64;
    for i in 1..=n {
        let at = spacing * i as f64 + rng.random_range(-spacing / 5.0..spacing / 5.0);
        let (a, b) = if rng.random_bool(0.5) {
            (0.0, SIZE)
        } else {
            // A wall from one side, leaving a passage at the other end.
            let open = rng.random_range(MIN_GAP + 10.0..160.0);
            if rng.random_bool(0.5) {
                (open, SIZE)
            } else {
                (0.0, SIZE - open)
            }
        };
        let gap = rng.random_range(MIN_GAP..120.0);
        let gap_at = rng.random_range(a + 30.0..b - 30.0 - gap);
        out.extend(wall_with_gap(horizontal, at, a, b, gap_at, gap));
    }
    let blocks = rng.random_range(2..=6usize);
    out.extend(scatter(rng, blocks, 0.0, 0.0, SIZE, SIZE, 50.0));
    out
}

/// The map as a map file (the format `Map::parse` reads).
pub fn to_toml(map: &Map, comment: &str) -> String {
    #[derive(Serialize)]
    struct File<'a> {
        name: &'a str,
        size: [f64; 2],
        obstacle: &'a [Obstacle],
    }
    let body = toml::to_string(&File {
        name: &map.name,
        size: map.size,
        obstacle: &map.obstacles,
    })
    .expect("a map serialises");
    format!("# {comment}\n{body}")
}

/// Parts a set of maps joined by `+` may have at most (a selection pays `select_episodes`
/// for each).
pub const MAX_SET_PARTS: usize = 16;

/// Where episodes are played: one map, or a generator's new map per episode (evaluation) or
/// per `train.gen_every` episodes (training).
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    Fixed(Map),
    Generated(Kind),
}

impl MapSource {
    /// A bundled name, a map file, or `gen:KIND`.
    pub fn resolve(name: &str) -> anyhow::Result<MapSource> {
        match Kind::parse_source(name) {
            Some(kind) => Ok(MapSource::Generated(kind.map_err(anyhow::Error::msg)?)),
            None => Ok(MapSource::Fixed(Map::resolve(name)?)),
        }
    }

    /// `spec` as a set: one map or generator, or several joined by `+` (`env2+gen:mixed`),
    /// each named once. `key` is the setting errors name.
    pub fn resolve_set(spec: &str, key: &str) -> anyhow::Result<Vec<MapSource>> {
        if spec.trim().is_empty() {
            anyhow::bail!("{key} is empty: name a map, a generator, or several joined by `+`");
        }
        // A whole name that resolves is one map (a file may have a `+` in its name), and a
        // file that is there but does not load says why.
        match MapSource::resolve(spec.trim()) {
            Ok(one) => return Ok(vec![one]),
            Err(e) if spec.contains('+') && std::path::Path::new(spec.trim()).is_file() => {
                anyhow::bail!("{key}: {e}")
            }
            Err(_) => {}
        }
        let parts: Vec<&str> = spec.split('+').map(str::trim).collect();
        if parts.len() > MAX_SET_PARTS {
            anyhow::bail!(
                "{key}: {} maps joined by `+`, at most {MAX_SET_PARTS}",
                parts.len()
            );
        }
        let mut set: Vec<MapSource> = Vec::with_capacity(parts.len());
        for p in parts {
            if p.is_empty() {
                anyhow::bail!("{key}: `{spec}` has an empty part around a `+`");
            }
            let src = MapSource::resolve(p).map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
            // Twice the same generator in a training stage would draw the same maps, and
            // reports name their parts by these names.
            if set.iter().any(|s| s.name() == src.name()) {
                anyhow::bail!("{key}: `{spec}` names {} twice", src.name());
            }
            set.push(src);
        }
        Ok(set)
    }

    /// The name reports show.
    pub fn name(&self) -> String {
        match self {
            MapSource::Fixed(m) => m.name.clone(),
            MapSource::Generated(k) => format!("gen:{}", k.name()),
        }
    }

    /// The seed of generated map `k` of an evaluation under `seed`.
    pub fn eval_map_seed(kind: Kind, seed: u64, k: u64) -> u64 {
        seed::rng(seed, Stream::EvalMap, kind.key(), k).random()
    }

    /// The seed of generated map `j` of training stage `stage` of a run seeded `seed`.
    pub fn train_map_seed(kind: Kind, seed: u64, stage: usize, j: u64) -> u64 {
        seed::rng(seed, Stream::TrainMap, kind.key() << 32 | stage as u64, j).random()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_makes_loadable_solvable_maps_that_repeat_for_a_seed() {
        let cfg = SimConfig::default();
        for kind in Kind::ALL {
            for seed in 0..6 {
                let m = generate(kind, seed, &cfg).unwrap();
                assert!(!m.obstacles.is_empty(), "{kind:?} {seed}");
                assert_eq!(m, generate(kind, seed, &cfg).unwrap(), "repeats");
                // The file it writes loads back as the same map.
                let text = to_toml(&m, "test");
                let back = Map::parse(&text, "gen.toml").unwrap();
                assert_eq!(back.obstacles, m.obstacles);
                assert_eq!(back.name, m.name);
                assert!(solvable(&back, &cfg, seed));
            }
            assert_ne!(
                generate(kind, 1, &cfg).unwrap().obstacles,
                generate(kind, 2, &cfg).unwrap().obstacles
            );
        }
    }

    #[test]
    fn a_walled_off_pocket_is_not_solvable() {
        // A closed box around a quarter of the map: free points fall on both sides of it.
        let mut obstacles = wall_with_gap(true, 400.0, 0.0, 400.0, 0.0, 0.0);
        obstacles.extend(wall_with_gap(false, 400.0, 0.0, 404.0, 0.0, 0.0));
        let map = Map {
            name: "pocket".into(),
            source: "test".into(),
            size: [SIZE, SIZE],
            obstacles,
            random: None,
        };
        assert!(!solvable(&map, &SimConfig::default(), 3));
    }

    #[test]
    fn generator_names_parse() {
        assert_eq!(Kind::parse_source("env1"), None);
        assert_eq!(Kind::parse_source("gen:rooms"), Some(Ok(Kind::Rooms)));
        let e = Kind::parse_source("gen:maze").unwrap().unwrap_err();
        assert!(e.contains("unknown map generator `maze`"), "{e}");
    }
}
