//! The portable dot-product kernel: plain Rust, i16 × i16 summed exactly in i64.

/// `Σ w[i]·x[i]` exactly in `i64`, `w` as i16 little-endian bytes, over
/// `n = min(w.len() / 2, x.len())` terms (see [`super`]).
///
/// ```
/// use firmware::policy::kernel::portable::dot;
/// let w = [3u8, 0, 0xfe, 0xff]; // 3, -2
/// assert_eq!(dot(&w, &[100, 7]), 286);
/// assert_eq!(dot(&w, &[100]), 300); // shorter x: fewer terms
/// ```
#[inline]
pub fn dot(w: &[u8], x: &[i16]) -> i64 {
    // Two terms per step from one 32-bit little-endian word of weights. Each
    // pair sum is at most 2^31 in magnitude, so it is formed in i64 too.
    let wp = w.chunks_exact(4);
    let xp = x.chunks_exact(2);
    let mut acc = 0i64;
    for (wc, xc) in wp.zip(xp) {
        if let ([a, b, c, d], [x0, x1]) = (wc, xc) {
            let word = u32::from_le_bytes([*a, *b, *c, *d]);
            let w0 = i64::from(word as u16 as i16);
            let w1 = i64::from((word >> 16) as u16 as i16);
            acc = acc
                .wrapping_add(w0 * i64::from(*x0))
                .wrapping_add(w1 * i64::from(*x1));
        }
    }
    // At most one term left: an odd length of `w / 2` or `x`, or both.
    let n = core::cmp::min(w.len() / 2, x.len());
    if n & 1 == 1 {
        let i = n.saturating_sub(1);
        let at = i.saturating_mul(2);
        let wi = match (w.get(at), w.get(at.saturating_add(1))) {
            (Some(&lo), Some(&hi)) => i16::from_le_bytes([lo, hi]),
            _ => 0,
        };
        acc = acc.wrapping_add(i64::from(wi) * i64::from(x.get(i).copied().unwrap_or(0)));
    }
    acc
}

/// Matrix-vector product: `out[j] = dot(row j, x)` where row `j` is bytes
/// `2·x.len()·j ..` of `w` (rows of `x.len()` i16 LE), for every
/// `j < out.len()`; a row cut short by the end of `w` gets fewer terms.
///
/// ```
/// use firmware::policy::kernel::portable::dot_rows;
/// let w = [1u8, 0, 2, 0, 3, 0, 4, 0]; // rows [1, 2] and [3, 4]
/// let mut out = [0i64; 2];
/// dot_rows(&w, &[5, 6], &mut out);
/// assert_eq!(out, [17, 39]);
/// ```
#[inline]
pub fn dot_rows(w: &[u8], x: &[i16], out: &mut [i64]) {
    super::each_row(w, x, out, dot);
}
