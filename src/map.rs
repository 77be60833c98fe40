//! Map files: the TOML schema, its validation into a [`Map`], and the bundled maps.
//!
//! The format is a contract (README, "Map format"): `name`, optional `size`, `[[obstacle]]`
//! tables of shape `rect` (lower-left corner before rotation, size, optional angle in degrees
//! about the centre) or `circle` (centre, radius), and an optional `[random]` table of squares
//! re-drawn every episode. Unknown keys are errors, so a typo never silently changes a map.

use serde::{Deserialize, Serialize};
use std::path::Path;
use toml::Spanned;

/// The maps compiled into the binary, by the name `--map` accepts.
pub const BUNDLED: [(&str, &str); 5] = [
    ("env1", include_str!("../maps/env1.toml")),
    ("env2", include_str!("../maps/env2.toml")),
    ("env3", include_str!("../maps/env3.toml")),
    ("env4", include_str!("../maps/env4.toml")),
    ("random20", include_str!("../maps/random20.toml")),
];

/// The longest side a map may have (units; the paper's maps are 800).
pub const MAX_SIDE: f64 = 100_000.0;
/// Characters a map name may have (names are printed in every report line).
pub const MAX_NAME: usize = 64;
/// Listed obstacles at most (the paper's maps have 9–18).
pub const MAX_OBSTACLES: usize = 10_000;
/// Random squares at most (random20 has 20).
pub const MAX_RANDOM: usize = 1_000;

/// An obstacle as the file states it (and as traces report it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase")]
pub enum Obstacle {
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        angle: f64,
    },
    Circle {
        x: f64,
        y: f64,
        r: f64,
    },
}

impl Obstacle {
    /// Axis-aligned bounds (min x, min y, max x, max y) of the obstacle.
    pub fn bounds(&self) -> [f64; 4] {
        match *self {
            Obstacle::Rect { x, y, w, h, angle } => {
                let (s, c) = angle.to_radians().sin_cos();
                let (cx, cy) = (x + w / 2.0, y + h / 2.0);
                let ex = (c * w / 2.0).abs() + (s * h / 2.0).abs();
                let ey = (s * w / 2.0).abs() + (c * h / 2.0).abs();
                [cx - ex, cy - ey, cx + ex, cy + ey]
            }
            Obstacle::Circle { x, y, r } => [x - r, y - r, x + r, y + r],
        }
    }
}

/// Obstacles drawn anew every episode: `count` axis-aligned squares of `size`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RandomSpec {
    pub count: usize,
    pub size: f64,
}

/// A validated map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Map {
    pub name: String,
    /// Where the map came from (a path, or `<bundled NAME>`), for messages.
    #[serde(skip)]
    pub source: String,
    pub size: [f64; 2],
    pub obstacles: Vec<Obstacle>,
    pub random: Option<RandomSpec>,
}

/// What is wrong with a map file, and where.
/// Shown as `path:line:col: what`, or `path: what` when the trouble has no position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", shown(self))]
pub struct MapError {
    pub path: String,
    pub line: usize,
    pub col: usize,
    pub what: String,
}

fn shown(e: &MapError) -> String {
    if e.line == 0 {
        format!("{}: {}", e.path, e.what)
    } else {
        format!("{}:{}:{}: {}", e.path, e.line, e.col, e.what)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMap {
    name: Spanned<String>,
    size: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    obstacle: Vec<Spanned<RawObstacle>>,
    random: Option<Spanned<RawRandom>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    shape: String,
    x: f64,
    y: f64,
    w: Option<f64>,
    h: Option<f64>,
    r: Option<f64>,
    angle: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRandom {
    count: usize,
    size: f64,
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

impl Map {
    /// Resolves `--map`: a bundled name (`env1` … `env4`, `random20`) or a file path.
    pub fn resolve(name_or_path: &str) -> Result<Map, MapError> {
        if let Some((name, text)) = BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            return Map::parse(text, &format!("<bundled {name}>"));
        }
        if name_or_path.starts_with("gen:") && !Path::new(name_or_path).exists() {
            return Err(MapError {
                path: name_or_path.to_string(),
                line: 0,
                col: 0,
                what: "a map generator, not one map: training stages, train.select_map and `eval --map` take it; `navtui maps generate` writes one of its maps as a file".into(),
            });
        }
        Map::load(Path::new(name_or_path))
    }

    pub fn load(path: &Path) -> Result<Map, MapError> {
        let shown = path.display().to_string();
        let text =
            crate::fsio::read_text_limited(path, crate::fsio::MAP_LIMIT, "a map").map_err(|e| {
                MapError {
                    path: shown.clone(),
                    line: 0,
                    col: 0,
                    // `symlink_metadata`, not `exists`: a link loop or a dangling link is there,
                    // and its read error says what is wrong with it.
                    what: if path.extension().is_none() && std::fs::symlink_metadata(path).is_err()
                    {
                        format!(
                            "no such map file, and not a bundled map name (bundled: {})",
                            BUNDLED.map(|(n, _)| n).join(", ")
                        )
                    } else {
                        format!("cannot read: {e}")
                    },
                }
            })?;
        Map::parse(&text, &shown)
    }

    /// Parses and validates map text; `path` only labels errors.
    pub fn parse(text: &str, path: &str) -> Result<Map, MapError> {
        let err_at = |offset: usize, what: String| {
            let (line, col) = line_col(text, offset);
            MapError {
                path: path.to_string(),
                line,
                col,
                what,
            }
        };
        let raw: RawMap = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            err_at(offset, e.message().trim().to_string())
        })?;

        let name = raw.name.get_ref().trim().to_string();
        if name.is_empty() {
            return Err(err_at(raw.name.span().start, "name is empty".into()));
        }
        if name.chars().count() > MAX_NAME {
            return Err(err_at(
                raw.name.span().start,
                format!(
                    "name is {} characters, at most {MAX_NAME}",
                    name.chars().count()
                ),
            ));
        }
        // Control characters, and the bidirectional overrides that reorder what a terminal
        // shows (U+202A–U+202E, U+2066–U+2069, U+200E, U+200F).
        let reorders = |c: char| matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' | '\u{200e}' | '\u{200f}');
        if let Some(c) = name.chars().find(|c| c.is_control() || reorders(*c)) {
            // Names are printed to terminals: an escape sequence in one would drive them.
            return Err(err_at(
                raw.name.span().start,
                format!("name contains the control character {:?}", c),
            ));
        }
        let size = match &raw.size {
            Some(s) => {
                let v = s.get_ref();
                if v.len() != 2 {
                    return Err(err_at(
                        s.span().start,
                        format!("size must be [width, height], got {} numbers", v.len()),
                    ));
                }
                if !v.iter().all(|x| x.is_finite() && *x > 0.0) {
                    return Err(err_at(
                        s.span().start,
                        format!(
                            "size must be two finite positive numbers, got [{}, {}]",
                            v[0], v[1]
                        ),
                    ));
                }
                if v.iter().any(|x| *x > MAX_SIDE) {
                    return Err(err_at(
                        s.span().start,
                        format!(
                            "size [{}, {}] is over the {MAX_SIDE}-unit limit of a side",
                            v[0], v[1]
                        ),
                    ));
                }
                [v[0], v[1]]
            }
            None => [800.0, 800.0],
        };

        if raw.obstacle.len() > MAX_OBSTACLES {
            return Err(err_at(
                raw.obstacle[MAX_OBSTACLES].span().start,
                format!(
                    "{} obstacles, over the limit of {MAX_OBSTACLES} (every step tests each one)",
                    raw.obstacle.len()
                ),
            ));
        }
        let mut obstacles = Vec::with_capacity(raw.obstacle.len());
        for (i, spanned) in raw.obstacle.iter().enumerate() {
            let at = spanned.span().start;
            let o = spanned.get_ref();
            let label = format!("obstacle {} ({})", i + 1, o.shape);
            let finite = |key: &str, v: f64| -> Result<f64, MapError> {
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(err_at(
                        at,
                        format!("{label}: {key} must be finite, got {v}"),
                    ))
                }
            };
            let positive = |key: &str, v: Option<f64>| -> Result<f64, MapError> {
                let v = v.ok_or_else(|| err_at(at, format!("{label}: missing field `{key}`")))?;
                let v = finite(key, v)?;
                if v <= 0.0 {
                    return Err(err_at(
                        at,
                        format!("{label}: {key} must be positive, got {v}"),
                    ));
                }
                Ok(v)
            };
            let unexpected = |key: &str, v: Option<f64>| -> Result<(), MapError> {
                match v {
                    Some(_) => Err(err_at(
                        at,
                        format!("{label}: field `{key}` does not apply to this shape"),
                    )),
                    None => Ok(()),
                }
            };
            let (x, y) = (finite("x", o.x)?, finite("y", o.y)?);
            let obstacle = match o.shape.as_str() {
                "rect" => {
                    unexpected("r", o.r)?;
                    Obstacle::Rect {
                        x,
                        y,
                        w: positive("w", o.w)?,
                        h: positive("h", o.h)?,
                        angle: finite("angle", o.angle.unwrap_or(0.0))?,
                    }
                }
                "circle" => {
                    unexpected("w", o.w)?;
                    unexpected("h", o.h)?;
                    unexpected("angle", o.angle)?;
                    Obstacle::Circle {
                        x,
                        y,
                        r: positive("r", o.r)?,
                    }
                }
                other => {
                    return Err(err_at(
                        at,
                        format!(
                            "obstacle {}: unknown shape `{other}`, expected `rect` or `circle`",
                            i + 1
                        ),
                    ));
                }
            };
            let b = obstacle.bounds();
            if b[2] <= 0.0 || b[3] <= 0.0 || b[0] >= size[0] || b[1] >= size[1] {
                return Err(err_at(
                    at,
                    format!(
                        "{label} lies entirely outside the {}x{} map",
                        size[0], size[1]
                    ),
                ));
            }
            obstacles.push(obstacle);
        }

        let random = match &raw.random {
            Some(r) => {
                let spec = r.get_ref();
                if !spec.size.is_finite() || spec.size <= 0.0 {
                    return Err(err_at(
                        r.span().start,
                        format!(
                            "random: size must be finite and positive, got {}",
                            spec.size
                        ),
                    ));
                }
                if spec.size >= size[0].min(size[1]) {
                    return Err(err_at(
                        r.span().start,
                        format!("random: size {} does not fit in the map", spec.size),
                    ));
                }
                // Each square is placed anew every episode; past these the draws run long
                // before failing (count 3000 took 1.7 s, 100 000 took 71 s).
                let covered = spec.count as f64 * spec.size * spec.size;
                if spec.count > MAX_RANDOM || covered > 0.5 * size[0] * size[1] {
                    return Err(err_at(
                        r.span().start,
                        format!(
                            "random: {} squares of {} cover {:.0} % of the map; at most {MAX_RANDOM} squares covering at most half of it",
                            spec.count,
                            spec.size,
                            100.0 * covered / (size[0] * size[1])
                        ),
                    ));
                }
                Some(RandomSpec {
                    count: spec.count,
                    size: spec.size,
                })
            }
            None => None,
        };

        Ok(Map {
            name,
            source: path.to_string(),
            size,
            obstacles,
            random,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_maps_parse() {
        for (name, _) in BUNDLED {
            let m = Map::resolve(name).unwrap();
            assert_eq!(m.size, [800.0, 800.0]);
            assert!(!m.obstacles.is_empty() || m.random.is_some(), "{name}");
        }
    }

    #[test]
    fn rect_and_circle_with_defaults() {
        let m = Map::parse(
            "name = \"t\"\n[[obstacle]]\nshape = \"rect\"\nx = 1\ny = 2\nw = 3\nh = 4\n\
             [[obstacle]]\nshape = \"circle\"\nx = 5.0\ny = 6.0\nr = 7.0\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(
            m.obstacles,
            vec![
                Obstacle::Rect {
                    x: 1.0,
                    y: 2.0,
                    w: 3.0,
                    h: 4.0,
                    angle: 0.0
                },
                Obstacle::Circle {
                    x: 5.0,
                    y: 6.0,
                    r: 7.0
                }
            ]
        );
    }

    #[test]
    fn error_points_at_the_obstacle_line() {
        let e = Map::parse(
            "name = \"t\"\n\n[[obstacle]]\nshape = \"rect\"\nx = 1.0\ny = 2.0\nw = -3.0\nh = 4.0\n",
            "t.toml",
        )
        .unwrap_err();
        assert_eq!(e.line, 3, "{e}");
        assert!(e.what.contains("w must be positive"), "{e}");
    }

    #[test]
    fn rotated_bounds() {
        let o = Obstacle::Rect {
            x: 0.0,
            y: 0.0,
            w: 2.0,
            h: 2.0,
            angle: 45.0,
        };
        let b = o.bounds();
        assert!((b[0] - (1.0 - 2f64.sqrt())).abs() < 1e-12);
    }
}
