//! Time for the main loop.
//!
//! The clock is timer 1 of the CMSDK APB dual timer (base `0x4000_2000`),
//! run free as a 32-bit down-counter at the 25 MHz system clock: reading it
//! never loses time, however late the loop is (it wraps every ~171 s and
//! [`Clock::now_ms`] is called far more often than that). QEMU drives it from
//! its virtual clock, which follows host time without `-icount`.
//!
//! SysTick only wakes the core from `wfi` at `tick_hz` so UART0 is polled
//! while idle; counting SysTick exceptions would lose ticks when QEMU is
//! descheduled on a busy host.

use core::sync::atomic::{AtomicBool, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::exception;
use vcell::VolatileCell;

/// Base address of the CMSDK dual timer on mps2-an385/an386.
pub const DUALTIMER_BASE: usize = 0x4000_2000;

/// `CONTROL`: enable, 32-bit counter, free-running, prescale 1, no interrupt.
const CONTROL_ENABLE_32BIT_FREE: u32 = (1 << 7) | (1 << 1);

/// Timer 1 of the dual timer.
#[repr(C)]
struct Timer1 {
    load: VolatileCell<u32>,
    value: VolatileCell<u32>,
    control: VolatileCell<u32>,
    intclr: VolatileCell<u32>,
}

/// Set once the single [`Clock`] has been handed out.
static TAKEN: AtomicBool = AtomicBool::new(false);

/// Monotonic millisecond clock.
pub struct Clock {
    regs: &'static Timer1,
    last: u32,
    ticks: u64,
    ticks_per_ms: core::num::NonZeroU64,
}

impl Clock {
    /// Take the dual timer (once) and start it; also start SysTick as the
    /// `wfi` wake-up at `tick_hz`.
    pub fn take(mut syst: SYST, sysclk_hz: u32, tick_hz: u32) -> Option<Self> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        // SAFETY: DUALTIMER_BASE is the CMSDK dual timer of the mps2-an386
        // memory map, device memory valid for the whole run; the TAKEN flag
        // makes this the only reference, and VolatileCell only does volatile
        // reads and writes of it.
        let regs = unsafe { &*(DUALTIMER_BASE as *const Timer1) };
        regs.control.set(0);
        regs.load.set(u32::MAX);
        regs.intclr.set(1);
        regs.control.set(CONTROL_ENABLE_32BIT_FREE);

        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(
            (sysclk_hz / tick_hz.max(1))
                .saturating_sub(1)
                .clamp(1, 0x00FF_FFFF),
        );
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();

        let last = regs.value.get();
        Some(Self {
            regs,
            last,
            ticks: 0,
            ticks_per_ms: core::num::NonZeroU64::new(u64::from(sysclk_hz / 1000))
                .unwrap_or(core::num::NonZeroU64::MIN),
        })
    }

    /// Milliseconds since [`Clock::take`].
    pub fn now_ms(&mut self) -> u64 {
        let value = self.regs.value.get();
        // Down-counter: elapsed = last - value (mod 2^32).
        self.ticks = self
            .ticks
            .wrapping_add(u64::from(self.last.wrapping_sub(value)));
        self.last = value;
        self.ticks / self.ticks_per_ms
    }
}

/// SysTick only ends `wfi`; there is nothing to do in it.
#[exception]
fn SysTick() {}
