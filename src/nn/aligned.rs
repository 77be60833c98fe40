//! A zero-initialised heap buffer of `u16` or `f32` whose first element sits on a 64-byte
//! boundary. The matrix unit loads and stores tiles 64 bytes a row; a `Vec`'s allocation
//! is only 16-byte aligned (glibc), so with a `Vec` every tile row straddles two cache
//! lines. Measured on this machine (`amx::matmul`, 416 × 416 × 32): 20.6 µs with all three
//! operands 16 bytes off a line, 6.9 µs with all three on one (README, "bf16 speed").

use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

#[repr(C, align(64))]
#[derive(Clone, Copy)]
struct Line([u8; 64]);

mod sealed {
    pub trait Sealed {}
    impl Sealed for u16 {}
    impl Sealed for f32 {}
}

/// Element types for which every bit pattern is a value, all-zero bits are zero and the
/// alignment is at most 64: `u16` and `f32`. Sealed, since the `unsafe` below relies on it.
pub trait Elem: sealed::Sealed + Copy + 'static {}
impl Elem for u16 {}
impl Elem for f32 {}

pub struct Aligned<T: Elem> {
    lines: Vec<Line>,
    len: usize,
    _t: PhantomData<T>,
}

impl<T: Elem> Aligned<T> {
    /// `len` zeros.
    pub fn zeroed(len: usize) -> Aligned<T> {
        let bytes = len
            .checked_mul(size_of::<T>())
            .expect("Aligned: size overflows");
        Aligned {
            lines: vec![Line([0; 64]); bytes.div_ceil(64)],
            len,
            _t: PhantomData,
        }
    }
}

impl<T: Elem> Deref for Aligned<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        // SAFETY: `lines` holds at least len · size_of::<T>() initialised bytes (zeroed(),
        // never shrunk), aligned to 64 ≥ align_of::<T>(), and every bit pattern is a T
        // (`Elem`). An empty Vec's dangling pointer is aligned too.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<T>(), self.len) }
    }
}

impl<T: Elem> DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        // SAFETY: as `deref`, borrowed mutably through `&mut self`.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<T>(), self.len) }
    }
}

impl<T: Elem> Clone for Aligned<T> {
    fn clone(&self) -> Aligned<T> {
        Aligned {
            lines: self.lines.clone(),
            len: self.len,
            _t: PhantomData,
        }
    }
}

impl<T: Elem + PartialEq> PartialEq for Aligned<T> {
    fn eq(&self, other: &Aligned<T>) -> bool {
        **self == **other
    }
}

impl<T: Elem + std::fmt::Debug> std::fmt::Debug for Aligned<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        (**self).fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_on_a_line_holds_zeros_and_its_length() {
        for len in [0, 1, 31, 32, 33, 1000] {
            let mut a = Aligned::<u16>::zeroed(len);
            let mut b = Aligned::<f32>::zeroed(len);
            assert_eq!((a.len(), b.len()), (len, len));
            assert_eq!(a.as_ptr() as usize % 64, 0);
            assert_eq!(b.as_ptr() as usize % 64, 0);
            assert!(a.iter().all(|&x| x == 0) && b.iter().all(|&x| x == 0.0));
            a.iter_mut().for_each(|x| *x = 7);
            b.iter_mut().for_each(|x| *x = 0.5);
            let (c, d) = (a.clone(), b.clone());
            assert_eq!((c.as_ptr() as usize % 64, d.as_ptr() as usize % 64), (0, 0));
            assert_eq!((c, d), (a, b));
        }
    }
}
