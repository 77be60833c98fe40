//! The DDPG update at the paper's sizes (batch 32), beside the same 85 GEMM shapes run alone
//! into preallocated buffers: the ratio of the two is the update's overhead over its matrix
//! arithmetic, on any machine. Each f32 row has a bf16 (AMX) twin in the same invocation, so
//! the speed-ups are ratios measured side by side (rows skipped where AMX is missing).

use criterion::{Criterion, criterion_group, criterion_main};
use navtui::nn::aligned::Aligned;
use navtui::nn::amx::{self, pad};
use navtui::nn::gemm::{Strides, gemm, on_matrixmultiply, rm, tr};
use navtui::nn::linear::Linear;
use navtui::nn::{ActorKind, NetConfig, Precision};
use navtui::rl::ddpg::{Ddpg, DdpgConfig};
use navtui::rl::replay::Batch;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

#[derive(Clone, Copy)]
struct Shape {
    m: usize,
    k: usize,
    n: usize,
    sa: Strides,
    sb: Strides,
    /// The (m, k, n) of the same product as the bf16 mode takes it (forward as Yᵀ = W·Xᵀ,
    /// every dimension padded to 32).
    amx: (usize, usize, usize),
}

fn fwd(l: &Linear, b: usize) -> Shape {
    Shape {
        m: b,
        k: l.inp,
        n: l.out,
        sa: rm(l.inp),
        sb: tr(l.inp),
        amx: (pad(l.out), pad(l.inp), pad(b)),
    }
}
fn dw(l: &Linear, b: usize) -> Shape {
    Shape {
        m: l.out,
        k: b,
        n: l.inp,
        sa: tr(l.out),
        sb: rm(l.inp),
        amx: (pad(l.out), pad(b), pad(l.inp)),
    }
}
fn dx(l: &Linear, b: usize) -> Shape {
    Shape {
        m: b,
        k: l.out,
        n: l.inp,
        sa: rm(l.out),
        sb: rm(l.inp),
        amx: (pad(b), pad(l.out), pad(l.inp)),
    }
}

/// The products one update performs, in its order (see `rl/ddpg.rs`).
fn update_shapes(d: &Ddpg, b: usize) -> Vec<Shape> {
    let (mods, trunk) = (d.actor.modules.as_ref().unwrap(), &d.actor.trunk.layers);
    let actor: Vec<&Linear> = mods
        .0
        .layers
        .iter()
        .chain(&mods.1.layers)
        .chain(trunk)
        .collect();
    let critic: Vec<&Linear> = d.critic.trunk.layers.iter().collect();
    let mut s = Vec::new();
    for _ in 0..2 {
        s.extend(actor.iter().map(|l| fwd(l, b))); // target actor, then online actor
        s.extend(critic.iter().map(|l| fwd(l, b))); // target critic, then critic on μ(s)
    }
    s.extend(critic.iter().map(|l| fwd(l, b))); // critic on (s, a)
    s.extend(critic.iter().map(|l| dw(l, b))); // critic weights
    s.extend(critic.iter().skip(1).map(|l| dx(l, b)));
    s.extend(critic.iter().map(|l| dx(l, b))); // dQ/da, down to the input
    s.extend(actor.iter().map(|l| dw(l, b)));
    s.extend(trunk.iter().map(|l| dx(l, b))); // into the concatenation
    s.extend([&mods.0.layers[1], &mods.1.layers[1]].map(|l| dx(l, b)));
    s
}

fn paper_agent() -> (Ddpg, Batch) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let cfg = DdpgConfig::default();
    let d = Ddpg::new(
        ActorKind::Hierarchical,
        20,
        &NetConfig::default(),
        &cfg,
        &mut rng,
    );
    let mut b = Batch::new(cfg.batch, 23);
    for v in b.obs.iter_mut().chain(b.next.iter_mut()) {
        *v = rng.random_range(-1.0f32..1.0);
    }
    for i in 0..cfg.batch {
        b.act[i] = rng.random_range(-1.0f32..1.0);
        b.rew[i] = rng.random_range(-0.1f32..0.1);
        b.term[i] = if i % 8 == 0 { 1.0 } else { 0.0 };
    }
    (d, b)
}

fn bench(c: &mut Criterion) {
    let (mut d, b) = paper_agent();
    let shapes = update_shapes(&d, 32);
    assert_eq!(shapes.len(), 85);
    let flops: usize = shapes.iter().map(|s| 2 * s.m * s.k * s.n).sum();
    eprintln!(
        "update: {} GEMMs, {:.1} MFLOP",
        shapes.len(),
        flops as f64 / 1e6
    );
    let bufs: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = shapes
        .iter()
        .map(|s| {
            (
                vec![0.5; s.m * s.k],
                vec![0.25; s.k * s.n],
                vec![0.0; s.m * s.n],
            )
        })
        .collect();
    let mut bufs = bufs;
    let mut g = c.benchmark_group("ddpg");
    g.sample_size(30);
    g.bench_function("gemm_shapes_alone", |bench| {
        bench.iter(|| {
            for (s, (a, bb, cc)) in shapes.iter().zip(bufs.iter_mut()) {
                gemm(s.m, s.k, s.n, a, s.sa, bb, s.sb, 0.0, cc, rm(s.n));
            }
            black_box(bufs[0].2[0])
        })
    });
    // The same products on matrixmultiply, which `nn::gemm` replaced with the same bits.
    g.bench_function("gemm_shapes_alone_matrixmultiply", |bench| {
        bench.iter(|| {
            for (s, (a, bb, cc)) in shapes.iter().zip(bufs.iter_mut()) {
                on_matrixmultiply(s.m, s.k, s.n, a, s.sa, bb, s.sb, 0.0, cc, rm(s.n));
            }
            black_box(bufs[0].2[0])
        })
    });
    let amx_ok = amx::support()
        .map_err(|e| eprintln!("bf16 rows skipped: {e}"))
        .is_ok();
    if amx_ok {
        // On 64-byte lines, as the update's own operands are (`nn::aligned`).
        let filled = |len: usize, v: u16| {
            let mut a = Aligned::<u16>::zeroed(len);
            a.fill(v);
            a
        };
        let mut bufs16: Vec<(Aligned<u16>, Aligned<u16>, Aligned<f32>)> = shapes
            .iter()
            .map(|s| {
                let (m, k, n) = s.amx;
                (
                    filled(m * k, 0x3f00),
                    filled(k * n, 0x3e80),
                    Aligned::zeroed(m * n),
                )
            })
            .collect();
        g.bench_function("gemm_shapes_alone_bf16", |bench| {
            bench.iter(|| {
                for (s, (a, bb, cc)) in shapes.iter().zip(bufs16.iter_mut()) {
                    let (m, k, n) = s.amx;
                    amx::matmul(m, k, n, a, k, bb, 2 * n, cc, n);
                }
                black_box(bufs16[0].2[0])
            })
        });
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    g.bench_function("update_1thread", |bench| {
        bench.iter(|| black_box(d.update(&b, false)))
    });
    g.bench_function("update_2threads", |bench| {
        bench.iter(|| pool.install(|| black_box(d.update(&b, true))))
    });
    // Two shadow actors (`train.shadow_actors = 2`), each one more actor step on the batch.
    let mut d_shadows = paper_agent().0;
    let t = navtui::rl::train::TrainConfig::default();
    d_shadows.shadows = (0..2)
        .map(|i| navtui::rl::shadow::Shadow::new(&d_shadows.actor, &d_shadows.critic, &t, 0, i))
        .collect();
    g.bench_function("update_1thread_2shadows", |bench| {
        bench.iter(|| black_box(d_shadows.update(&b, false)))
    });
    if amx_ok {
        let mut d16 = paper_agent().0;
        d16.set_precision(Precision::Bf16).unwrap();
        g.bench_function("update_1thread_bf16", |bench| {
            bench.iter(|| black_box(d16.update(&b, false)))
        });
        g.bench_function("update_2threads_bf16", |bench| {
            bench.iter(|| pool.install(|| black_box(d16.update(&b, true))))
        });
    }
    let mut adam = navtui::nn::Adam::new(d.actor_p.len() + d.critic_p.len(), 3e-4);
    let mut p = vec![0.1f32; adam.m.len()];
    let gr = vec![0.01f32; adam.m.len()];
    g.bench_function("adam_all_params", |bench| {
        bench.iter(|| adam.step(&mut p, &gr))
    });
    // One batch drawn from a full memory of the recipe's 100 000 transitions, uniformly and by
    // priority (with the priorities of those drawn set again after, as the trainer does).
    for (name, alpha) in [
        ("replay_sample_uniform", 0.0),
        ("replay_sample_prioritised", 0.6),
    ] {
        let mut r = navtui::rl::replay::Replay::new(100_000, 23).with_priorities(alpha);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let o = [0.5f32; 23];
        for _ in 0..r.capacity {
            r.push(&o, 0.1, 0.0, &o, false);
        }
        let ids: Vec<usize> = (0..r.capacity).collect();
        let errors: Vec<f32> = ids.iter().map(|_| rng.random_range(-2.0f32..2.0)).collect();
        r.reprioritise(&ids, errors.iter().copied());
        let mut batch = Batch::new(32, 23);
        g.bench_function(name, |bench| {
            bench.iter(|| {
                r.sample(&mut rng, 0.7, &mut batch);
                r.reprioritise(&batch.idx, errors[..32].iter().copied());
            })
        });
    }
    // A whole training step at the paper's sizes on Env-2: act (batch-1 forward) + noise,
    // simulate, store, sample, update. Episode starts (draws) are included as they come.
    let mut cfg = navtui::config::Config::default();
    cfg.train.schedule = navtui::rl::train::Schedule::Simple;
    let mut t = navtui::rl::train::Trainer::new(cfg, 0).unwrap();
    while t.updates < 200 {
        t.step().unwrap();
    }
    g.bench_function("train_step_1thread", |bench| {
        bench.iter(|| black_box(t.step().unwrap()))
    });
    // The same with the critic's auxiliary head (`train.ddpg.aux_clearance`): a 2-wide
    // output layer and a clearance per sample read from the batch.
    let mut cfg = navtui::config::Config::default();
    cfg.train.schedule = navtui::rl::train::Schedule::Simple;
    cfg.train.ddpg.aux_clearance = 1.0;
    let mut t_aux = navtui::rl::train::Trainer::new(cfg, 0).unwrap();
    while t_aux.updates < 200 {
        t_aux.step().unwrap();
    }
    g.bench_function("train_step_1thread_aux", |bench| {
        bench.iter(|| black_box(t_aux.step().unwrap()))
    });
    // Experiment 5's recipe, without and with two shadow actors (geodesic reward, averaged
    // actors, the egocentric observation): what a fork with them costs a step.
    for shadows in [0, 2] {
        let mut cfg = navtui::config::Config::default()
            .with_sets(&navtui::config::RECIPE.map(String::from))
            .unwrap();
        cfg.train.shadow_actors = shadows;
        let mut t = navtui::rl::train::Trainer::new(cfg, 0).unwrap();
        while t.updates < 200 {
            t.step().unwrap();
        }
        g.bench_function(
            format!("train_step_1thread_recipe_{shadows}shadows"),
            |bench| bench.iter(|| black_box(t.step().unwrap())),
        );
    }
    if amx_ok {
        let mut cfg = navtui::config::Config::default();
        cfg.train.schedule = navtui::rl::train::Schedule::Simple;
        cfg.train.precision = Precision::Bf16;
        let mut t = navtui::rl::train::Trainer::new(cfg, 0).unwrap();
        while t.updates < 200 {
            t.step().unwrap();
        }
        g.bench_function("train_step_1thread_bf16", |bench| {
            bench.iter(|| black_box(t.step().unwrap()))
        });
    }
    let mut act_agent = paper_agent().0;
    let obs = vec![0.5f32; 23];
    g.bench_function("act_batch1", |bench| {
        bench.iter(|| black_box(act_agent.act(&obs)))
    });
    g.finish();
}

// No plots: criterion draws them with a font that headless machines (this project's CI and
// its bench machine) lack, and panics there; the numbers are the report.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
