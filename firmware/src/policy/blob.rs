//! The `.hwp` policy blob: byte layout, limits and the validating loader.
//!
//! # Layout (format version 5)
//!
//! All integers little-endian. Offsets are relative to the start of the blob.
//!
//! | bytes | content |
//! |---|---|
//! | `0..4` | [`MAGIC`] `b"HWP\x01"` |
//! | `4..6` | format version, `u16` LE ([`FORMAT_VERSION`]) |
//! | `6..h` | [`BlobHeader`], postcard-encoded (shapes, shifts, normalisation, output range, validated domain, command lag) |
//! | `h..p` | zero padding so that `p` is a multiple of 4 |
//! | `p..p+L` | parameter section (weights then biases per layer, see below), read in place |
//! | `p+L..p+L+4` | CRC-32/ISO-HDLC of bytes `0..p+L`, `u32` LE (the `PolicyId`) |
//!
//! Parameter section, for each layer in order (input layer first):
//! - weights: `n_out` rows of `stride(n_in)` `i32` LE values, row-major
//!   (`w[j][i]` multiplies input `i` for output `j`), where
//!   `stride(n) = n` rounded up to a multiple of [`ROW_PAD`] (4); the padding
//!   weights must be zero. Every row therefore starts 4-byte aligned and
//!   holds a multiple of 16 bytes, so the DSP kernel reads four weights per
//!   aligned `LDM`.
//! - biases: `n_out` values, `i64` LE, in accumulator units (scale
//!   `2^-(weight_shift + input activation shift)`), each at most
//!   [`BIAS_MAX`] in magnitude ([`BlobError::BiasRange`] otherwise).
//!
//! # Alignment
//!
//! The loader requires the parameter section to sit at a 4-byte aligned
//! *address* ([`BlobError::Misaligned`] otherwise), so a blob must start at a
//! 4-byte aligned address. Heap buffers (`Vec<u8>`, libFuzzer input) are; for
//! a `static` embedded with `include_bytes!` wrap it in [`AlignedBuf`]:
//!
//! ```ignore
//! static BLOB: &headway_firmware::policy::AlignedBuf<[u8]> =
//!     &headway_firmware::policy::AlignedBuf(*include_bytes!("policy.hwp"));
//! let policy = headway_firmware::policy::Policy::load(&BLOB.0)?;
//! ```
//!
//! # Fixed-point scales
//!
//! An activation `a` (an `i32` within `±ACT_MAX`, 24 bits) with shift `s`
//! stands for the real value `a / 2^s`; a weight (`i32`) with shift `sw` for
//! `w / 2^sw`. Layer `l` reads activations with shift `s_in` (the blob's
//! `input_shift` for the first layer, the previous layer's `out_shift` after
//! that), accumulates `Σ w·a` exactly in 64 bits (scale `2^-(sw + s_in)`),
//! adds the bias and shifts right by `r = sw + s_in - out_shift` (round half
//! up) to its own `out_shift`. The last layer's `out_shift` must be
//! [`Z_SHIFT`]: its output is the tanh argument `z` in Q12.
//!
//! # No overflow for any blob
//!
//! Activations are saturated to `[-ACT_MAX, ACT_MAX]` (ReLU outputs to
//! `[0, ACT_MAX]`, `ACT_MAX = 2^23 - 1`) and weights are `i32`, so every
//! product is below `2^54` in magnitude and a row of at most [`MAX_WIDTH`] =
//! 256 terms sums to less than `2^62`; with the bias (at most [`BIAS_MAX`] =
//! `2^61`, checked by the loader) and the rounding constant `2^(r-1) ≤ 2^61`
//! the accumulator stays below `2^63`. The kernels accumulate in 64 bits
//! (SMLAL on the target), so no blob and no input can overflow them. The
//! arithmetic is wrapping all the same, so no input can make it panic.
//!
//! # Why 24-bit values (format history)
//!
//! Format version 1 had `i16` weights and activations and accumulated in 32
//! bits (SMLAD, two MACs per instruction), which needed a per-row bound in the
//! loader; version 2 kept the 16-bit values and accumulated in 64 bits
//! (SMLALD). On the shipped actor they left 0.053 and 0.034 m/s² of open-loop
//! error against the 0.01 goal, and the quantisation study
//! (`policy_export/examples/quant_study.rs`) found that with 16-bit inputs,
//! activations and weights no rescaling meets it: the float policy is too
//! steep where the error peaks. Version 3 stores `i32` weights and `i64`
//! biases and carries 24-bit activations, which takes the error down to the
//! tanh head's 0.001 m/s², at one SMLAL per MAC. This firmware refuses
//! versions 1 and 2 ([`BlobError::UnsupportedVersion`]): their layout differs.
//! The measurements behind this are in `docs/decisions/0003-blob-format-3.md`.
//!
//! Version 4 keeps version 3's layout and appends the policy's validated
//! domain to the header ([`InputDomain`]: one range per input and the range
//! of desired time gaps), which the controller enforces; a version 3 blob
//! has none, so it is refused as well
//! (`docs/decisions/0008-blob-format-4.md`).
//!
//! Version 5 appends the command lag after the domain ([`CommandLag`]: α
//! of the lag between the network and the envelope, per range of T),
//! which the controller applies; a version 4 header has none and is
//! refused (`docs/decisions/0010-blob-format-5.md`).

use crc::{Crc, CRC_32_ISO_HDLC};
use heapless::Vec;
use serde::{Deserialize, Serialize};

use super::command_lag::{CommandLag, CommandLagError};
use super::domain::{DomainError, InputDomain};

/// The four magic bytes that open every policy blob.
///
/// ```
/// assert_eq!(&headway_firmware::policy::MAGIC, b"HWP\x01");
/// ```
pub const MAGIC: [u8; 4] = *b"HWP\x01";

/// The blob format version this firmware reads.
///
/// ```
/// assert_eq!(headway_firmware::policy::FORMAT_VERSION, 5);
/// ```
pub const FORMAT_VERSION: u16 = 5;

/// Most hidden layers a blob may have.
///
/// ```
/// assert_eq!(headway_firmware::policy::MAX_HIDDEN, 4);
/// ```
pub const MAX_HIDDEN: usize = 4;

/// Most layers (hidden layers plus the output layer).
///
/// ```
/// assert_eq!(headway_firmware::policy::MAX_LAYERS, headway_firmware::policy::MAX_HIDDEN + 1);
/// ```
pub const MAX_LAYERS: usize = MAX_HIDDEN + 1;

/// Widest layer (and most inputs) the firmware's scratch buffers hold; a
/// multiple of [`ROW_PAD`].
///
/// ```
/// assert_eq!(headway_firmware::policy::MAX_WIDTH % headway_firmware::policy::blob::ROW_PAD, 0);
/// ```
pub const MAX_WIDTH: usize = 256;

/// Most network inputs (each carries its own [`InputNorm`]).
///
/// ```
/// assert!(headway_firmware::policy::MAX_INPUTS >= 4);
/// ```
pub const MAX_INPUTS: usize = 16;

/// Layer list capacity on the wire (a blob with more layers than
/// [`MAX_LAYERS`] but at most this many decodes and is refused with
/// [`BlobError::TooManyLayers`]).
///
/// ```
/// use headway_firmware::policy::{blob::WIRE_MAX_LAYERS, MAX_LAYERS};
/// assert!(WIRE_MAX_LAYERS > MAX_LAYERS);
/// ```
pub const WIRE_MAX_LAYERS: usize = 16;

/// Rows of the weight matrix are padded to a multiple of this many `i32`
/// (one 16-byte `LDM` of the DSP kernel).
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::stride(4), 4);
/// assert_eq!(headway_firmware::policy::blob::stride(5), 8);
/// ```
pub const ROW_PAD: usize = 4;

/// Largest shift (fractional bits) allowed for weights and activations.
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::MAX_SHIFT, 31); // Q0.31 at most
/// ```
pub const MAX_SHIFT: u8 = 31;

/// Largest requantisation shift `weight_shift + in_shift - out_shift`
/// (every pair of shifts up to [`MAX_SHIFT`] is within it; the rounding
/// constant `2^(r-1)` stays at most `2^61`).
///
/// ```
/// use headway_firmware::policy::blob::{MAX_REQUANT_SHIFT, MAX_SHIFT};
/// assert_eq!(MAX_REQUANT_SHIFT, 2 * MAX_SHIFT);
/// ```
pub const MAX_REQUANT_SHIFT: u8 = 62;

/// Fractional bits of the tanh argument `z` (the last layer's `out_shift`):
/// Q12; the head saturates beyond `|z| = 8`.
///
/// ```
/// assert_eq!(1i32 << headway_firmware::policy::blob::Z_SHIFT, 4096); // z = 1.0
/// ```
pub const Z_SHIFT: u8 = 12;

/// Largest magnitude of an activation, `2^23 - 1`: activations are 24-bit
/// signed values held in `i32`, symmetric around 0.
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::ACT_MAX, (1 << 23) - 1);
/// ```
pub const ACT_MAX: i32 = (1 << 23) - 1;

/// Largest magnitude of a bias in accumulator units, `2^61` (see "No
/// overflow for any blob" above).
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::BIAS_MAX, 1i64 << 61);
/// ```
pub const BIAS_MAX: i64 = 1 << 61;

/// Largest magnitude of an output range bound, milli-m/s² (±20 m/s²).
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::OUTPUT_LIMIT_MILLI, 20_000);
/// ```
pub const OUTPUT_LIMIT_MILLI: i32 = 20_000;

/// Alignment (bytes) of the parameter section.
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::PARAMS_ALIGN, core::mem::align_of::<u32>());
/// ```
pub const PARAMS_ALIGN: usize = 4;

/// Bytes before the postcard header: magic and version.
///
/// ```
/// use headway_firmware::policy::{blob::PREAMBLE_LEN, MAGIC};
/// assert_eq!(PREAMBLE_LEN, MAGIC.len() + 2); // magic, then the u16 version
/// ```
pub const PREAMBLE_LEN: usize = 6;

/// Bytes of the trailing CRC.
///
/// ```
/// assert_eq!(headway_firmware::policy::blob::CRC_LEN, 4);
/// ```
pub const CRC_LEN: usize = 4;

/// The CRC used over the blob (CRC-32/ISO-HDLC, as zlib and PNG).
///
/// ```
/// // The CRC-32 check value of the catalogue.
/// assert_eq!(headway_firmware::policy::blob::BLOB_CRC.checksum(b"123456789"), 0xcbf4_3926);
/// ```
pub const BLOB_CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// `n` rounded up to a multiple of [`ROW_PAD`]: the row stride in `i32`.
///
/// ```
/// use headway_firmware::policy::blob::stride;
/// assert_eq!(stride(1), 4);
/// assert_eq!(stride(9), 12);
/// ```
pub const fn stride(n: usize) -> usize {
    n.div_ceil(ROW_PAD).saturating_mul(ROW_PAD)
}

/// A 4-byte aligned wrapper, for blobs in `static`s and on the stack.
///
/// ```
/// use headway_firmware::policy::AlignedBuf;
/// let buf = AlignedBuf([0u8; 16]);
/// assert_eq!(buf.0.as_ptr() as usize % 4, 0);
/// static B: &AlignedBuf<[u8]> = &AlignedBuf([1, 2, 3]);
/// assert_eq!(B.0.len(), 3);
/// ```
#[repr(C, align(4))]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlignedBuf<B: ?Sized>(pub B);

/// Per-input normalisation: the network sees `(x - offset) · scale`
/// (docs/science.md §2b: `v/25, Δv/10, S/100, T/2`, i.e. offsets 0 and scales
/// `1/25, 1/10, 1/100, 1/2`, or values learned from the training set).
///
/// ```
/// let n = headway_firmware::policy::InputNorm { offset: 0.0, scale: 0.04 };
/// assert_eq!(n.apply(25.0), 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InputNorm {
    /// Subtracted from the physical value (physical units).
    pub offset: f32,
    /// Multiplies the offset value (1 / physical unit).
    pub scale: f32,
}

impl InputNorm {
    /// The normalised value `(x - offset) · scale` (docs/science.md §2b), in `f32`
    /// (IEEE single precision, so the same bits on every platform).
    ///
    /// ```
    /// let n = headway_firmware::policy::InputNorm { offset: 1.0, scale: 0.5 };
    /// assert_eq!(n.apply(3.0), 1.0);
    /// ```
    pub fn apply(&self, x: f32) -> f32 {
        (x - self.offset) * self.scale
    }
}

/// The output range the tanh head is mapped onto, milli-m/s²
/// (`AccelCmd` resolution): `a = centre + half_range · tanh(z)`.
///
/// ```
/// let r = headway_firmware::policy::OutputRange::default();
/// assert_eq!((r.min_milli, r.max_milli), (-4000, 2000));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputRange {
    /// `a_min` in milli-m/s².
    pub min_milli: i32,
    /// `a_max` in milli-m/s².
    pub max_milli: i32,
}

impl Default for OutputRange {
    /// Spec §1/§2b: `[a_min, a_max] = [-4, 2]` m/s².
    fn default() -> Self {
        Self {
            min_milli: -4000,
            max_milli: 2000,
        }
    }
}

/// Shape and scales of one layer.
///
/// ```
/// let l = headway_firmware::policy::LayerSpec { n_out: 64, weight_shift: 12, out_shift: 10 };
/// assert_eq!(l.n_out, 64);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerSpec {
    /// Number of outputs (neurons); 1 for the last layer.
    pub n_out: u16,
    /// Fractional bits of the weights (Q-format `w / 2^weight_shift`).
    pub weight_shift: u8,
    /// Fractional bits of the layer's output activations ([`Z_SHIFT`] for the
    /// last layer).
    pub out_shift: u8,
}

/// The postcard-encoded part of the blob: everything but the parameters.
///
/// ```
/// use headway_firmware::policy::{BlobHeader, OutputRange};
/// let h = BlobHeader { n_inputs: 0, input_shift: 0, norm: Default::default(),
///     layers: Default::default(), output: OutputRange::default(),
///     domain: headway_firmware::policy::InputDomain::unbounded(0),
///     command_lag: Default::default() };
/// assert_eq!(h.hidden_layers(), 0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlobHeader {
    /// Number of network inputs (4 for `(v, Δv, S, T)`).
    pub n_inputs: u16,
    /// Fractional bits of the quantised network input.
    pub input_shift: u8,
    /// One normalisation per input.
    pub norm: Vec<InputNorm, MAX_INPUTS>,
    /// The layers, input side first; the last one is the tanh head's `z`.
    pub layers: Vec<LayerSpec, WIRE_MAX_LAYERS>,
    /// The range the tanh head is mapped onto.
    pub output: OutputRange,
    /// The validated domain: a range per input and the time-gap range
    /// (format 4; after the fields of format 3, so they keep their place).
    pub domain: InputDomain,
    /// The lag between the network and the envelope (format 5; last, so
    /// the fields before keep their place).
    pub command_lag: CommandLag,
}

impl BlobHeader {
    /// Number of hidden layers (all layers but the last).
    ///
    /// ```
    /// # use headway_firmware::policy::{BlobHeader, OutputRange};
    /// # let h = BlobHeader { n_inputs: 0, input_shift: 0, norm: Default::default(),
    /// #     layers: Default::default(), output: OutputRange::default(),
    /// #     domain: headway_firmware::policy::InputDomain::unbounded(4),
    /// #     command_lag: Default::default() };
    /// assert_eq!(h.hidden_layers(), 0);
    /// ```
    pub fn hidden_layers(&self) -> usize {
        self.layers.len().saturating_sub(1)
    }

    /// Number of inputs of layer `l` (`None` past the last layer).
    ///
    /// ```
    /// # use headway_firmware::policy::{BlobHeader, LayerSpec, OutputRange};
    /// # let mut h = BlobHeader { n_inputs: 4, input_shift: 0, norm: Default::default(),
    /// #     layers: Default::default(), output: OutputRange::default(),
    /// #     domain: headway_firmware::policy::InputDomain::unbounded(4),
    /// #     command_lag: Default::default() };
    /// h.layers.push(LayerSpec { n_out: 8, weight_shift: 0, out_shift: 0 }).unwrap();
    /// assert_eq!(h.layer_inputs(0), Some(4));
    /// assert_eq!(h.layer_inputs(1), None);
    /// ```
    pub fn layer_inputs(&self, l: usize) -> Option<usize> {
        if l >= self.layers.len() {
            return None;
        }
        match l.checked_sub(1) {
            None => Some(usize::from(self.n_inputs)),
            Some(prev) => self.layers.get(prev).map(|p| usize::from(p.n_out)),
        }
    }

    /// Fractional bits of the activations layer `l` reads.
    ///
    /// ```
    /// # use headway_firmware::policy::{BlobHeader, LayerSpec, OutputRange};
    /// # let mut h = BlobHeader { n_inputs: 4, input_shift: 11, norm: Default::default(),
    /// #     layers: Default::default(), output: OutputRange::default(),
    /// #     domain: headway_firmware::policy::InputDomain::unbounded(4),
    /// #     command_lag: Default::default() };
    /// h.layers.push(LayerSpec { n_out: 8, weight_shift: 0, out_shift: 9 }).unwrap();
    /// assert_eq!(h.layer_in_shift(0), Some(11));
    /// assert_eq!(h.layer_in_shift(1), Some(9));
    /// ```
    pub fn layer_in_shift(&self, l: usize) -> Option<u8> {
        match l.checked_sub(1) {
            None => Some(self.input_shift),
            Some(prev) => self.layers.get(prev).map(|p| p.out_shift),
        }
    }

    /// Length in bytes of the parameter section these shapes imply
    /// (`None` on arithmetic overflow).
    ///
    /// ```
    /// # use headway_firmware::policy::{BlobHeader, LayerSpec, OutputRange};
    /// # let mut h = BlobHeader { n_inputs: 4, input_shift: 0, norm: Default::default(),
    /// #     layers: Default::default(), output: OutputRange::default(),
    /// #     domain: headway_firmware::policy::InputDomain::unbounded(4),
    /// #     command_lag: Default::default() };
    /// h.layers.push(LayerSpec { n_out: 2, weight_shift: 0, out_shift: 12 }).unwrap();
    /// assert_eq!(h.params_len(), Some(2 * 4 * 4 + 2 * 8));
    /// ```
    pub fn params_len(&self) -> Option<usize> {
        let mut total = 0usize;
        for l in 0..self.layers.len() {
            let (w, b) = self.layer_lens(l)?;
            total = total.checked_add(w)?.checked_add(b)?;
        }
        Some(total)
    }

    /// Byte lengths `(weights, biases)` of layer `l` in the parameter section.
    fn layer_lens(&self, l: usize) -> Option<(usize, usize)> {
        let n_in = self.layer_inputs(l)?;
        let n_out = usize::from(self.layers.get(l)?.n_out);
        let w = n_out.checked_mul(stride(n_in))?.checked_mul(4)?;
        let b = n_out.checked_mul(8)?;
        Some((w, b))
    }
}

/// Why a blob was refused. Every check of [`Policy::load`] has its own variant.
///
/// ```
/// use headway_firmware::policy::{BlobError, Policy};
/// assert_eq!(Policy::load(&[0u8; 3]).unwrap_err(), BlobError::TooShort { len: 3 });
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlobError {
    /// Shorter than magic, version and CRC together.
    TooShort {
        /// Length of the offered slice.
        len: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// The stored CRC-32 does not match the bytes.
    CrcMismatch {
        /// CRC stored in the last four bytes.
        stored: u32,
        /// CRC computed over the rest.
        computed: u32,
    },
    /// A format version this firmware does not read.
    UnsupportedVersion(u16),
    /// The postcard header does not decode.
    Header,
    /// No layers at all.
    NoLayers,
    /// More hidden layers than [`MAX_HIDDEN`].
    TooManyLayers {
        /// Hidden layers in the blob.
        hidden: usize,
    },
    /// Number of inputs is 0 or above [`MAX_INPUTS`].
    BadInputCount(u16),
    /// The number of [`InputNorm`] entries differs from `n_inputs`.
    NormCount {
        /// `n_inputs` in the header.
        inputs: u16,
        /// Normalisation entries.
        norms: usize,
    },
    /// A normalisation offset or scale is NaN or infinite, or a scale is 0.
    BadNorm {
        /// Index of the input.
        input: usize,
    },
    /// A layer width is 0 or above [`MAX_WIDTH`].
    BadWidth {
        /// Layer index.
        layer: usize,
        /// Its width.
        width: u16,
    },
    /// The last layer must have exactly one output.
    OutputWidth(u16),
    /// A shift is above [`MAX_SHIFT`], or the input shift is.
    BadShift {
        /// Layer index (`None`: the input shift).
        layer: Option<usize>,
    },
    /// `weight_shift + in_shift - out_shift` is negative or above
    /// [`MAX_REQUANT_SHIFT`].
    BadRequantShift {
        /// Layer index.
        layer: usize,
    },
    /// The last layer's `out_shift` is not [`Z_SHIFT`].
    BadOutputShift(u8),
    /// The output range is empty, inverted or beyond ±[`OUTPUT_LIMIT_MILLI`].
    BadOutputRange,
    /// A padding byte after the header is not zero.
    NonZeroPadding,
    /// The blob length differs from what the header implies.
    LengthMismatch {
        /// Length the header implies.
        expected: usize,
        /// Actual length.
        actual: usize,
    },
    /// The parameter section is not at a 4-byte aligned address.
    Misaligned,
    /// A row-padding weight is not zero.
    NonZeroWeightPadding {
        /// Layer index.
        layer: usize,
        /// Row index.
        row: usize,
    },
    /// A bias is beyond ±[`BIAS_MAX`].
    BiasRange {
        /// Layer index.
        layer: usize,
        /// Row (output) index.
        row: usize,
    },
    /// The validated domain ([`InputDomain`]) fails its checks.
    BadDomain(DomainError),
    /// The command lag ([`CommandLag`]) fails its checks.
    BadCommandLag(CommandLagError),
}

impl core::fmt::Display for BlobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooShort { len } => write!(f, "policy blob too short ({len} bytes)"),
            Self::BadMagic => write!(f, "policy blob: bad magic"),
            Self::CrcMismatch { stored, computed } => write!(
                f,
                "policy blob: CRC mismatch (stored {stored:#010x}, computed {computed:#010x})"
            ),
            Self::UnsupportedVersion(v) => write!(f, "policy blob: unsupported version {v}"),
            Self::Header => write!(f, "policy blob: header does not decode"),
            Self::NoLayers => write!(f, "policy blob: no layers"),
            Self::TooManyLayers { hidden } => write!(
                f,
                "policy blob: {hidden} hidden layers (at most {MAX_HIDDEN})"
            ),
            Self::BadInputCount(n) => {
                write!(f, "policy blob: {n} inputs (1 to {MAX_INPUTS} allowed)")
            }
            Self::NormCount { inputs, norms } => write!(
                f,
                "policy blob: {norms} normalisation entries for {inputs} inputs"
            ),
            Self::BadNorm { input } => {
                write!(f, "policy blob: bad normalisation of input {input}")
            }
            Self::BadWidth { layer, width } => write!(
                f,
                "policy blob: layer {layer} width {width} (1 to {MAX_WIDTH} allowed)"
            ),
            Self::OutputWidth(w) => {
                write!(f, "policy blob: output layer width {w} (must be 1)")
            }
            Self::BadShift { layer: Some(l) } => {
                write!(f, "policy blob: layer {l} shift out of range")
            }
            Self::BadShift { layer: None } => write!(f, "policy blob: input shift out of range"),
            Self::BadRequantShift { layer } => {
                write!(
                    f,
                    "policy blob: layer {layer} requantisation shift out of range"
                )
            }
            Self::BadOutputShift(s) => {
                write!(f, "policy blob: output layer shift {s} (must be {Z_SHIFT})")
            }
            Self::BadOutputRange => write!(f, "policy blob: bad output range"),
            Self::NonZeroPadding => write!(f, "policy blob: non-zero header padding"),
            Self::LengthMismatch { expected, actual } => {
                write!(f, "policy blob: length {actual}, header implies {expected}")
            }
            Self::Misaligned => write!(f, "policy blob: parameter section not 4-byte aligned"),
            Self::NonZeroWeightPadding { layer, row } => write!(
                f,
                "policy blob: non-zero padding weight in layer {layer} row {row}"
            ),
            Self::BiasRange { layer, row } => write!(
                f,
                "policy blob: bias of layer {layer} row {row} beyond ±2^61"
            ),
            Self::BadDomain(DomainError::Count { ranges }) => write!(
                f,
                "policy blob: {ranges} domain ranges (one per input expected)"
            ),
            Self::BadDomain(DomainError::Input { input }) => write!(
                f,
                "policy blob: domain range of input {input} not finite or inverted"
            ),
            Self::BadDomain(DomainError::TimeGap) => write!(
                f,
                "policy blob: time-gap range not finite, inverted, outside [0, 25.5] s or without a 0.1 s step"
            ),
            Self::BadCommandLag(e) => write!(f, "policy blob: {e}"),
        }
    }
}

/// One validated layer: its spec and its parameter slices in the blob.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LayerView<'a> {
    /// Number of inputs.
    pub n_in: usize,
    /// Shape and shifts.
    pub spec: LayerSpec,
    /// Right shift from accumulator to output activation.
    pub requant_shift: u8,
    /// `n_out` rows of `stride(n_in)` i32 LE (4-byte aligned rows).
    pub weights: &'a [u8],
    /// `n_out` i64 LE biases, each within ±[`BIAS_MAX`].
    pub biases: &'a [u8],
}

/// A validated policy that borrows its blob (weights stay in flash).
///
/// ```
/// use headway_firmware::policy::{reference::TestNet, Policy};
/// let net = TestNet::generate(4, &[8, 8], 7);
/// let mut buf = headway_firmware::policy::AlignedBuf([0u8; 2048]);
/// let n = net.build_blob(&mut buf.0).unwrap();
/// let p = Policy::load(&buf.0[..n]).unwrap();
/// assert_eq!(p.header().layers.len(), 3);
/// ```
#[derive(Debug, Clone)]
pub struct Policy<'a> {
    header: BlobHeader,
    layers: Vec<LayerView<'a>, MAX_LAYERS>,
    crc: u32,
    blob: &'a [u8],
}

/// The little-endian `i64` in `b` (0 unless `b` has exactly 8 bytes).
pub(crate) fn read_i64(b: &[u8]) -> i64 {
    <[u8; 8]>::try_from(b).map_or(0, i64::from_le_bytes)
}

/// Reads a little-endian `u32` at `off` (`None` out of range).
fn read_u32(bytes: &[u8], off: usize) -> Option<u32> {
    let b = bytes.get(off..off.checked_add(4)?)?;
    let arr: [u8; 4] = b.try_into().ok()?;
    Some(u32::from_le_bytes(arr))
}

impl<'a> Policy<'a> {
    /// Validates `blob` and borrows it. Checks, in order: length, magic, CRC,
    /// version, header decoding, shapes and limits, shifts, normalisation,
    /// output range, domain, command lag, padding, exact length, alignment, weight padding and
    /// bias range.
    /// Never panics.
    ///
    /// ```
    /// use headway_firmware::policy::{BlobError, Policy};
    /// let mut bad = [0u8; 16];
    /// bad[..4].copy_from_slice(b"NOPE");
    /// assert_eq!(Policy::load(&bad).unwrap_err(), BlobError::BadMagic);
    /// ```
    pub fn load(blob: &'a [u8]) -> Result<Self, BlobError> {
        let len = blob.len();
        if len < PREAMBLE_LEN + CRC_LEN {
            return Err(BlobError::TooShort { len });
        }
        if blob.get(..4) != Some(&MAGIC[..]) {
            return Err(BlobError::BadMagic);
        }
        let body_len = len - CRC_LEN;
        let body = blob.get(..body_len).ok_or(BlobError::TooShort { len })?;
        let stored = read_u32(blob, body_len).ok_or(BlobError::TooShort { len })?;
        let computed = BLOB_CRC.checksum(body);
        if stored != computed {
            return Err(BlobError::CrcMismatch { stored, computed });
        }
        let version = blob
            .get(4..6)
            .and_then(|b| <[u8; 2]>::try_from(b).ok())
            .map(u16::from_le_bytes)
            .ok_or(BlobError::TooShort { len })?;
        if version != FORMAT_VERSION {
            return Err(BlobError::UnsupportedVersion(version));
        }
        let after_preamble = body
            .get(PREAMBLE_LEN..)
            .ok_or(BlobError::TooShort { len })?;
        let (header, rest) = postcard::take_from_bytes::<BlobHeader>(after_preamble)
            .map_err(|_| BlobError::Header)?;
        validate_header(&header)?;
        let header_end = body_len - rest.len();
        let params_start = header_end.next_multiple_of(PARAMS_ALIGN);
        let params_len = header.params_len().ok_or(BlobError::LengthMismatch {
            expected: usize::MAX,
            actual: len,
        })?;
        let expected = params_start
            .checked_add(params_len)
            .and_then(|v| v.checked_add(CRC_LEN))
            .ok_or(BlobError::LengthMismatch {
                expected: usize::MAX,
                actual: len,
            })?;
        if expected != len {
            return Err(BlobError::LengthMismatch {
                expected,
                actual: len,
            });
        }
        let pad = body
            .get(header_end..params_start)
            .ok_or(BlobError::NonZeroPadding)?;
        if pad.iter().any(|&b| b != 0) {
            return Err(BlobError::NonZeroPadding);
        }
        let params = body.get(params_start..).ok_or(BlobError::Misaligned)?;
        if (params.as_ptr() as usize) & (PARAMS_ALIGN - 1) != 0 {
            return Err(BlobError::Misaligned);
        }
        let layers = split_layers(&header, params)?;
        Ok(Self {
            header,
            layers,
            crc: stored,
            blob,
        })
    }

    /// The CRC-32 stored in the blob: the `PolicyId` reported in `EcuStatus`.
    ///
    /// ```
    /// # use headway_firmware::policy::{reference::TestNet, Policy};
    /// # let mut buf = headway_firmware::policy::AlignedBuf([0u8; 2048]);
    /// # let n = TestNet::generate(4, &[8], 1).build_blob(&mut buf.0).unwrap();
    /// let p = Policy::load(&buf.0[..n]).unwrap();
    /// let tail: [u8; 4] = buf.0[n - 4..n].try_into().unwrap();
    /// assert_eq!(p.id(), u32::from_le_bytes(tail));
    /// ```
    pub fn id(&self) -> u32 {
        self.crc
    }

    /// The decoded header (shapes, shifts, normalisation, output range).
    ///
    /// ```
    /// # use headway_firmware::policy::{reference::TestNet, Policy};
    /// # let mut buf = headway_firmware::policy::AlignedBuf([0u8; 2048]);
    /// # let n = TestNet::generate(4, &[8], 1).build_blob(&mut buf.0).unwrap();
    /// let p = Policy::load(&buf.0[..n]).unwrap();
    /// assert_eq!(p.header().n_inputs, 4);
    /// ```
    pub fn header(&self) -> &BlobHeader {
        &self.header
    }

    /// The whole blob this policy borrows.
    ///
    /// ```
    /// # use headway_firmware::policy::{reference::TestNet, Policy};
    /// # let mut buf = headway_firmware::policy::AlignedBuf([0u8; 2048]);
    /// # let n = TestNet::generate(4, &[8], 1).build_blob(&mut buf.0).unwrap();
    /// let p = Policy::load(&buf.0[..n]).unwrap();
    /// assert_eq!(p.blob().len(), n);
    /// ```
    pub fn blob(&self) -> &'a [u8] {
        self.blob
    }

    /// Total multiply-accumulates per inference (unpadded).
    ///
    /// ```
    /// # use headway_firmware::policy::{reference::TestNet, Policy};
    /// # let mut buf = headway_firmware::policy::AlignedBuf([0u8; 4096]);
    /// # let n = TestNet::generate(4, &[8, 8], 1).build_blob(&mut buf.0).unwrap();
    /// let p = Policy::load(&buf.0[..n]).unwrap();
    /// assert_eq!(p.macs(), 4 * 8 + 8 * 8 + 8);
    /// ```
    pub fn macs(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.n_in.saturating_mul(usize::from(l.spec.n_out)))
            .fold(0usize, usize::saturating_add)
    }

    /// The validated layers.
    pub(crate) fn layers(&self) -> &[LayerView<'a>] {
        &self.layers
    }
}

/// Shape, shift, normalisation and output-range checks on a decoded header.
pub(crate) fn validate_header(h: &BlobHeader) -> Result<(), BlobError> {
    if h.n_inputs == 0 || usize::from(h.n_inputs) > MAX_INPUTS {
        return Err(BlobError::BadInputCount(h.n_inputs));
    }
    if h.norm.len() != usize::from(h.n_inputs) {
        return Err(BlobError::NormCount {
            inputs: h.n_inputs,
            norms: h.norm.len(),
        });
    }
    for (input, n) in h.norm.iter().enumerate() {
        if !n.offset.is_finite() || !n.scale.is_finite() || n.scale == 0.0 {
            return Err(BlobError::BadNorm { input });
        }
    }
    if h.input_shift > MAX_SHIFT {
        return Err(BlobError::BadShift { layer: None });
    }
    let last = match h.layers.len().checked_sub(1) {
        None => return Err(BlobError::NoLayers),
        Some(last) => last,
    };
    if last > MAX_HIDDEN {
        return Err(BlobError::TooManyLayers { hidden: last });
    }
    for (layer, spec) in h.layers.iter().enumerate() {
        if spec.n_out == 0 || usize::from(spec.n_out) > MAX_WIDTH {
            return Err(BlobError::BadWidth {
                layer,
                width: spec.n_out,
            });
        }
        if spec.weight_shift > MAX_SHIFT || spec.out_shift > MAX_SHIFT {
            return Err(BlobError::BadShift { layer: Some(layer) });
        }
        let s_in = h.layer_in_shift(layer).unwrap_or(0);
        let r = spec
            .weight_shift
            .saturating_add(s_in)
            .checked_sub(spec.out_shift);
        if !matches!(r, Some(r) if r <= MAX_REQUANT_SHIFT) {
            return Err(BlobError::BadRequantShift { layer });
        }
    }
    if let Some(out) = h.layers.get(last) {
        if out.n_out != 1 {
            return Err(BlobError::OutputWidth(out.n_out));
        }
        if out.out_shift != Z_SHIFT {
            return Err(BlobError::BadOutputShift(out.out_shift));
        }
    }
    let r = h.output;
    if r.min_milli >= r.max_milli
        || r.min_milli < -OUTPUT_LIMIT_MILLI
        || r.max_milli > OUTPUT_LIMIT_MILLI
    {
        return Err(BlobError::BadOutputRange);
    }
    h.domain
        .validate(usize::from(h.n_inputs))
        .map_err(BlobError::BadDomain)?;
    h.command_lag
        .validate(h.domain.time_gap_limits_ds())
        .map_err(BlobError::BadCommandLag)
}

/// Splits the parameter section into per-layer slices and checks the weight
/// padding and the bias of every row.
fn split_layers<'a>(
    h: &BlobHeader,
    mut params: &'a [u8],
) -> Result<Vec<LayerView<'a>, MAX_LAYERS>, BlobError> {
    let mut out = Vec::new();
    let short = BlobError::LengthMismatch {
        expected: usize::MAX,
        actual: params.len(),
    };
    for (layer, spec) in h.layers.iter().enumerate() {
        let n_in = h.layer_inputs(layer).ok_or(short)?;
        let (wl, bl) = h.layer_lens(layer).ok_or(short)?;
        let (weights, rest) = params.split_at_checked(wl).ok_or(short)?;
        let (biases, rest) = rest.split_at_checked(bl).ok_or(short)?;
        params = rest;
        let s_in = h.layer_in_shift(layer).unwrap_or(0);
        let requant_shift = spec
            .weight_shift
            .saturating_add(s_in)
            .saturating_sub(spec.out_shift);
        let row_bytes = stride(n_in).saturating_mul(4);
        for (row, r) in weights.chunks_exact(row_bytes.max(4)).enumerate() {
            if !row_padding_is_zero(r, n_in) {
                return Err(BlobError::NonZeroWeightPadding { layer, row });
            }
        }
        for (row, b) in biases.chunks_exact(8).enumerate() {
            if read_i64(b).unsigned_abs() > BIAS_MAX.unsigned_abs() {
                return Err(BlobError::BiasRange { layer, row });
            }
        }
        out.push(LayerView {
            n_in,
            spec: *spec,
            requant_shift,
            weights,
            biases,
        })
        .map_err(|_| BlobError::TooManyLayers {
            hidden: h.hidden_layers(),
        })?;
    }
    Ok(out)
}

/// `true` when every weight of `row` beyond its first `n_in` is zero.
fn row_padding_is_zero(row: &[u8], n_in: usize) -> bool {
    row.get(n_in.saturating_mul(4)..)
        .unwrap_or(&[])
        .iter()
        .all(|&b| b == 0)
}
