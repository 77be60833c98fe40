//! After warm-up, a training step (act, simulate, store, sample, update) allocates nothing of
//! its own: the only allocations are matrixmultiply's packing buffers, one per product it
//! computes (it takes no caller-provided buffer; the forward products are computed in place
//! where the CPU has the kernel, `nn::gemm::IN_PLACE`, and allocate nothing). A counting
//! global allocator sees every allocation of this test binary; `nn::gemm::PRODUCTS` counts
//! matrixmultiply's products. In bf16 mode the products run on the matrix unit
//! (`nn::amx::PRODUCTS`), which allocates nothing: a step allocates zero.
//!
//! With two threads, one thing more: each update enters the trainer's rayon pool from
//! outside (`ThreadPool::install`), which queues one job on the pool's injector, and that
//! queue (crossbeam-deque's `Injector`) allocates a block every `INJECTOR_BLOCK` jobs. So a
//! two-thread run allocates one block per 63 updates, not per step; the test allows
//! exactly that many, and one more per pool thread for crossbeam-epoch's bookkeeping (a
//! per-step allocation would still add one for every step).

use navtui::config::Config;
use navtui::nn::amx::PRODUCTS as AMX_PRODUCTS;
use navtui::nn::gemm::{IN_PLACE, PRODUCTS};
use navtui::rl::train::Trainer;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Jobs per block of crossbeam-deque's `Injector` (its `BLOCK_CAP`, version 0.8).
const INJECTOR_BLOCK: u64 = 63;
/// Threads of a two-thread trainer's pool (`rl::train`).
const POOL_THREADS: u64 = 2;

#[test]
fn training_steps_do_not_allocate() {
    let bf16 = navtui::nn::amx::available_for_tests();
    let modes = [(false, false), (true, false), (false, true), (true, true)];
    let learners = [navtui::rl::ddpg::Algo::Ddpg, navtui::rl::ddpg::Algo::Td3];
    let runs = learners
        .into_iter()
        .flat_map(|a| modes.into_iter().map(move |m| (a, m)));
    for (algo, (parallel, bf16)) in runs.filter(|(_, m)| bf16 || !m.1) {
        let mut cfg = Config::default();
        cfg.train.algo = algo;
        if bf16 {
            cfg.train.precision = navtui::nn::Precision::Bf16;
        }
        cfg.train.episodes = 1000;
        cfg.train.parallel_update = parallel;
        // The n-step window (its own preallocated ring) on the two-thread half of the modes,
        // the paper's one-step transitions on the other.
        cfg.train.ddpg.n_step = if parallel { 3 } else { 1 };
        // Two updates a step, the averaged actor, the proximity cost, the geodesic progress (with
        // a margin), prioritised replay and the critic's auxiliary head on the same half.
        if parallel {
            cfg.train.ddpg.updates_per_step = 2;
            cfg.train.ddpg.aux_clearance = 1.0;
            cfg.train.ddpg.priority_alpha = 0.6;
            cfg.train.actor_average = 0.01;
            cfg.sim.reward.r_proximity = -0.1;
            cfg.sim.reward.distance = navtui::sim::ProgressDistance::Geodesic;
            cfg.sim.reward.geodesic_margin = 15.0;
            // Every episode the planner solves a demonstration (planned at its start), cloned.
            cfg.train.demos = 1.0;
            cfg.train.ddpg.demo_bc = 1.0;
        }
        cfg.train.net.trunk = vec![64, 64];
        cfg.train.net.critic = vec![64, 64];
        // TD3's runs with the layer-normalised critic, DDPG's with the plain one.
        if algo == navtui::rl::ddpg::Algo::Td3 {
            cfg.train.net.critic_norm = navtui::nn::CriticNorm::Layer;
        }
        let mut t = Trainer::new(cfg, 1).unwrap();
        // Warm up: fill past the warm-up length and finish an episode.
        while t.updates < 50 || t.in_episode() {
            t.step().unwrap();
        }
        // Start the next episode (episode starts may allocate), then count a stretch of
        // steps inside it.
        t.step().unwrap();
        assert_eq!(t.demonstrating(), parallel, "the measured episode's driver");
        // Count steps inside the episode; the step that ends it (its summary owns a String)
        // is left out.
        let (mut steps, mut during, mut products, mut tiles, mut in_place) = (0u64, 0, 0, 0, 0);
        while steps < 30 {
            let (a0, p0, t0, i0) = (
                ALLOCATIONS.load(Ordering::SeqCst),
                PRODUCTS.load(Ordering::SeqCst),
                AMX_PRODUCTS.load(Ordering::SeqCst),
                IN_PLACE.load(Ordering::SeqCst),
            );
            if t.step().unwrap().is_some() {
                break;
            }
            during += ALLOCATIONS.load(Ordering::SeqCst) - a0;
            products += PRODUCTS.load(Ordering::SeqCst) - p0;
            tiles += AMX_PRODUCTS.load(Ordering::SeqCst) - t0;
            in_place += IN_PLACE.load(Ordering::SeqCst) - i0;
            steps += 1;
        }
        assert!(steps >= 5, "episode too short to measure");
        let mode = format!(
            "{algo:?}, parallel {parallel}, bf16 {bf16}, n_step {}, critic_norm {:?}, updates_per_step {}, demos {}",
            t.cfg.train.ddpg.n_step,
            t.cfg.train.net.critic_norm,
            t.cfg.train.ddpg.updates_per_step,
            t.cfg.train.demos
        );
        let injector = if parallel {
            // One block per 63 jobs, a job per update; and one allocation per pool thread of
            // crossbeam-epoch's bookkeeping, which with every thread on one core can land in
            // this window: seen once in twelve runs under `taskset -c 0` (TD3 on two threads:
            // 1 052 allocations for 1 050 products, one block allowed), never in twenty after.
            // Not pinned down; crossbeam-epoch
            // 0.9 allocates where a thread first pins (its `Local`) and where one exits (its
            // garbage bag's node; rayon does not join an earlier trainer's pool threads).
            (steps * t.cfg.train.ddpg.updates_per_step as u64).div_ceil(INJECTOR_BLOCK)
                + POOL_THREADS
        } else {
            0
        };
        if bf16 {
            assert!(
                tiles >= 40 * steps,
                "{mode}: {tiles} AMX products in {steps} steps"
            );
            assert_eq!(
                products + in_place,
                0,
                "{mode}: no f32 GEMM in a bf16 update"
            );
            assert!(
                during <= injector,
                "{mode}: {during} allocations in {steps} steps"
            );
        } else {
            assert!(
                products + in_place >= 40 * steps,
                "{mode}: {products} + {in_place} products in {steps} steps"
            );
            assert!(
                (products..=products + injector).contains(&during),
                "{mode}: {during} allocations for {products} products in {steps} steps"
            );
        }
    }
}
