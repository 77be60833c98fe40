//! Layout on ratatui's TestBackend: a full 120 x 40 screen (training on Env-2, with help and
//! without), and the too-small message. Snapshots live in tests/snapshots/.

use navtui::map::Map;
use navtui::sim::Event;
use navtui::ui::app::{App, Msg, Overlay};
use navtui::ui::view;
use navtui::worker::{Mode, Snapshot, Speed, TrainView};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::path::PathBuf;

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
        last_outcomes: vec![
            Event::Reach,
            Event::Collision,
            Event::Reach,
            Event::Timeout,
            Event::Reach,
        ],
        ratios: [0.62, 0.3, 0.08],
        window: 100,
        steps_per_second: 1480.0,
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
            critic_loss: Some(0.00412),
            mean_q: Some(0.325),
            max_q: Some(1.204),
            replay_len: 7000,
            replay_capacity: 7000,
            updates: 187_654,
        }),
        returns: (0..100)
            .map(|i| (f64::from(i) * 0.3).sin() * 3.0 + f64::from(i) * 0.05)
            .collect(),
        success_curve: (0..100).map(|i| f64::from(i) / 160.0).collect(),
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
        "62%",
        "0.213",
        "7000/7000",
        "RCRTR",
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
                .any(|r| r.matches('%').count() >= 3 && r.contains("62%")),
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
fn charts_end_with_the_newest_episode_and_draw_zero() {
    let mut s = snapshot();
    // 150 episodes: all successes but the newest, a 0 %.
    s.success_curve = (0..150).map(|i| if i == 149 { 0.0 } else { 1.0 }).collect();
    let mut a = app();
    a.update(Msg::Snapshot(Box::new(s)));
    let t = draw(&a, 120, 40);
    let text = format!("{}", t.backend());
    let rows: Vec<&str> = text.lines().collect();
    // The success chart's bottom row: the last row above its lower border.
    let title = rows
        .iter()
        .position(|r| r.contains("success, rolling"))
        .unwrap();
    let bottom = rows[title + 1..]
        .iter()
        .position(|r| r.contains('└'))
        .map(|i| rows[title + i])
        .unwrap();
    let chart: Vec<char> = bottom.chars().collect();
    let right = chart.iter().rposition(|c| *c == '│').unwrap();
    assert_eq!(
        chart[right - 1],
        '▁',
        "the newest (0 %) is drawn, at the right edge: {bottom}"
    );
    assert_eq!(chart[right - 2], '█', "{bottom}");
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
