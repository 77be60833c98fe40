use navtui::nn::Adam;
fn main() {
    let n = 1_247_022;
    let mut adam = Adam::new(n, 3e-4);
    let mut p = vec![0.1f32; n];
    let mut t = vec![0.1f32; n];
    let g: Vec<f32> = (0..n).map(|i| ((i % 97) as f32 - 48.0) * 1e-3).collect();
    for _ in 0..20 {
        adam.step_tracking(&mut p, &g, Some(&mut t), 0.01);
    }
    let t0 = std::time::Instant::now();
    for _ in 0..200 {
        adam.step_tracking(&mut p, &g, Some(&mut t), 0.01);
    }
    eprintln!("adam+target: {:?}", t0.elapsed() / 200);
    let mut h = 0u64;
    for x in p.iter().chain(&t).chain(&adam.m).chain(&adam.v) {
        h = h
            .wrapping_mul(0x100000001b3)
            .wrapping_add(u64::from(x.to_bits()));
    }
    eprintln!("checksum {h:016x}");
}
