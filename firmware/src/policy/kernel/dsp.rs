//! The SMLALD dot-product kernel for Cortex-M4/M7 (thumbv7em, DSP extension).
//!
//! Same function as [`super::portable::dot`] (see [`super`]): SMLALD adds two
//! 16 × 16-bit products to a 64-bit accumulator (`RdHi:RdLo`) at full
//! precision, so its sum is the exact one the portable kernel forms in `i64`.
//! Its host-side model is [`super::model::dot`].
//!
//! Fast path (both slices 4-byte aligned, as the blob's weight rows and the
//! forward pass's scratch buffers are): one `asm!` block over whole rows of
//! 8-term blocks. Its loop handles 16 terms per iteration: `LDM` of four
//! packed weight pairs, `LDM` of four packed activation pairs and four
//! `SMLALD`, twice, then `SUBS`/`BNE`: 14 instructions per 16 MACs (0.875 per
//! MAC); an odd 8-term block is done once before the loop. The weight pointer
//! runs on from one row into the next (the rows lie back to back), so a row
//! costs 13 more instructions (reload of the activation pointer and count,
//! clearing and storing the accumulator). SMLALD on single pairs handles the
//! last `n mod 8` terms, and unaligned slices entirely (ARMv7-M `LDR`
//! tolerates unaligned addresses, `LDM` does not).
//!
//! Why SMLALD and not SMLAD (format version 1): a 32-bit accumulator forced
//! the loader to bound `Σ|w|·ACT_MAX` per row, which cost the shipped actor two
//! bits of weight resolution and most of its quantisation error; the 64-bit
//! one cannot overflow (see [`crate::policy::blob`], "No overflow"). The
//! price, measured under QEMU by `cargo xtask bench-firmware` (whole
//! `Policy::forward_with`): 75 778 instructions for 4-256-256-1 (1.13 per
//! MAC; format 1's row-pair SMLAD kernel took 61 776) and 9 419 for 4-64-64-1
//! (7 326); two 64-bit accumulators plus their operands no longer fit the
//! registers, so rows cannot share activation loads.

use core::arch::asm;

/// `true` when `p` is 4-byte aligned (`LDM`'s requirement).
#[inline(always)]
fn aligned4<T>(p: *const T) -> bool {
    (p as usize) & 3 == 0
}

/// One SMLALD: `acc + lo(a)·lo(b) + hi(a)·hi(b)`, 64-bit.
#[inline(always)]
fn smlald(a: u32, b: u32, acc: i64) -> i64 {
    let mut lo = acc as u32;
    let mut hi = (acc >> 32) as u32;
    // SAFETY: SMLALD only reads four registers and writes two (RdLo and RdHi,
    // distinct operands as the instruction requires); no memory is touched and
    // no flags change.
    unsafe {
        asm!(
            "smlald {lo}, {hi}, {a}, {b}",
            lo = inout(reg) lo,
            hi = inout(reg) hi,
            a = in(reg) a,
            b = in(reg) b,
            options(pure, nomem, nostack),
        );
    }
    (u64::from(lo) | (u64::from(hi) << 32)) as i64
}

/// `out[j] = Σ_{i < n} row_j[i]·x[i]` for every `j < out.len()`, rows of
/// `n = x.len()` i16 back to back in `w`, with `LDM`/`SMLALD`. Does nothing
/// (and reads nothing) unless `out` is not empty, `n` is a positive multiple
/// of 8, both slices are 4-byte aligned and `w` holds `out.len()` rows.
#[inline(always)]
fn rows8(w: &[u8], x: &[i16], out: &mut [i64]) {
    let n = x.len();
    let rows = out.len();
    let need = rows.saturating_mul(n).saturating_mul(2);
    if rows == 0
        || n == 0
        || n & 7 != 0
        || w.len() < need
        || !aligned4(w.as_ptr())
        || !aligned4(x.as_ptr())
    {
        return;
    }
    // One past the last accumulator written; `rows >= 1` here, so the loop's
    // `out == out_end` test ends it after exactly `rows` passes.
    let out_end = out.as_mut_ptr().wrapping_add(rows);
    // SAFETY: checked just above: `w` and `x` are 4-byte aligned (LDM), every
    // row is a whole number of 16-byte blocks (n multiple of 8, so the next row
    // stays aligned), `w` holds the `rows` rows the loop reads, `x` the n values
    // read per row and `out` the `rows` i64 written (STRD, 8-byte aligned as an
    // i64 slice). r6/r7 (not allocatable in Rust asm) are saved and restored on
    // the stack; the 16-byte context pushed below is popped before the block
    // ends; all other registers used are declared clobbered.
    unsafe {
        asm!(
            "push {{r6, r7}}",
            // Context: [sp] x base, [sp+4] 8-term blocks per row, [sp+8] out
            // pointer, [sp+12] end of out.
            "push {{r2, r3, r4, r5}}",
            "1:",
            "ldr r1, [sp]",
            "ldr r6, [sp, #4]",
            "mov r12, #0",
            "mov lr, #0",
            // r6 = blocks / 2 (16-term iterations); C = the odd 8-term block.
            "lsrs r6, r6, #1",
            "bcc 2f",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "ldm r1!, {{r8, r9, r10, r11}}",
            "smlald r12, lr, r2, r8",
            "smlald r12, lr, r3, r9",
            "smlald r12, lr, r4, r10",
            "smlald r12, lr, r5, r11",
            // Z is still that of `lsrs` (LDM and SMLALD leave N, Z, C alone):
            // no 16-term iteration when blocks / 2 == 0.
            "2:",
            "beq 4f",
            "3:",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "ldm r1!, {{r8, r9, r10, r11}}",
            "smlald r12, lr, r2, r8",
            "smlald r12, lr, r3, r9",
            "smlald r12, lr, r4, r10",
            "smlald r12, lr, r5, r11",
            "ldm r0!, {{r2, r3, r4, r5}}",
            "ldm r1!, {{r8, r9, r10, r11}}",
            "smlald r12, lr, r2, r8",
            "smlald r12, lr, r3, r9",
            "smlald r12, lr, r4, r10",
            "smlald r12, lr, r5, r11",
            "subs r6, r6, #1",
            "bne 3b",
            "4:",
            // Store RdLo at the lower address (little-endian i64); r0 already
            // points at the next row.
            "ldr r2, [sp, #8]",
            "strd r12, lr, [r2], #8",
            "str r2, [sp, #8]",
            "ldr r3, [sp, #12]",
            "cmp r2, r3",
            "bne 1b",
            "add sp, sp, #16",
            "pop {{r6, r7}}",
            inout("r0") w.as_ptr() => _,
            inout("r2") x.as_ptr() => _,
            inout("r3") n / 8 => _,
            inout("r4") out.as_mut_ptr() => _,
            inout("r5") out_end => _,
            out("r1") _, out("r8") _, out("r9") _, out("r10") _, out("r11") _,
            out("r12") _, out("lr") _,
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
/// enough, as in the forward pass): one `asm!` block over every row, 0.875
/// instructions per MAC in the inner loop and 13 per row.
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
/// let (mut a, mut b) = ([0i64; 2], [0i64; 2]);
/// dsp::dot_rows(&w, &[5, 6], &mut a);
/// portable::dot_rows(&w, &[5, 6], &mut b);
/// assert_eq!(a, b);
/// ```
#[inline]
pub fn dot_rows(w: &[u8], x: &[i16], out: &mut [i64]) {
    let n = x.len();
    let row_bytes = n.saturating_mul(2);
    let rows = out.len();
    let fast = n != 0
        && n & 7 == 0
        && aligned4(w.as_ptr())
        && aligned4(x.as_ptr())
        && w.len() >= rows.saturating_mul(row_bytes);
    if fast {
        rows8(w, x, out);
    } else {
        super::each_row(w, x, out, dot);
    }
}

/// `Σ w[i]·x[i]` exactly in 64 bits with SMLALD, `w` as i16 little-endian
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
pub fn dot(w: &[u8], x: &[i16]) -> i64 {
    let n = core::cmp::min(w.len() / 2, x.len());
    let mut acc = 0i64;
    let mut done = 0usize;
    if aligned4(w.as_ptr()) && aligned4(x.as_ptr()) {
        let blocks = n / 8;
        done = blocks.saturating_mul(8);
        if done > 0 {
            let mut head = [0i64; 1];
            rows8(
                w.get(..done.saturating_mul(2)).unwrap_or(&[]),
                x.get(..done).unwrap_or(&[]),
                &mut head,
            );
            let [h] = head;
            acc = h;
        }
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
            acc = smlald(rn, rm, acc);
        }
    }
    if let ([lo, hi], [xi]) = (w_rem, x_rem) {
        let wi = i16::from_le_bytes([*lo, *hi]);
        acc = acc.wrapping_add(i64::from(wi) * i64::from(*xi));
    }
    acc
}
