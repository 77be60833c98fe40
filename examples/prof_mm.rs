use navtui::nn::amx;
fn main() {
    amx::support().unwrap();
    let (m, k, n) = (400usize, 416usize, 32usize);
    let nb = 40;
    let a: Vec<Vec<u16>> = (0..nb).map(|_| vec![0x3f00u16; 416 * k]).collect();
    let b = vec![0x3e80u16; k * 64];
    let mut c = vec![0f32; m * n];
    for (label, cycle) in [("hot", 1), ("cold", nb)] {
        let t = std::time::Instant::now();
        for i in 0..4000 {
            amx::matmul(m, k, n, &a[i % cycle], k, &b, 64, &mut c, n);
        }
        let dt = t.elapsed().as_secs_f64() / 4000.0;
        eprintln!(
            "{label}: {:.1} us, {:.0} GFLOP/s, {:.1} GB/s of A",
            dt * 1e6,
            2.0 * (m * k * n) as f64 / dt / 1e9,
            (416 * k * 2) as f64 / dt / 1e9
        );
    }
}
