//! Polled driver of the CMSDK APB UART0 of mps2-an386 (base `0x4000_4000`).
//!
//! Registers (Arm CMSDK technical reference, APB UART): `DATA` (+0x00),
//! `STATE` (+0x04: bit 0 TX buffer full, bit 1 RX buffer full), `CTRL`
//! (+0x08: bit 0 TX enable, bit 1 RX enable), `INTSTATUS` (+0x0C), `BAUDDIV`
//! (+0x10, at least 16). QEMU's model forwards bytes to the `-serial`
//! chardev at once and applies back-pressure on receive, so polling loses
//! nothing.

use core::sync::atomic::{AtomicBool, Ordering};
use vcell::VolatileCell;

/// Base address of UART0 on mps2-an385/an386.
pub const UART0_BASE: usize = 0x4000_4000;

const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;

/// The register block.
#[repr(C)]
struct Regs {
    data: VolatileCell<u32>,
    state: VolatileCell<u32>,
    ctrl: VolatileCell<u32>,
    intstatus: VolatileCell<u32>,
    bauddiv: VolatileCell<u32>,
}

/// Set once the single [`Uart0`] has been handed out.
static TAKEN: AtomicBool = AtomicBool::new(false);

/// UART0, owned by one value at a time.
pub struct Uart0 {
    regs: &'static Regs,
}

impl Uart0 {
    /// Take UART0 (once; later calls give `None`), enable TX and RX and set
    /// the divider: `bauddiv = sysclk / baud` (QEMU ignores the rate, real
    /// hardware does not).
    pub fn take(sysclk_hz: u32, baud: u32) -> Option<Self> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        // SAFETY: UART0_BASE is the CMSDK APB UART0 register block of the
        // mps2-an386 memory map, valid and device memory for the whole run;
        // the TAKEN flag makes this the only reference, and VolatileCell only
        // does volatile reads and writes of it.
        let regs = unsafe { &*(UART0_BASE as *const Regs) };
        regs.ctrl.set(0);
        regs.bauddiv.set((sysclk_hz / baud.max(1)).max(16));
        regs.intstatus.set(0xF);
        regs.ctrl.set(CTRL_TX_EN | CTRL_RX_EN);
        Some(Self { regs })
    }

    /// One received byte, if any.
    pub fn read(&mut self) -> Option<u8> {
        if self.regs.state.get() & STATE_RX_FULL != 0 {
            Some(self.regs.data.get() as u8)
        } else {
            None
        }
    }

    /// Write one byte, waiting while the TX buffer is full.
    pub fn write(&mut self, byte: u8) {
        while self.regs.state.get() & STATE_TX_FULL != 0 {}
        self.regs.data.set(u32::from(byte));
    }

    /// Write all bytes.
    pub fn write_all(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write(b);
        }
    }
}
