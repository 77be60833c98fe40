//! The pictures, PNG or SVG by the file's extension: training curves and trajectories on a
//! map. Text uses the bundled DejaVu Sans (assets/fonts, with its licence), so no system
//! font or C library is needed.

use super::Curve;
use crate::map::Obstacle;
use crate::sim::Event;
use anyhow::{anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled font is known good; a failure would show as missing text only.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Which backend a path's extension asks for.
fn kind(path: &Path) -> anyhow::Result<&'static str> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => Ok("png"),
        Some("svg") => Ok("svg"),
        _ => bail!(
            "{}: the picture's name must end in .png or .svg",
            path.display()
        ),
    }
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Success over the window against episode, one line per curve with its min–max band, the
/// curriculum's switch as a dashed vertical line.
pub fn curves(series: &[Curve], path: &Path) -> anyhow::Result<()> {
    let k = kind(path)?;
    check_target(path)?;
    register_font();
    // The image encoder picks the format by extension, so the temporary name keeps it.
    let tmp = temp_for(path, k)?;
    let size = (900, 520);
    let res = match k {
        "png" => draw_curves(BitMapBackend::new(&tmp, size).into_drawing_area(), series),
        _ => draw_curves(SVGBackend::new(&tmp, size).into_drawing_area(), series),
    };
    finish(res, &tmp, path)
}

/// The drawing's temp file beside `path`: per process, so that two plots of one picture do
/// not share it, and cleared first, so that the encoder (which opens it plainly) cannot
/// write through a link left there.
fn temp_for(path: &Path, ext: &str) -> anyhow::Result<std::path::PathBuf> {
    // Those of drawings that were killed (a signal ends `reproduce` at once while it draws).
    if let Some(name) = path.file_name() {
        let name = name.to_string_lossy();
        crate::fsio::remove_stale(
            crate::fsio::dir_of(path),
            &format!("{name}."),
            &format!(".tmp.{ext}"),
        );
    }
    let tmp = crate::fsio::with_suffix(path, &format!(".{}.tmp.{ext}", std::process::id()));
    if std::fs::symlink_metadata(&tmp).is_ok() {
        std::fs::remove_file(&tmp).map_err(|e| anyhow!("{}: cannot remove: {e}", tmp.display()))?;
    }
    Ok(tmp)
}

fn finish(res: anyhow::Result<()>, tmp: &Path, path: &Path) -> anyhow::Result<()> {
    if let Err(e) = res {
        let _ = std::fs::remove_file(tmp);
        return Err(e.context(format!("{}: cannot draw", path.display())));
    }
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        anyhow!("{}: cannot write: {e}", path.display())
    })
}

/// Makes a picture's directory, as `train --out` and `maps generate -o` do theirs (the
/// drawing backend's own error for a missing one is an unreadable debug dump), and refuses a
/// path that names anything but a regular file.
fn check_target(path: &Path) -> anyhow::Result<()> {
    let dir = crate::fsio::dir_of(path);
    if !dir.is_dir() {
        std::fs::create_dir_all(dir).map_err(|e| {
            anyhow!(
                "{}: cannot create its directory {}: {e}",
                path.display(),
                dir.display()
            )
        })?;
    }
    crate::fsio::check_replaceable(path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("{e}")
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    series: &[Curve],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let xmax = series
        .iter()
        .flat_map(|c| c.points.last().map(|p| p.0))
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "training success over the last 100 episodes (mean over seeds, min-max band)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..xmax, 0f64..100f64)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc("success (%)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for (i, c) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let band: Vec<(f64, f64)> = c
            .points
            .iter()
            .map(|p| (p.0, 100.0 * p.3))
            .chain(c.points.iter().rev().map(|p| (p.0, 100.0 * p.2)))
            .collect();
        if c.points.iter().any(|p| p.2 != p.3) {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band,
                    color.mix(0.18).filled(),
                )))
                .map_err(err)?;
        }
        chart
            .draw_series(LineSeries::new(
                c.points.iter().map(|p| (p.0, 100.0 * p.1)),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        if let Some(sw) = c.switch {
            let sw = sw as f64;
            // Dashes by hand: a short segment every 4 % of the height.
            for k in (0..25).step_by(2) {
                let (y0, y1) = (k as f64 * 4.0, (k as f64 + 1.0) * 4.0);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(sw, y0), (sw, y1)],
                        color.mix(0.7).stroke_width(1),
                    )))
                    .map_err(err)?;
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// One episode of an evaluation trace, as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceEpisode {
    pub map: String,
    pub episode: u64,
    pub size: [f64; 2],
    pub start: [f64; 3],
    pub target: [f64; 2],
    pub obstacles: Vec<Obstacle>,
    /// Positions: the start, then after every step.
    pub path: Vec<[f64; 2]>,
    pub event: Event,
}

#[derive(serde::Deserialize)]
struct LineType {
    r#type: String,
}

#[derive(serde::Deserialize)]
struct EpisodeLine {
    map: String,
    episode: u64,
    size: [f64; 2],
    start: [f64; 3],
    target: [f64; 2],
    obstacles: Vec<Obstacle>,
}

#[derive(serde::Deserialize)]
struct StepLine {
    episode: u64,
    pose: [f64; 3],
    event: Event,
}

/// Episodes at most a trace picture takes (a trace may hold millions).
pub const MAX_TRACE_EPISODES: usize = 1000;

/// Reads an `eval --trace` file (JSON lines). `label` names it in errors.
pub fn parse_trace(text: &str, label: &str) -> anyhow::Result<Vec<TraceEpisode>> {
    let mut out: Vec<TraceEpisode> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = |what: String| anyhow!("{label}:{}: {what}", i + 1);
        // Typed parses, fields not drawn (the observations) skipped unread: a generic JSON
        // value of a long line took 16 times its size.
        let kind: LineType = serde_json::from_str(line).map_err(|e| {
            at(if e.is_data() {
                format!("not a trace line: {e}")
            } else {
                format!("not JSON: {e}")
            })
        })?;
        match kind.r#type.as_str() {
            "episode" => {
                if out.len() >= MAX_TRACE_EPISODES {
                    break;
                }
                let e: EpisodeLine = serde_json::from_str(line)
                    .map_err(|e| at(format!("not an episode line: {e}")))?;
                if !(e
                    .size
                    .iter()
                    .all(|s| s.is_finite() && *s > 0.0 && *s <= 100_000.0))
                {
                    return Err(at("the map size must be positive and at most 100000".into()));
                }
                out.push(TraceEpisode {
                    map: e.map,
                    episode: e.episode,
                    size: e.size,
                    start: e.start,
                    target: e.target,
                    obstacles: e.obstacles,
                    path: vec![[e.start[0], e.start[1]]],
                    event: Event::None,
                });
            }
            "step" => {
                let s: StepLine =
                    serde_json::from_str(line).map_err(|e| at(format!("not a step line: {e}")))?;
                let Some(ep) = out.last_mut().filter(|ep| ep.episode == s.episode) else {
                    return Err(at(format!(
                        "a step of episode {} outside that episode's lines",
                        s.episode
                    )));
                };
                if ep.path.len() > 100_000 {
                    return Err(at("more than 100000 steps in one episode".into()));
                }
                ep.path.push([s.pose[0], s.pose[1]]);
                ep.event = s.event;
            }
            _ => return Err(at("a line whose type is neither episode nor step".into())),
        }
    }
    if out.is_empty() {
        bail!("{label}: holds no episode line");
    }
    Ok(out)
}

/// Layout of a trajectory panel: title band and margins (pixels).
const TITLE: u32 = 34;
const MARGIN: u32 = 12;
const PANEL_WIDTH: u32 = 760;

/// The picture's size for one panel of a map of `size`.
pub fn trajectory_size(size: [f64; 2]) -> (u32, u32) {
    let body = PANEL_WIDTH - 2 * MARGIN;
    let h = (f64::from(body) * size[1] / size[0])
        .round()
        .clamp(50.0, 4000.0) as u32;
    (PANEL_WIDTH, TITLE + 2 * MARGIN + h)
}

/// The pixel a map point lands on in a one-panel trajectory picture (for tests and for
/// anyone overlaying on it).
pub fn trajectory_pixel(size: [f64; 2], p: [f64; 2]) -> (u32, u32) {
    let (w, h) = trajectory_size(size);
    let (bw, bh) = (f64::from(w - 2 * MARGIN), f64::from(h - TITLE - 2 * MARGIN));
    (
        (f64::from(MARGIN) + p[0] / size[0] * bw).round() as u32,
        (f64::from(TITLE + MARGIN) + (1.0 - p[1] / size[1]) * bh).round() as u32,
    )
}

/// The paths of `episodes` on their map: start (circle, with a heading tick) and target
/// (ring of the reach radius) marked, each path coloured by outcome (green reach, red
/// collision, orange timeout). Episodes whose obstacles differ (random obstacles) get a
/// panel each; otherwise all share one.
pub fn trajectories(episodes: &[TraceEpisode], title: &str, path: &Path) -> anyhow::Result<()> {
    let k = kind(path)?;
    check_target(path)?;
    if episodes.is_empty() {
        bail!("no episode to draw");
    }
    register_font();
    let shared = episodes
        .iter()
        .all(|e| e.obstacles == episodes[0].obstacles && e.size == episodes[0].size);
    let (pw, ph) = trajectory_size(episodes[0].size);
    let (cols, rows) = if shared {
        (1, 1)
    } else {
        let n = episodes.len().min(10) as u32;
        (n.min(5), n.div_ceil(5))
    };
    let scale = if shared { 1.0 } else { 0.5 };
    let size = (
        ((pw as f64 * scale) as u32) * cols,
        ((ph as f64 * scale) as u32) * rows,
    );
    // The image encoder picks the format by extension, so the temporary name keeps it.
    let tmp = temp_for(path, k)?;
    let res = match k {
        "png" => draw_trajectories(
            BitMapBackend::new(&tmp, size).into_drawing_area(),
            episodes,
            title,
            shared,
            (cols, rows),
        ),
        _ => draw_trajectories(
            SVGBackend::new(&tmp, size).into_drawing_area(),
            episodes,
            title,
            shared,
            (cols, rows),
        ),
    };
    finish(res, &tmp, path)
}

fn outcome_color(e: Event) -> RGBColor {
    match e {
        Event::Reach => RGBColor(30, 150, 40),
        Event::Collision => RGBColor(210, 35, 35),
        _ => RGBColor(235, 140, 0),
    }
}

fn obstacle_outline(o: &Obstacle) -> Vec<(f64, f64)> {
    match *o {
        Obstacle::Rect { x, y, w, h, angle } => {
            let (s, c) = angle.to_radians().sin_cos();
            let (cx, cy) = (x + w / 2.0, y + h / 2.0);
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .iter()
                .map(|(a, b)| {
                    let (dx, dy) = (a * w / 2.0, b * h / 2.0);
                    (cx + c * dx - s * dy, cy + s * dx + c * dy)
                })
                .collect()
        }
        Obstacle::Circle { x, y, r } => (0..48)
            .map(|i| {
                let t = i as f64 / 48.0 * std::f64::consts::TAU;
                (x + r * t.cos(), y + r * t.sin())
            })
            .collect(),
    }
}

fn draw_trajectories<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    episodes: &[TraceEpisode],
    title: &str,
    shared: bool,
    (cols, rows): (u32, u32),
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let panels: Vec<(DrawingArea<DB, Shift>, Vec<&TraceEpisode>)> = if shared {
        vec![(root.clone(), episodes.iter().collect())]
    } else {
        root.split_evenly((rows as usize, cols as usize))
            .into_iter()
            .zip(episodes.iter().take(10))
            .map(|(a, e)| (a, vec![e]))
            .collect()
    };
    let reach = 20.0;
    for (area, eps) in panels {
        let (w, _) = area.dim_in_pixel();
        let scale = f64::from(w) / f64::from(PANEL_WIDTH);
        let px = |v: u32| ((f64::from(v) * scale).round() as u32).max(1);
        let (top, body) = area.split_vertically(px(TITLE));
        let label = if shared {
            title.to_string()
        } else {
            format!("{} episode {}", eps[0].map, eps[0].episode)
        };
        top.draw_text(
            &label,
            &("sans-serif", (16.0 * scale.max(0.6)) as u32).into_text_style(&top),
            (px(MARGIN) as i32, (px(TITLE) / 4) as i32),
        )
        .map_err(err)?;
        let body = body.margin(px(MARGIN), px(MARGIN), px(MARGIN), px(MARGIN));
        let size = eps[0].size;
        let mut chart = ChartBuilder::on(&body)
            .build_cartesian_2d(0f64..size[0], 0f64..size[1])
            .map_err(err)?;
        let frame = vec![
            (0.0, 0.0),
            (size[0], 0.0),
            (size[0], size[1]),
            (0.0, size[1]),
            (0.0, 0.0),
        ];
        chart
            .draw_series(std::iter::once(PathElement::new(
                frame,
                BLACK.stroke_width(1),
            )))
            .map_err(err)?;
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(
                eps[0]
                    .obstacles
                    .iter()
                    .map(|o| Polygon::new(obstacle_outline(o), grey.filled())),
            )
            .map_err(err)?;
        for e in &eps {
            let color = outcome_color(e.event);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    e.path.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
                    color.stroke_width(px(2)),
                )))
                .map_err(err)?;
            let ring: Vec<(f64, f64)> = (0..=36)
                .map(|i| {
                    let t = i as f64 / 36.0 * std::f64::consts::TAU;
                    (e.target[0] + reach * t.cos(), e.target[1] + reach * t.sin())
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    ring,
                    BLUE.stroke_width(px(2)),
                )))
                .map_err(err)?;
            let (sx, sy, sh) = (e.start[0], e.start[1], e.start[2]);
            chart
                .draw_series(std::iter::once(Circle::new(
                    (sx, sy),
                    px(4),
                    BLACK.filled(),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(sx, sy), (sx + 18.0 * sh.cos(), sy + 18.0 * sh.sin())],
                    BLACK.stroke_width(px(2)),
                )))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_drawings_temp_file_goes_at_the_next_drawing_a_live_ones_stays() {
        let dir = std::env::temp_dir().join(format!("navtui-plot-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // No process has pid 4294967295; pid 1 is always alive.
        let dead = dir.join("c.png.4294967295.tmp.png");
        let live = dir.join("c.png.1.tmp.png");
        let other = dir.join("d.png.4294967295.tmp.png");
        for p in [&dead, &live, &other] {
            std::fs::write(p, b"partial").unwrap();
        }
        let tmp = temp_for(&dir.join("c.png"), "png").unwrap();
        assert!(!dead.exists() && live.exists() && other.exists());
        assert!(!tmp.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
