use navtui::nn::{ActorKind, NetConfig, Precision};
use navtui::rl::ddpg::{Ddpg, DdpgConfig};
use navtui::rl::replay::Batch;
use rand::{RngExt, SeedableRng};
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let cfg = DdpgConfig::default();
    let mut d = Ddpg::new(
        ActorKind::Hierarchical,
        20,
        &NetConfig::default(),
        &cfg,
        &mut rng,
    );
    d.set_precision(Precision::Bf16).unwrap();
    let mut b = Batch::new(cfg.batch, 23);
    for v in b.obs.iter_mut().chain(b.next.iter_mut()) {
        *v = rng.random_range(-1.0f32..1.0);
    }
    for i in 0..cfg.batch {
        b.act[i] = rng.random_range(-1.0f32..1.0);
        b.rew[i] = 0.01;
    }
    let t = std::time::Instant::now();
    for _ in 0..1000 {
        std::hint::black_box(d.update(&b, false));
    }
    eprintln!("{:?} per update", t.elapsed() / 1000);
    let mut h = 0u64;
    for x in d
        .actor_p
        .iter()
        .chain(&d.critic_p)
        .chain(&d.actor_t)
        .chain(&d.critic_t)
    {
        h = h
            .wrapping_mul(0x100000001b3)
            .wrapping_add(u64::from(x.to_bits()));
    }
    eprintln!("checksum {h:016x}");
}
