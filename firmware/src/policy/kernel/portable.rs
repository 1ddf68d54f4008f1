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

/// Matrix-vector product: `out[j] = dot(row j, x)` where row `j` is bytes
/// `2·x.len()·j ..` of `w` (rows of `x.len()` i16 LE), for every
/// `j < out.len()`; a row cut short by the end of `w` gets fewer terms.
///
/// ```
/// use firmware::policy::kernel::portable::dot_rows;
/// let w = [1u8, 0, 2, 0, 3, 0, 4, 0]; // rows [1, 2] and [3, 4]
/// let mut out = [0i32; 2];
/// dot_rows(&w, &[5, 6], &mut out);
/// assert_eq!(out, [17, 39]);
/// ```
#[inline]
pub fn dot_rows(w: &[u8], x: &[i16], out: &mut [i32]) {
    let row_bytes = x.len().saturating_mul(2);
    for (j, o) in out.iter_mut().enumerate() {
        let row = w.get(j.saturating_mul(row_bytes)..).unwrap_or(&[]);
        *o = dot(row.get(..row_bytes.min(row.len())).unwrap_or(&[]), x);
    }
}
