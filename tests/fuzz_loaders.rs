//! Property tests of the loaders on hostile input: random map documents, and random or
//! mutated bytes as policy and checkpoint files. Each load gives an error or a valid value,
//! never a panic, and no single allocation exceeds the budget (a counting global allocator
//! records the largest one, as tests/no_alloc.rs counts them).

use navtui::map::Map;
use navtui::sim::{Drawer, SimConfig};
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Largest;
static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Largest = Largest;

/// The largest single allocation a load of a small file may make: the drawer's grid at its
/// cell budget is 16 M cells; a few bytes each.
const BUDGET: usize = 256 << 20;

/// The tests share the allocator's record: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn within_budget<T>(f: impl FnOnce() -> T) -> T {
    LARGEST.store(0, Ordering::Relaxed);
    let out = f();
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(largest <= BUDGET, "an allocation of {largest} bytes");
    out
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        80 => (0f64..800.0).prop_map(|v| format!("{v:.1}")),
        1 => (-1e3f64..0.0).prop_map(|v| format!("{v}")),
        1 => Just("1e300".to_string()),
        1 => Just("nan".to_string()),
        1 => Just("inf".to_string()),
        1 => Just("18446744073709551615".to_string()),
        1 => Just("\"7\"".to_string()),
        1 => (0u64..2_000_000).prop_map(|v| v.to_string()),
    ]
}

fn obstacle() -> impl Strategy<Value = String> {
    (
        prop_oneof![4 => Just("rect"), 4 => Just("circle"), 1 => Just("triangle")],
        proptest::collection::vec(number(), 6),
        // Usually complete; sometimes a field dropped or one of the other shape's added.
        prop_oneof![6 => Just(None), 1 => Just(Some(0usize)), 1 => Just(Some(1usize))],
    )
        .prop_map(|(shape, v, change)| {
            let mut fields: Vec<&str> = match shape {
                "circle" => vec!["x", "y", "r"],
                _ => vec!["x", "y", "w", "h", "angle"],
            };
            match change {
                Some(0) => {
                    fields.pop();
                }
                Some(_) => fields.push(if shape == "circle" { "w" } else { "r" }),
                None => {}
            }
            let mut s = format!("[[obstacle]]\nshape = \"{shape}\"\n");
            for (k, v) in fields.iter().zip(&v) {
                s += &format!("{k} = {v}\n");
            }
            s
        })
}

fn map_document() -> impl Strategy<Value = String> {
    (
        prop_oneof![8 => Just("m".to_string()), 1 => Just("".to_string()), 2 => "[ -~\\t\\u{1b}]{0,12}"],
        proptest::option::weighted(0.5, prop_oneof![
            6 => (number(), number()).prop_map(|(a, b)| vec![a, b]),
            1 => proptest::collection::vec(number(), 0..4),
        ]),
        proptest::collection::vec(obstacle(), 0..12),
        proptest::option::weighted(0.3, (number(), number())),
    )
        .prop_map(|(name, size, obstacles, random)| {
            let mut s = format!("name = {}\n", toml::Value::String(name));
            if let Some(v) = size {
                s += &format!("size = [{}]\n", v.join(", "));
            }
            for o in obstacles {
                s += &o;
            }
            if let Some((c, z)) = random {
                s += &format!("[random]\ncount = {c}\nsize = {z}\n");
            }
            s
        })
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("navtui-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A real tiny run's policy and checkpoint files, to mutate.
fn real_files() -> &'static (Vec<u8>, String, Vec<u8>) {
    static FILES: std::sync::OnceLock<(Vec<u8>, String, Vec<u8>)> = std::sync::OnceLock::new();
    FILES.get_or_init(|| {
        let dir = tmp("real");
        let cfg = dir.join("c.toml");
        std::fs::write(
            &cfg,
            "[train]\nselect_every = 0\ncheckpoint_every = 0\nepisodes = 2\n[train.ddpg]\nreplay_capacity = 64\n[train.net]\nobstacle = [4]\ngoal = [4]\ntrunk = [4]\ncritic = [8]\n",
        )
        .unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_navtui"))
            .args(["train", "--no-ui", "--force", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(dir.join("r"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (
            std::fs::read(dir.join("r.safetensors")).unwrap(),
            std::fs::read_to_string(dir.join("r.toml")).unwrap(),
            std::fs::read(dir.join("r.ckpt.safetensors")).unwrap(),
        )
    })
}

/// `bytes` with `edits` (position as a fraction of the length, new byte) applied.
fn mutate(bytes: &[u8], edits: &[(f64, u8)]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for &(at, v) in edits {
        let i = ((at * b.len() as f64) as usize).min(b.len().saturating_sub(1));
        if let Some(x) = b.get_mut(i) {
            *x = v;
        }
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        rng_seed: proptest::test_runner::RngSeed::Fixed(17),
        ..ProptestConfig::default()
    })]

    #[test]
    fn map_documents_parse_or_fail_within_budget(doc in map_document()) {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        within_budget(|| {
            if let Ok(m) = Map::parse(&doc, "fuzz.toml") {
                // A valid map must also be drawable or refused, within the budget.
                let _ = Drawer::new(&m, &SimConfig::default()).map(|mut d| d.eval_episode(0, 0));
            }
        });
    }

    #[test]
    fn policy_files_load_or_fail_within_budget(
        edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..4),
        meta_edits in proptest::collection::vec((0.0f64..1.0, 32u8..127), 0..2),
        header in proptest::option::weighted(0.1, any::<u64>()),
    ) {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let (weights, meta, _) = real_files();
        let dir = tmp("policy");
        let mut w = mutate(weights, &edits);
        if let (Some(h), true) = (header, w.len() >= 8) {
            w[..8].copy_from_slice(&h.to_le_bytes());
        }
        let m = String::from_utf8_lossy(&mutate(meta.as_bytes(), &meta_edits)).into_owned();
        std::fs::write(dir.join("p.safetensors"), &w).unwrap();
        std::fs::write(dir.join("p.toml"), m).unwrap();
        let path = dir.join("p.safetensors").display().to_string();
        within_budget(|| {
            let _ = navtui::policy::Policy::load(&path, &SimConfig::default());
        });
    }

    #[test]
    fn checkpoint_files_load_or_fail_within_budget(
        edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..4),
        header in proptest::option::weighted(0.1, any::<u64>()),
        random in proptest::option::weighted(0.1, proptest::collection::vec(any::<u8>(), 0..256)),
    ) {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let (_, _, ckpt) = real_files();
        let dir = tmp("ckpt");
        let mut c = match random {
            Some(r) => r,
            None => mutate(ckpt, &edits),
        };
        if let (Some(h), true) = (header, c.len() >= 8) {
            c[..8].copy_from_slice(&h.to_le_bytes());
        }
        let path = dir.join("r.ckpt.safetensors");
        std::fs::write(&path, &c).unwrap();
        within_budget(|| {
            let _ = navtui::rl::checkpoint::load(&path);
        });
    }
}
