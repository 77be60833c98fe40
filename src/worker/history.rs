//! What the panel's numbers and the charts show of finished episodes: one track per mode,
//! cut into segments where the map or the driver changes, so that no number pools two maps
//! (or a training run with an evaluation).

use crate::sim::Event;
use std::collections::VecDeque;

/// Episodes a segment's rolling numbers cover.
pub const WINDOW: usize = 100;
/// Episodes a track keeps for its charts (wider than any chart's dots).
pub const KEPT: usize = 400;

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Its place on the charts' episode axis: the run's episode number while training, the
    /// count of evaluated episodes in eval mode.
    pub x: u64,
    pub ret: f64,
    pub event: Event,
    pub steps: u32,
    /// Success over its segment's last [`WINDOW`] episodes, this one included.
    pub success: f64,
    pub segment: u32,
}

/// A stretch of episodes on one map with one driver.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub id: u32,
    pub label: String,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// Oldest first, at most [`KEPT`].
    pub points: VecDeque<Point>,
    /// The segments that kept points belong to, and the current one, oldest first.
    pub segments: Vec<Segment>,
    count: u64,
}

impl Track {
    /// The current segment's label; empty before the first [`Track::enter`].
    pub fn label(&self) -> &str {
        self.segments.last().map_or("", |s| s.label.as_str())
    }

    /// Continues the current segment if its label is `label`, else starts a new one.
    pub fn enter(&mut self, label: &str) {
        if self.segments.last().is_none_or(|s| s.label != label) {
            self.restart(label);
        }
    }

    /// Starts a new segment even under the same label (a different policy on the same map).
    pub fn restart(&mut self, label: &str) {
        let id = self.segments.last().map_or(0, |s| s.id + 1);
        self.segments.push(Segment {
            id,
            label: label.to_string(),
        });
        self.prune();
    }

    /// Episodes pushed so far, kept or not.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Records a finished episode in the current segment.
    pub fn push(&mut self, x: u64, ret: f64, event: Event, steps: u32) {
        if self.segments.is_empty() {
            self.restart("");
        }
        let segment = self.segments.last().expect("entered").id;
        let reach = |e: Event| usize::from(e == Event::Reach);
        let (n, reached) = self
            .current()
            .take(WINDOW - 1)
            .fold((1, reach(event)), |(n, r), p| (n + 1, r + reach(p.event)));
        self.points.push_back(Point {
            x,
            ret,
            event,
            steps,
            success: reached as f64 / n as f64,
            segment,
        });
        self.count += 1;
        if self.points.len() > KEPT {
            self.points.pop_front();
        }
        self.prune();
    }

    /// The current segment's episodes, newest first.
    pub fn current(&self) -> impl Iterator<Item = &Point> {
        let id = self.segments.last().map(|s| s.id);
        self.points
            .iter()
            .rev()
            .take_while(move |p| Some(p.segment) == id)
    }

    /// The current segment's last [`WINDOW`] episodes: how many, and their success, collision
    /// and timeout shares.
    pub fn ratios(&self) -> (usize, [f64; 3]) {
        let mut counts = [0usize; 3];
        let mut n = 0;
        for p in self.current().take(WINDOW) {
            n += 1;
            match p.event {
                Event::Reach => counts[0] += 1,
                Event::Collision => counts[1] += 1,
                Event::Timeout => counts[2] += 1,
                Event::None => {}
            }
        }
        (n, counts.map(|c| c as f64 / n.max(1) as f64))
    }

    fn prune(&mut self) {
        let oldest = self.points.front().map(|p| p.segment);
        let keep_from = self
            .segments
            .iter()
            .position(|s| Some(s.id) == oldest)
            .unwrap_or(self.segments.len().saturating_sub(1));
        self.segments.drain(..keep_from);
    }
}

/// A map's segment label: generated maps count as their generator (`gen:mixed#17` is
/// `gen:mixed`), so a stage of generated maps is one stretch.
pub fn map_label(name: &str) -> &str {
    name.split('#').next().unwrap_or(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_keep_maps_apart() {
        let mut t = Track::default();
        t.enter("Env-1");
        for x in 1..=4 {
            t.push(x, 1.0, Event::Reach, 80);
        }
        t.enter("Env-1");
        t.push(5, -1.0, Event::Collision, 30);
        assert_eq!(t.ratios(), (5, [0.8, 0.2, 0.0]));
        t.enter("Env-2");
        // A new map starts with no numbers of its own.
        assert_eq!(t.ratios().0, 0);
        t.push(6, -1.0, Event::Timeout, 500);
        assert_eq!(t.ratios(), (1, [0.0, 0.0, 1.0]));
        let last = t.points.back().unwrap();
        assert_eq!((last.success, last.segment), (0.0, 1));
        assert_eq!(t.points[4].success, 0.8);
        assert_eq!(t.segments.len(), 2);
        // The same map with another driver is a new stretch too.
        t.restart("Env-2");
        assert_eq!(t.ratios().0, 0);
        assert_eq!(t.label(), "Env-2");
    }

    #[test]
    fn the_window_and_the_memory_are_bounded() {
        let mut t = Track::default();
        t.enter("a");
        for x in 0..(KEPT as u64 + 50) {
            let e = if x % 4 == 0 {
                Event::Reach
            } else {
                Event::Collision
            };
            t.push(x, 0.0, e, 1);
        }
        assert_eq!(t.points.len(), KEPT);
        assert_eq!(t.count(), KEPT as u64 + 50);
        assert_eq!(t.ratios(), (WINDOW, [0.25, 0.75, 0.0]));
        assert!((t.points.back().unwrap().success - 0.25).abs() < 1e-12);
        // Segments whose episodes all dropped out are forgotten.
        t.enter("b");
        for x in 0..KEPT as u64 {
            t.push(x, 0.0, Event::Reach, 1);
        }
        assert_eq!(t.segments.len(), 1);
        assert_eq!(t.label(), "b");
    }

    #[test]
    fn generated_maps_are_their_generator() {
        assert_eq!(map_label("gen:mixed#17"), "gen:mixed");
        assert_eq!(map_label("Env-2"), "Env-2");
    }
}
