//! bf16 matrix products on the CPU's matrix unit (Intel AMX: AMX-TILE + AMX-BF16), f32
//! accumulation. Stable Rust has no AMX intrinsics, so the six instructions go through
//! `asm!`. Linux hands out the tile state only on request (`arch_prctl`), and the tile
//! configuration is per thread: `support()` asks once per process, `matmul` loads the
//! configuration once per thread. Nothing here runs a tile instruction before both.
//!
//! Operand layouts (all dimensions padded to multiples of 32 by the caller, padding zero
//! where it is summed over):
//! - A (M × K): bf16 row-major, `lda` elements per row.
//! - B (K × N): bf16 "pair rows": row r holds, for every column n, the two values of k = 2r
//!   and k = 2r + 1 side by side (what `tdpbf16ps` reads), `ldb` elements per pair row.
//! - C (M × N): f32 row-major, `ldc` elements per row, overwritten.
//!
//! Tile rows are 64 bytes: A and B should start on a 64-byte line with strides that keep
//! every row on one (`nn::aligned`); an operand off the lines is still right, but each row
//! then costs two lines (416 × 416 × 32: 6.9 µs on lines, 20.6 µs all 16 bytes off). C goes
//! through an aligned scratch wherever its rows are off the lines.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Products computed on the matrix unit so far, process-wide (the allocation test counts
/// them beside matrixmultiply's).
pub static PRODUCTS: AtomicU64 = AtomicU64::new(0);

static READY: AtomicBool = AtomicBool::new(false);
static SUPPORT: OnceLock<Result<(), String>> = OnceLock::new();

/// Whether this CPU and kernel let the process use AMX-BF16; asks the kernel for the tile
/// state the first time. The error says which part is missing.
pub fn support() -> Result<(), String> {
    SUPPORT
        .get_or_init(|| {
            let r = detect();
            if r.is_ok() {
                READY.store(true, Ordering::SeqCst);
            }
            r
        })
        .clone()
}

/// For tests of the bf16 mode: whether they can run here; prints why not (they then skip,
/// and say so).
pub fn available_for_tests() -> bool {
    match support() {
        Ok(()) => true,
        Err(e) => {
            eprintln!("skipped (bf16 needs AMX-BF16): {e}");
            false
        }
    }
}

/// One line for `navtui info`.
pub fn describe() -> String {
    match support() {
        Ok(()) => "AMX-BF16: available (train.precision = \"bf16\" runs on the matrix unit)".into(),
        Err(e) => format!("AMX-BF16: not available ({e}); train.precision = \"bf16\" is refused"),
    }
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> Result<(), String> {
    use std::arch::x86_64::__cpuid_count;
    // Lets a machine with AMX show (and test) what one without it does.
    if std::env::var_os("NAVTUI_NO_AMX").is_some_and(|v| !v.is_empty() && v != "0") {
        return Err("disabled by NAVTUI_NO_AMX".into());
    }
    #[allow(unused_unsafe)]
    let (max, l1, l7) = unsafe {
        (
            __cpuid_count(0, 0).eax,
            __cpuid_count(1, 0),
            __cpuid_count(7, 0),
        )
    };
    if max < 7 || (l7.edx >> 22) & 1 == 0 || (l7.edx >> 24) & 1 == 0 {
        return Err("the CPU has no AMX-BF16/AMX-TILE (CPUID leaf 7, EDX bits 22 and 24)".into());
    }
    // The rounding and rearranging helpers are compiled for these (`simd` below).
    if !(std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512bf16"))
    {
        return Err(
            "the CPU has AMX but not AVX512-F/VL/BW/BF16 (used for rounding to bf16)".into(),
        );
    }
    if (l1.ecx >> 27) & 1 == 0 {
        return Err("the OS has not enabled XSAVE".into());
    }
    let (lo, _hi): (u32, u32);
    // SAFETY: XGETBV with ECX = 0 is valid whenever OSXSAVE is set (checked above).
    unsafe {
        std::arch::asm!("xgetbv", in("ecx") 0u32, out("eax") lo, out("edx") _hi,
            options(nomem, nostack, preserves_flags));
    }
    // XCR0 bits 17 (XTILECFG) and 18 (XTILEDATA): the OS saves the tile state.
    if (lo >> 17) & 3 != 3 {
        return Err("the OS does not save the tile state (XCR0 bits 17-18)".into());
    }
    const ARCH_REQ_XCOMP_PERM: usize = 0x1023;
    const XFEATURE_XTILEDATA: usize = 18;
    let ret: isize;
    // SAFETY: arch_prctl (syscall 158) only changes this process's permission bits; the
    // syscall clobbers rcx and r11 and nothing else.
    unsafe {
        std::arch::asm!("syscall",
            inlateout("rax") 158isize => ret,
            in("rdi") ARCH_REQ_XCOMP_PERM,
            in("rsi") XFEATURE_XTILEDATA,
            lateout("rcx") _, lateout("r11") _,
            options(nostack));
    }
    if ret != 0 {
        return Err(format!(
            "the kernel refused the tile state (arch_prctl(ARCH_REQ_XCOMP_PERM) = {ret})"
        ));
    }
    Ok(())
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> Result<(), String> {
    Err("AMX needs x86-64 Linux".into())
}

/// Rounds to bf16, to nearest even (NaN stays a quiet NaN).
#[inline]
pub fn bf16(x: f32) -> u16 {
    let b = x.to_bits();
    if x.is_nan() {
        ((b >> 16) | 0x40) as u16
    } else {
        ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
    }
}

/// The f32 a bf16 stands for.
#[inline]
pub fn f32_of(h: u16) -> f32 {
    f32::from_bits(u32::from(h) << 16)
}

/// `n` rounded up to the tile granularity every dimension is padded to.
pub const fn pad(n: usize) -> usize {
    n.div_ceil(32) * 32
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod kernel {
    use std::cell::Cell;

    thread_local! {
        static CONFIGURED: Cell<bool> = const { Cell::new(false) };
    }

    /// Palette 1, all eight tiles 16 rows × 64 bytes.
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    fn config() -> TileConfig {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t..18 + 2 * t].copy_from_slice(&64u16.to_le_bytes());
            c[48 + t] = 16;
        }
        TileConfig(c)
    }

    /// # Safety
    /// `support()` has succeeded (the process holds the tile state).
    pub unsafe fn ensure_thread_config() {
        CONFIGURED.with(|done| {
            if !done.get() {
                let cfg = config();
                // SAFETY: only reached once `support()` succeeded (the caller asserts it);
                // the configuration is a valid palette-1 layout.
                unsafe {
                    std::arch::asm!("ldtilecfg [{}]", in(reg) cfg.0.as_ptr(),
                        options(nostack, readonly));
                }
                done.set(true);
            }
        });
    }

    /// One 32 × 32 block of C from `kt` steps of 32 along K.
    ///
    /// # Safety
    /// The tile state is granted and configured on this thread; `a` addresses 32 rows of
    /// `lda` bytes with 64·kt bytes each, `b` 16·kt pair rows of `ldb` bytes with 128 bytes
    /// each, `c` 32 rows of `ldc` bytes with 128 bytes each.
    #[inline]
    unsafe fn block(
        a: *const u16,
        lda: usize,
        b: *const u16,
        ldb: usize,
        kt: usize,
        c: *mut f32,
        ldc: usize,
    ) {
        unsafe {
            std::arch::asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                "2:",
                "tileloadd tmm4, [{a0} + {lda}*1]",
                "tileloadd tmm5, [{a1} + {lda}*1]",
                "tileloadd tmm6, [{b0} + {ldb}*1]",
                "tileloadd tmm7, [{b1} + {ldb}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                "add {a0}, 64",
                "add {a1}, 64",
                "add {b0}, {bstep}",
                "add {b1}, {bstep}",
                "dec {k}",
                "jnz 2b",
                "tilestored [{c} + {ldc}*1], tmm0",
                "tilestored [{c} + {ldc}*1 + 64], tmm1",
                "mov {a0}, {ldc}",
                "shl {a0}, 4",
                "add {c}, {a0}",
                "tilestored [{c} + {ldc}*1], tmm2",
                "tilestored [{c} + {ldc}*1 + 64], tmm3",
                a0 = inout(reg) a => _,
                a1 = inout(reg) a.byte_add(16 * lda) => _,
                b0 = inout(reg) b => _,
                b1 = inout(reg) b.byte_add(64) => _,
                lda = in(reg) lda,
                ldb = in(reg) ldb,
                bstep = in(reg) 16 * ldb,
                k = inout(reg) kt => _,
                c = inout(reg) c => _,
                ldc = in(reg) ldc,
                options(nostack),
            );
        }
    }

    #[repr(C, align(64))]
    struct Scratch([f32; 32 * 32]);

    /// A block of C of `rows` × `cols` (each ≤ 32) at `c`, `ldc` elements per row: whole
    /// blocks whose rows all start on 64-byte lines go straight to C, the others (edge
    /// blocks, and rows off the lines) through an aligned scratch on the stack.
    ///
    /// # Safety
    /// As `block` for `a` and `b`; `c` addresses `rows` rows of `ldc` elements with `cols`
    /// each.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub unsafe fn block_to(
        a: *const u16,
        lda: usize,
        b: *const u16,
        ldb: usize,
        kt: usize,
        c: *mut f32,
        ldc: usize,
        rows: usize,
        cols: usize,
    ) {
        // A tile row stored across two cache lines costs about twice one on a line, so C
        // goes straight out only where its every row starts on one.
        let on_lines = (c as usize).is_multiple_of(64) && ldc.is_multiple_of(16);
        unsafe {
            if rows == 32 && cols == 32 && on_lines {
                block(a, lda, b, ldb, kt, c, 4 * ldc);
            } else {
                // Uninitialised: `block` stores all of it before it is read.
                let mut s = std::mem::MaybeUninit::<Scratch>::uninit();
                let s = s.as_mut_ptr().cast::<f32>();
                block(a, lda, b, ldb, kt, s, 128);
                for r in 0..rows {
                    std::ptr::copy_nonoverlapping(s.add(32 * r), c.add(r * ldc), cols);
                }
            }
        }
    }
}

/// `C (m × n) = A (m × k) · B (k × n)` in bf16 with f32 accumulation. C is written at its
/// true size; `k` is a multiple of 32 (the caller pads it with zeros, since it is summed
/// over), and A must hold pad(m) readable rows and B pad(n) readable columns (their values
/// there reach no element of C). Strides are in elements; see the module doc for layouts.
///
/// Panics when `support()` has not succeeded (no tile instruction runs then) or when a
/// view reaches past its slice: that is what makes the `asm!` sound.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    m: usize,
    k: usize,
    n: usize,
    a: &[u16],
    lda: usize,
    b: &[u16],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
) {
    assert!(
        READY.load(Ordering::Relaxed),
        "amx::matmul before amx::support() succeeded"
    );
    assert!(
        k.is_multiple_of(32) && k > 0,
        "amx::matmul: k = {k} is not a positive multiple of 32"
    );
    if m == 0 || n == 0 {
        return;
    }
    // Every extent in checked arithmetic: a wrapped product would let a bound pass.
    let fits = |x: Option<usize>, len: usize| x.is_some_and(|x| x <= len);
    let (mp, np) = (pad(m), pad(n));
    let byte_stride = |s: usize| s.checked_mul(32).is_some_and(|b| b <= isize::MAX as usize);
    assert!(
        lda >= k && ldb >= 2 * np && ldc >= n && byte_stride(lda) && byte_stride(ldb),
        "amx::matmul: strides"
    );
    let a_end = (mp - 1).checked_mul(lda).and_then(|x| x.checked_add(k));
    let b_end = (k / 2 - 1)
        .checked_mul(ldb)
        .and_then(|x| x.checked_add(2 * np));
    let c_end = (m - 1).checked_mul(ldc).and_then(|x| x.checked_add(n));
    assert!(fits(a_end, a.len()), "amx::matmul: A view out of bounds");
    assert!(fits(b_end, b.len()), "amx::matmul: B view out of bounds");
    assert!(fits(c_end, c.len()), "amx::matmul: C view out of bounds");
    PRODUCTS.fetch_add(1, Ordering::Relaxed);
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    {
        // SAFETY: READY (asserted above) is set only once `support()` succeeded.
        unsafe { kernel::ensure_thread_config() };
        for mb in 0..mp / 32 {
            for nb in 0..np / 32 {
                let (rows, cols) = ((m - mb * 32).min(32), (n - nb * 32).min(32));
                // SAFETY: the asserts above bound every row and pair row the block reads
                // inside `a` and `b`, and the rows × cols it writes inside `c` (borrowed
                // mutably, so aliasing neither).
                unsafe {
                    kernel::block_to(
                        a.as_ptr().add(mb * 32 * lda),
                        2 * lda,
                        b.as_ptr().add(nb * 64),
                        2 * ldb,
                        k / 32,
                        c.as_mut_ptr().add(mb * 32 * ldc + nb * 32),
                        ldc,
                        rows,
                        cols,
                    );
                }
            }
        }
    }
}

/// `dst[i] = bf16(src[i])`, 16 at a time on AVX512-BF16 (`vcvtneps2bf16`, nearest even).
/// Unlike the scalar `bf16`, the instruction flushes subnormal inputs to zero: every bf16
/// operand of training goes through here, so the mode is consistent with itself.
pub fn convert(src: &[f32], dst: &mut [u16]) {
    assert!(
        READY.load(Ordering::Relaxed),
        "amx::convert before support()"
    );
    assert!(dst.len() >= src.len());
    // SAFETY: `support()` verified AVX512-BF16 and AVX512-BW; bounds as asserted.
    unsafe { simd::convert(src, dst) }
}

/// `dst[2i] = bf16(even[i])`, `dst[2i + 1] = bf16(odd[i])`: two rows as one pair row.
pub fn interleave(even: &[f32], odd: &[f32], dst: &mut [u16]) {
    assert!(
        READY.load(Ordering::Relaxed),
        "amx::interleave before support()"
    );
    assert!(odd.len() == even.len() && dst.len() >= 2 * even.len());
    // SAFETY: as `convert`.
    unsafe { simd::interleave(even, odd, dst) }
}

/// `dst[c · rows + r] = src[r · cols + c]` for a `rows` × `cols` f32 matrix (gathers).
pub fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    assert!(
        READY.load(Ordering::Relaxed),
        "amx::transpose before support()"
    );
    let len = rows
        .checked_mul(cols)
        .expect("amx::transpose: size overflows");
    assert!(src.len() >= len && dst.len() >= len && len < i32::MAX as usize);
    // SAFETY: as `convert`; every gathered offset r·cols + c < len fits in an i32.
    unsafe { simd::transpose(src, rows, cols, dst) }
}

/// Column `c` of the `rows` × `cols` f32 matrix `src`, rounded to bf16, into row `c` of
/// `dst` (`ld` elements per row), the row's tail from `rows` to `ld` set to 0.
pub fn convert_transposed(src: &[f32], rows: usize, cols: usize, dst: &mut [u16], ld: usize) {
    assert!(
        READY.load(Ordering::Relaxed),
        "amx::convert_transposed before support()"
    );
    let len = rows
        .checked_mul(cols)
        .expect("amx::convert_transposed: size overflows");
    let out = cols
        .checked_mul(ld)
        .expect("amx::convert_transposed: size overflows");
    assert!(src.len() >= len && ld >= rows && dst.len() >= out && len < i32::MAX as usize);
    if rows == 0 {
        dst[..out].fill(0);
        return;
    }
    // SAFETY: as `convert`; every gathered offset r·cols + c < len fits in an i32, and
    // rows > 0 keeps the clamped base pointer inside `src`.
    unsafe { simd::convert_transposed(src, rows, cols, dst, ld) }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    /// Offsets 0, s, 2s, … 15s.
    #[target_feature(enable = "avx512f")]
    fn lanes(s: usize) -> __m512i {
        let s = s as i32;
        _mm512_mullo_epi32(
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            _mm512_set1_epi32(s),
        )
    }

    fn mask(n: usize) -> u16 {
        if n >= 16 {
            0xffff
        } else {
            ((1u32 << n) - 1) as u16
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16,avx512vl")]
    pub unsafe fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
        let idx = lanes(cols);
        unsafe {
            for c in 0..cols {
                let mut r = 0;
                while r < rows {
                    let m = mask(rows - r);
                    let v = _mm512_mask_i32gather_ps::<4>(
                        _mm512_setzero_ps(),
                        m,
                        idx,
                        src.as_ptr().add(r * cols + c),
                    );
                    _mm512_mask_storeu_ps(dst.as_mut_ptr().add(c * rows + r), m, v);
                    r += 16;
                }
            }
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16,avx512vl")]
    pub unsafe fn convert_transposed(
        src: &[f32],
        rows: usize,
        cols: usize,
        dst: &mut [u16],
        ld: usize,
    ) {
        let idx = lanes(cols);
        unsafe {
            for c in 0..cols {
                let mut r = 0;
                while r < ld {
                    let m = mask(rows.saturating_sub(r));
                    let v = _mm512_mask_i32gather_ps::<4>(
                        _mm512_setzero_ps(),
                        m,
                        idx,
                        src.as_ptr().add((r * cols + c).min(rows * cols - 1)),
                    );
                    let h: __m256i = std::mem::transmute(_mm512_cvtneps_pbh(v));
                    _mm256_mask_storeu_epi16(
                        dst.as_mut_ptr().add(c * ld + r).cast(),
                        mask(ld - r),
                        h,
                    );
                    r += 16;
                }
            }
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16,avx512vl")]
    pub unsafe fn convert(src: &[f32], dst: &mut [u16]) {
        let n = src.len();
        let mut i = 0;
        unsafe {
            while i + 16 <= n {
                let h = _mm512_cvtneps_pbh(_mm512_loadu_ps(src.as_ptr().add(i)));
                _mm256_storeu_si256(
                    dst.as_mut_ptr().add(i).cast(),
                    std::mem::transmute::<__m256bh, __m256i>(h),
                );
                i += 16;
            }
            if i < n {
                let m: u16 = (1u32 << (n - i)).wrapping_sub(1) as u16;
                let h = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, src.as_ptr().add(i)));
                _mm256_mask_storeu_epi16(
                    dst.as_mut_ptr().add(i).cast(),
                    m,
                    std::mem::transmute::<__m256bh, __m256i>(h),
                );
            }
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16,avx512vl")]
    pub unsafe fn interleave(even: &[f32], odd: &[f32], dst: &mut [u16]) {
        let n = even.len();
        let mut i = 0;
        unsafe {
            let pair =
                |m: u16, i: usize| {
                    let e: __m256i = std::mem::transmute(_mm512_cvtneps_pbh(
                        _mm512_maskz_loadu_ps(m, even.as_ptr().add(i)),
                    ));
                    let o: __m256i = std::mem::transmute(_mm512_cvtneps_pbh(
                        _mm512_maskz_loadu_ps(m, odd.as_ptr().add(i)),
                    ));
                    // Each 32-bit lane: the even row's value low, the odd row's high, which in
                    // memory is [even, odd].
                    _mm512_or_si512(
                        _mm512_cvtepu16_epi32(e),
                        _mm512_slli_epi32(_mm512_cvtepu16_epi32(o), 16),
                    )
                };
            while i + 16 <= n {
                _mm512_storeu_si512(dst.as_mut_ptr().add(2 * i).cast(), pair(0xffff, i));
                i += 16;
            }
            if i < n {
                let m: u16 = (1u32 << (n - i)).wrapping_sub(1) as u16;
                _mm512_mask_storeu_epi32(dst.as_mut_ptr().add(2 * i).cast(), m, pair(m, i));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_even() {
        assert_eq!(bf16(1.0), 0x3f80);
        // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: ties go to the even mantissa (1.0).
        assert_eq!(bf16(1.0 + 1.0 / 256.0), 0x3f80);
        // 1 + 3·2^-8 is halfway between 1 + 2^-7 and 1 + 2^-6: even is 1 + 2^-6.
        assert_eq!(f32_of(bf16(1.0 + 3.0 / 256.0)), 1.0 + 1.0 / 64.0);
        assert_eq!(f32_of(bf16(1.0 + 1.1 / 256.0)), 1.0 + 1.0 / 128.0);
        assert_eq!(f32_of(bf16(-2.5)), -2.5);
        assert!(f32_of(bf16(f32::NAN)).is_nan());
        assert_eq!(f32_of(bf16(f32::INFINITY)), f32::INFINITY);
    }

    #[test]
    fn vector_rounding_matches_the_scalar_one() {
        if !available_for_tests() {
            return;
        }
        for n in [0, 1, 15, 16, 17, 40] {
            let src: Vec<f32> = (0..n)
                .map(|i| (i as f32 * 0.731).sin() * 1e3 + 1.0 / 256.0)
                .collect();
            let odd: Vec<f32> = src.iter().map(|x| -x * 0.37).collect();
            let mut d = vec![7u16; n + 1];
            convert(&src, &mut d);
            assert!(src.iter().zip(&d).all(|(x, h)| bf16(*x) == *h));
            assert_eq!(d[n], 7, "nothing written past the end");
            let mut pi = vec![7u16; 2 * n + 1];
            interleave(&src, &odd, &mut pi);
            for i in 0..n {
                assert_eq!((pi[2 * i], pi[2 * i + 1]), (bf16(src[i]), bf16(odd[i])));
            }
            assert_eq!(pi[2 * n], 7);
        }
        for (rows, cols) in [(32, 300), (5, 1), (17, 3), (1, 20)] {
            let src: Vec<f32> = (0..rows * cols).map(|i| i as f32 * 0.5 - 3.0).collect();
            let mut t = vec![f32::NAN; rows * cols + 1];
            transpose(&src, rows, cols, &mut t);
            let ld = pad(rows);
            let mut h = vec![7u16; cols * ld + 1];
            convert_transposed(&src, rows, cols, &mut h, ld);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(t[c * rows + r], src[r * cols + c]);
                    assert_eq!(h[c * ld + r], bf16(src[r * cols + c]));
                }
            }
            for c in 0..cols {
                assert!(h[c * ld + rows..(c + 1) * ld].iter().all(|&x| x == 0));
            }
            assert!(t[rows * cols].is_nan() && h[cols * ld] == 7);
        }
    }

    #[test]
    fn matmul_matches_f64_on_the_same_bf16_inputs() {
        if !available_for_tests() {
            return;
        }
        for (m, k, n) in [
            (32, 32, 32),
            (64, 96, 32),
            (32, 416, 416),
            (96, 32, 160),
            (7, 64, 45),
            (300, 32, 1),
        ] {
            let (lda, ldb, ldc) = (k + 32, 2 * pad(n) + 64, n + 3);
            let a: Vec<u16> = (0..pad(m) * lda)
                .map(|i| bf16(((i * 37 % 101) as f32 - 50.0) / 31.0))
                .collect();
            let b: Vec<u16> = (0..k / 2 * ldb)
                .map(|i| bf16(((i * 53 % 97) as f32 - 48.0) / 29.0))
                .collect();
            let mut c = vec![f32::NAN; m * ldc];
            matmul(m, k, n, &a, lda, &b, ldb, &mut c, ldc);
            for i in 0..m {
                for j in n..ldc {
                    assert!(c[i * ldc + j].is_nan(), "written outside C at ({i},{j})");
                }
                for j in 0..n {
                    let (mut want, mut mag) = (0.0f64, 0.0f64);
                    for p in 0..k {
                        let x = f64::from(f32_of(a[i * lda + p]));
                        let y = f64::from(f32_of(b[p / 2 * ldb + 2 * j + p % 2]));
                        want += x * y;
                        mag += (x * y).abs();
                    }
                    let got = f64::from(c[i * ldc + j]);
                    assert!(
                        // Products of two bf16 are exact in f32; only the k additions round: |err| <= k·u·Σ|xy|.
                        (got - want).abs() <= k as f64 * 2f64.powi(-24) * mag + 1e-30,
                        "{m}×{k}×{n} at ({i},{j}): {got} vs {want}"
                    );
                }
            }
        }
    }
}
