//! The one matrix product every layer uses: `matrixmultiply::sgemm` with explicit strides.
//!
//! Why not nalgebra's `gemm`: when any dimension is ≤ 5 (the goal module's 3 inputs, every
//! 1-wide output layer) it leaves matrixmultiply for a slow loop, and with a transposed view it
//! writes out of bounds (see PERF-NOTES.md). Strides give transposes for free at full speed.

use std::sync::atomic::{AtomicU64, Ordering};

/// Products computed so far, process-wide. matrixmultiply allocates one packing buffer per
/// product and offers no way to pass one in; counting products lets a test prove that these
/// are the only allocations a training step makes.
pub static PRODUCTS: AtomicU64 = AtomicU64::new(0);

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

fn extent(rows: usize, cols: usize, s: Strides) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * s.row + (cols - 1) * s.col + 1
    }
}

/// `C (m×n) = A (m×k) · B (k×n) + beta · C`.
///
/// Panics when a view reaches past its slice, which is what makes the `unsafe` call sound.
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
    assert!(extent(m, k, sa) <= a.len(), "gemm: A view out of bounds");
    assert!(extent(k, n, sb) <= b.len(), "gemm: B view out of bounds");
    assert!(extent(m, n, sc) <= c.len(), "gemm: C view out of bounds");
    if m == 0 || n == 0 {
        return;
    }
    PRODUCTS.fetch_add(1, Ordering::Relaxed);
    // SAFETY: the asserts above keep every element the views address inside the slices,
    // and `c` is borrowed mutably, so it aliases neither `a` nor `b`.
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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn refuses_short_slices() {
        let a = vec![0.0; 5];
        let mut c = vec![0.0; 4];
        gemm(2, 3, 2, &a, rm(3), &a, rm(2), 0.0, &mut c, rm(2));
    }
}
