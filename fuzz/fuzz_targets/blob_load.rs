//! Fuzzes the policy blob loader and, for accepted blobs, the forward pass.
//!
//! Each input is tried twice: as is (almost always refused by the CRC check),
//! and with magic, version and CRC patched to be valid, so the fuzzer reaches
//! the header decoding, the shape/shift/normalisation checks, the length and
//! padding checks and the accumulator bound. Both copies sit in a 4-byte
//! aligned buffer so alignment is not what refuses them.
#![no_main]

use firmware::policy::blob::{BLOB_CRC, CRC_LEN, PREAMBLE_LEN};
use firmware::policy::{AlignedBuf, Kernel, Policy, FORMAT_VERSION, MAGIC};
use libfuzzer_sys::fuzz_target;

const CAP: usize = 1 << 16;

fn exercise(bytes: &[u8]) {
    if let Ok(p) = Policy::load(bytes) {
        let n = usize::from(p.header().n_inputs);
        for x in [0.0f32, 1.0, -1.0e3, 3.0e38] {
            let input = [x; 16];
            let a = p.forward_with(Kernel::Portable, &input[..n]);
            let b = p.forward_with(Kernel::Dsp, &input[..n]);
            assert_eq!(a, b, "kernels disagree");
            if let Ok(out) = a {
                let r = p.header().output;
                assert!((r.min_milli..=r.max_milli).contains(&out.accel_milli));
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    if data.len() > CAP {
        return;
    }
    let mut buf = Box::new(AlignedBuf([0u8; CAP]));
    let len = data.len();
    buf.0[..len].copy_from_slice(data);
    exercise(&buf.0[..len]);
    if len >= PREAMBLE_LEN + CRC_LEN {
        buf.0[..4].copy_from_slice(&MAGIC);
        buf.0[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        let crc = BLOB_CRC.checksum(&buf.0[..len - CRC_LEN]);
        buf.0[len - CRC_LEN..len].copy_from_slice(&crc.to_le_bytes());
        exercise(&buf.0[..len]);
    }
});
