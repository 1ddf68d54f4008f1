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
const CTRL_RX_INTEN: u32 = 1 << 3;
/// `INTSTATUS` / `INTCLEAR` bit of the RX interrupt (write 1 to clear).
const INT_RX: u32 = 1 << 1;
/// UART0's RX interrupt on mps2-an385/an386 (QEMU `hw/arm/mps2.c`: UART
/// `i` has RX IRQ `2i`, TX IRQ `2i + 1`).
pub const UART0_RX_IRQ: u16 = 0;

/// An NVIC interrupt number.
#[derive(Clone, Copy)]
struct Irq(u16);

// SAFETY: `Irq` only wraps device interrupt numbers of mps2-an386 (below
// the 32 external interrupts QEMU's armv7m model has), as the trait requires.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self.0
    }
}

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

    /// Let a received byte raise UART0's RX interrupt (it ends `wfi`; the
    /// handler calls [`clear_rx_interrupt`]).
    pub fn enable_rx_interrupt(&mut self) {
        self.regs.intstatus.set(INT_RX);
        self.regs.ctrl.set(self.regs.ctrl.get() | CTRL_RX_INTEN);
        // SAFETY: unmasking is unsafe only because it may break a critical
        // section based on masking; the main loop's critical sections use
        // PRIMASK, and the handler only writes INTCLEAR.
        unsafe { cortex_m::peripheral::NVIC::unmask(Irq(UART0_RX_IRQ)) };
    }

    /// Whether a received byte is waiting.
    pub fn rx_ready(&self) -> bool {
        self.regs.state.get() & STATE_RX_FULL != 0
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

/// Acknowledge UART0's RX interrupt (from the interrupt handler, which has
/// no [`Uart0`]): write its bit to `INTCLEAR`.
pub fn clear_rx_interrupt() {
    // SAFETY: UART0_BASE is UART0's register block (see `Uart0::take`); a
    // volatile write of the RX bit to INTCLEAR (+0x0C) only clears that
    // interrupt and races with nothing the main loop reads.
    unsafe {
        core::ptr::write_volatile((UART0_BASE + 0x0C) as *mut u32, INT_RX);
    }
}
