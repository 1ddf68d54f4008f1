//! Host-side semantic model of the SMLALD DSP kernel.
//!
//! It processes the terms exactly as `dsp::dot` does: consecutive pairs
//! `(2k, 2k+1)` packed into 32-bit words (low half = even index, as a
//! little-endian 32-bit load gives), one SMLALD per pair in order, and a last
//! odd term added with a 64-bit multiply-add. [`smlald`] reproduces the
//! ARMv7E-M pseudo-code: both products and the 64-bit accumulator are added
//! at full precision and bits `63:0` are kept.

/// One SMLALD: `acc + rn[15:0]·rm[15:0] + rn[31:16]·rm[31:16]`, keeping bits
/// `63:0` (ARMv7-M ARM, A7.7.135: `RdHi:RdLo` as one 64-bit accumulator).
///
/// ```
/// use firmware::policy::kernel::model::{pack, smlald};
/// assert_eq!(smlald(pack(2, 3), pack(5, 7), 1), 1 + 10 + 21);
/// // (-2^15)² · 2 = 2^31 does not fit 32 bits; the 64-bit accumulator keeps it.
/// assert_eq!(smlald(pack(i16::MIN, i16::MIN), pack(i16::MIN, i16::MIN), 0), 1 << 31);
/// ```
pub fn smlald(rn: u32, rm: u32, acc: i64) -> i64 {
    let lo = |v: u32| i64::from(v as u16 as i16);
    let hi = |v: u32| i64::from((v >> 16) as u16 as i16);
    acc.wrapping_add(lo(rn) * lo(rm))
        .wrapping_add(hi(rn) * hi(rm))
}

/// Packs two i16 as SMLALD sees them after a little-endian 32-bit load.
///
/// ```
/// use firmware::policy::kernel::model::pack;
/// assert_eq!(pack(1, -1), 0xffff_0001);
/// ```
pub fn pack(lo: i16, hi: i16) -> u32 {
    u32::from(lo as u16) | (u32::from(hi as u16) << 16)
}

/// The model of `dsp::dot`: the same bits as the SMLALD kernel on the target.
///
/// ```
/// use firmware::policy::kernel::{model, portable};
/// let w = [0xff, 0x7f, 0x01, 0x80, 0x05, 0x00];
/// let x = [i16::MAX, -3, 9];
/// assert_eq!(model::dot(&w, &x), portable::dot(&w, &x));
/// ```
pub fn dot(w: &[u8], x: &[i16]) -> i64 {
    let n = core::cmp::min(w.len() / 2, x.len());
    let (w, x) = (
        w.get(..n.saturating_mul(2)).unwrap_or(&[]),
        x.get(..n).unwrap_or(&[]),
    );
    let mut acc = 0i64;
    let wp = w.chunks_exact(4);
    let xp = x.chunks_exact(2);
    let (w_rem, x_rem) = (wp.remainder(), xp.remainder());
    for (wc, xc) in wp.zip(xp) {
        let rn = match *wc {
            [a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => 0,
        };
        let rm = match *xc {
            [lo, hi] => pack(lo, hi),
            _ => 0,
        };
        acc = smlald(rn, rm, acc);
    }
    if let ([lo, hi], [xi]) = (w_rem, x_rem) {
        let wi = i16::from_le_bytes([*lo, *hi]);
        acc = acc.wrapping_add(i64::from(wi) * i64::from(*xi));
    }
    acc
}

/// The model of `dsp::dot_rows`: [`dot`] on each row of `x.len()` i16.
///
/// ```
/// use firmware::policy::kernel::model::dot_rows;
/// let mut out = [0i64; 2];
/// dot_rows(&[1, 0, 2, 0, 3, 0, 4, 0], &[5, 6], &mut out);
/// assert_eq!(out, [17, 39]);
/// ```
pub fn dot_rows(w: &[u8], x: &[i16], out: &mut [i64]) {
    super::each_row(w, x, out, dot);
}
