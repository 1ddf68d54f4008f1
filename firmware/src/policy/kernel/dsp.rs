//! The SMLAD dot-product kernel for Cortex-M4/M7 (thumbv7em, DSP extension).
//!
//! Same function as [`super::portable::dot`] (see [`super`]): bit-identical
//! because SMLAD keeps bits `31:0` of each dual multiply-accumulate, which is
//! the wrapping 32-bit sum the portable kernel computes. Its host-side model is
//! [`super::model::dot`].
//!
//! Fast path (both slices 4-byte aligned, as the blob's weight rows and the
//! forward pass's scratch buffers are): an unrolled loop over 16 terms per
//! iteration, `LDM` of four packed weight pairs, `LDM` of four packed
//! activation pairs and four `SMLAD`, twice, then `SUBS`/`BNE`: 14
//! instructions per 16 MACs (0.875 per MAC). An 8-term block and SMLAD on
//! single pairs handle the rest; unaligned slices take the single-pair path
//! (ARMv7-M `LDR` tolerates unaligned addresses, `LDM` does not).

use core::arch::asm;

/// One SMLAD: `acc + lo(a)·lo(b) + hi(a)·hi(b)`, bits `31:0`.
#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let out: i32;
    // SAFETY: SMLAD only reads three registers and writes one (and the sticky
    // Q flag, which we do not promise to preserve); no memory is touched.
    unsafe {
        asm!(
            "smlad {out}, {a}, {b}, {acc}",
            out = lateout(reg) out,
            a = in(reg) a,
            b = in(reg) b,
            acc = in(reg) acc,
            options(pure, nomem, nostack),
        );
    }
    out
}

/// Sixteen terms per iteration over `blocks` blocks; `w` and `x` must be
/// 4-byte aligned and hold at least `32 · blocks` bytes each.
#[inline(always)]
fn blocks16(w: &[u8], x: &[i16], blocks: usize, acc: i32) -> i32 {
    let need = blocks.saturating_mul(32);
    if blocks == 0
        || w.len() < need
        || x.len().saturating_mul(2) < need
        || (w.as_ptr() as usize) % 4 != 0
        || (x.as_ptr() as usize) % 4 != 0
    {
        return acc;
    }
    let mut acc = acc;
    // SAFETY: checked just above: both pointers are 4-byte aligned (LDM's
    // requirement) and both slices hold at least 32·blocks bytes, exactly what
    // the loop reads (two LDM of 16 bytes per iteration from each); the block
    // only reads memory, writes the named scratch registers and the flags.
    unsafe {
        asm!(
            "2:",
            "ldm {pw}!, {{r2, r3, r4, r5}}",
            "ldm {px}!, {{r8, r9, r10, r11}}",
            "smlad {acc}, r2, r8, {acc}",
            "smlad {acc}, r3, r9, {acc}",
            "smlad {acc}, r4, r10, {acc}",
            "smlad {acc}, r5, r11, {acc}",
            "ldm {pw}!, {{r2, r3, r4, r5}}",
            "ldm {px}!, {{r8, r9, r10, r11}}",
            "smlad {acc}, r2, r8, {acc}",
            "smlad {acc}, r3, r9, {acc}",
            "smlad {acc}, r4, r10, {acc}",
            "smlad {acc}, r5, r11, {acc}",
            "subs {n}, {n}, #1",
            "bne 2b",
            pw = inout(reg) w.as_ptr() => _,
            px = inout(reg) x.as_ptr() => _,
            n = inout(reg) blocks => _,
            acc = inout(reg) acc,
            out("r2") _, out("r3") _, out("r4") _, out("r5") _,
            out("r8") _, out("r9") _, out("r10") _, out("r11") _,
            options(readonly, nostack),
        );
    }
    acc
}

/// Eight terms; `w` and `x` must be 4-byte aligned and hold 16 bytes each.
#[inline(always)]
fn block8(w: &[u8], x: &[i16], acc: i32) -> i32 {
    if w.len() < 16
        || x.len() < 8
        || (w.as_ptr() as usize) % 4 != 0
        || (x.as_ptr() as usize) % 4 != 0
    {
        return acc;
    }
    let mut acc = acc;
    // SAFETY: checked just above: both pointers are 4-byte aligned and both
    // slices hold at least the 16 bytes the two LDM read; only the named
    // scratch registers and the flags are written.
    unsafe {
        asm!(
            "ldm {pw}, {{r2, r3, r4, r5}}",
            "ldm {px}, {{r8, r9, r10, r11}}",
            "smlad {acc}, r2, r8, {acc}",
            "smlad {acc}, r3, r9, {acc}",
            "smlad {acc}, r4, r10, {acc}",
            "smlad {acc}, r5, r11, {acc}",
            pw = in(reg) w.as_ptr(),
            px = in(reg) x.as_ptr(),
            acc = inout(reg) acc,
            out("r2") _, out("r3") _, out("r4") _, out("r5") _,
            out("r8") _, out("r9") _, out("r10") _, out("r11") _,
            options(readonly, nostack),
        );
    }
    acc
}

/// `Σ w[i]·x[i]` wrapping at 32 bits with SMLAD, `w` as i16 little-endian
/// bytes, over `n = min(w.len() / 2, x.len())` terms; bit-identical to
/// [`super::portable::dot`] for every input.
///
/// ```ignore
/// // thumbv7em only (run by the ECU's QEMU test):
/// use firmware::policy::kernel::{dsp, portable};
/// let w = [1u8, 0, 2, 0, 3, 0];
/// assert_eq!(dsp::dot(&w, &[4, 5, 6]), portable::dot(&w, &[4, 5, 6]));
/// ```
#[inline]
pub fn dot(w: &[u8], x: &[i16]) -> i32 {
    let n = core::cmp::min(w.len() / 2, x.len());
    let mut acc = 0i32;
    let mut done = 0usize;
    if (w.as_ptr() as usize) % 4 == 0 && (x.as_ptr() as usize) % 4 == 0 {
        let b16 = n / 16;
        acc = blocks16(w, x, b16, acc);
        done = b16 * 16;
        if n - done >= 8 {
            acc = block8(
                w.get(done * 2..).unwrap_or(&[]),
                x.get(done..).unwrap_or(&[]),
                acc,
            );
            done += 8;
        }
    }
    let wt = w.get(done * 2..n * 2).unwrap_or(&[]);
    let xt = x.get(done..n).unwrap_or(&[]);
    let wp = wt.chunks_exact(4);
    let xp = xt.chunks_exact(2);
    let (w_rem, x_rem) = (wp.remainder(), xp.remainder());
    for (wc, xc) in wp.zip(xp) {
        if let ([a, b, c, d], [lo, hi]) = (wc, xc) {
            let rn = u32::from_le_bytes([*a, *b, *c, *d]);
            let rm = u32::from(*lo as u16) | (u32::from(*hi as u16) << 16);
            acc = smlad(rn, rm, acc);
        }
    }
    if let ([lo, hi], [xi]) = (w_rem, x_rem) {
        let wi = i16::from_le_bytes([*lo, *hi]);
        acc = acc.wrapping_add(i32::from(wi).wrapping_mul(i32::from(*xi)));
    }
    acc
}
