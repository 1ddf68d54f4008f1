//! headway ECU for QEMU's mps2-an386 (Cortex-M4F): board glue only.
//!
//! UART0 carries SLCAN ([`firmware::slcan`]) to and from the controller
//! (`firmware::controller::Controller`, through `firmware::ecu_loop`, the
//! main loop shared with the native ECU process); the CMSDK dual timer gives the time; the embedded policy blob is
//! checked at boot; every 100 ms the controller is polled and its frames are
//! written as SLCAN `t` lines while the channel is open.
//!
//! Release builds link `panic-never`: the link fails if any panic is
//! reachable, so a release build is the proof that the firmware has no panic
//! path. Debug builds report a panic over semihosting and exit QEMU.
#![no_std]
#![no_main]

mod clock;
mod uart;

use clock::Clock;
use cortex_m_rt::entry;
use firmware::controller::{Controller, ControllerConfig};
use firmware::ecu_loop::{EcuLoop, EcuLoopConfig, Node};
use firmware::policy::AlignedBuf;
use firmware::slcan::{self, DeviceConfig};
use uart::Uart0;

#[cfg(not(debug_assertions))]
use panic_never as _;

/// Board constants of mps2-an386 and the cycle timing.
pub struct BoardConfig {
    /// System (processor and APB) clock, Hz: 25 MHz on mps2 (QEMU `SYSCLK_FRQ`).
    pub sysclk_hz: u32,
    /// SysTick rate, Hz: how often an idle `wfi` wakes up to poll UART0.
    pub tick_hz: u32,
    /// Controller cycle, ms (10 Hz).
    pub cycle_ms: u64,
    /// UART0 baud rate (ignored by QEMU).
    pub baud: u32,
}

/// The board configuration.
pub const BOARD: BoardConfig = BoardConfig {
    sysclk_hz: 25_000_000,
    tick_hz: 10_000,
    cycle_ms: 100,
    baud: 115_200,
};

/// The embedded policy blob, 4-byte aligned in flash and read in place
/// (synthetic until a trained policy exists: see `policy/README.md`).
static POLICY_BLOB: &AlignedBuf<[u8]> =
    &AlignedBuf(*include_bytes!("../policy/synthetic-4-64-64-1.hwp"));

#[entry]
fn main() -> ! {
    let Some(cp) = cortex_m::Peripherals::take() else {
        halt()
    };
    let Some(mut uart) = Uart0::take(BOARD.sysclk_hz, BOARD.baud) else {
        halt()
    };
    let Some(mut clock) = Clock::take(cp.SYST, BOARD.sysclk_hz, BOARD.tick_hz) else {
        halt()
    };
    // Boot check: `Controller::new` runs `Policy::load` on the blob; one that
    // fails any check puts the controller in Fault for good (it never engages
    // and reports BLOB_INVALID in every AccelCommand).
    let node = Controller::new(ControllerConfig::default(), &POLICY_BLOB.0);
    run(&mut uart, &mut clock, node)
}

/// The main loop: UART bytes → [`EcuLoop`] (SLCAN → node); every cycle
/// node → SLCAN → UART. The loop logic itself is `firmware::ecu_loop`, shared
/// with the native ECU process; this is only the board I/O around it.
fn run(uart: &mut Uart0, clock: &mut Clock, node: impl Node) -> ! {
    let config = EcuLoopConfig {
        cycle_ms: BOARD.cycle_ms,
        device: DeviceConfig::default(),
    };
    let mut ecu = EcuLoop::<_, { slcan::MAX_LINE }>::new(config, node, clock.now_ms());
    loop {
        while let Some(byte) = uart.read() {
            ecu.on_byte(clock.now_ms(), byte, &mut |b: &[u8]| uart.write_all(b));
        }
        ecu.poll(clock.now_ms(), &mut |b: &[u8]| uart.write_all(b));
        // Sleep until the next SysTick. Busy-polling UART0 instead would
        // contend with QEMU's I/O thread, which delivers each received byte,
        // and slow reception down under load.
        cortex_m::asm::wfi();
    }
}

/// Stop for good (nothing to run without the core peripherals or UART0).
fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[cfg(debug_assertions)]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    cortex_m_semihosting::hprintln!("headway-ecu panic: {}", info);
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    halt()
}
