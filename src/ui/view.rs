//! Rendering: one function per screen region, each reading `&App` only.

use super::app::{App, Overlay, marker_name};
use super::keymap::{legend, shown};
use super::line_edit::{LineEdit, char_width};
use crate::map::Obstacle;
use crate::sim::Event;
use crate::worker::history::{Point, WINDOW, map_label};
use crate::worker::{FieldKind, Mode, Snapshot, Track};
use ratatui::Frame;
use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Context, Line as CLine, Points};
use ratatui::widgets::{Axis, Block, Chart, Clear, Dataset, GraphType, Paragraph, Wrap};

pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;
const PANEL_WIDTH: u16 = 40;

/// The screen's regions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Areas {
    pub map: Rect,
    /// The map block's inside: the canvas.
    pub map_inner: Rect,
    pub panel: Rect,
    pub status: Rect,
    pub legend: Rect,
}

/// Splits the screen: a square map (terminal cells are about twice as tall as wide, so
/// square is twice as many columns as rows), the side panel, a status line and the legend.
pub fn layout(area: Rect) -> Areas {
    let [main, status, legend] = Layout::vertical([
        Constraint::Min(3),
        Constraint::Length(1),
        Constraint::Length(1),
    ])
    .areas(area);
    let rows = main.height.saturating_sub(2);
    let cols = (2 * rows).min(main.width.saturating_sub(PANEL_WIDTH + 2));
    let rows = rows.min(cols / 2);
    let map = Rect::new(main.x, main.y, 2 * rows + 2, rows + 2);
    let panel = Rect::new(
        map.right(),
        main.y,
        main.width.saturating_sub(map.width),
        main.height,
    );
    Areas {
        map,
        map_inner: map.inner(ratatui::layout::Margin::new(1, 1)),
        panel,
        status,
        legend,
    }
}

/// The map point under terminal cell (col, row), if the cell is on the canvas.
pub fn cell_to_map(inner: Rect, size: [f64; 2], col: u16, row: u16) -> Option<[f64; 2]> {
    if !inner.contains(ratatui::layout::Position::new(col, row))
        || inner.width == 0
        || inner.height == 0
    {
        return None;
    }
    let fx = (f64::from(col - inner.x) + 0.5) / f64::from(inner.width);
    let fy = (f64::from(row - inner.y) + 0.5) / f64::from(inner.height);
    Some([fx * size[0], (1.0 - fy) * size[1]])
}

fn color(app: &App, c: Color) -> Color {
    if app.color { c } else { Color::Reset }
}

pub fn render(f: &mut Frame, app: &App) {
    let area = f.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        render_too_small(f, area);
        return;
    }
    if let Some(msg) = &app.fatal {
        render_fatal(f, area, msg);
        return;
    }
    let a = layout(area);
    match &app.snapshot {
        Some(s) => {
            render_map(f, app, s, a.map);
            render_panel(f, app, s, a.panel);
        }
        None => f.render_widget(Paragraph::new("starting…").block(Block::bordered()), a.map),
    }
    render_status(f, app, a.status);
    f.render_widget(
        Paragraph::new(legend(usize::from(a.legend.width)))
            .style(Style::new().add_modifier(Modifier::DIM)),
        a.legend,
    );
    match &app.overlay {
        Overlay::None => {}
        Overlay::Help => render_help(f, area),
        Overlay::Save { input } => render_save(f, area, input),
        Overlay::Load {
            items,
            about,
            selected,
        } => render_load(f, area, items, about, *selected),
        Overlay::ConfirmOverwrite { name } => render_confirm(f, area, name),
    }
}

fn render_too_small(f: &mut Frame, area: Rect) {
    let text = vec![
        Line::from("Enlarge the terminal"),
        Line::from(format!(
            "it is {}x{}, navtui needs at least {MIN_WIDTH}x{MIN_HEIGHT}",
            area.width, area.height
        )),
        Line::from("(q quits)"),
    ];
    let [mid] = Layout::vertical([Constraint::Length(3)])
        .flex(Flex::Center)
        .areas(area);
    f.render_widget(
        Paragraph::new(text).centered().wrap(Wrap { trim: true }),
        mid,
    );
}

fn render_fatal(f: &mut Frame, area: Rect, msg: &str) {
    let p = Paragraph::new(vec![
        Line::from(Span::styled(
            "The worker stopped:",
            Style::new().add_modifier(Modifier::BOLD),
        )),
        Line::from(msg.to_string()),
        Line::from(""),
        Line::from("press any key to leave"),
    ])
    .wrap(Wrap { trim: false })
    .block(Block::bordered().title(" navtui: error "));
    f.render_widget(p, area);
}

fn rect_corners(x: f64, y: f64, w: f64, h: f64, angle_deg: f64) -> [(f64, f64); 4] {
    let (s, c) = angle_deg.to_radians().sin_cos();
    let (cx, cy) = (x + w / 2.0, y + h / 2.0);
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(sx, sy)| {
        let (lx, ly) = (sx * w / 2.0, sy * h / 2.0);
        (cx + c * lx - s * ly, cy + s * lx + c * ly)
    })
}

fn outline(ctx: &mut Context, pts: &[(f64, f64)], color: Color) {
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        ctx.draw(&CLine::new(a.0, a.1, b.0, b.1, color));
    }
}

/// Points filling an obstacle at `step` spacing, so walls read as solid in any marker.
fn fill(o: &Obstacle, step: f64, out: &mut Vec<(f64, f64)>) {
    let b = o.bounds();
    let mut y = b[1] + step / 2.0;
    while y < b[3] {
        let mut x = b[0] + step / 2.0;
        while x < b[2] {
            let inside = match *o {
                Obstacle::Rect {
                    x: rx,
                    y: ry,
                    w,
                    h,
                    angle,
                } => {
                    let (s, c) = angle.to_radians().sin_cos();
                    let (dx, dy) = (x - rx - w / 2.0, y - ry - h / 2.0);
                    let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                    lx.abs() <= w / 2.0 && ly.abs() <= h / 2.0
                }
                Obstacle::Circle { x: cx, y: cy, r } => {
                    (x - cx).powi(2) + (y - cy).powi(2) <= r * r
                }
            };
            if inside {
                out.push((x, y));
            }
            x += step;
        }
        y += step;
    }
}

/// A field cell's glyph and colour: steering as L l · r R (strong and mild left, ahead, mild
/// and strong right, relative to the heading), a value as one of four shades from the
/// field's lowest to its highest.
fn field_glyph(kind: FieldKind, v: f32, lo: f32, hi: f32) -> (&'static str, Color) {
    match kind {
        FieldKind::Value => {
            let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            let shades = [
                ("░", Color::Red),
                ("▒", Color::Yellow),
                ("▓", Color::LightGreen),
                ("█", Color::Green),
            ];
            shades[((t * 4.0) as usize).min(3)]
        }
        _ => match v {
            v if v >= 0.5 => ("L", Color::LightBlue),
            v if v >= 0.15 => ("l", Color::Blue),
            v if v > -0.15 => ("·", Color::DarkGray),
            v if v > -0.5 => ("r", Color::Magenta),
            _ => ("R", Color::LightMagenta),
        },
    }
}

/// Markers with one dot a cell across (Block) or down too (HalfBlock): a shape smaller than a
/// cell can vanish under a label, so the target square is drawn at least a cell wide.
fn coarse(m: Marker) -> bool {
    matches!(m, Marker::Block | Marker::HalfBlock | Marker::Bar)
}

/// The map's key, the widest that fits `width` columns: the colours where there are colours,
/// the glyphs of `NO_COLOR` otherwise.
fn map_legend(app: &App, width: u16) -> Line<'static> {
    let c = |c: Color| Style::new().fg(color(app, c));
    let items: [(&str, Style, &str, &str); 5] = if app.color {
        [
            ("T", label_style(app, Color::LightGreen), " target", ""),
            ("S", label_style(app, Color::LightRed), " start", ""),
            ("▮", c(Color::Red), " agent", ""),
            ("─", c(Color::Yellow), " beams", ""),
            ("•", c(Color::Green), " trail", " (grey: earlier)"),
        ]
    } else {
        [
            ("T", label_style(app, Color::LightGreen), " target", ""),
            ("S", label_style(app, Color::LightRed), " start", ""),
            ("@", Style::new().add_modifier(Modifier::BOLD), " agent", ""),
            ("⠒", Style::new(), " beams", ""),
            ("o", Style::new(), " trail", " (· earlier)"),
        ]
    };
    for (long, sep) in [(true, "  "), (false, " "), (false, "")] {
        let mut spans = vec![Span::raw(" ")];
        for (glyph, style, word, extra) in items {
            spans.push(Span::styled(glyph, style));
            if sep.is_empty() {
                spans.push(Span::raw(" "));
                continue;
            }
            spans.push(Span::raw(word));
            if long {
                spans.push(Span::raw(extra));
            }
            spans.push(Span::raw(sep));
        }
        let line = Line::from(spans);
        if line.width() + 2 <= usize::from(width) {
            return line;
        }
    }
    Line::from("")
}

/// A label's style: its colour behind a dark letter, so that it reads on any marker's cell
/// (Block and HalfBlock paint the cell's background too); reversed without colours.
fn label_style(app: &App, c: Color) -> Style {
    let s = Style::new().add_modifier(Modifier::BOLD);
    if app.color {
        s.fg(Color::Black).bg(c)
    } else {
        s.add_modifier(Modifier::REVERSED)
    }
}

fn render_map(f: &mut Frame, app: &App, s: &Snapshot, area: Rect) {
    let wide = area.width >= 60;
    let title = match &s.field {
        Some(fl) if fl.kind == FieldKind::Value && wide => {
            format!(" {} · field: Q(s, μ(s)) ░ low … █ high ", s.map_name)
        }
        Some(fl) if fl.kind == FieldKind::Value => format!(" {} · Q ░▒▓█ ", s.map_name),
        Some(_) if wide => format!(
            " {} · field: steering L/l left · ahead r/R right ",
            s.map_name
        ),
        Some(_) => format!(" {} · steering L l · r R ", s.map_name),
        None => format!(" {} ", s.map_name),
    };
    let block = Block::bordered()
        .title(title)
        .title_bottom(map_legend(app, area.width));
    let inner = block.inner(area);
    // One fill point per canvas dot (Braille has 2 x 4 dots a cell).
    let step = (s.map_size[0] / f64::from(inner.width.max(1)) / 2.0).max(1.0);
    let mut filled = Vec::new();
    for o in &s.obstacles {
        fill(o, step, &mut filled);
    }
    let trails: Vec<Vec<(f64, f64)>> = if app.show_trails {
        s.old_trails
            .iter()
            .map(|t| t.iter().map(|p| (p[0], p[1])).collect())
            .collect()
    } else {
        Vec::new()
    };
    let trail: Vec<(f64, f64)> = s.trail.iter().map(|p| (p[0], p[1])).collect();
    // Map units a terminal cell covers.
    let cell = [
        s.map_size[0] / f64::from(inner.width.max(1)),
        s.map_size[1] / f64::from(inner.height.max(1)),
    ];
    let canvas = Canvas::default()
        .block(block)
        .marker(app.marker)
        .x_bounds([0.0, s.map_size[0]])
        .y_bounds([0.0, s.map_size[1]])
        .paint(|ctx| {
            if let Some(fl) = &s.field {
                let known = fl.values.iter().flatten();
                let lo = known.clone().copied().fold(f32::INFINITY, f32::min);
                let hi = known.copied().fold(f32::NEG_INFINITY, f32::max);
                let (cw, ch) = (s.map_size[0] / fl.nx as f64, s.map_size[1] / fl.ny as f64);
                for (k, v) in fl.values.iter().enumerate() {
                    let Some(v) = v else { continue };
                    let (i, j) = (k % fl.nx, k / fl.nx);
                    let (glyph, c) = field_glyph(fl.kind, *v, lo, hi);
                    ctx.print(
                        (i as f64 + 0.5) * cw,
                        (j as f64 + 0.5) * ch,
                        Span::styled(glyph, Style::new().fg(color(app, c))),
                    );
                }
            }
            // Back to front: trails, beams, then the obstacles over them (a beam ends on an
            // obstacle's edge and must not erase it), then the markers. Without colours the
            // trails take their own glyphs: `o` the current, `·` the earlier ones.
            if !app.color {
                ctx.marker(Marker::Custom('·'));
            }
            for t in &trails {
                ctx.draw(&Points {
                    coords: t,
                    color: color(app, Color::DarkGray),
                });
            }
            ctx.layer();
            if !app.color {
                ctx.marker(Marker::Custom('o'));
            }
            ctx.draw(&Points {
                coords: &trail,
                color: color(app, Color::Green),
            });
            ctx.layer();
            // Without colours the beams are Braille lines whatever the marker, so that they
            // never take the obstacles' block glyphs.
            ctx.marker(if app.color {
                app.marker
            } else {
                Marker::Braille
            });
            if app.show_beams {
                for b in &s.beams {
                    ctx.draw(&CLine::new(
                        s.pose[0],
                        s.pose[1],
                        b[0],
                        b[1],
                        color(app, Color::Yellow),
                    ));
                }
            }
            ctx.layer();
            ctx.marker(app.marker);
            ctx.draw(&Points {
                coords: &filled,
                color: color(app, Color::Gray),
            });
            for o in &s.obstacles {
                match *o {
                    Obstacle::Rect { x, y, w, h, angle } => outline(
                        ctx,
                        &rect_corners(x, y, w, h, angle),
                        color(app, Color::White),
                    ),
                    Obstacle::Circle { x, y, r } => ctx.draw(&ratatui::widgets::canvas::Circle {
                        x,
                        y,
                        radius: r,
                        color: color(app, Color::White),
                    }),
                }
            }
            ctx.layer();
            // Target: the reach square, labelled; start: a small square, labelled (Braille
            // without colours, as the beams).
            if !app.color {
                ctx.marker(Marker::Braille);
            }
            let (tx, ty) = (s.target[0], s.target[1]);
            let r = if coarse(app.marker) && app.color {
                (s.reach_radius / 2.0).max(cell[0]).max(cell[1])
            } else {
                s.reach_radius / 2.0
            };
            outline(
                ctx,
                &[
                    (tx - r, ty - r),
                    (tx + r, ty - r),
                    (tx + r, ty + r),
                    (tx - r, ty + r),
                ],
                color(app, Color::LightGreen),
            );
            let (sx, sy) = (s.start[0], s.start[1]);
            outline(
                ctx,
                &[
                    (sx - 4.0, sy - 4.0),
                    (sx + 4.0, sy - 4.0),
                    (sx + 4.0, sy + 4.0),
                    (sx - 4.0, sy + 4.0),
                ],
                color(app, Color::LightRed),
            );
            ctx.layer();
            // The agent: its rotated rectangle and a heading line to its nose (`@` without
            // colours, so that it differs from the beams it sends).
            if !app.color {
                ctx.marker(Marker::Custom('@'));
            }
            let [x, y, h] = s.pose;
            let [len, wid] = s.agent_size;
            let corners = rect_corners(x - len / 2.0, y - wid / 2.0, len, wid, h.to_degrees());
            outline(ctx, &corners, color(app, Color::Red));
            ctx.draw(&CLine::new(
                x,
                y,
                x + len * h.cos(),
                y + len * h.sin(),
                color(app, Color::Red),
            ));
            ctx.print(
                tx,
                ty,
                Span::styled("T", label_style(app, Color::LightGreen)),
            );
            ctx.print(sx, sy, Span::styled("S", label_style(app, Color::LightRed)));
        });
    f.render_widget(canvas, area);
}

fn outcome_letter(e: &Event) -> &'static str {
    match e {
        Event::Reach => "R",
        Event::Collision => "C",
        Event::Timeout => "T",
        Event::None => "·",
    }
}

/// How the newest episode of the current map ended, in words.
fn ended(p: &Point) -> String {
    match p.event {
        Event::Reach => format!("reach in {} steps", p.steps),
        Event::Collision => format!("collision at step {}", p.steps),
        Event::Timeout => format!("timeout at step {}", p.steps),
        Event::None => format!("stopped at step {}", p.steps),
    }
}

/// `text` cut to `width` terminal columns (wide characters count two), with `…` where it
/// was cut.
fn fit(text: &str, width: usize) -> String {
    if Span::raw(text).width() <= width {
        return text.to_string();
    }
    let mut t = String::new();
    let mut used = 0;
    for ch in text.chars() {
        let w = char_width(ch);
        if used + w + 1 > width {
            break;
        }
        t.push(ch);
        used += w;
    }
    t.push('…');
    t
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn render_panel(f: &mut Frame, app: &App, s: &Snapshot, area: Rect) {
    let bold = Style::new().add_modifier(Modifier::BOLD);
    let mode = match s.mode {
        Mode::Train => "train",
        Mode::Eval => "eval",
    };
    let state = if s.paused { "paused" } else { "running" };
    // The numbers are the current map's (the track's last segment), never pooled with
    // another map's or mode's.
    let h = &s.history;
    let (n, ratios) = h.ratios();
    let letters: Vec<&str> = h
        .current()
        .take(10)
        .map(|p| outcome_letter(&p.event))
        .collect();
    let mut lines = vec![
        Line::from(vec![
            Span::styled(mode, bold),
            Span::raw(format!(
                "  {state}  speed {}  {}",
                s.speed.label(),
                marker_name(app.marker)
            )),
        ]),
        Line::from(fit(
            &format!("map      {}", s.map_name),
            usize::from(area.width.saturating_sub(2)),
        )),
        Line::from(format!("driver   {}", s.controller)),
        Line::from(format!("episode  {}   step {}", s.episode, s.step)),
        Line::from(format!("return   {:+.3}", s.ret)),
        Line::from(if letters.is_empty() {
            format!("last     none yet on {}", h.label())
        } else {
            let letters: String = letters.into_iter().rev().collect();
            // The letters spelled out where the panel has room (they are in `?` too).
            if area.width >= 46 {
                format!("last     {letters:<10}   (R reach C coll T t/o)")
            } else {
                format!("last     {letters}")
            }
        }),
        Line::from(match h.current().next() {
            Some(p) => format!("ended    {}", ended(p)),
            None => "ended    -".into(),
        }),
        // Narrow panels (80 columns) take the short form, so that no `%` is cut.
        Line::from(match (n, area.width >= 42) {
            (0, _) => "last 0   none finished on this map".to_string(),
            (_, true) => format!(
                "last {n:<3} success {:.0}%  coll {:.0}%  t/o {:.0}%",
                100.0 * ratios[0],
                100.0 * ratios[1],
                100.0 * ratios[2]
            ),
            (_, false) => format!(
                "last {n} R {:.0}% C {:.0}% T {:.0}%",
                100.0 * ratios[0],
                100.0 * ratios[1],
                100.0 * ratios[2]
            ),
        }),
        Line::from(match (s.paused, s.steps_per_second) {
            (true, _) => "steps/s  —".to_string(),
            (false, None) => "steps/s  …".to_string(),
            (false, Some(r)) => format!("steps/s  {r:.0}"),
        }),
    ];
    if let Some(t) = &s.train {
        lines.push(Line::from(format!("run      {}", t.run)));
        // A generated stage is its generator here (the map line and the title have its seed);
        // a map chosen with a key is outside the schedule's stages.
        let stage_map = map_label(&t.stage_map);
        let (lead, ep) = if area.width >= 46 {
            ("stage    ", "episode")
        } else {
            ("stage ", "ep")
        };
        lines.push(Line::from(if t.stage < t.stages {
            format!(
                "{lead}{}/{} {stage_map}   {ep} {}/{}",
                t.stage + 1,
                t.stages,
                t.episode,
                t.episodes
            )
        } else {
            format!(
                "{lead}off schedule: {stage_map}  ep {}/{}",
                t.episode, t.episodes
            )
        }));
        if let Some((e, success, map)) = &t.last_selection {
            lines.push(Line::from(format!(
                "selected {:.0}% on {map} at ep {e}",
                100.0 * success
            )));
        }
        if let Some(done) = &t.done {
            lines.push(Line::styled(done.clone(), bold));
        }
        lines.push(Line::from(if t.demo {
            format!("planner demo   updates {}", t.updates)
        } else {
            format!("noise σ  {:.3}   updates {}", t.sigma, t.updates)
        }));
        lines.push(Line::from(format!("critic loss {}", opt(t.critic_loss, 5))));
        lines.push(Line::from(format!(
            "Q mean {}  max {}",
            opt(t.mean_q, 3),
            opt(t.max_q, 3)
        )));
        lines.push(Line::from(format!(
            "replay   {}/{}",
            t.replay_len, t.replay_capacity
        )));
    }
    // The numbers take the lines they need; the two charts share the rest, as tall as the
    // panel allows.
    let [info, returns, success] = Layout::vertical([
        Constraint::Length(lines.len() as u16 + 2),
        Constraint::Min(3),
        Constraint::Min(3),
    ])
    .areas(area);
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" navtui ")),
        info,
    );
    let label = h.label();
    let title = |what: &str| {
        if label.is_empty() {
            format!(" {what} ")
        } else {
            format!(" {what} · {label} ")
        }
    };
    render_chart(
        f,
        app,
        h,
        |p| p.ret,
        None,
        Color::Cyan,
        &title("return"),
        returns,
    );
    render_chart(
        f,
        app,
        h,
        |p| 100.0 * p.success,
        Some([0.0, 100.0]),
        Color::Green,
        &title(&format!("success %, last {WINDOW}")),
        success,
    );
}

/// A chart of the newest episodes (two a column, newest at the right edge) over an episode
/// axis; a grey rule marks where the map (or the driver) changed, and the line starts anew
/// there, as its numbers do.
#[allow(clippy::too_many_arguments)]
fn render_chart(
    f: &mut Frame,
    app: &App,
    h: &Track,
    value: impl Fn(&Point) -> f64,
    y_bounds: Option<[f64; 2]>,
    c: Color,
    title: &str,
    area: Rect,
) {
    let block = Block::bordered().title(title.to_string());
    let inner = block.inner(area);
    // Room for the axes: a label column and two rows (the axis and its labels).
    let axes = inner.height >= 5 && inner.width >= 16;
    let cols = usize::from(inner.width.saturating_sub(if axes { 6 } else { 0 }));
    let shown: Vec<&Point> = {
        let skip = h.points.len().saturating_sub(2 * cols.max(1));
        h.points.iter().skip(skip).collect()
    };
    if shown.is_empty() {
        f.render_widget(
            Paragraph::new(Span::styled(
                "no finished episode yet",
                Style::new().add_modifier(Modifier::DIM),
            ))
            .block(block),
            area,
        );
        return;
    }
    let (x0, x1) = (shown[0].x as f64, shown[shown.len() - 1].x as f64);
    // A map switched to whose first episode is still running: its rule at the right edge
    // now, so that the old map's line is not read as the new one's.
    let pending = h.current().next().is_none();
    let x_end = if pending { x1 + 1.0 } else { x1 };
    // One episode sits at the right edge too.
    let x_bounds = if x_end > x0 {
        [x0, x_end]
    } else {
        [x0 - 1.0, x0]
    };
    let y_bounds = y_bounds.unwrap_or_else(|| {
        let lo = shown.iter().map(|p| value(p)).fold(f64::INFINITY, f64::min);
        let hi = shown
            .iter()
            .map(|p| value(p))
            .fold(f64::NEG_INFINITY, f64::max);
        if hi > lo {
            [lo, hi]
        } else {
            [lo - 1.0, hi + 1.0]
        }
    });
    // One line per segment, and a rule at each segment's first episode but the leftmost.
    let mut lines: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut rules: Vec<[(f64, f64); 2]> = Vec::new();
    let rule = |x: f64| [(x, y_bounds[0]), (x, y_bounds[1])];
    let mut last_segment = None;
    for p in &shown {
        if last_segment != Some(p.segment) {
            if last_segment.is_some() {
                rules.push(rule(p.x as f64 - 0.5));
            }
            lines.push(Vec::new());
            last_segment = Some(p.segment);
        }
        lines
            .last_mut()
            .expect("pushed")
            .push((p.x as f64, value(p)));
    }
    if pending {
        rules.push(rule(x_end));
    }
    // A one-episode segment has no line to draw: its point, then. The rules go on top, so
    // that a chart one row tall still shows them.
    let mut datasets: Vec<Dataset> = lines
        .iter()
        .map(|l| {
            Dataset::default()
                .data(l)
                .marker(Marker::Braille)
                .graph_type(if l.len() == 1 {
                    GraphType::Scatter
                } else {
                    GraphType::Line
                })
                .style(Style::new().fg(color(app, c)))
        })
        .collect();
    datasets.extend(rules.iter().map(|r| {
        Dataset::default()
            .data(r)
            // Without colours the rule is dotted, unlike the Braille line.
            .marker(if app.color {
                Marker::Braille
            } else {
                Marker::Dot
            })
            .graph_type(GraphType::Line)
            .style(Style::new().fg(color(app, Color::DarkGray)))
    }));
    let dim = Style::new().add_modifier(Modifier::DIM);
    let mut x_axis = Axis::default().bounds(x_bounds).style(dim);
    let mut y_axis = Axis::default().bounds(y_bounds).style(dim);
    if axes {
        x_axis = x_axis.labels([
            format!("ep {:.0}", x_bounds[0]),
            format!("{:.0}", x_bounds[1]),
        ]);
        // Labels of one width in both charts, so that an episode has one column in both.
        y_axis = y_axis
            .labels([fmt_tick(y_bounds[0]), fmt_tick(y_bounds[1])].map(|l| format!("{l:>5}")));
    }
    f.render_widget(
        Chart::new(datasets)
            .block(block)
            .x_axis(x_axis)
            .y_axis(y_axis),
        area,
    );
}

fn fmt_tick(v: f64) -> String {
    if v.abs() >= 10.0 || v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

fn render_status(f: &mut Frame, app: &App, area: Rect) {
    let (text, style) = match &app.message {
        Some((m, true)) => (
            format!("error: {m}"),
            Style::new()
                .add_modifier(Modifier::BOLD)
                .fg(color(app, Color::Red)),
        ),
        Some((m, false)) => (m.clone(), Style::new()),
        None => (
            if app.mouse {
                "mouse: left click places the target, right click the start".into()
            } else {
                String::new()
            },
            Style::new().add_modifier(Modifier::DIM),
        ),
    };
    f.render_widget(Paragraph::new(text).style(style), area);
}

fn popup(area: Rect, w: u16, h: u16) -> Rect {
    let [v] = Layout::vertical([Constraint::Length(h.min(area.height))])
        .flex(Flex::Center)
        .areas(area);
    let [r] = Layout::horizontal([Constraint::Length(w.min(area.width))])
        .flex(Flex::Center)
        .areas(v);
    r
}

fn render_help(f: &mut Frame, area: Rect) {
    let mut lines: Vec<Line> = shown()
        .map(|b| {
            Line::from(vec![
                Span::styled(
                    format!("{:>6}  ", b.label),
                    Style::new().add_modifier(Modifier::BOLD),
                ),
                Span::raw(b.help),
            ])
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::from(
        "  map: T target, S start, @ agent (no colours), trail o, earlier ·",
    ));
    lines.push(Line::from(
        "  last: R reach, C collision, T timeout (newest right, this map)",
    ));
    lines.push(Line::from(
        "  with --mouse: left click places the target, right the start",
    ));
    lines.push(Line::from("  any key closes this help"));
    // As wide as its widest line (the screen permitting), so that no line is cut.
    let w = lines.iter().map(Line::width).max().unwrap_or(0) as u16 + 2;
    let r = popup(area, w, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" keys ")),
        r,
    );
}

fn render_save(f: &mut Frame, area: Rect, input: &LineEdit) {
    let r = popup(area, 60, 5);
    f.render_widget(Clear, r);
    // The field scrolls to keep the cursor in view; the cursor is the reversed cell (a `_`
    // after the text's end).
    let room = usize::from(r.width.saturating_sub(2 + 6)).max(3);
    let (shown, at) = input.window(room);
    let before: String = shown.chars().take(at).collect();
    let under: String = shown.chars().nth(at).map_or("_".into(), String::from);
    let after: String = shown.chars().skip(at + 1).collect();
    let bold = Style::new().add_modifier(Modifier::BOLD);
    let p = Paragraph::new(vec![
        Line::from(vec![
            Span::raw("name: "),
            Span::styled(before, bold),
            Span::styled(under, bold.add_modifier(Modifier::REVERSED)),
            Span::styled(after, bold),
        ]),
        Line::from(""),
        Line::from(Span::styled(
            "Enter saves to policies/NAME, Esc cancels, ←/→ to edit",
            Style::new().add_modifier(Modifier::DIM),
        )),
    ])
    .block(Block::bordered().title(" save policy "));
    f.render_widget(p, r);
}

fn render_confirm(f: &mut Frame, area: Rect, name: &str) {
    let r = popup(area, 60, 5);
    f.render_widget(Clear, r);
    let p = Paragraph::new(vec![
        Line::from(format!("policies/{name} exists. Overwrite it?")),
        Line::from(""),
        Line::from(Span::styled(
            "y overwrites, any other key goes back to the name",
            Style::new().add_modifier(Modifier::DIM),
        )),
    ])
    .block(Block::bordered().title(" save policy "));
    f.render_widget(p, r);
}

fn render_load(f: &mut Frame, area: Rect, items: &[String], about: &[String], selected: usize) {
    let h = (items.len() as u16 + 4).min(area.height.saturating_sub(2));
    let r = popup(area, 76, h);
    f.render_widget(Clear, r);
    let visible = usize::from(h.saturating_sub(4)).max(1);
    let first = selected.saturating_sub(visible - 1);
    // The names' column: as wide as the widest (in terminal columns), at most 20; a longer
    // name is cut with `…`, its description kept.
    const NAME_COLUMNS: usize = 20;
    let names: Vec<String> = items.iter().map(|n| fit(n, NAME_COLUMNS)).collect();
    let width = names
        .iter()
        .map(|n| Span::raw(n.as_str()).width())
        .max()
        .unwrap_or(0);
    let pad = |n: &str| {
        let w = Span::raw(n).width();
        format!("{n}{}", " ".repeat(width.saturating_sub(w)))
    };
    let dim = Style::new().add_modifier(Modifier::DIM);
    let mut lines: Vec<Line> = names
        .iter()
        .enumerate()
        .skip(first)
        .take(visible)
        .map(|(i, n)| {
            let about = about.get(i).map_or("", String::as_str);
            if i == selected {
                Line::from(Span::styled(
                    format!("> {}  {about}", pad(n)),
                    Style::new().add_modifier(Modifier::REVERSED),
                ))
            } else {
                Line::from(vec![
                    Span::raw(format!("  {}  ", pad(n))),
                    Span::styled(about.to_string(), dim),
                ])
            }
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::from(Span::styled(
        "↑/↓ choose, Enter loads, Esc cancels",
        dim,
    )));
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" load policy ")),
        r,
    );
}
