//! The SMLAD dot-product kernel for Cortex-M4/M7 (thumbv7em, DSP extension).
//!
//! Same function as [`super::portable::dot`] (see [`super`]): bit-identical
//! because SMLAD keeps bits `31:0` of each dual multiply-accumulate, which is
//! the wrapping 32-bit sum the portable kernel computes. Its host-side model is
//! [`super::model::dot`].
//!
//! Fast path (both slices 4-byte aligned, as the blob's weight rows and the
//! forward pass's scratch buffers are): one `asm!` block over all whole
//! 8-term blocks. Its loop handles 16 terms per iteration: `LDM` of four
//! packed weight pairs, `LDM` of four packed activation pairs and four `SMLAD`,
//! twice, then `SUBS`/`BNE`: 14 instructions per 16 MACs (0.875 per MAC); an
//! odd 8-term block is done once before the loop. SMLAD on single pairs
//! handles the last `n mod 8` terms, and unaligned slices entirely (ARMv7-M
//! `LDR` tolerates unaligned addresses, `LDM` does not).
//!
//! [`dot_rows`] (the forward pass's matrix-vector product) goes further: two
//! rows per pass share every activation load, 0.75 instructions per MAC in
//! the inner loop. Measured under QEMU (mps2-an386, one instruction per
//! translation block, whole `Policy::forward_with` including normalisation
//! and the tanh head; `cargo xtask bench-firmware`): 61 776 instructions for
//! 4-256-256-1 (0.92 per MAC) and 7 326 for 4-64-64-1 (1.66 per MAC, where
//! per-row and per-layer overhead weighs more: 8 instructions per row in this
//! kernel's pair loop, about 8 per row for bias and requantisation, about
//! 180 per layer); the portable kernel takes 381 844 and 33 558.

use core::arch::asm;

/// `true` when `p` is 4-byte aligned (`LDM`'s requirement).
#[inline(always)]
fn aligned4<T>(p: *const T) -> bool {
    (p as usize) & 3 == 0
}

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

/// `acc` plus the first `8 · blocks` terms with `LDM`/`SMLAD`. Returns `acc`
/// unchanged (and reads nothing) unless both slices are 4-byte aligned and
/// hold at least `16 · blocks` bytes each.
#[inline(always)]
fn blocks8(w: &[u8], x: &[i16], blocks: usize, acc: i32) -> i32 {
    let need = blocks.saturating_mul(16);
    if blocks == 0
        || w.len() < need
        || x.len().saturating_mul(2) < need
        || !aligned4(w.as_ptr())
        || !aligned4(x.as_ptr())
    {
        return acc;
    }
    let mut acc = acc;
    // SAFETY: checked just above: both pointers are 4-byte aligned (LDM's
    // requirement) and both slices hold at least 16·blocks bytes, exactly what
    // the block reads (one LDM of 16 bytes from each per 8-term block); it only
    // reads memory and writes the named scratch registers and the flags.
    unsafe {
        asm!(
            // n = blocks / 2 (16-term iterations); C = the odd 8-term block.
            "lsrs {n}, {n}, #1",
            "bcc 1f",
            "ldm {pw}!, {{r2, r3, r4, r5}}",
            "ldm {px}!, {{r8, r9, r10, r11}}",
            "smlad {acc}, r2, r8, {acc}",
            "smlad {acc}, r3, r9, {acc}",
            "smlad {acc}, r4, r10, {acc}",
            "smlad {acc}, r5, r11, {acc}",
            "1:",
            "cmp {n}, #0",
            "beq 3f",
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
            "3:",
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

/// Pairs of rows with shared activation loads: rows `2k` and `2k+1` of `w`
/// (each `x.len()` i16 long) against `x`, results into `out[2k]`,
/// `out[2k+1]`, for `k < pairs`. Requires (checked by the caller,
/// [`dot_rows`]): `w`, `x` 4-byte aligned, `x.len()` a positive multiple of 8,
/// `w` at least `2 · pairs · 2 · x.len()` bytes, `out` at least `2 · pairs`.
///
/// Inner loop per 16 terms of two rows: `LDM` of x, `LDM` of row A, 4 SMLAD,
/// `LDM` of row B, 4 SMLAD, twice, then `SUBS`/`BNE`: 24 instructions per 32
/// MACs (0.75 per MAC); 16 more per pair of rows (set-up, store, pointer
/// updates).
#[inline(always)]
fn row_pairs(w: &[u8], x: &[i16], pairs: usize, out: &mut [i32]) {
    let n = x.len();
    let row_bytes = n.saturating_mul(2);
    let need_w = pairs.saturating_mul(2).saturating_mul(row_bytes);
    if pairs == 0
        || n == 0
        || n & 7 != 0
        || w.len() < need_w
        || out.len() < pairs.saturating_mul(2)
        || !aligned4(w.as_ptr())
        || !aligned4(x.as_ptr())
    {
        return;
    }
    let pw_b = w.get(row_bytes..).unwrap_or(&[]).as_ptr();
    // One past the last word written; `pairs >= 1` here, so the loop's
    // `out == out_end` test ends it after exactly `pairs` passes.
    let out_end = out.as_mut_ptr().wrapping_add(pairs.saturating_mul(2));
    // SAFETY: checked just above: `w` and `x` are 4-byte aligned (LDM), every
    // row is a whole number of 16-byte blocks (n multiple of 8, so the next row
    // stays aligned), `w` holds the 2·pairs rows the loop reads, `x` the n
    // values read per row and `out` the 2·pairs words written (STRD, 4-byte
    // aligned as an i32 slice). r6/r7 (not allocatable in Rust asm) are saved
    // and restored on the stack; the 20-byte context pushed below is popped
    // before the block ends; all other registers used are declared clobbered.
    unsafe {
        asm!(
            "push {{r6, r7}}",
            // Context: [sp] x base, [sp+4] 8-term blocks per row, [sp+8] out
            // pointer, [sp+12] end of out (after the last pair), [sp+16] row
            // bytes.
            "push {{r2, r3, r4, r5, r10}}",
            "1:",
            "ldr r12, [sp]",
            "ldr lr, [sp, #4]",
            "movs r10, #0",
            "movs r11, #0",
            "lsrs lr, lr, #1",
            "bcc 2f",
            "ldm r12!, {{r6, r7, r8, r9}}",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "smlad r10, r2, r6, r10",
            "smlad r10, r3, r7, r10",
            "smlad r10, r4, r8, r10",
            "smlad r10, r5, r9, r10",
            "ldm r1!, {{r2, r3, r4, r5}}",
            "smlad r11, r2, r6, r11",
            "smlad r11, r3, r7, r11",
            "smlad r11, r4, r8, r11",
            "smlad r11, r5, r9, r11",
            // Z is still that of `lsrs` (LDM and SMLAD leave N, Z, C alone):
            // no 16-term iteration when blocks / 2 == 0.
            "2:",
            "beq 4f",
            "3:",
            "ldm r12!, {{r6, r7, r8, r9}}",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "smlad r10, r2, r6, r10",
            "smlad r10, r3, r7, r10",
            "smlad r10, r4, r8, r10",
            "smlad r10, r5, r9, r10",
            "ldm r1!, {{r2, r3, r4, r5}}",
            "smlad r11, r2, r6, r11",
            "smlad r11, r3, r7, r11",
            "smlad r11, r4, r8, r11",
            "smlad r11, r5, r9, r11",
            "ldm r12!, {{r6, r7, r8, r9}}",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "smlad r10, r2, r6, r10",
            "smlad r10, r3, r7, r10",
            "smlad r10, r4, r8, r10",
            "smlad r10, r5, r9, r10",
            "ldm r1!, {{r2, r3, r4, r5}}",
            "smlad r11, r2, r6, r11",
            "smlad r11, r3, r7, r11",
            "smlad r11, r4, r8, r11",
            "smlad r11, r5, r9, r11",
            "subs lr, lr, #1",
            "bne 3b",
            "4:",
            "ldr r2, [sp, #8]",
            "strd r10, r11, [r2], #8",
            "str r2, [sp, #8]",
            // Row A's pointer now starts row B; row B's starts the next pair.
            "ldr r3, [sp, #16]",
            "mov r0, r1",
            "add r1, r1, r3",
            "ldr r3, [sp, #12]",
            "cmp r2, r3",
            "bne 1b",
            "add sp, sp, #20",
            "pop {{r6, r7}}",
            inout("r0") w.as_ptr() => _,
            inout("r1") pw_b => _,
            inout("r2") x.as_ptr() => _,
            inout("r3") n / 8 => _,
            inout("r4") out.as_mut_ptr() => _,
            inout("r5") out_end => _,
            inout("r10") row_bytes => _,
            out("r8") _, out("r9") _, out("r11") _, out("r12") _, out("lr") _,
        );
    }
}

/// Matrix-vector product: `out[j] = dot(row j, x)` where row `j` is bytes
/// `2·x.len()·j ..` of `w` (rows of `x.len()` i16 LE, as the blob stores
/// them), for every `j < out.len()`; exactly [`dot`] on each row (a row cut
/// short by the end of `w` gets fewer terms), so bit-identical to
/// [`super::portable::dot_rows`].
///
/// Fast path (aligned `w` and `x`, `x.len()` a multiple of 8, `w` long
/// enough, as in the forward pass): two rows at a time sharing each
/// activation load, 0.75 instructions per MAC in the inner loop.
///
/// This module exists only on thumbv7em, where doctests cannot run, and
/// rustdoc collects doctests on the host, where it is compiled out; so the
/// example below is not compile-checked. What checks it instead: the
/// `kernel-check` binary (`firmware/ecu/src/bin/kernel-check.rs`) runs the
/// whole forward pass of a 4-64-64-1 blob (whose matrix-vector products are
/// this function) with `Kernel::Dsp` and `Kernel::Portable` on 200 states on
/// the target and counts any difference, and `tests/tests/qemu_ecu.rs`
/// (`portable_and_dsp_kernels_agree_on_the_target`) boots it under QEMU and
/// compares its checksum with the host's; on the host, the run doctests of
/// [`super::model::dot_rows`] and `Kernel::Dsp` exercise this kernel's
/// semantic model.
///
/// ```ignore
/// // thumbv7em only (checked by kernel-check under QEMU, see above):
/// use firmware::policy::kernel::{dsp, portable};
/// let w = [1u8, 0, 2, 0, 3, 0, 4, 0];
/// let (mut a, mut b) = ([0i32; 2], [0i32; 2]);
/// dsp::dot_rows(&w, &[5, 6], &mut a);
/// portable::dot_rows(&w, &[5, 6], &mut b);
/// assert_eq!(a, b);
/// ```
#[inline]
pub fn dot_rows(w: &[u8], x: &[i16], out: &mut [i32]) {
    let n = x.len();
    let row_bytes = n.saturating_mul(2);
    let rows = out.len();
    let fast = n != 0
        && n & 7 == 0
        && aligned4(w.as_ptr())
        && aligned4(x.as_ptr())
        && w.len() >= rows.saturating_mul(row_bytes);
    let mut done = 0usize;
    if fast {
        let pairs = rows / 2;
        row_pairs(w, x, pairs, out);
        done = pairs.saturating_mul(2);
    }
    for (j, o) in out.iter_mut().enumerate().skip(done) {
        let row = w.get(j.saturating_mul(row_bytes)..).unwrap_or(&[]);
        *o = dot(row.get(..row_bytes.min(row.len())).unwrap_or(&[]), x);
    }
}

/// `Σ w[i]·x[i]` wrapping at 32 bits with SMLAD, `w` as i16 little-endian
/// bytes, over `n = min(w.len() / 2, x.len())` terms; bit-identical to
/// [`super::portable::dot`] for every input.
///
/// Not compile-checked for the reason given at [`dot_rows`]; `kernel-check`
/// runs `dsp::dot` against `portable::dot` on the target over every length
/// 0..=300 at every alignment (QEMU test
/// `portable_and_dsp_kernels_agree_on_the_target`).
///
/// ```ignore
/// // thumbv7em only (checked by kernel-check under QEMU):
/// use firmware::policy::kernel::{dsp, portable};
/// let w = [1u8, 0, 2, 0, 3, 0];
/// assert_eq!(dsp::dot(&w, &[4, 5, 6]), portable::dot(&w, &[4, 5, 6]));
/// ```
#[inline]
pub fn dot(w: &[u8], x: &[i16]) -> i32 {
    let n = core::cmp::min(w.len() / 2, x.len());
    let mut acc = 0i32;
    let mut done = 0usize;
    if aligned4(w.as_ptr()) && aligned4(x.as_ptr()) {
        let blocks = n / 8;
        acc = blocks8(w, x, blocks, acc);
        done = blocks.saturating_mul(8);
        if done == n {
            return acc;
        }
    }
    let wt = w
        .get(done.saturating_mul(2)..n.saturating_mul(2))
        .unwrap_or(&[]);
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
