//! Rendering: one function per screen region, each reading `&App` only.

use super::app::{App, Overlay, marker_name};
use super::keymap::{legend, shown};
use crate::map::Obstacle;
use crate::sim::Event;
use crate::worker::{FieldKind, Mode, Snapshot};
use ratatui::Frame;
use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Context, Line as CLine, Points};
use ratatui::widgets::{Block, Clear, Paragraph, Sparkline, Wrap};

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
        Overlay::Load { items, selected } => render_load(f, area, items, *selected),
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

fn render_map(f: &mut Frame, app: &App, s: &Snapshot, area: Rect) {
    let title = match &s.field {
        Some(fl) if fl.kind == FieldKind::Value => {
            format!(" {} · field: Q(s, μ(s)) ░ low … █ high ", s.map_name)
        }
        Some(_) => format!(
            " {} · field: steering L/l left · ahead r/R right ",
            s.map_name
        ),
        None => format!(" {} ", s.map_name),
    };
    let block = Block::bordered().title(title);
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
    let canvas = Canvas::default()
        .block(block)
        .marker(app.marker)
        .x_bounds([0.0, s.map_size[0]])
        .y_bounds([0.0, s.map_size[1]])
        .paint(|ctx| {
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
            ctx.layer();
            for t in &trails {
                ctx.draw(&Points {
                    coords: t,
                    color: color(app, Color::DarkGray),
                });
            }
            ctx.draw(&Points {
                coords: &trail,
                color: color(app, Color::Green),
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
            // Target: the reach square, labelled; start: a small square, labelled.
            let (tx, ty, r) = (s.target[0], s.target[1], s.reach_radius / 2.0);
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
            // The agent: its rotated rectangle and a heading line to its nose.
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
                Span::styled(
                    "T",
                    Style::new()
                        .fg(color(app, Color::LightGreen))
                        .add_modifier(Modifier::BOLD),
                ),
            );
            ctx.print(
                sx,
                sy,
                Span::styled(
                    "S",
                    Style::new()
                        .fg(color(app, Color::LightRed))
                        .add_modifier(Modifier::ITALIC),
                ),
            );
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
    let mut lines = vec![
        Line::from(vec![
            Span::styled(mode, bold),
            Span::raw(format!(
                "  {state}  speed {}  {}",
                s.speed.label(),
                marker_name(app.marker)
            )),
        ]),
        Line::from(format!("map      {}", s.map_name)),
        Line::from(format!("driver   {}", s.controller)),
        Line::from(format!("episode  {}   step {}", s.episode, s.step)),
        Line::from(format!("return   {:+.3}", s.ret)),
        Line::from(format!(
            "last     {}",
            s.last_outcomes
                .iter()
                .map(outcome_letter)
                .collect::<Vec<_>>()
                .join("")
        )),
        // Narrow panels (80 columns) take the short form, so that no `%` is cut.
        Line::from(if area.width >= 42 {
            format!(
                "last {:<3} success {:.0}%  coll {:.0}%  t/o {:.0}%",
                s.window,
                100.0 * s.ratios[0],
                100.0 * s.ratios[1],
                100.0 * s.ratios[2]
            )
        } else {
            format!(
                "last {} R {:.0}% C {:.0}% T {:.0}%",
                s.window,
                100.0 * s.ratios[0],
                100.0 * s.ratios[1],
                100.0 * s.ratios[2]
            )
        }),
        Line::from(if s.paused {
            "steps/s  —".to_string()
        } else {
            format!("steps/s  {:.0}", s.steps_per_second)
        }),
    ];
    if let Some(t) = &s.train {
        lines.push(Line::from(format!("run      {}", t.run)));
        lines.push(Line::from(format!(
            "stage    {}/{} {}   episode {}/{}",
            t.stage + 1,
            t.stages,
            t.stage_map,
            t.episode,
            t.episodes
        )));
        if let Some((e, success, map)) = &t.last_selection {
            lines.push(Line::from(format!(
                "selected {:.0}% on {map} at ep {e}",
                100.0 * success
            )));
        }
        if let Some(done) = &t.done {
            lines.push(Line::styled(done.clone(), bold));
        }
        lines.push(Line::from(format!(
            "noise σ  {:.3}   updates {}",
            t.sigma, t.updates
        )));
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
    // The newest episodes, as many as the chart has columns, newest at the right edge.
    let newest = |v: &[f64], a: Rect| {
        v[v.len()
            .saturating_sub(usize::from(a.width.saturating_sub(2)))..]
            .to_vec()
    };
    let (rets, succs) = (
        newest(&s.returns, returns),
        newest(&s.success_curve, success),
    );
    // Sparklines take whole numbers: returns shifted to start at 0, success in percent; both
    // one bar up, so that the lowest value still draws (an empty column reads as no data).
    let lo = rets.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = rets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ret_data: Vec<u64> = rets
        .iter()
        .map(|r| {
            ((r - lo) * 100.0).round() as u64 + ((hi - lo) * 100.0 / 15.0).ceil().max(1.0) as u64
        })
        .collect();
    let ret_title = if s.returns.is_empty() {
        " episode return ".to_string()
    } else {
        format!(" episode return {lo:.1} … {hi:.1} ")
    };
    f.render_widget(
        Sparkline::default()
            .block(Block::bordered().title(ret_title))
            .data(&ret_data)
            .style(Style::new().fg(color(app, Color::Cyan))),
        returns,
    );
    let zero = one_level(100, success);
    let succ: Vec<u64> = succs
        .iter()
        .map(|v| (v * 100.0).round() as u64 + zero)
        .collect();
    f.render_widget(
        Sparkline::default()
            .block(Block::bordered().title(" success, rolling 100 (0–100%) "))
            .data(&succ)
            .max(100 + zero)
            .style(Style::new().fg(color(app, Color::Green))),
        success,
    );
}

/// The offset that lifts a chart's lowest value to one eighth of a cell: a sparkline of
/// `area`'s inner height has 8 levels a row, and values span `span`.
fn one_level(span: u64, area: Rect) -> u64 {
    let levels = u64::from(area.height.saturating_sub(2)).max(1) * 8;
    span.max(1).div_ceil(levels - 1)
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
        "  with --mouse: left click places the target, right the start",
    ));
    lines.push(Line::from("  any key closes this help"));
    let r = popup(area, 66, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" keys ")),
        r,
    );
}

fn render_save(f: &mut Frame, area: Rect, input: &str) {
    let r = popup(area, 60, 5);
    f.render_widget(Clear, r);
    let p = Paragraph::new(vec![
        Line::from(vec![
            Span::raw("name: "),
            Span::styled(
                format!("{input}_"),
                Style::new().add_modifier(Modifier::BOLD),
            ),
        ]),
        Line::from(""),
        Line::from(Span::styled(
            "Enter saves to policies/NAME, Esc cancels",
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

fn render_load(f: &mut Frame, area: Rect, items: &[String], selected: usize) {
    let h = (items.len() as u16 + 4).min(area.height.saturating_sub(2));
    let r = popup(area, 50, h);
    f.render_widget(Clear, r);
    let visible = usize::from(h.saturating_sub(4)).max(1);
    let first = selected.saturating_sub(visible - 1);
    let mut lines: Vec<Line> = items
        .iter()
        .enumerate()
        .skip(first)
        .take(visible)
        .map(|(i, n)| {
            if i == selected {
                Line::from(Span::styled(
                    format!("> {n}"),
                    Style::new().add_modifier(Modifier::REVERSED),
                ))
            } else {
                Line::from(format!("  {n}"))
            }
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::from(Span::styled(
        "↑/↓ choose, Enter loads, Esc cancels",
        Style::new().add_modifier(Modifier::DIM),
    )));
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" load policy ")),
        r,
    );
}
