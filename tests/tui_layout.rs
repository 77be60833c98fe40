//! Layout on ratatui's TestBackend: a full 120 x 40 screen (training on Env-2, with help and
//! without), and the too-small message. Snapshots live in tests/snapshots/.

use navtui::map::Map;
use navtui::sim::Event;
use navtui::ui::app::{App, Msg, Overlay};
use navtui::ui::view;
use navtui::worker::{Mode, Snapshot, Speed, Track, TrainView};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::path::PathBuf;

/// 1200 episodes on Env-1, then 34 on Env-2 (the last 400 kept): the curriculum's switch.
fn history() -> Track {
    let mut h = Track::default();
    for x in 1..=1234u64 {
        h.enter(if x <= 1200 { "Env-1" } else { "Env-2" });
        let e = match x % 8 {
            0 | 3 => Event::Collision,
            5 if x > 1200 => Event::Timeout,
            _ if x > 1220 && x % 2 == 0 => Event::Collision,
            _ => Event::Reach,
        };
        let ret = (x as f64 * 0.3).sin() * 3.0 + (x % 100) as f64 * 0.05;
        h.push(x, ret, e, 40 + (x % 50) as u32);
    }
    h
}

fn snapshot() -> Snapshot {
    let map = Map::resolve("env2").unwrap();
    let pose = [420.0, 230.0, 0.6];
    let beams = (0..20)
        .map(|i| {
            let a =
                pose[2] - std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(i) / 19.0;
            let r = 60.0 + 4.0 * f64::from(i);
            [pose[0] + r * a.cos(), pose[1] + r * a.sin()]
        })
        .collect();
    let trail = (0..30)
        .map(|i| [300.0 + 4.0 * f64::from(i), 160.0 + 2.3 * f64::from(i)])
        .collect();
    Snapshot {
        mode: Mode::Train,
        paused: true,
        speed: Speed::X10,
        map_name: map.name.clone(),
        map_size: map.size,
        obstacles: map.obstacles.clone(),
        pose,
        agent_size: [20.0, 10.0],
        start: [300.0, 160.0, 0.4],
        target: [640.0, 420.0],
        reach_radius: 20.0,
        beams,
        trail,
        old_trails: vec![
            (0..40)
                .map(|i| [100.0 + 3.0 * f64::from(i), 700.0 - 5.0 * f64::from(i)])
                .collect(),
        ],
        controller: "DDPG hierarchical actor".into(),
        episode: 1234,
        step: 31,
        ret: 1.234,
        steps_per_second: Some(1480.0),
        train: Some(TrainView {
            run: "DDPG hierarchical, 2 stages".into(),
            stage: 1,
            stages: 2,
            stage_map: "Env-2".into(),
            episode: 1234,
            episodes: 2000,
            last_selection: Some((1000, 0.71, "Env-2".into())),
            done: None,
            sigma: 0.213,
            demo: false,
            critic_loss: Some(0.00412),
            mean_q: Some(0.325),
            max_q: Some(1.204),
            replay_len: 7000,
            replay_capacity: 7000,
            updates: 187_654,
        }),
        history: history(),
        field: None,
    }
}

fn app() -> App {
    let mut a = App::new(PathBuf::from("policies"), false, false);
    a.clock = || "20261212-0600".to_string();
    a.update(Msg::Resize(120, 40));
    a.update(Msg::Snapshot(Box::new(snapshot())));
    a
}

fn draw(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| view::render(f, app)).unwrap();
    t
}

#[test]
fn full_screen_120x40() {
    let t = draw(&app(), 120, 40);
    insta::assert_snapshot!(t.backend());
}

#[test]
fn help_overlay_120x40() {
    let mut a = app();
    a.overlay = Overlay::Help;
    insta::assert_snapshot!(draw(&a, 120, 40).backend());
    // The smallest screen holds the whole help, its last line included.
    let text = format!("{}", draw(&a, 80, 24).backend());
    assert!(text.contains("any key closes this help"), "{text}");
    assert!(text.contains("R reach, C collision, T timeout"), "{text}");
    // No line is cut: the box is as wide as its widest line.
    for (w, h) in [(80, 24), (120, 40)] {
        let text = format!("{}", draw(&a, w, h).backend());
        assert!(text.contains("trail o, earlier ·"), "{w}x{h}:\n{text}");
        assert!(text.contains("then off"), "{w}x{h}:\n{text}");
    }
}

#[test]
fn too_small_says_so() {
    let t = draw(&app(), 60, 15);
    let text = format!("{}", t.backend());
    assert!(text.contains("Enlarge the terminal"), "{text}");
    insta::assert_snapshot!(t.backend());
}

#[test]
fn screen_shows_the_numbers_of_the_snapshot() {
    let text = format!("{}", draw(&app(), 120, 40).backend());
    for want in [
        "Env-2",
        "train",
        "paused",
        "10x",
        "1234",
        "50%",
        "0.213",
        "7000/7000",
        "RCCCTCRCRC",
        "T",
        "S",
    ] {
        assert!(text.contains(want), "missing {want:?}");
    }
    // The map stays square (twice as many columns as rows) at any size.
    for (w, h) in [(120u16, 40u16), (200, 40), (100, 60)] {
        let a = view::layout(ratatui::layout::Rect::new(0, 0, w, h));
        assert_eq!(a.map_inner.width, 2 * a.map_inner.height, "{w}x{h}");
        assert!(a.panel.width >= 40, "{w}x{h}");
    }
}

#[test]
fn overwrite_question_names_the_policy_and_the_keys() {
    let mut a = app();
    a.overlay = Overlay::ConfirmOverwrite {
        name: "exp4".into(),
    };
    let text = format!("{}", draw(&a, 120, 40).backend());
    assert!(
        text.contains("policies/exp4 exists. Overwrite it?"),
        "{text}"
    );
    assert!(text.contains("y overwrites"), "{text}");
}

#[test]
fn small_screens_keep_the_legend_and_the_stats_whole() {
    for (w, h) in [(80u16, 24u16), (100, 30)] {
        let t = draw(&app(), w, h);
        let text = format!("{}", t.backend());
        let rows: Vec<&str> = text.lines().collect();
        let legend = rows[rows.len() - 1];
        for key in ["q", "?", "spc", "1-5", "+/-", "e", "s", "l"] {
            assert!(
                legend.contains(key),
                "{w}x{h}: legend {legend:?} lacks {key}"
            );
        }
        // The success, collision and timeout shares all keep their `%`.
        assert!(
            rows.iter()
                .any(|r| r.matches('%').count() >= 3 && r.contains("50%")),
            "{w}x{h}: stats cut:\n{text}"
        );
        assert!(text.contains("steps/s  —"), "{w}x{h}: paused shows no rate");
        match w {
            80 => insta::assert_snapshot!("full_screen_80x24", t.backend()),
            _ => insta::assert_snapshot!("full_screen_100x30", t.backend()),
        }
    }
}

#[test]
fn four_quick_presses_move_the_speed_four_steps_and_messages_expire() {
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    use navtui::worker::{Command, Report, Speed};
    let mut a = app();
    let mut s = snapshot();
    s.speed = Speed::RealTime;
    let mut a2 = App::new(PathBuf::from("policies"), false, false);
    a2.update(Msg::Snapshot(Box::new(s.clone())));
    // Four presses in one batch, no snapshot between them.
    let plus = || Msg::Key(KeyEvent::new(KeyCode::Char('+'), KeyModifiers::NONE));
    let sent: Vec<Command> = (0..4).flat_map(|_| a2.update(plus())).collect();
    let mut want = Speed::RealTime;
    let steps: Vec<Command> = (0..4)
        .map(|_| {
            want = want.faster();
            Command::SetSpeed(want)
        })
        .collect();
    assert_eq!(sent, steps);
    // A snapshot still showing the old speed does not undo them.
    a2.update(Msg::Snapshot(Box::new(s)));
    assert_eq!(a2.speed, Some(want));
    // Status messages expire: information after 5 s, errors after 10.
    let now = std::time::Instant::now();
    a.update(Msg::Report(Report::Info("saved x".into())));
    assert!(!a.expire_message(now + std::time::Duration::from_secs(4)));
    assert!(a.expire_message(now + std::time::Duration::from_secs(6)));
    assert!(a.message.is_none());
    a.update(Msg::Report(Report::Error("bad".into())));
    assert!(!a.expire_message(now + std::time::Duration::from_secs(8)));
    assert!(a.expire_message(now + std::time::Duration::from_secs(11)));
}

#[test]
fn charts_end_with_the_newest_episode_and_mark_the_map_change() {
    let mut s = snapshot();
    // 149 successes on Env-1, then Env-2's first episode, a collision: its own 0 %.
    let mut h = Track::default();
    h.enter("Env-1");
    for x in 1..150 {
        h.push(x, 1.0, Event::Reach, 60);
    }
    h.enter("Env-2");
    h.push(150, -1.0, Event::Collision, 12);
    s.history = h;
    let mut a = app();
    a.color = true;
    a.update(Msg::Snapshot(Box::new(s)));
    let t = draw(&a, 120, 40);
    let text = format!("{}", t.backend());
    assert!(text.contains("success %, last 100 · Env-2"), "{text}");
    assert!(text.contains("last 1   success 0%  coll 100%"), "{text}");
    assert!(text.contains("ended    collision at step 12"), "{text}");
    let rows: Vec<&str> = text.lines().collect();
    let title = rows.iter().position(|r| r.contains("success %")).unwrap();
    // Under the plot: the axis, then its labels, the newest episode at the right.
    let labels = title
        + rows[title..]
            .iter()
            .position(|r| r.contains("ep "))
            .unwrap();
    assert!(
        rows[labels]
            .trim_end_matches(['"', '│'])
            .trim_end()
            .ends_with("150"),
        "{}",
        rows[labels]
    );
    let plot: Vec<char> = rows[labels - 2].chars().collect();
    let right = plot.iter().rposition(|c| *c == '│').unwrap();
    assert!(
        ('\u{2801}'..='\u{28ff}').contains(&plot[right - 1]),
        "the newest (0 %) is drawn at the right edge's bottom: {}",
        rows[labels - 2]
    );
    // The map change: a grey rule across the plot's rows, just before the newest episode.
    let buf = t.backend().buffer();
    let rule_rows = (title as u16 + 1..labels as u16 - 1)
        .filter(|&y| {
            (0..120).any(|x| {
                let c = &buf[(x, y)];
                c.fg == ratatui::style::Color::DarkGray && c.symbol() != " "
            })
        })
        .count();
    assert!(rule_rows >= 3, "{rule_rows} rows of the rule");
}

#[test]
fn the_field_overlay_draws_the_networks_view() {
    use navtui::worker::{Field, FieldKind};
    for kind in [FieldKind::Steering, FieldKind::Value] {
        let mut s = snapshot();
        // 16 x 16 cells: steering sweeps from hard left (bottom) to hard right (top), a
        // blocked cell at the origin.
        let values = (0..256)
            .map(|k| (k > 0).then(|| 1.0 - 2.0 * (k / 16) as f32 / 15.0))
            .collect();
        s.field = Some(Field {
            kind,
            nx: 16,
            ny: 16,
            values,
        });
        let mut a = app();
        a.update(Msg::Snapshot(Box::new(s)));
        let t = draw(&a, 120, 40);
        let text = format!("{}", t.backend());
        match kind {
            FieldKind::Value => {
                assert!(text.contains("field: Q(s, μ(s))"));
                for g in ["░", "▒", "▓", "█"] {
                    assert!(text.contains(g), "{g}");
                }
            }
            _ => {
                assert!(text.contains("field: steering"));
                for g in ["L", "l", "·", "r", "R"] {
                    assert!(text.contains(g), "{g}");
                }
                insta::assert_snapshot!("field_overlay_120x40", t.backend());
            }
        }
    }
}

/// The cell a canvas label landed on: the one holding `glyph` inside the map block.
fn label_cell(t: &Terminal<TestBackend>, glyph: &str) -> ratatui::buffer::Cell {
    let buf = t.backend().buffer();
    let a = view::layout(*buf.area());
    let inner = a.map_inner;
    (inner.y..inner.bottom())
        .flat_map(|y| (inner.x..inner.right()).map(move |x| (x, y)))
        .map(|p| buf[p].clone())
        .find(|c| c.symbol() == glyph)
        .unwrap_or_else(|| panic!("no {glyph} on the map"))
}

#[test]
fn every_marker_keeps_the_labels_readable_and_the_target_square_drawn() {
    use ratatui::style::{Color, Modifier};
    use ratatui::symbols::Marker;
    for color in [true, false] {
        for marker in [Marker::Braille, Marker::HalfBlock, Marker::Block] {
            let mut a = app();
            a.color = color;
            a.marker = marker;
            let t = draw(&a, 120, 40);
            for g in ["T", "S"] {
                let c = label_cell(&t, g);
                if color {
                    // A dark letter on its colour: readable whatever the marker painted.
                    assert_eq!(c.fg, Color::Black, "{marker:?} {g}");
                    assert_ne!(c.bg, Color::Black, "{marker:?} {g}");
                    assert_ne!(c.bg, Color::Reset, "{marker:?} {g}");
                } else {
                    assert!(c.modifier.contains(Modifier::REVERSED), "{marker:?} {g}");
                }
            }
            // The reach square shows around the T, even a cell a dot (Block).
            let text = format!("{}", t.backend());
            let row = text
                .lines()
                .find(|r| r.contains('T') && r.contains("││"))
                .unwrap();
            let chars: Vec<char> = row.chars().collect();
            let i = chars.iter().position(|c| *c == 'T').unwrap();
            assert!(
                chars[i + 1] != ' ' || chars[i - 1] != ' ',
                "{marker:?}: no square beside T: {row}"
            );
            if color {
                let name = format!("map_{marker:?}_120x40").to_lowercase();
                insta::assert_snapshot!(name, t.backend());
            }
        }
    }
}

#[test]
fn obstacles_stay_whole_under_beams_and_trails() {
    let bare = {
        let mut s = snapshot();
        s.beams.clear();
        s.trail.clear();
        s.old_trails.clear();
        s
    };
    let mut s = snapshot();
    // Beams that run across the Env-2 blocks, and a trail through one.
    s.beams = (0..20)
        .map(|i| [60.0 + 36.0 * f64::from(i), 780.0 - 30.0 * f64::from(i)])
        .collect();
    s.trail = (0..200).map(|i| [4.0 * f64::from(i), 400.0]).collect();
    let render = |s: Snapshot| {
        let mut a = app();
        a.update(Msg::Snapshot(Box::new(s)));
        draw(&a, 120, 40)
    };
    let (plain, busy) = (render(bare), render(s));
    let (p, b) = (plain.backend().buffer(), busy.backend().buffer());
    let inner = view::layout(*p.area()).map_inner;
    let mut solid = 0;
    for y in inner.y..inner.bottom() {
        for x in inner.x..inner.right() {
            if p[(x, y)].symbol() == "⣿" {
                solid += 1;
                assert_eq!(b[(x, y)].symbol(), "⣿", "obstacle cell ({x}, {y}) lost");
            }
        }
    }
    assert!(solid > 100, "{solid} solid cells");
}

#[test]
fn without_colours_agent_beams_and_trails_differ_by_glyph() {
    let mut a = app();
    a.color = false;
    let text = format!("{}", draw(&a, 120, 40).backend());
    let map: String = text
        .lines()
        .map(|r| r.chars().take(74).collect::<String>())
        .collect();
    for g in ['@', 'o', '·'] {
        assert!(map.contains(g), "no {g} on the map:\n{text}");
    }
    // The map's key says which is which.
    assert!(text.contains("@ agent") && text.contains("o trail (· earlier)"));
}

#[test]
fn the_load_list_says_what_each_policy_is() {
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let mut a = app();
    a.update(Msg::Key(KeyEvent::new(
        KeyCode::Char('l'),
        KeyModifiers::NONE,
    )));
    let text = format!("{}", draw(&a, 120, 40).backend());
    let row = |name: &str| {
        text.lines()
            .find(|r| r.contains(&format!(" {name} ")) && r.contains(" ep"))
            .unwrap_or_else(|| panic!("no {name} row:\n{text}"))
            .to_string()
    };
    // The shipped recipe actor, and a paper-recipe one, read from their metadata.
    let d = row("default");
    assert!(
        d.contains("hierarchical, ") && d.contains(" ep, egocentric, "),
        "{d}"
    );
    // Its selection score on the map (or maps) its metadata names.
    let meta: toml::Table = std::fs::read_to_string("policies/default.toml")
        .unwrap()
        .parse()
        .unwrap();
    let map = meta["evaluation"]["map"].as_str().unwrap();
    assert!(d.contains(&format!("% {map}")), "{d}");
    let e = row("exp4");
    assert!(
        e.contains("hierarchical, ") && !e.contains("egocentric"),
        "{e}"
    );
}

#[test]
fn the_save_field_scrolls_to_the_cursor() {
    let mut a = app();
    let long = format!("{}END", "x".repeat(70));
    a.overlay = Overlay::Save { input: long.into() };
    let text = format!("{}", draw(&a, 120, 40).backend());
    let row = text.lines().find(|r| r.contains("name: ")).unwrap();
    assert!(
        row.contains("name: …xxx") && row.contains("xxxEND_│"),
        "{row}"
    );
}

#[test]
fn the_rate_reads_a_dash_when_paused_and_an_ellipsis_while_it_is_measured() {
    for (paused, rate, shown) in [
        (true, Some(1480.0), "steps/s  —"),
        (false, None, "steps/s  …"),
        (false, Some(1480.0), "steps/s  1480"),
    ] {
        let mut s = snapshot();
        s.paused = paused;
        s.steps_per_second = rate;
        let mut a = app();
        a.update(Msg::Snapshot(Box::new(s)));
        let text = format!("{}", draw(&a, 120, 40).backend());
        assert!(text.contains(shown), "{paused} {rate:?}:\n{text}");
    }
}

#[test]
fn the_save_field_shows_its_cursor_where_the_keys_moved_it() {
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    use ratatui::style::Modifier;
    let mut a = app();
    a.overlay = Overlay::Save {
        input: format!("START{}END", "x".repeat(52)).into(),
    };
    // Home, then three to the right: the cursor is on the `R`, the field scrolled to the start.
    for code in [
        KeyCode::Home,
        KeyCode::Right,
        KeyCode::Right,
        KeyCode::Right,
    ] {
        a.update(Msg::Key(KeyEvent::new(code, KeyModifiers::NONE)));
    }
    let t = draw(&a, 120, 40);
    let buf = t.backend().buffer();
    let text = format!("{}", t.backend());
    let (y, row) = text
        .lines()
        .enumerate()
        .find(|(_, r)| r.contains("name: "))
        .unwrap();
    assert!(row.contains("name: START") && row.contains("xx…│"), "{row}");
    let reversed: Vec<&str> = (0..buf.area.width)
        .map(|x| &buf[(x, y as u16)])
        .filter(|c| c.modifier.contains(Modifier::REVERSED))
        .map(|c| c.symbol())
        .collect();
    assert_eq!(reversed, ["R"], "{row}");
    // Typed there, the character goes in before the cursor; past 64 bytes nothing more does.
    for c in ['-', '+', '+', '+', '+', '+'] {
        a.update(Msg::Key(KeyEvent::new(
            KeyCode::Char(c),
            KeyModifiers::NONE,
        )));
    }
    let text = format!("{}", draw(&a, 120, 40).backend());
    assert!(text.contains("name: STA-+++RT"), "{text}");
}

#[test]
fn a_switched_to_map_shows_its_rule_before_its_first_episode_ends() {
    let mut s = snapshot();
    let mut h = Track::default();
    h.enter("Env-1");
    for x in 1..=20 {
        h.push(x, 1.0, Event::Reach, 60);
    }
    // Switched, nothing finished on Env-2 yet.
    h.enter("Env-2");
    s.history = h;
    let mut a = app();
    a.color = true;
    a.update(Msg::Snapshot(Box::new(s)));
    for (w, hgt) in [(120u16, 40u16), (80, 24)] {
        let t = draw(&a, w, hgt);
        let buf = t.backend().buffer();
        let panel = view::layout(*buf.area()).panel;
        // The rule: grey cells at the charts' right edge, even where a chart is one row tall.
        let grey_at_right = (panel.y..panel.bottom())
            .filter(|&y| {
                let c = &buf[(panel.right() - 2, y)];
                c.fg == ratatui::style::Color::DarkGray && c.symbol() != " "
            })
            .count();
        assert!(
            grey_at_right >= 2,
            "{w}x{hgt}: {grey_at_right}\n{}",
            t.backend()
        );
    }
}

#[test]
fn one_episode_is_drawn_at_the_right_edge() {
    let mut s = snapshot();
    let mut h = Track::default();
    h.enter("Env-2");
    h.push(1, 0.5, Event::Reach, 60);
    s.history = h;
    let mut a = app();
    a.update(Msg::Snapshot(Box::new(s)));
    let t = draw(&a, 120, 40);
    let text = format!("{}", t.backend());
    let rows: Vec<&str> = text.lines().collect();
    let title = rows.iter().position(|r| r.contains("success %")).unwrap();
    let top: Vec<char> = rows[title + 1].chars().collect();
    let right = top.iter().rposition(|c| *c == '│').unwrap();
    assert!(
        ('\u{2801}'..='\u{28ff}').contains(&top[right - 1]),
        "100 % at the top right: {}",
        rows[title + 1]
    );
}

#[test]
fn without_colours_beams_never_take_the_obstacles_glyphs() {
    use ratatui::symbols::Marker;
    for marker in [Marker::HalfBlock, Marker::Block] {
        let mut a = app();
        a.color = false;
        a.marker = marker;
        let mut s = snapshot();
        s.obstacles.clear();
        s.trail.clear();
        s.old_trails.clear();
        a.update(Msg::Snapshot(Box::new(s)));
        let text = format!("{}", draw(&a, 120, 40).backend());
        let map: String = text
            .lines()
            .map(|r| r.chars().skip(1).take(72).collect::<String>())
            .collect();
        // No obstacles: every block glyph left would be a beam (or a square) drawn as one.
        for g in ['█', '▀', '▄'] {
            assert!(!map.contains(g), "{marker:?}: {g} on an empty map:\n{text}");
        }
        assert!(map.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c)));
    }
}

#[test]
fn the_stage_line_names_generators_and_maps_off_the_schedule() {
    let mut s = snapshot();
    let t = s.train.as_mut().unwrap();
    t.stage = 2;
    t.stages = 3;
    t.stage_map = "gen:mixed#4979012044563585962".into();
    s.map_name = "gen:mixed#4979012044563585962".into();
    let mut a = app();
    a.update(Msg::Snapshot(Box::new(s.clone())));
    for (w, h, want) in [
        (120u16, 40u16, "stage    3/3 gen:mixed   episode 1234/2000"),
        (80, 24, "stage 3/3 gen:mixed   ep 1234/2000"),
    ] {
        let text = format!("{}", draw(&a, w, h).backend());
        assert!(text.contains(want), "{w}x{h}:\n{text}");
    }
    // A map key while training: an extra stage outside the schedule's count.
    let t = s.train.as_mut().unwrap();
    t.stage = 3;
    t.stage_map = "Env-3".into();
    a.update(Msg::Snapshot(Box::new(s)));
    let text = format!("{}", draw(&a, 120, 40).backend());
    assert!(
        text.contains("stage    off schedule: Env-3  ep 1234/2000"),
        "{text}"
    );
    assert!(!text.contains("4/3"), "{text}");
}

#[test]
fn a_demonstration_says_the_planner_drives_in_place_of_the_noise() {
    let mut s = snapshot();
    s.controller = "planner (demonstration)".into();
    let t = s.train.as_mut().unwrap();
    t.demo = true;
    let mut a = app();
    a.update(Msg::Snapshot(Box::new(s)));
    for (w, h) in [(120u16, 40u16), (80, 24)] {
        let text = format!("{}", draw(&a, w, h).backend());
        assert!(
            text.contains("planner demo   updates 187654"),
            "{w}x{h}:\n{text}"
        );
        assert!(!text.contains("0.213"), "{w}x{h}:\n{text}");
    }
}
