//! Unit tests of the policy blob, forward pass and kernels. Every blob is built
//! from weights the test generates from a seed ([`TestNet`]).

extern crate std;

use super::blob::{
    stride, ACT_MAX, BIAS_MAX, BLOB_CRC, CRC_LEN, MAX_SHIFT, OUTPUT_LIMIT_MILLI, PREAMBLE_LEN,
    ROW_PAD,
};
use super::builder::BuildError;
use super::kernel::{model, portable};
use super::mlp::{bias_requantise, head_milli, requantise, tanh_q15, TANH_SEGMENTS};
use super::reference::{sample_state, TestNet, TestRng};
use super::*;
use proptest::prelude::*;
use std::boxed::Box;
use std::vec::Vec;

/// Capacity of a test blob buffer (a 4-256-256-1 blob is about 270 KiB).
const CAP: usize = 1 << 19;

/// A 4-byte aligned heap buffer holding one blob.
struct TestBlob {
    buf: Box<AlignedBuf<[u8; CAP]>>,
    len: usize,
}

impl TestBlob {
    fn empty() -> Self {
        Self {
            buf: Box::new(AlignedBuf([0u8; CAP])),
            len: 0,
        }
    }
    fn from_net(net: &TestNet) -> Self {
        let mut b = Self::empty();
        b.len = net.build_blob(&mut b.buf.0).expect("test net builds");
        b
    }
    fn from_bytes(bytes: &[u8]) -> Self {
        let mut b = Self::empty();
        b.buf.0[..bytes.len()].copy_from_slice(bytes);
        b.len = bytes.len();
        b
    }
    fn bytes(&self) -> &[u8] {
        &self.buf.0[..self.len]
    }
    fn bytes_mut(&mut self) -> &mut [u8] {
        &mut self.buf.0[..self.len]
    }
    /// Recomputes the trailing CRC after a deliberate edit.
    fn fix_crc(&mut self) {
        let n = self.len;
        let crc = BLOB_CRC.checksum(&self.buf.0[..n - CRC_LEN]);
        self.buf.0[n - CRC_LEN..n].copy_from_slice(&crc.to_le_bytes());
    }
    fn load(&self) -> Result<Policy<'_>, BlobError> {
        Policy::load(self.bytes())
    }
}

/// Writes a blob by hand (independently of [`BlobBuilder`]) so that headers
/// the builder refuses can be offered to the loader, with a valid CRC.
fn raw_blob(version: u16, header: &BlobHeader, params: &[u8], pad: u8) -> TestBlob {
    let mut v: Vec<u8> = Vec::new();
    v.extend_from_slice(&MAGIC);
    v.extend_from_slice(&version.to_le_bytes());
    let mut tmp = [0u8; 1024];
    v.extend_from_slice(postcard::to_slice(header, &mut tmp).expect("header encodes"));
    while v.len() & 3 != 0 {
        v.push(pad);
    }
    v.extend_from_slice(params);
    v.extend_from_slice(&[0; CRC_LEN]);
    let mut b = TestBlob::from_bytes(&v);
    b.fix_crc();
    b
}

/// A valid 4-2-1 header and its zero parameters.
fn small() -> (BlobHeader, Vec<u8>) {
    let h = BlobSpec::spec_default(&[2]).unwrap().header();
    let p = std::vec![0u8; h.params_len().unwrap()];
    (h, p)
}

/// Loads `header` with zero parameters of the right length.
fn load_header(h: &BlobHeader) -> Result<(), BlobError> {
    let p = std::vec![0u8; h.params_len().unwrap_or(0).min(CAP / 2)];
    raw_blob(FORMAT_VERSION, h, &p, 0).load().map(|_| ())
}

// ---------------------------------------------------------------- loading

#[test]
fn raw_writer_matches_builder_layout() {
    // The hand writer and the builder agree byte for byte on a valid blob.
    let net = TestNet::generate(4, &[8, 8], 11);
    let built = TestBlob::from_net(&net);
    let h = net.spec.header();
    let hl = PREAMBLE_LEN + postcard::experimental::serialized_size(&h).unwrap();
    let p0 = hl.next_multiple_of(4);
    let params = &built.bytes()[p0..built.len - CRC_LEN];
    let raw = raw_blob(FORMAT_VERSION, &h, params, 0);
    assert_eq!(raw.bytes(), built.bytes());
    assert!(raw.load().is_ok());
}

#[test]
fn round_trip_builder_loader_forward() {
    let net = TestNet::generate(4, &[64, 64], 1);
    let blob = TestBlob::from_net(&net);
    assert_eq!(BlobBuilder::new(&net.spec).blob_len(), Ok(blob.len));
    let p = blob.load().expect("loads");
    assert_eq!(p.header(), &net.spec.header());
    assert_eq!(p.macs(), 4 * 64 + 64 * 64 + 64);
    let tail: [u8; 4] = blob.bytes()[blob.len - 4..].try_into().unwrap();
    assert_eq!(p.id(), u32::from_le_bytes(tail));
    assert_eq!(p.id(), BLOB_CRC.checksum(&blob.bytes()[..blob.len - 4]));
    let out = p.forward(&[20.0, -1.0, 35.0, 1.5]).unwrap();
    assert!((-4000..=2000).contains(&out.accel_milli));
    assert_eq!(out.accel_mps2(), out.accel_milli as f32 / 1000.0);
}

#[test]
fn weights_are_read_in_place() {
    let net = TestNet::generate(4, &[16, 16], 2);
    let blob = TestBlob::from_net(&net);
    let p = blob.load().unwrap();
    let range = blob.bytes().as_ptr_range();
    assert_eq!(p.blob().as_ptr(), blob.bytes().as_ptr());
    for l in p.layers() {
        assert!(range.contains(&l.weights.as_ptr()));
        assert!(range.contains(&l.biases.as_ptr()));
        assert_eq!(
            l.weights.as_ptr() as usize % 4,
            0,
            "rows are 4-byte aligned"
        );
        assert_eq!(
            l.weights.len(),
            usize::from(l.spec.n_out) * stride(l.n_in) * 4
        );
        assert_eq!(l.biases.len(), usize::from(l.spec.n_out) * 8);
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let a = TestBlob::from_net(&TestNet::generate(4, &[32], 5));
    let b = TestBlob::from_net(&TestNet::generate(4, &[32], 5));
    let c = TestBlob::from_net(&TestNet::generate(4, &[32], 6));
    assert_eq!(a.bytes(), b.bytes());
    assert_ne!(a.bytes(), c.bytes());
}

#[test]
fn too_short_and_every_truncation_is_refused() {
    let blob = TestBlob::from_net(&TestNet::generate(4, &[4], 3));
    for n in 0..PREAMBLE_LEN + CRC_LEN {
        assert_eq!(
            Policy::load(&blob.bytes()[..n]).unwrap_err(),
            BlobError::TooShort { len: n }
        );
    }
    for n in 0..blob.len {
        assert!(
            Policy::load(&blob.bytes()[..n]).is_err(),
            "prefix of {n} bytes accepted"
        );
    }
    assert!(blob.load().is_ok());
}

#[test]
fn bad_magic() {
    let mut blob = TestBlob::from_net(&TestNet::generate(4, &[4], 3));
    blob.bytes_mut()[0] = b'X';
    blob.fix_crc();
    assert_eq!(blob.load().unwrap_err(), BlobError::BadMagic);
}

#[test]
fn crc_flip_at_every_byte_and_bit() {
    let blob = TestBlob::from_net(&TestNet::generate(4, &[2], 4));
    let n = blob.len;
    assert!(n < 200, "small blob");
    for i in 0..n {
        for bit in 0..8 {
            let mut b = TestBlob::from_bytes(blob.bytes());
            b.bytes_mut()[i] ^= 1 << bit;
            let e = b.load().unwrap_err();
            if i < 4 {
                assert_eq!(e, BlobError::BadMagic, "byte {i}");
            } else {
                assert!(
                    matches!(e, BlobError::CrcMismatch { .. }),
                    "byte {i} bit {bit}: {e:?}"
                );
            }
        }
    }
}

#[test]
fn unsupported_version() {
    let (h, p) = small();
    assert!(raw_blob(FORMAT_VERSION, &h, &p, 0).load().is_ok());
    for v in [1, 2, 3, 4, 6] {
        assert_eq!(
            raw_blob(v, &h, &p, 0).load().unwrap_err(),
            BlobError::UnsupportedVersion(v)
        );
    }
    assert_eq!(
        raw_blob(0, &h, &p, 0).load().unwrap_err(),
        BlobError::UnsupportedVersion(0)
    );
}

#[test]
fn header_that_does_not_decode() {
    // A valid preamble followed by a varint that never ends, CRC correct.
    let mut v = std::vec::Vec::from(MAGIC);
    v.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    v.extend_from_slice(&[0xff; 12]);
    v.extend_from_slice(&[0; 4]);
    let mut b = TestBlob::from_bytes(&v);
    b.fix_crc();
    assert_eq!(b.load().unwrap_err(), BlobError::Header);
}

#[test]
fn no_layers_and_too_many_layers() {
    let (mut h, _) = small();
    h.layers.clear();
    assert_eq!(load_header(&h), Err(BlobError::NoLayers));
    // 5 hidden layers (one above the limit) with otherwise valid shapes.
    let mut h = BlobSpec::spec_default(&[8; MAX_HIDDEN]).unwrap().header();
    assert_eq!(load_header(&h), Ok(()));
    h.layers
        .insert(
            0,
            LayerSpec {
                n_out: 8,
                weight_shift: 11,
                out_shift: 10,
            },
        )
        .unwrap();
    assert_eq!(
        load_header(&h),
        Err(BlobError::TooManyLayers {
            hidden: MAX_HIDDEN + 1
        })
    );
    assert_eq!(
        BlobSpec::spec_default(&[8; MAX_HIDDEN + 1]).unwrap_err(),
        BuildError::Spec(BlobError::TooManyLayers {
            hidden: MAX_HIDDEN + 1
        })
    );
}

#[test]
fn input_count_and_normalisation() {
    let (h0, _) = small();
    let mut h = h0.clone();
    h.n_inputs = 0;
    assert_eq!(load_header(&h), Err(BlobError::BadInputCount(0)));
    h.n_inputs = MAX_INPUTS as u16 + 1;
    assert_eq!(
        load_header(&h),
        Err(BlobError::BadInputCount(MAX_INPUTS as u16 + 1))
    );
    let mut h = h0.clone();
    h.n_inputs = 3;
    assert_eq!(
        load_header(&h),
        Err(BlobError::NormCount {
            inputs: 3,
            norms: 4
        })
    );
    for (input, bad) in [(0, f32::NAN), (1, f32::INFINITY), (3, f32::NEG_INFINITY)] {
        let mut h = h0.clone();
        h.norm[input].offset = bad;
        assert_eq!(load_header(&h), Err(BlobError::BadNorm { input }));
        let mut h = h0.clone();
        h.norm[input].scale = bad;
        assert_eq!(load_header(&h), Err(BlobError::BadNorm { input }));
    }
    let mut h = h0.clone();
    h.norm[2].scale = 0.0;
    assert_eq!(load_header(&h), Err(BlobError::BadNorm { input: 2 }));
}

#[test]
fn widths_over_limits() {
    let (h0, _) = small();
    let mut h = h0.clone();
    h.layers[0].n_out = 0;
    assert_eq!(
        load_header(&h),
        Err(BlobError::BadWidth { layer: 0, width: 0 })
    );
    let mut h = h0.clone();
    h.layers[0].n_out = MAX_WIDTH as u16 + 1;
    assert_eq!(
        load_header(&h),
        Err(BlobError::BadWidth {
            layer: 0,
            width: 257
        })
    );
    let mut h = h0.clone();
    h.layers[0].n_out = MAX_WIDTH as u16;
    assert_eq!(load_header(&h), Ok(()));
    let mut h = h0.clone();
    h.layers[1].n_out = 2;
    assert_eq!(load_header(&h), Err(BlobError::OutputWidth(2)));
}

#[test]
fn shifts_out_of_range() {
    let (h0, _) = small();
    let mut h = h0.clone();
    h.input_shift = MAX_SHIFT + 1;
    assert_eq!(load_header(&h), Err(BlobError::BadShift { layer: None }));
    let mut h = h0.clone();
    h.layers[0].weight_shift = MAX_SHIFT + 1;
    assert_eq!(load_header(&h), Err(BlobError::BadShift { layer: Some(0) }));
    let mut h = h0.clone();
    h.layers[0].weight_shift = MAX_SHIFT;
    h.input_shift = MAX_SHIFT;
    h.layers[0].out_shift = 0;
    assert_eq!(load_header(&h), Ok(()), "the largest shifts load");
    let mut h = h0.clone();
    h.layers[0].out_shift = MAX_SHIFT + 1;
    assert_eq!(load_header(&h), Err(BlobError::BadShift { layer: Some(0) }));
    // Negative requantisation: out_shift above weight_shift + in_shift.
    let mut h = h0.clone();
    h.input_shift = 0;
    h.layers[0].weight_shift = 2;
    h.layers[0].out_shift = 3;
    assert_eq!(
        load_header(&h),
        Err(BlobError::BadRequantShift { layer: 0 })
    );
    let mut h = h0.clone();
    h.layers[1].out_shift = 11;
    assert_eq!(load_header(&h), Err(BlobError::BadOutputShift(11)));
}

#[test]
fn output_range_checked() {
    let (h0, _) = small();
    for (lo, hi) in [
        (2000, -4000),
        (1000, 1000),
        (-OUTPUT_LIMIT_MILLI - 1, 0),
        (0, OUTPUT_LIMIT_MILLI + 1),
    ] {
        let mut h = h0.clone();
        h.output = OutputRange {
            min_milli: lo,
            max_milli: hi,
        };
        assert_eq!(
            load_header(&h),
            Err(BlobError::BadOutputRange),
            "{lo}..{hi}"
        );
    }
}

#[test]
fn length_padding_and_alignment() {
    let (h, p) = small();
    // Extra and missing parameter bytes (CRC recomputed).
    let mut longer = p.clone();
    longer.push(0);
    let expected = raw_blob(FORMAT_VERSION, &h, &p, 0).len;
    let e = raw_blob(FORMAT_VERSION, &h, &longer, 0).load().unwrap_err();
    assert_eq!(
        e,
        BlobError::LengthMismatch {
            expected,
            actual: expected + 1
        }
    );
    let e = raw_blob(FORMAT_VERSION, &h, &p[..p.len() - 1], 0)
        .load()
        .unwrap_err();
    assert_eq!(
        e,
        BlobError::LengthMismatch {
            expected,
            actual: expected - 1
        }
    );
    // Non-zero header padding: find a header length that leaves a gap.
    let mut hp = h.clone();
    let hl = |h: &BlobHeader| PREAMBLE_LEN + postcard::experimental::serialized_size(h).unwrap();
    while hl(&hp) % 4 == 0 {
        hp.output.min_milli -= 1000; // changes the zigzag varint length
    }
    let pp = std::vec![0u8; hp.params_len().unwrap()];
    assert!(raw_blob(FORMAT_VERSION, &hp, &pp, 0).load().is_ok());
    assert_eq!(
        raw_blob(FORMAT_VERSION, &hp, &pp, 0xAA).load().unwrap_err(),
        BlobError::NonZeroPadding
    );
    // The same bytes one byte off a 4-byte boundary.
    let good = raw_blob(FORMAT_VERSION, &h, &p, 0);
    let mut shifted = TestBlob::empty();
    shifted.buf.0[1..1 + good.len].copy_from_slice(good.bytes());
    assert_eq!(
        Policy::load(&shifted.buf.0[1..1 + good.len]).unwrap_err(),
        BlobError::Misaligned
    );
}

#[test]
fn weight_padding_must_be_zero() {
    // Three inputs, padded to a row of ROW_PAD = 4: weight 3 of each row is padding.
    let net = TestNet::generate(3, &[2], 8);
    let mut blob = TestBlob::from_net(&net);
    assert!(blob.load().is_ok());
    let p0 = blob.len - CRC_LEN - net.spec.header().params_len().unwrap();
    let off = p0 + (ROW_PAD + 3) * 4;
    blob.bytes_mut()[off] = 1;
    blob.fix_crc();
    assert_eq!(
        blob.load().unwrap_err(),
        BlobError::NonZeroWeightPadding { layer: 0, row: 1 }
    );
}

/// Byte offset of layer `l`'s bias `row` in a blob of `net`.
fn bias_offset(net: &TestNet, blob: &TestBlob, l: usize, row: usize) -> usize {
    let h = net.spec.header();
    let mut off = blob.len - CRC_LEN - h.params_len().unwrap();
    for k in 0..=l {
        let n_out = usize::from(h.layers[k].n_out);
        off += n_out * stride(h.layer_inputs(k).unwrap()) * 4;
        if k < l {
            off += n_out * 8;
        }
    }
    off + row * 8
}

#[test]
fn biases_beyond_bias_max_are_refused() {
    let net = TestNet::generate(4, &[3], 8);
    let clean = TestBlob::from_net(&net);
    for (l, row) in [(0, 2), (1, 0)] {
        let off = bias_offset(&net, &clean, l, row);
        for (v, ok) in [
            (BIAS_MAX, true),
            (-BIAS_MAX, true),
            (BIAS_MAX + 1, false),
            (-BIAS_MAX - 1, false),
            (i64::MIN, false),
        ] {
            let mut blob = TestBlob::from_bytes(clean.bytes());
            blob.bytes_mut()[off..off + 8].copy_from_slice(&v.to_le_bytes());
            blob.fix_crc();
            let got = blob.load().map(|_| ());
            if ok {
                assert_eq!(got, Ok(()), "layer {l} row {row} bias {v}");
            } else {
                assert_eq!(got, Err(BlobError::BiasRange { layer: l, row }), "bias {v}");
            }
        }
    }
}

#[test]
fn the_largest_sums_accumulate_exactly() {
    // The biggest dot product any blob and input can produce: 256 weights
    // i32::MIN against activations at -ACT_MAX, 2^62 - 2^39, exact in every
    // kernel (a 32-bit accumulator would have wrapped many times over).
    let w_min: Vec<u8> = std::iter::repeat_n(i32::MIN.to_le_bytes(), 256)
        .flatten()
        .collect();
    let x_min = [-ACT_MAX; 256];
    let exact = 256 * (1i64 << 31) * i64::from(ACT_MAX);
    assert_eq!(exact, (1i64 << 62) - (1i64 << 39));
    for k in [Kernel::Portable, Kernel::Dsp] {
        assert_eq!(k.dot(&w_min, &x_min), exact);
    }
    assert_eq!(model::dot(&w_min, &x_min), exact);
    // Through the forward pass: weights 0.99 at shift 31 (about 2^30.99),
    // inputs at ACT_MAX (shift 0) and a bias of 2^29 at scale 2^31 (2^60):
    // the exact sum, shifted by 31 - 12, saturates z at +ACT_MAX.
    let norm = [InputNorm {
        offset: 0.0,
        scale: 1.0,
    }; 3];
    let mut spec = BlobSpec::new(&norm, &[], OutputRange::default()).unwrap();
    spec.input_shift = 0;
    spec.layers[0].weight_shift = 31;
    spec.layers[0].out_shift = 12;
    let w = [0.99f32; 3];
    let bias = [(1u32 << 29) as f32];
    let mut buf = TestBlob::empty();
    buf.len = BlobBuilder::new(&spec)
        .build(
            &[LayerParams {
                weights: &w,
                biases: &bias,
            }],
            &mut buf.buf.0,
        )
        .unwrap();
    let p = buf.load().unwrap();
    let row = p.layers()[0].weights;
    let x = [ACT_MAX, ACT_MAX, ACT_MAX, 0];
    let w0 = i64::from(i32::from_le_bytes(row[..4].try_into().unwrap()));
    assert_eq!(w0, (f64::from(0.99f32) * 2f64.powi(31)).round() as i64);
    let sum = 3 * w0 * i64::from(ACT_MAX);
    assert!(sum > 1i64 << 55);
    for k in [Kernel::Portable, Kernel::Dsp] {
        assert_eq!(k.dot(row, &x), sum);
    }
    let out = p.forward_quantised(Kernel::Portable, &[ACT_MAX; 3]);
    assert_eq!(out.z_q12, ACT_MAX);
    assert_eq!(out.tanh_q15, i16::MAX);
    assert_eq!(out, p.forward_quantised(Kernel::Dsp, &[ACT_MAX; 3]));
    // Inputs beyond ±ACT_MAX are clamped, not wrapped.
    assert_eq!(out, p.forward_quantised(Kernel::Portable, &[i32::MAX; 3]));
    assert_eq!(
        p.forward_quantised(Kernel::Portable, &[i32::MIN; 3]),
        p.forward_quantised(Kernel::Portable, &[-ACT_MAX; 3])
    );
}

#[test]
fn blobs_of_format_versions_1_to_3_are_refused() {
    // Version 3 has the layout of 4 without the domain at the header's end.
    let net = TestNet::generate(4, &[8], 3);
    let mut blob = TestBlob::from_net(&net);
    assert!(blob.load().is_ok());
    for v in [1u16, 2, 3] {
        blob.bytes_mut()[4..6].copy_from_slice(&v.to_le_bytes());
        blob.fix_crc();
        assert_eq!(blob.load().unwrap_err(), BlobError::UnsupportedVersion(v));
    }
}

#[test]
fn biases_must_fit_bias_max_and_fit_shifts_backs_off_for_them() {
    // One input, weight 0.999; a bias of 1.5 · 2^31 needs 1.5 · 2^62 at
    // weight shift 31 (input shift 0), beyond BIAS_MAX = 2^61, so the builder
    // refuses it there and fit_shifts backs the weight shift off to 29
    // (1.5 · 2^60 fits; 1.5 · 2^61 at 30 does not).
    let norm = [InputNorm {
        offset: 0.0,
        scale: 1.0,
    }];
    let mut spec = BlobSpec::new(&norm, &[], OutputRange::default()).unwrap();
    spec.input_shift = 0;
    spec.layers[0].weight_shift = 31;
    spec.layers[0].out_shift = 12;
    let w = [0.999f32];
    let big_bias = [(3u64 << 30) as f32];
    let params = [LayerParams {
        weights: &w,
        biases: &big_bias,
    }];
    let mut buf = TestBlob::empty();
    assert_eq!(
        BlobBuilder::new(&spec).build(&params, &mut buf.buf.0),
        Err(BuildError::BiasRange { layer: 0 })
    );
    spec.fit_shifts(&params).unwrap();
    assert_eq!(spec.layers[0].weight_shift, 29);
    buf.len = BlobBuilder::new(&spec)
        .build(&params, &mut buf.buf.0)
        .unwrap();
    assert!(buf.load().is_ok());
}

#[test]
fn fit_shifts_picks_the_finest_shift_that_builds() {
    let net = TestNet::generate(4, &[64, 64], 21);
    let params = net.params();
    for (l, layer) in net.spec.layers.iter().enumerate() {
        assert!(layer.weight_shift <= MAX_SHIFT);
        // One finer shift than the fitted one does not build (unless at the cap).
        if layer.weight_shift < MAX_SHIFT {
            let mut finer = net.spec.clone();
            finer.layers[l].weight_shift += 1;
            let mut out = TestBlob::empty();
            assert!(
                BlobBuilder::new(&finer)
                    .build(&params, &mut out.buf.0)
                    .is_err(),
                "layer {l}"
            );
        }
    }
    let mut spec = net.spec.clone();
    assert_eq!(
        spec.fit_shifts(&params[..1]),
        Err(BuildError::LayerCount {
            expected: 3,
            got: 1
        })
    );
}

#[test]
fn builder_errors() {
    let net = TestNet::generate(4, &[4], 9);
    let b = BlobBuilder::new(&net.spec);
    let mut out = TestBlob::empty();
    let params = net.params();
    assert_eq!(
        b.build(&params[..1], &mut out.buf.0),
        Err(BuildError::LayerCount {
            expected: 2,
            got: 1
        })
    );
    let mut short = params.clone();
    short[0].weights = &net.weights[0][..3];
    assert_eq!(
        b.build(&short, &mut out.buf.0),
        Err(BuildError::ParamCount { layer: 0 })
    );
    let mut w = net.weights[1].clone();
    w[0] = f32::NAN;
    let mut bad = params.clone();
    bad[1].weights = &w;
    assert_eq!(
        b.build(&bad, &mut out.buf.0),
        Err(BuildError::NonFinite { layer: 1 })
    );
    let mut w2 = net.weights[1].clone();
    w2[0] = 100.0;
    bad[1].weights = &w2;
    assert_eq!(
        b.build(&bad, &mut out.buf.0),
        Err(BuildError::WeightRange { layer: 1 })
    );
    let big_bias = [1.0e9f32];
    let mut bad = params.clone();
    bad[1].biases = &big_bias;
    assert_eq!(
        b.build(&bad, &mut out.buf.0),
        Err(BuildError::BiasRange { layer: 1 })
    );
    let len = b.blob_len().unwrap();
    assert_eq!(
        b.build(&params, &mut out.buf.0[..len - 1]),
        Err(BuildError::BufferTooSmall)
    );
    assert_eq!(b.build(&params, &mut out.buf.0[..len]), Ok(len));
}

// ------------------------------------------------------------- forward pass

/// Largest |fixed − float| (m/s²) over `n` random states.
fn max_error(net: &TestNet, p: &Policy<'_>, n: usize, seed: u64) -> (f64, f64) {
    let mut rng = TestRng::new(seed);
    let (mut max, mut sum) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let s = sample_state(&mut rng);
        let fixed = f64::from(p.forward_with(Kernel::Portable, &s).unwrap().accel_milli) / 1000.0;
        let float = net.forward_f64(&s).unwrap();
        let e = (fixed - float).abs();
        max = max.max(e);
        sum += e;
    }
    (max, sum / n as f64)
}

/// Stated tolerance of the fixed-point policy against the float reference,
/// m/s² (measured with blob format 3: about 0.0009 for 4-64-64-1 and
/// 4-256-256-1, which is the tanh head's Q12 argument and the 0.001 m/s²
/// command grid; format 2's 16-bit values gave 0.0026 and 0.0043).
const TOLERANCE_MPS2: f64 = 0.002;

#[test]
fn fixed_point_close_to_float_4_64_64_1() {
    for seed in 0..4 {
        let net = TestNet::generate(4, &[64, 64], 100 + seed);
        let blob = TestBlob::from_net(&net);
        let p = blob.load().unwrap();
        let (max, mean) = max_error(&net, &p, 2000, seed);
        std::println!(
            "4-64-64-1 seed {}: max |fixed-float| = {max:.5} m/s², mean {mean:.5}",
            100 + seed
        );
        assert!(max < TOLERANCE_MPS2, "max error {max}");
    }
}

#[test]
fn fixed_point_close_to_float_4_256_256_1_and_kernels_agree() {
    let net = TestNet::generate(4, &[256, 256], 7);
    let blob = TestBlob::from_net(&net);
    let p = blob.load().unwrap();
    assert_eq!(p.macs(), 4 * 256 + 256 * 256 + 256);
    let (max, mean) = max_error(&net, &p, 300, 1);
    std::println!("4-256-256-1: max |fixed-float| = {max:.5} m/s², mean {mean:.5}");
    assert!(max < TOLERANCE_MPS2, "max error {max}");
    let mut rng = TestRng::new(2);
    for _ in 0..50 {
        let s = sample_state(&mut rng);
        assert_eq!(
            p.forward_with(Kernel::Portable, &s),
            p.forward_with(Kernel::Dsp, &s)
        );
    }
}

#[test]
fn four_hidden_layers_work() {
    let net = TestNet::generate(4, &[32, 17, 9, 40], 12);
    let blob = TestBlob::from_net(&net);
    let p = blob.load().unwrap();
    let (max, _) = max_error(&net, &p, 500, 3);
    assert!(max < TOLERANCE_MPS2, "max error {max}");
}

#[test]
fn forward_input_errors() {
    let blob = TestBlob::from_net(&TestNet::generate(4, &[8], 1));
    let p = blob.load().unwrap();
    assert_eq!(
        p.forward(&[1.0; 5]),
        Err(ForwardError::InputCount {
            expected: 4,
            got: 5
        })
    );
    assert_eq!(
        p.forward(&[]),
        Err(ForwardError::InputCount {
            expected: 4,
            got: 0
        })
    );
    assert_eq!(
        p.forward(&[0.0, 0.0, f32::INFINITY, 1.0]),
        Err(ForwardError::NonFinite { input: 2 })
    );
    // Finite input whose normalised value overflows f32.
    let mut h = BlobSpec::spec_default(&[8]).unwrap();
    h.norm[1].scale = 1.0e30;
    let net = TestNet {
        spec: h,
        ..TestNet::generate(4, &[8], 1)
    };
    let blob = TestBlob::from_net(&net);
    let p = blob.load().unwrap();
    assert_eq!(
        p.forward(&[0.0, 1.0e10, 0.0, 1.0]),
        Err(ForwardError::NonFinite { input: 1 })
    );
}

#[test]
fn tanh_table_error_against_f64() {
    let mut max = 0.0f64;
    let mut prev = i16::MIN;
    for z in -32767..=32767i32 {
        let t = tanh_q15(z);
        assert!(t >= prev, "monotone at {z}");
        prev = t;
        let e = (f64::from(t) / 32768.0 - (f64::from(z) / 4096.0).tanh()).abs();
        max = max.max(e);
    }
    std::println!(
        "tanh_q15: max |error| = {max:.3e} over all Q12 inputs in [-8, 8] ({TANH_SEGMENTS} segments)"
    );
    assert!(max < 5e-5, "tanh error {max}");
    // Saturated beyond |z| = 8, up to the largest activation.
    for z in [32_768, 1 << 20, ACT_MAX] {
        assert_eq!(tanh_q15(z), i16::MAX, "z = {z}");
        assert_eq!(tanh_q15(-z), -i16::MAX, "z = -{z}");
    }
}

#[test]
fn head_maps_tanh_onto_the_range() {
    let r = OutputRange::default();
    assert_eq!(head_milli(0, r.min_milli, r.max_milli), -1000);
    assert_eq!(head_milli(16384, r.min_milli, r.max_milli), 500); // -1 + 3·0.5
    assert_eq!(head_milli(-16384, r.min_milli, r.max_milli), -2500);
    assert_eq!(head_milli(i16::MAX, r.min_milli, r.max_milli), 2000);
    assert_eq!(head_milli(i16::MIN, r.min_milli, r.max_milli), -4000);
}

// ------------------------------------------------------------- properties

/// An i32 that is often an extreme value (of the weights or the activations).
fn i32_extreme() -> impl Strategy<Value = i32> {
    prop_oneof![
        3 => any::<i32>(),
        2 => -ACT_MAX..=ACT_MAX,
        1 => Just(i32::MIN),
        1 => Just(i32::MAX),
        1 => Just(ACT_MAX),
        1 => Just(-ACT_MAX),
        1 => -2i32..=2,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// The forward pass's requantisation (clamp the 64-bit sum, then shift)
    /// gives the bits of the general `requantise` for every dot product a
    /// row can produce (|acc| < 2^62), every bias the loader admits, every
    /// shift and both floors.
    #[test]
    fn fast_requantisation_equals_the_general_one(
        acc in prop_oneof![
            3 => -(1i64 << 62) + 1..(1i64 << 62),
            1 => -(1i64 << 40)..(1i64 << 40),
            1 => -(1i64 << 20)..(1i64 << 20),
        ],
        bias in prop_oneof![3 => -BIAS_MAX..=BIAS_MAX, 1 => -1000i64..1000],
        r in 0u8..=62,
        relu in any::<bool>(),
    ) {
        let floor = if relu { 0 } else { -ACT_MAX };
        let mut out = [0i32; 1];
        bias_requantise(&[acc], &bias.to_le_bytes(), &mut out, r, floor);
        prop_assert_eq!(out[0], requantise(acc + bias, r, floor));
    }

    /// The SMLAL semantic model equals the portable kernel for any lengths,
    /// any values (extremes, and sums that wrap, which both wrap alike) and
    /// any byte alignment of the weights.
    #[test]
    fn dsp_model_equals_portable(
        w in proptest::collection::vec(i32_extreme(), 0..600),
        x in proptest::collection::vec(i32_extreme(), 0..600),
        offset in 0usize..4,
        x_off in 0usize..2,
    ) {
        let mut bytes = std::vec![0u8; offset];
        for v in &w {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let wb = &bytes[offset..];
        let xs = &x[x_off.min(x.len())..];
        let expect = w
            .iter()
            .zip(xs)
            .fold(0i64, |a, (&p, &q)| a.wrapping_add(i64::from(p) * i64::from(q)));
        prop_assert_eq!(portable::dot(wb, xs), expect);
        prop_assert_eq!(model::dot(wb, xs), portable::dot(wb, xs));
        prop_assert_eq!(Kernel::Dsp.dot(wb, xs), Kernel::Portable.dot(wb, xs));
    }

    /// The matrix-vector products of all kernels equal per-row `dot`, for any
    /// row length (multiples of 4 or not), row count (odd included) and
    /// weight alignment.
    #[test]
    fn dot_rows_equal_per_row_dot(
        n in 1usize..40,
        rows in 0usize..9,
        seed in any::<u64>(),
        offset in 0usize..4,
        short in 0usize..3,
    ) {
        let mut rng = TestRng::new(seed);
        let x: Vec<i32> = (0..n).map(|_| rng.next_u64() as i32).collect();
        let mut bytes = std::vec![0u8; offset];
        for _ in 0..rows * n {
            bytes.extend_from_slice(&(rng.next_u64() as i32).to_le_bytes());
        }
        let wb = &bytes[offset..bytes.len() - short.min(bytes.len() - offset)];
        let expect: Vec<i64> = (0..rows)
            .map(|j| {
                let row = wb.get(j * 4 * n..).unwrap_or(&[]);
                portable::dot(&row[..(4 * n).min(row.len())], &x)
            })
            .collect();
        for k in [Kernel::Portable, Kernel::Dsp] {
            let mut out = std::vec![0i64; rows];
            k.dot_rows(wb, &x, &mut out);
            prop_assert_eq!(&out, &expect);
        }
        let mut out = std::vec![0i64; rows];
        model::dot_rows(wb, &x, &mut out);
        prop_assert_eq!(&out, &expect);
    }

    /// Any seeded network and any finite input: both kernels give the same
    /// output bits, and the command is inside the output range.
    #[test]
    fn forward_kernels_bit_identical(
        seed in any::<u64>(),
        h1 in 1u16..40,
        h2 in 1u16..40,
        input in proptest::array::uniform4(-1.0e6f32..1.0e6),
    ) {
        let net = TestNet::generate(4, &[h1, h2], seed);
        let blob = TestBlob::from_net(&net);
        let p = blob.load().unwrap();
        let a = p.forward_with(Kernel::Portable, &input).unwrap();
        let b = p.forward_with(Kernel::Dsp, &input).unwrap();
        prop_assert_eq!(a, b);
        prop_assert!((-4000..=2000).contains(&a.accel_milli));
    }

    /// The loader never panics, whatever the bytes (with and without a valid CRC).
    #[test]
    fn loader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut b = TestBlob::from_bytes(&bytes);
        let _ = b.load();
        if b.len >= 10 {
            b.bytes_mut()[..4].copy_from_slice(&MAGIC);
            b.bytes_mut()[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
            b.fix_crc();
            if let Ok(p) = b.load() {
                let _ = p.forward(&[1.0; 4]);
            }
        }
    }
}

#[test]
fn each_command_lag_rule_refuses_its_blob() {
    use super::command_lag::CommandLagError;
    use super::{CommandLag, InputRange, LagStage};
    let (mut h, _) = small();
    h.domain.time_gap_s = InputRange { min: 1.0, max: 2.0 };
    let stage = |up_to_time_gap_ds, alpha_milli| LagStage {
        up_to_time_gap_ds,
        alpha_milli,
    };
    let cases: [(&[LagStage], Option<CommandLagError>); 6] = [
        (&[], None),
        (&[stage(12, 300), stage(20, 200)], None),
        (&[stage(20, 0)], Some(CommandLagError::Alpha { stage: 0 })),
        (
            &[stage(12, 300), stage(20, 1_001)],
            Some(CommandLagError::Alpha { stage: 1 }),
        ),
        (
            &[stage(15, 300), stage(15, 200)],
            Some(CommandLagError::NotAscending { stage: 1 }),
        ),
        (
            &[stage(19, 300)],
            Some(CommandLagError::Uncovered {
                up_to_ds: 19,
                domain_max_ds: 20,
            }),
        ),
    ];
    for (stages, want) in cases {
        h.command_lag = CommandLag {
            stages: heapless::Vec::from_slice(stages).unwrap(),
        };
        assert_eq!(
            load_header(&h),
            want.map_or(Ok(()), |e| Err(BlobError::BadCommandLag(e))),
            "{stages:?}"
        );
    }
}

#[test]
fn more_command_lag_stages_than_fit_are_refused() {
    use super::command_lag::{CommandLagError, MAX_LAG_STAGES};
    use super::{CommandLag, LagStage};
    let stages: std::vec::Vec<LagStage> = (0..=MAX_LAG_STAGES as u8)
        .map(|k| LagStage {
            up_to_time_gap_ds: 10 + k,
            alpha_milli: 500,
        })
        .collect();
    assert_eq!(
        CommandLag::from_stages(&stages),
        Err(CommandLagError::TooManyStages)
    );
    assert!(CommandLag::from_stages(&stages[..MAX_LAG_STAGES]).is_ok());
}

proptest! {
    /// The lag lands between the previous command and the target, within
    /// one milli-m/s² of the real `previous + α·(target − previous)`, and
    /// moves at least one milli-m/s² towards a target it is not at.
    #[test]
    fn the_command_lag_lands_between_previous_and_target(
        previous in -5_000i32..5_000,
        target in -5_000i32..5_000,
        alpha_milli in 1u16..=1_000,
    ) {
        let lag = super::CommandLag::from_stages(&[super::LagStage {
            up_to_time_gap_ds: 20,
            alpha_milli,
        }])
        .unwrap();
        let a = lag.apply(previous, target, 15);
        prop_assert!(a >= previous.min(target) && a <= previous.max(target));
        let exact = f64::from(previous) + f64::from(alpha_milli) / 1000.0 * f64::from(target - previous);
        prop_assert!((f64::from(a) - exact).abs() <= 1.0, "{a} against {exact}");
        if target != previous {
            prop_assert!(a != previous);
        }
    }
}
