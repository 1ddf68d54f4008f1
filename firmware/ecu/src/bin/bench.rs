//! Instruction-count benchmark of one inference, run by
//! `cargo xtask bench-firmware` under QEMU with a one-instruction-per-block
//! execution trace.
//!
//! For each blob (4-64-64-1 and 4-256-256-1, built by
//! `make-synthetic-blob` into `$HEADWAY_BENCH_BLOBS`) and each kernel it
//! calls [`headway_bench_begin`], runs one full inference
//! (`Policy::forward_with`: input normalisation, quantisation, every layer,
//! the tanh head), then calls [`headway_bench_end`]. The xtask counts the
//! instructions executed between the two markers in the trace and subtracts
//! the count of an empty region (tag 0) measured the same way. Between
//! regions, the results are printed over semihosting as
//! `bench: tag T shape S kernel K macs M accel A`.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use firmware::policy::{AlignedBuf, Kernel, Policy};

static BLOB_64: &AlignedBuf<[u8]> = &AlignedBuf(*include_bytes!(concat!(
    env!("HEADWAY_BENCH_BLOBS"),
    "/4-64-64-1.hwp"
)));
static BLOB_256: &AlignedBuf<[u8]> = &AlignedBuf(*include_bytes!(concat!(
    env!("HEADWAY_BENCH_BLOBS"),
    "/4-256-256-1.hwp"
)));

/// The state every inference is run on: `[v, Δv, S, T]`.
const STATE: [f32; 4] = [20.0, -1.0, 30.0, 1.5];

/// Start of a measured region (the xtask looks up its address).
#[inline(never)]
#[no_mangle]
pub extern "C" fn headway_bench_begin(tag: u32) {
    // black_box: an opaque use, so the call cannot be removed or merged.
    black_box(tag);
}

/// End of a measured region.
#[inline(never)]
#[no_mangle]
pub extern "C" fn headway_bench_end(tag: u32) {
    black_box(tag | 0x8000_0000);
}

#[entry]
fn main() -> ! {
    // Tag 0: empty region, the marker overhead.
    headway_bench_begin(0);
    headway_bench_end(0);
    hprintln!("bench: tag 0 shape empty kernel none macs 0 accel 0");
    let mut tag = 0u32;
    let mut ok = true;
    for (shape, blob) in [("4-64-64-1", BLOB_64), ("4-256-256-1", BLOB_256)] {
        let Ok(policy) = Policy::load(&blob.0) else {
            hprintln!("bench: blob {} does not load", shape);
            ok = false;
            continue;
        };
        for (name, kernel) in [("portable", Kernel::Portable), ("dsp", Kernel::Dsp)] {
            tag += 1;
            let state = STATE;
            headway_bench_begin(tag);
            let out = policy.forward_with(black_box(kernel), black_box(&state));
            let out = black_box(out);
            headway_bench_end(tag);
            match out {
                Ok(o) => hprintln!(
                    "bench: tag {} shape {} kernel {} macs {} accel {}",
                    tag,
                    shape,
                    name,
                    policy.macs(),
                    o.accel_milli
                ),
                Err(e) => {
                    hprintln!("bench: forward failed: {:?}", e);
                    ok = false;
                }
            }
        }
    }
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("bench: panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
