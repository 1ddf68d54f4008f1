//! The portable dot-product kernel: plain Rust, i16 × i16 → i32, wrapping.

/// `Σ w[i]·x[i]` wrapping at 32 bits, `w` as i16 little-endian bytes,
/// over `n = min(w.len() / 2, x.len())` terms (see [`super`]).
///
/// ```
/// use firmware::policy::kernel::portable::dot;
/// let w = [3u8, 0, 0xfe, 0xff]; // 3, -2
/// assert_eq!(dot(&w, &[100, 7]), 286);
/// assert_eq!(dot(&w, &[100]), 300); // shorter x: fewer terms
/// ```
#[inline]
pub fn dot(w: &[u8], x: &[i16]) -> i32 {
    w.chunks_exact(2).zip(x).fold(0i32, |acc, (pair, &xi)| {
        let wi = match *pair {
            [lo, hi] => i16::from_le_bytes([lo, hi]),
            _ => 0,
        };
        acc.wrapping_add(i32::from(wi).wrapping_mul(i32::from(xi)))
    })
}
