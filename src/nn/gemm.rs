//! The one f32 matrix product every layer's batched pass uses, with explicit strides.
//!
//! Its arithmetic is matrixmultiply 0.3's `sgemm`, bit for bit, whichever of the two computes
//! it: each element of C is one fused multiply-add chain over k, started from +0, cut into
//! blocks of `KC` = 256 whose sums are added to C in order (matrixmultiply's `kc` loop), and
//! `beta · C` (rounded) is added to the first block's sum. Only the order in which elements
//! are computed differs, which changes no bits, so every f32 run, checksum and stored result
//! repeats (a test checks the two against each other on every kernel).
//!
//! Who computes what, by measurement (`cargo bench --bench ddpg -- gemm_shapes_alone`, and
//! the shapes one by one): where B's rows are contiguous (the two backward products, `dz·W`
//! and `dzᵀ·x`) matrixmultiply, whose packed kernels were as fast or faster there on the
//! machine measured. Where they are not (the forward product `x·Wᵀ`, B = Wᵀ), matrixmultiply
//! packs the whole weight matrix column by column on every call, and that costs it 2–3×:
//! there the product is taken transposed (Yᵀ = W·Xᵀ), W read in place as broadcasts and the
//! small batch-side operand Xᵀ copied into a per-thread scratch allocated once, on a tile
//! picked for the CPU at run time (AVX-512: 12 × 32, or 6 × 64 from a batch of 64; AVX2 with
//! FMA: 6 × 16). On a CPU with neither, matrixmultiply computes every product (its kernel
//! there does not fuse). The one exception to "bit for bit" is a chain ending on −0 with
//! beta 0, which matrixmultiply's own kernels leave −0 or turn to +0 depending on which runs:
//! a chain starts from +0, so that takes a negative sum underflowing to zero.
//! Why not nalgebra's `gemm`: when any dimension is ≤ 5 it leaves matrixmultiply for a slow
//! loop, and with a transposed view it writes out of bounds (see PERF-NOTES.md).

use std::cell::RefCell;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// Products given to matrixmultiply so far, process-wide. It allocates one packing buffer per
/// product and offers no way to pass one in; counting them lets a test prove that these are
/// the only allocations a training step makes.
pub static PRODUCTS: AtomicU64 = AtomicU64::new(0);

/// Products computed here in place so far (they allocate nothing after a thread's first).
pub static IN_PLACE: AtomicU64 = AtomicU64::new(0);

/// The length of the blocks of k whose sums are added to C one after another
/// (matrixmultiply's `S_KC`): part of the arithmetic, not a tuning knob.
const KC: usize = 256;

/// A matrix view's strides: element (i, j) is at `i * row + j * col`.
#[derive(Debug, Clone, Copy)]
pub struct Strides {
    pub row: usize,
    pub col: usize,
}

/// Row-major strides of a matrix with `cols` columns.
pub const fn rm(cols: usize) -> Strides {
    Strides { row: cols, col: 1 }
}

/// Strides of the transpose of a row-major matrix with `cols` columns.
pub const fn tr(cols: usize) -> Strides {
    Strides { row: 1, col: cols }
}

impl Strides {
    fn t(self) -> Strides {
        Strides {
            row: self.col,
            col: self.row,
        }
    }
}

/// One past the last element a view addresses; None where that does not fit a usize.
fn extent(rows: usize, cols: usize, s: Strides) -> Option<usize> {
    if rows == 0 || cols == 0 {
        return Some(0);
    }
    (rows - 1)
        .checked_mul(s.row)?
        .checked_add((cols - 1).checked_mul(s.col)?)?
        .checked_add(1)
}

/// A view fits its slice, its strides pointer offsets (matrixmultiply takes them as isize).
fn fits(rows: usize, cols: usize, s: Strides, len: usize) -> bool {
    let small = |x: usize| isize::try_from(x).is_ok();
    small(s.row) && small(s.col) && extent(rows, cols, s).is_some_and(|e| e <= len)
}

thread_local! {
    /// The forward product's transposed batch operand; grows to the largest one and stays.
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// `C (m×n) = A (m×k) · B (k×n) + beta · C`.
///
/// Panics when a view reaches past its slice, which is what makes the `unsafe` kernels sound.
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    sa: Strides,
    b: &[f32],
    sb: Strides,
    beta: f32,
    c: &mut [f32],
    sc: Strides,
) {
    if !checked(m, k, n, a, sa, b, sb, c, sc) {
        return;
    }
    match kernel() {
        Some(kern) if sb.col != 1 && k > 0 => in_place(kern, m, k, n, a, sa, b, sb, beta, c, sc),
        _ => sgemm(m, k, n, a, sa, b, sb, beta, c, sc),
    }
}

/// The same product always on matrixmultiply, with the same checks (the reference the tests
/// and the bench hold `gemm` against).
#[allow(clippy::too_many_arguments)]
pub fn on_matrixmultiply(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    sa: Strides,
    b: &[f32],
    sb: Strides,
    beta: f32,
    c: &mut [f32],
    sc: Strides,
) {
    if checked(m, k, n, a, sa, b, sb, c, sc) {
        sgemm(m, k, n, a, sa, b, sb, beta, c, sc);
    }
}

/// Panics unless every view fits its slice; false when C is empty (nothing to compute).
#[allow(clippy::too_many_arguments)]
fn checked(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    sa: Strides,
    b: &[f32],
    sb: Strides,
    c: &[f32],
    sc: Strides,
) -> bool {
    assert!(fits(m, k, sa, a.len()), "gemm: A view out of bounds");
    assert!(fits(k, n, sb, b.len()), "gemm: B view out of bounds");
    assert!(fits(m, n, sc, c.len()), "gemm: C view out of bounds");
    m > 0 && n > 0
}

/// matrixmultiply's `sgemm`, for views `checked` has passed.
#[allow(clippy::too_many_arguments)]
fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    sa: Strides,
    b: &[f32],
    sb: Strides,
    beta: f32,
    c: &mut [f32],
    sc: Strides,
) {
    PRODUCTS.fetch_add(1, Ordering::Relaxed);
    // SAFETY: `checked` kept every element the views address inside the slices (and every
    // stride an isize), and `c` is borrowed mutably, so it aliases neither `a` nor `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            sa.row as isize,
            sa.col as isize,
            b.as_ptr(),
            sb.row as isize,
            sb.col as isize,
            beta,
            c.as_mut_ptr(),
            sc.row as isize,
            sc.col as isize,
        );
    }
}

/// `gemm` on `kern`, for views `gemm` has checked (k > 0). The kernel reads its second
/// operand by rows, so the product is taken transposed (Cᵀ = Bᵀ·Aᵀ) with Aᵀ as that operand:
/// in place if its rows are contiguous, else copied so (for the forward product that is the
/// batch × inputs matrix, not the weights).
#[allow(clippy::too_many_arguments)]
fn in_place(
    kern: Kernel,
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    sa: Strides,
    b: &[f32],
    sb: Strides,
    beta: f32,
    c: &mut [f32],
    sc: Strides,
) {
    IN_PLACE.fetch_add(1, Ordering::Relaxed);
    let op = Op {
        m: n,
        k,
        n: m,
        beta,
    };
    // SAFETY (both calls): the views were checked against their slices by `gemm`, the
    // transposed ones address the same elements, the copy is k × m with row stride m, `c`
    // is borrowed mutably so it aliases neither input, and `kernel` hands out a kernel only
    // where the CPU has the features it was compiled for.
    if sa.row == 1 {
        unsafe {
            kern(
                op,
                b.as_ptr(),
                sb.t(),
                a.as_ptr(),
                sa.col,
                c.as_mut_ptr(),
                sc.t(),
            )
        }
    } else {
        SCRATCH.with_borrow_mut(|s| {
            if s.len() < k * m {
                s.resize(k * m, 0.0);
            }
            for i in 0..m {
                for p in 0..k {
                    s[p * m + i] = a[i * sa.row + p * sa.col];
                }
            }
            unsafe {
                kern(
                    op,
                    b.as_ptr(),
                    sb.t(),
                    s.as_ptr(),
                    m,
                    c.as_mut_ptr(),
                    sc.t(),
                )
            }
        });
    }
}

#[derive(Clone, Copy)]
struct Op {
    m: usize,
    k: usize,
    n: usize,
    beta: f32,
}

type Kernel = unsafe fn(Op, *const f32, Strides, *const f32, usize, *mut f32, Strides);

/// The kernel for this CPU, chosen once: None where matrixmultiply computes every product.
/// Only where matrixmultiply's own kernel fuses (AVX-512, AVX2 with FMA) is a fused chain its
/// arithmetic; on an x86 CPU without them it multiplies and adds apart, and its bits are
/// then its own.
fn kernel() -> Option<Kernel> {
    static K: OnceLock<Option<Kernel>> = OnceLock::new();
    *K.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Some(avx512 as Kernel);
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Some(avx2 as Kernel);
            }
        }
        None
    })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn avx512(
    op: Op,
    a: *const f32,
    sa: Strides,
    b: *const f32,
    bs: usize,
    c: *mut f32,
    sc: Strides,
) {
    // 32 vector registers: 24 accumulators and the row operand's loads.
    unsafe {
        if op.n >= 64 {
            blocks::<6, 64>(op, a, sa, b, bs, c, sc)
        } else {
            blocks::<12, 32>(op, a, sa, b, bs, c, sc)
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn avx2(
    op: Op,
    a: *const f32,
    sa: Strides,
    b: *const f32,
    bs: usize,
    c: *mut f32,
    sc: Strides,
) {
    // 16 vector registers: 12 accumulators.
    unsafe { blocks::<6, 16>(op, a, sa, b, bs, c, sc) }
}

/// The product in blocks of `KC` along k; in each, tiles of R rows × C columns of C, then
/// what is left of the columns in tiles 16 and 1 wide, of the rows 1 high. The tile shape
/// changes only which elements are computed together, never an element's arithmetic.
#[inline(always)]
unsafe fn blocks<const R: usize, const C: usize>(
    op: Op,
    a: *const f32,
    sa: Strides,
    b: *const f32,
    bs: usize,
    c: *mut f32,
    sc: Strides,
) {
    let mut k0 = 0;
    while k0 < op.k {
        let k1 = (k0 + KC).min(op.k);
        let mut j = 0;
        unsafe {
            while j + C <= op.n {
                rows::<R, C>(op, k0, k1, j, a, sa, b, bs, c, sc);
                j += C;
            }
            if C > 16 {
                while j + 16 <= op.n {
                    rows::<R, 16>(op, k0, k1, j, a, sa, b, bs, c, sc);
                    j += 16;
                }
            }
            while j < op.n {
                rows::<R, 1>(op, k0, k1, j, a, sa, b, bs, c, sc);
                j += 1;
            }
        }
        k0 = k1;
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn rows<const R: usize, const C: usize>(
    op: Op,
    k0: usize,
    k1: usize,
    j: usize,
    a: *const f32,
    sa: Strides,
    b: *const f32,
    bs: usize,
    c: *mut f32,
    sc: Strides,
) {
    let mut i = 0;
    unsafe {
        while i + R <= op.m {
            tile::<R, C>(op.beta, k0, k1, i, j, a, sa, b, bs, c, sc);
            i += R;
        }
        while i < op.m {
            tile::<1, C>(op.beta, k0, k1, i, j, a, sa, b, bs, c, sc);
            i += 1;
        }
    }
}

/// Rows `i..i+R`, columns `j..j+C` of C over `k0..k1`: each element's chain in registers,
/// A's elements broadcast, B's row segment loaded once per k.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<const R: usize, const C: usize>(
    beta: f32,
    k0: usize,
    k1: usize,
    i: usize,
    j: usize,
    a: *const f32,
    sa: Strides,
    b: *const f32,
    bs: usize,
    c: *mut f32,
    sc: Strides,
) {
    let mut acc = [[0.0f32; C]; R];
    unsafe {
        for p in k0..k1 {
            let bv = std::ptr::read_unaligned(b.add(p * bs + j) as *const [f32; C]);
            for (r, acc) in acc.iter_mut().enumerate() {
                let av = *a.add((i + r) * sa.row + p * sa.col);
                for (s, bv) in acc.iter_mut().zip(&bv) {
                    *s = av.mul_add(*bv, *s);
                }
            }
        }
        // The combine is the same per element either way. The forward product's Yᵀ is
        // strided (a row of Yᵀ is a column of Y); a C with contiguous rows (a 1-wide layer's
        // Yᵀ, or a product handed over transposed) goes as whole vectors.
        let combine = |v: f32, s: f32| {
            if k0 > 0 {
                v + s
            } else if beta == 0.0 {
                s
            } else {
                v * beta + s
            }
        };
        for (r, acc) in acc.iter().enumerate() {
            if sc.col == 1 {
                let row = c.add((i + r) * sc.row + j) as *mut [f32; C];
                let mut v = std::ptr::read_unaligned(row);
                for (v, s) in v.iter_mut().zip(acc) {
                    *v = combine(*v, *s);
                }
                std::ptr::write_unaligned(row, v);
            } else {
                for (q, s) in acc.iter().enumerate() {
                    let v = c.add((i + r) * sc.row + (j + q) * sc.col);
                    *v = combine(*v, *s);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filled(len: usize, seed: usize) -> Vec<f32> {
        (0..len)
            .map(|i| (((i * 7919 + seed * 104729) % 2003) as f32 / 1001.0 - 1.0) * 1.3)
            .collect()
    }

    #[test]
    fn matches_naive_product_with_transposes() {
        let (m, k, n) = (3, 4, 2);
        let a: Vec<f32> = (0..m * k).map(|i| i as f32 * 0.5 - 1.0).collect();
        let bt: Vec<f32> = (0..n * k).map(|i| (i as f32).sin()).collect(); // (n×k)
        let mut c = vec![1.0; m * n];
        gemm(m, k, n, &a, rm(k), &bt, tr(k), 2.0, &mut c, rm(n));
        for i in 0..m {
            for j in 0..n {
                let want: f32 = (0..k).map(|p| a[i * k + p] * bt[j * k + p]).sum::<f32>() + 2.0;
                assert!((c[i * n + j] - want).abs() < 1e-5);
            }
        }
    }

    /// The layers' three products (forward `x·Wᵀ`, data `dz·W`, weights `dzᵀ·x`) and a
    /// product with both operands transposed, over the shapes the networks have (1-wide
    /// outputs, the 3-input goal module, k past one and two blocks of 256) and odd ones:
    /// every bit equal to matrixmultiply's, through `gemm` and on each kernel this CPU can
    /// run, each on every layout (with the transposition and copy `gemm` gives it).
    #[test]
    fn every_bit_matches_matrixmultiply_on_every_kernel() {
        let shapes = [
            (32, 400, 400),
            (32, 300, 1),
            (32, 3, 200),
            (1, 23, 5),
            (7, 513, 67),
            (33, 257, 31),
            (32, 10, 300),
            (5, 1, 9),
            (64, 600, 17),
            (100, 40, 48),
        ];
        #[allow(unused_mut)]
        let mut kernels: Vec<(&str, Kernel)> = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                kernels.push(("avx512", avx512 as Kernel));
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                kernels.push(("avx2", avx2 as Kernel));
            }
        }
        if kernels.is_empty() {
            eprintln!("no in-place kernel on this CPU: matrixmultiply computes every product");
        }
        for (m, k, n) in shapes {
            // (A strides, B strides, C strides) for C (m×n) = A (m×k) · B (k×n).
            let layouts = [
                ("nt", rm(k), tr(k), rm(n)),
                ("nn", rm(k), rm(n), rm(n)),
                ("tn", tr(m), rm(n), rm(n)),
                ("tt", tr(m), tr(k), tr(m)),
            ];
            for (name, sa, sb, sc) in layouts {
                let a = filled(m * k, 1);
                let b = filled(k * n, 2);
                // 0.3: not a power of two, so beta · C rounds.
                for beta in [0.0f32, 0.3] {
                    let mut want = filled(m * n, 3);
                    on_matrixmultiply(m, k, n, &a, sa, &b, sb, beta, &mut want, sc);
                    let same = |got: &[f32]| {
                        got.iter()
                            .zip(&want)
                            .all(|(g, w)| g.to_bits() == w.to_bits())
                    };
                    let mut got = filled(m * n, 3);
                    gemm(m, k, n, &a, sa, &b, sb, beta, &mut got, sc);
                    assert!(
                        same(&got),
                        "{name} {m}×{k}×{n} beta {beta}: differs from matrixmultiply"
                    );
                    for (kname, kern) in &kernels {
                        let mut got = filled(m * n, 3);
                        in_place(*kern, m, k, n, &a, sa, &b, sb, beta, &mut got, sc);
                        assert!(
                            same(&got),
                            "{name} {m}×{k}×{n} beta {beta} on {kname}: differs"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn an_empty_inner_dimension_gives_beta_c() {
        let mut c = vec![2.0; 6];
        gemm(2, 0, 3, &[], rm(0), &[], rm(3), 0.5, &mut c, rm(3));
        assert_eq!(c, vec![1.0; 6]);
        gemm(2, 0, 3, &[], rm(0), &[], rm(3), 0.0, &mut c, rm(3));
        assert_eq!(c, vec![0.0; 6]);
    }

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn refuses_short_slices() {
        let a = vec![0.0; 5];
        let mut c = vec![0.0; 4];
        gemm(2, 3, 2, &a, rm(3), &a, rm(2), 0.0, &mut c, rm(2));
    }

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn refuses_strides_whose_reach_overflows() {
        let a = vec![0.0; 8];
        let mut c = vec![0.0; 4];
        let wild = Strides {
            row: usize::MAX / 2 + 2,
            col: 1,
        };
        gemm(3, 2, 2, &a, wild, &a, rm(2), 0.0, &mut c, rm(2));
    }
}
