//! The policy's validated operating domain, carried in the blob (format 4 and later):
//! one [`InputRange`] per network input (the envelope of the states the
//! export validated the fixed-point policy on) and the range of desired
//! time gaps T the policy was trained for. The exporter writes it
//! (`policy_export`), the loader checks it ([`super::Policy::load`]), and the
//! controller enforces it ([`crate::controller`]): T is clamped into
//! [`InputDomain::time_gap_s`], and a state with any input beyond its range
//! is not given to the policy (Fallback, never extrapolation).
//!
//! The ranges are per input index, `n_inputs` long, so a blob with another
//! number of inputs carries its own.
//!
//! ```
//! use headway_firmware::policy::{InputDomain, InputRange};
//! let mut d = InputDomain::unbounded(4);
//! d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
//! assert_eq!(d.time_gap_limits_ds(), Some((10, 20)));
//! assert_eq!(d.first_outside(&[1.0, 2.0, 3.0, 4.0]), None);
//! d.inputs[2] = InputRange { min: 0.5, max: 200.0 };
//! assert_eq!(d.first_outside(&[1.0, 2.0, 250.0, 1.5]), Some(2));
//! ```

use heapless::Vec;
use serde::{Deserialize, Serialize};

use super::blob::MAX_INPUTS;

/// Largest `TimeGap` the wire carries, s (`EgoMotion.TimeGap`: 8 bits of 0.1 s).
///
/// ```
/// assert_eq!(headway_firmware::policy::domain::TIME_GAP_WIRE_MAX_S, 25.5);
/// ```
pub const TIME_GAP_WIRE_MAX_S: f32 = 25.5;

/// Largest raw `TimeGap`, 0.1 s.
const TIME_GAP_WIRE_MAX_DS: u32 = 255;

/// A closed range `[min, max]` of one physical value.
///
/// ```
/// let r = headway_firmware::policy::InputRange { min: -1.0, max: 1.0 };
/// assert!(r.contains(1.0) && !r.contains(1.5) && !r.contains(f32::NAN));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InputRange {
    /// Smallest validated value.
    pub min: f32,
    /// Largest validated value.
    pub max: f32,
}

impl InputRange {
    /// This range of time gaps in raw `TimeGap` steps (0.1 s): the
    /// smallest and the largest raw value whose `raw as f32 / 10.0` is
    /// inside (the controller's own conversion); `None` when no raw value is.
    ///
    /// ```
    /// let r = headway_firmware::policy::InputRange { min: 1.04, max: 1.96 };
    /// assert_eq!(r.wire_time_gap_limits_ds(), Some((11, 19)));
    /// ```
    pub fn wire_time_gap_limits_ds(&self) -> Option<(u32, u32)> {
        let t = *self;
        let s = |k: u32| k as f32 / 10.0;
        // A first guess from the product (saturating casts), corrected by
        // a step or two: `k as f32 / 10.0` grows with k.
        let mut lo = ((t.min * 10.0) as u32).min(TIME_GAP_WIRE_MAX_DS);
        while lo > 0 && s(lo - 1) >= t.min {
            lo -= 1;
        }
        while lo < TIME_GAP_WIRE_MAX_DS && s(lo) < t.min {
            lo += 1;
        }
        let mut hi = ((t.max * 10.0) as u32).min(TIME_GAP_WIRE_MAX_DS);
        while hi < TIME_GAP_WIRE_MAX_DS && s(hi + 1) <= t.max {
            hi += 1;
        }
        while hi > 0 && s(hi) > t.max {
            hi -= 1;
        }
        let inside = |k: u32| t.contains(s(k));
        (lo <= hi && inside(lo) && inside(hi)).then_some((lo, hi))
    }

    /// Every finite value.
    ///
    /// ```
    /// assert!(headway_firmware::policy::InputRange::ANY.contains(1e30));
    /// ```
    pub const ANY: Self = Self {
        min: f32::MIN,
        max: f32::MAX,
    };

    /// `min <= x <= max` (false for NaN).
    ///
    /// ```
    /// assert!(headway_firmware::policy::InputRange { min: 0.0, max: 0.0 }.contains(0.0));
    /// ```
    pub fn contains(&self, x: f32) -> bool {
        self.min <= x && x <= self.max
    }

    /// Both bounds finite and `min <= max`.
    ///
    /// ```
    /// use headway_firmware::policy::InputRange;
    /// assert!(InputRange::ANY.is_valid());
    /// assert!(!InputRange { min: 2.0, max: 1.0 }.is_valid());
    /// ```
    pub fn is_valid(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.min <= self.max
    }
}

/// The blob's validated domain: per-input ranges and the time-gap range.
///
/// ```
/// let d = headway_firmware::policy::InputDomain::unbounded(5);
/// assert_eq!(d.inputs.len(), 5);
/// assert_eq!(d.time_gap_limits_ds(), Some((0, 255)));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputDomain {
    /// One range per network input, in the inputs' physical units (for the
    /// car-following actor `(v m/s, Δv m/s, S m, T s)`).
    pub inputs: Vec<InputRange, MAX_INPUTS>,
    /// The desired time gaps T the policy was trained and validated for, s
    /// (the exporter writes the range of the training config's
    /// `env.time_gaps_s`).
    pub time_gap_s: InputRange,
}

/// Why a domain was refused by the loader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DomainError {
    /// The number of ranges differs from the number of inputs.
    Count {
        /// Ranges in the blob.
        ranges: usize,
    },
    /// Input `input`'s range is not finite or is inverted.
    Input {
        /// Index of the input.
        input: usize,
    },
    /// The time-gap range is not finite, inverted, below 0, above
    /// [`TIME_GAP_WIRE_MAX_S`], or holds no 0.1 s step of the wire.
    TimeGap,
}

impl InputDomain {
    /// `n` inputs with [`InputRange::ANY`] and every time gap the wire
    /// carries (0 to 25.5 s): what a blob built without a domain carries.
    ///
    /// ```
    /// let d = headway_firmware::policy::InputDomain::unbounded(4);
    /// assert!(d.validate(4).is_ok());
    /// ```
    pub fn unbounded(n: usize) -> Self {
        let mut inputs = Vec::new();
        for _ in 0..n.min(MAX_INPUTS) {
            // Capacity MAX_INPUTS: cannot fail.
            let _ = inputs.push(InputRange::ANY);
        }
        Self {
            inputs,
            time_gap_s: InputRange {
                min: 0.0,
                max: TIME_GAP_WIRE_MAX_S,
            },
        }
    }

    /// The loader's checks for a blob of `n_inputs` inputs.
    ///
    /// ```
    /// use headway_firmware::policy::{domain::DomainError, InputDomain, InputRange};
    /// let mut d = InputDomain::unbounded(4);
    /// assert_eq!(d.validate(5), Err(DomainError::Count { ranges: 4 }));
    /// d.time_gap_s = InputRange { min: 1.52, max: 1.58 }; // no 0.1 s step inside
    /// assert_eq!(d.validate(4), Err(DomainError::TimeGap));
    /// ```
    pub fn validate(&self, n_inputs: usize) -> Result<(), DomainError> {
        if self.inputs.len() != n_inputs {
            return Err(DomainError::Count {
                ranges: self.inputs.len(),
            });
        }
        if let Some(input) = self.inputs.iter().position(|r| !r.is_valid()) {
            return Err(DomainError::Input { input });
        }
        let t = self.time_gap_s;
        if !t.is_valid() || t.min < 0.0 || t.max > TIME_GAP_WIRE_MAX_S {
            return Err(DomainError::TimeGap);
        }
        if self.time_gap_limits_ds().is_none() {
            return Err(DomainError::TimeGap);
        }
        Ok(())
    }

    /// The time-gap range in raw `TimeGap` steps (0.1 s): the smallest and
    /// the largest raw value whose `raw as f32 / 10.0` is inside
    /// [`InputDomain::time_gap_s`] (the controller's own conversion);
    /// `None` when no raw value is.
    ///
    /// ```
    /// use headway_firmware::policy::{InputDomain, InputRange};
    /// let mut d = InputDomain::unbounded(4);
    /// d.time_gap_s = InputRange { min: 0.95, max: 2.04 };
    /// assert_eq!(d.time_gap_limits_ds(), Some((10, 20)));
    /// ```
    pub fn time_gap_limits_ds(&self) -> Option<(u32, u32)> {
        self.time_gap_s.wire_time_gap_limits_ds()
    }

    /// The first input of `x` outside its range (`None`: all inside; an
    /// input without a range is outside).
    ///
    /// ```
    /// use headway_firmware::policy::{InputDomain, InputRange};
    /// let mut d = InputDomain::unbounded(2);
    /// d.inputs[1] = InputRange { min: 0.0, max: 1.0 };
    /// assert_eq!(d.first_outside(&[5.0, 0.5]), None);
    /// assert_eq!(d.first_outside(&[5.0, -0.5]), Some(1));
    /// assert_eq!(d.first_outside(&[5.0, 0.5, 0.0]), Some(2));
    /// ```
    pub fn first_outside(&self, x: &[f32]) -> Option<usize> {
        x.iter()
            .enumerate()
            .position(|(i, v)| !self.inputs.get(i).is_some_and(|r| r.contains(*v)))
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    fn t_range(min: f32, max: f32) -> InputDomain {
        InputDomain {
            time_gap_s: InputRange { min, max },
            ..InputDomain::unbounded(4)
        }
    }

    #[test]
    fn time_gap_limits_are_the_raw_steps_inside_the_range() {
        assert_eq!(t_range(1.0, 2.0).time_gap_limits_ds(), Some((10, 20)));
        assert_eq!(t_range(1.01, 1.99).time_gap_limits_ds(), Some((11, 19)));
        assert_eq!(t_range(0.0, 25.5).time_gap_limits_ds(), Some((0, 255)));
        assert_eq!(t_range(1.5, 1.5).time_gap_limits_ds(), Some((15, 15)));
        assert_eq!(t_range(1.52, 1.58).time_gap_limits_ds(), None);
        // Exhaustive against the definition, over a grid of ranges.
        for a in 0..=60u32 {
            for b in a..=60u32 {
                let (min, max) = (a as f32 * 0.043, b as f32 * 0.043);
                let d = t_range(min, max);
                let inside: std::vec::Vec<u32> = (0..=255u32)
                    .filter(|&k| d.time_gap_s.contains(k as f32 / 10.0))
                    .collect();
                let want = inside.first().map(|&lo| (lo, *inside.last().unwrap()));
                assert_eq!(d.time_gap_limits_ds(), want, "[{min}, {max}]");
            }
        }
    }

    #[test]
    fn the_loader_checks_refuse_each_bad_domain() {
        assert_eq!(InputDomain::unbounded(4).validate(4), Ok(()));
        assert_eq!(
            InputDomain::unbounded(3).validate(4),
            Err(DomainError::Count { ranges: 3 })
        );
        let mut d = InputDomain::unbounded(4);
        d.inputs[1] = InputRange {
            min: 1.0,
            max: f32::NAN,
        };
        assert_eq!(d.validate(4), Err(DomainError::Input { input: 1 }));
        d.inputs[1] = InputRange { min: 1.0, max: 0.0 };
        assert_eq!(d.validate(4), Err(DomainError::Input { input: 1 }));
        for (min, max) in [(-0.1, 2.0), (1.0, 25.6), (2.0, 1.0), (f32::NAN, 1.0)] {
            assert_eq!(
                t_range(min, max).validate(4),
                Err(DomainError::TimeGap),
                "[{min}, {max}]"
            );
        }
    }
}
