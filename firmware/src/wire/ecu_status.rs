//! `EcuStatus` (0x600, ECU → all, 1000 ms): which policy runs and how it is doing.

use serde::{Deserialize, Serialize};

use super::{Frame, WireError};

/// Signals of `EcuStatus`.
///
/// ```
/// use firmware::wire::{signals::ecu_status, MessageKind};
/// assert_eq!(&ecu_status::ALL[..], MessageKind::EcuStatus.signals());
/// assert_eq!(ecu_status::ALL[0], ecu_status::POLICY_ID);
/// ```
pub mod signals {
    use crate::wire::signal::Signal;

    /// `PolicyId`: CRC-32 of the loaded policy blob.
    ///
    /// ```
    /// use firmware::wire::signals::ecu_status::POLICY_ID;
    /// assert_eq!(POLICY_ID.bit_len, 32);
    /// ```
    pub const POLICY_ID: Signal = Signal::plain("PolicyId", 0, 32, 0, 0xffff_ffff);

    /// `CycleCount`: controller cycles since boot, modulo 4096 (12 bits;
    /// 409.6 s at 10 Hz; a receiver takes differences modulo 4096).
    ///
    /// ```
    /// use firmware::wire::signals::ecu_status::CYCLE_COUNT;
    /// assert_eq!(CYCLE_COUNT.raw_max, 4095);
    /// ```
    pub const CYCLE_COUNT: Signal = Signal::plain("CycleCount", 32, 12, 0, 4095);

    /// `RxErrors`: E2E receive errors since boot, saturating at 255.
    ///
    /// ```
    /// use firmware::wire::signals::ecu_status::RX_ERRORS;
    /// assert_eq!((RX_ERRORS.start_bit, RX_ERRORS.bit_len), (44, 8));
    /// ```
    pub const RX_ERRORS: Signal = Signal::plain("RxErrors", 44, 8, 0, 255);

    /// Every signal of the message in DBC order.
    ///
    /// ```
    /// assert_eq!(firmware::wire::signals::ecu_status::ALL.len(), 5);
    /// ```
    pub const ALL: [Signal; 5] = [
        POLICY_ID,
        CYCLE_COUNT,
        RX_ERRORS,
        crate::wire::signal::COUNTER,
        crate::wire::signal::CRC,
    ];
}

use signals::{CYCLE_COUNT, POLICY_ID, RX_ERRORS};

/// `EcuStatus` in its own units (identifiers and counts).
///
/// ```
/// use firmware::wire::{EcuStatusRepr, Frame};
/// let repr = EcuStatusRepr { policy_id: 0xdead_beef, cycle_count: 4097, rx_errors: 3 };
/// let mut frame = Frame::new_checked([0u8; 8]).unwrap();
/// repr.emit(&mut frame);
/// // CycleCount wraps modulo 4096.
/// assert_eq!(EcuStatusRepr::parse(&frame), Ok(EcuStatusRepr { cycle_count: 1, ..repr }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct EcuStatusRepr {
    /// CRC-32 of the policy blob (0 when none is loaded).
    pub policy_id: u32,
    /// Cycle counter; only the low 12 bits are sent (wraps, does not saturate).
    pub cycle_count: u16,
    /// Receive error count (the caller saturates its wider counter to 255).
    pub rx_errors: u8,
}

impl EcuStatusRepr {
    /// Parses the signals of a payload (not the E2E trailer).
    ///
    /// ```
    /// use firmware::wire::{EcuStatusRepr, Frame};
    /// let repr = EcuStatusRepr::parse(&Frame::new_unchecked([1, 0, 0, 0, 0x0a, 0x20, 0, 0])).unwrap();
    /// assert_eq!(repr, EcuStatusRepr { policy_id: 1, cycle_count: 10, rx_errors: 2 });
    /// ```
    pub fn parse<T: AsRef<[u8]>>(frame: &Frame<T>) -> Result<Self, WireError> {
        frame.check_len()?;
        Ok(EcuStatusRepr {
            policy_id: (frame.get(&POLICY_ID) & 0xffff_ffff) as u32,
            cycle_count: (frame.get(&CYCLE_COUNT) & 0x0fff) as u16,
            rx_errors: (frame.get(&RX_ERRORS) & 0xff) as u8,
        })
    }

    /// Writes the signals into a payload (not the E2E trailer).
    ///
    /// ```
    /// use firmware::wire::{EcuStatusRepr, Frame};
    /// let mut frame = Frame::new_unchecked([0u8; 8]);
    /// EcuStatusRepr { policy_id: 0x0403_0201, cycle_count: 0, rx_errors: 0 }.emit(&mut frame);
    /// assert_eq!(frame.as_bytes()[..4], [1, 2, 3, 4]);
    /// ```
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut Frame<T>) {
        frame.set(&POLICY_ID, i64::from(self.policy_id));
        frame.set(&CYCLE_COUNT, i64::from(self.cycle_count & 0x0fff));
        frame.set(&RX_ERRORS, i64::from(self.rx_errors));
    }
}
