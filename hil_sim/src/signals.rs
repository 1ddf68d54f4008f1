//! SIGTERM and SIGINT: stop every QEMU child ([`process::kill_all`]), say
//! so, and exit with `128 + signal` (143, 130), as the default action would.
//!
//! [`install`] blocks both signals in the calling thread, which every
//! thread started after it inherits, and waits for them on a thread of its
//! own (`sigwait`): no signal handler runs asynchronously, so none needs
//! `unsafe`. Children inherit the blocked mask too; hil-sim stops its QEMU
//! children with SIGKILL, which no mask blocks. A SIGKILL of hil-sim
//! itself cannot be handled: there the kernel's parent-death signal
//! ([`process::guarded`]) kills QEMU.

use anyhow::{Context, Result};
use nix::sys::signal::{SigSet, Signal};

use crate::ecu::qemu::process;

/// The signals handled.
///
/// ```
/// assert_eq!(headway_hil::signals::HANDLED.len(), 2);
/// ```
pub const HANDLED: [Signal; 2] = [Signal::SIGTERM, Signal::SIGINT];

/// Install the handler; call it first in `main`, before any thread starts.
pub fn install() -> Result<()> {
    let mut set = SigSet::empty();
    for s in HANDLED {
        set.add(s);
    }
    set.thread_block()
        .context("block SIGTERM and SIGINT for the signal thread")?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || loop {
            if let Ok(sig) = set.wait() {
                let n = process::kill_all();
                eprintln!("hil-sim: {sig}: stopped {n} QEMU process(es), exiting");
                std::process::exit(128 + sig as i32);
            }
        })
        .context("start the signal thread")?;
    Ok(())
}
