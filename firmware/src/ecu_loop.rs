//! `ecu_loop`: the ECU's main loop as a sans-IO state machine, shared by the
//! bare-metal ECU (`firmware/ecu`, bytes from UART0, time from the board
//! timer) and the native ECU process (`hil_sim::ecu::native`, bytes from a
//! TCP socket, time from `std::time::Instant`).
//!
//! Bytes from the host go through the SLCAN [`Device`]; its reply goes back at
//! once, and a received frame is handed to the [`Node`] (the controller) with
//! the time it completed. [`EcuLoop::poll`] runs the 10 Hz cycle when it is
//! due and writes the node's frames as SLCAN `t` lines while the channel is
//! open. Output goes to a sink closure, so nothing here allocates, blocks or
//! panics; the same bytes in at the same times give the same bytes out on
//! every platform.
//!
//! ```
//! use firmware::controller::{Controller, ControllerConfig};
//! use firmware::ecu_loop::{EcuLoop, EcuLoopConfig};
//!
//! let node = Controller::new(ControllerConfig::default(), b"no blob");
//! let mut ecu = EcuLoop::<_>::new(EcuLoopConfig::default(), node, 0);
//! let mut out = heapless::Vec::<u8, 64>::new();
//! let mut sink = |b: &[u8]| out.extend_from_slice(b).unwrap_or(());
//! ecu.on_bytes(0, b"O\r", &mut sink);
//! assert!(!ecu.poll(50, &mut sink)); // not due yet
//! assert!(ecu.poll(100, &mut sink)); // the cycle at 100 ms
//! drop(sink);
//! assert_eq!(out[0], b'\r'); // ack of `O`
//! assert!(out[1..].starts_with(b"t100")); // AccelCommand
//! ```

use crate::controller::{AccelPolicy, Controller, TxFrames};
use crate::slcan::{self, Device, DeviceConfig, MAX_LINE};
use crate::wire::CanFrame;

/// What the main loop drives: a sans-IO node fed received frames with their
/// time and polled once per cycle for the frames to send. Implemented by
/// [`Controller`], the same code that runs in-process on the host.
///
/// ```
/// use firmware::controller::{Controller, ControllerConfig};
/// use firmware::ecu_loop::Node;
/// let mut c = Controller::new(ControllerConfig::default(), b"no blob");
/// assert!(!Node::cycle(&mut c, 100).is_empty());
/// ```
pub trait Node {
    /// A frame arrived at `now_ms`.
    fn on_frame(&mut self, now_ms: u64, frame: &CanFrame);
    /// The cycle at `now_ms`: the frames to send, in order.
    fn cycle(&mut self, now_ms: u64) -> TxFrames;
}

impl<P: AccelPolicy> Node for Controller<P> {
    fn on_frame(&mut self, now_ms: u64, frame: &CanFrame) {
        self.receive(now_ms, frame);
    }

    fn cycle(&mut self, now_ms: u64) -> TxFrames {
        self.poll(now_ms)
    }
}

/// Timing and identity of the loop.
///
/// ```
/// let c = firmware::ecu_loop::EcuLoopConfig::default();
/// assert_eq!(c.cycle_ms, 100);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EcuLoopConfig {
    /// Controller cycle, ms (spec: 10 Hz, so 100).
    pub cycle_ms: u64,
    /// The SLCAN device's identity (`V`, `v`, `N` replies).
    pub device: DeviceConfig,
}

impl Default for EcuLoopConfig {
    /// A 100 ms cycle and the default SLCAN identity.
    fn default() -> Self {
        Self {
            cycle_ms: 100,
            device: DeviceConfig::default(),
        }
    }
}

/// The main loop: SLCAN device, node and cycle schedule.
///
/// ```
/// use firmware::controller::{Controller, ControllerConfig};
/// use firmware::ecu_loop::{EcuLoop, EcuLoopConfig};
/// let node = Controller::new(ControllerConfig::default(), b"no blob");
/// let ecu = EcuLoop::<_>::new(EcuLoopConfig::default(), node, 1000);
/// assert_eq!(ecu.next_cycle_ms(), 1100);
/// assert!(!ecu.link().is_open());
/// ```
#[derive(Debug, Clone)]
pub struct EcuLoop<Nd, const N: usize = MAX_LINE> {
    node: Nd,
    link: Device<N>,
    cycle_ms: u64,
    next_cycle: u64,
}

impl<Nd: Node, const N: usize> EcuLoop<Nd, N> {
    /// A loop started at `now_ms`: closed channel, first cycle one period later.
    pub fn new(config: EcuLoopConfig, node: Nd, now_ms: u64) -> Self {
        Self {
            node,
            link: Device::new(config.device),
            cycle_ms: config.cycle_ms,
            next_cycle: now_ms.saturating_add(config.cycle_ms),
        }
    }

    /// The node (for status and tests).
    pub fn node(&self) -> &Nd {
        &self.node
    }

    /// The SLCAN device (open state, counters).
    pub fn link(&self) -> &Device<N> {
        &self.link
    }

    /// When the next cycle is due, ms.
    pub fn next_cycle_ms(&self) -> u64 {
        self.next_cycle
    }

    /// Feed one byte from the host at `now_ms`. At the end of a line the
    /// reply goes to `out` and a received frame, already handed to the node,
    /// is returned.
    pub fn on_byte(
        &mut self,
        now_ms: u64,
        byte: u8,
        out: &mut impl FnMut(&[u8]),
    ) -> Option<CanFrame> {
        let o = self.link.push::<CanFrame>(byte)?;
        out(&o.reply);
        let frame = o.frame?;
        self.node.on_frame(now_ms, &frame);
        Some(frame)
    }

    /// Feed several bytes received at `now_ms` (see [`EcuLoop::on_byte`]);
    /// returns how many frames reached the node.
    pub fn on_bytes(&mut self, now_ms: u64, bytes: &[u8], out: &mut impl FnMut(&[u8])) -> usize {
        bytes
            .iter()
            .filter(|&&b| self.on_byte(now_ms, b, out).is_some())
            .count()
    }

    /// Run the cycle if it is due at `now_ms`: the node's frames go to `out`
    /// as SLCAN `t` lines while the channel is open (else they are dropped,
    /// like a closed adapter's). Returns whether a cycle ran. A schedule more
    /// than a whole cycle late restarts from `now_ms` rather than bursting the
    /// missed cycles.
    pub fn poll(&mut self, now_ms: u64, out: &mut impl FnMut(&[u8])) -> bool {
        if now_ms < self.next_cycle {
            return false;
        }
        self.next_cycle = self.next_cycle.saturating_add(self.cycle_ms);
        if now_ms >= self.next_cycle {
            self.next_cycle = now_ms.saturating_add(self.cycle_ms);
        }
        let tx = self.node.cycle(now_ms);
        if self.link.is_open() {
            for frame in &tx {
                if let Ok(line) = slcan::encode(frame) {
                    out(&line);
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::controller::ControllerConfig;

    struct Recorder {
        frames: u32,
        cycles: u32,
    }

    impl Node for Recorder {
        fn on_frame(&mut self, _now: u64, _f: &CanFrame) {
            self.frames += 1;
        }
        fn cycle(&mut self, _now: u64) -> TxFrames {
            self.cycles += 1;
            let mut tx = TxFrames::new();
            let _ = tx.push(CanFrame::try_new(0x100, &[1, 2]).unwrap());
            tx
        }
    }

    fn run(ecu: &mut EcuLoop<Recorder>, now: u64, bytes: &[u8]) -> std::vec::Vec<u8> {
        let mut out = std::vec::Vec::new();
        ecu.on_bytes(now, bytes, &mut |b: &[u8]| out.extend_from_slice(b));
        ecu.poll(now, &mut |b: &[u8]| out.extend_from_slice(b));
        out
    }

    #[test]
    fn frames_only_flow_while_open_and_cycles_keep_schedule() {
        let mut ecu = EcuLoop::<_>::new(
            EcuLoopConfig::default(),
            Recorder {
                frames: 0,
                cycles: 0,
            },
            0,
        );
        // Closed: `t` refused, the cycle runs but sends nothing.
        assert_eq!(run(&mut ecu, 100, b"t1230\r"), b"\x07");
        assert_eq!(ecu.node().cycles, 1);
        assert_eq!(ecu.node().frames, 0);
        assert_eq!(run(&mut ecu, 150, b"O\rt1230\r"), b"\r\r");
        assert_eq!(ecu.node().frames, 1);
        assert_eq!(run(&mut ecu, 200, b""), b"t10020102\r");
        // 450 ms: more than a whole cycle late: one cycle, schedule restarts.
        assert_eq!(run(&mut ecu, 450, b""), b"t10020102\r");
        assert_eq!(ecu.next_cycle_ms(), 550);
        assert_eq!(ecu.node().cycles, 3);
    }

    #[test]
    fn drives_the_controller_like_direct_calls() {
        let cfg = ControllerConfig::default();
        let mut ecu = EcuLoop::<_>::new(EcuLoopConfig::default(), Controller::new(cfg, b"x"), 0);
        let mut direct = Controller::new(cfg, b"x");
        let mut out = heapless::Vec::<u8, 256>::new();
        ecu.on_bytes(0, b"O\r", &mut |b: &[u8]| out.extend_from_slice(b).unwrap());
        out.clear();
        assert!(ecu.poll(100, &mut |b: &[u8]| out.extend_from_slice(b).unwrap()));
        let mut want = heapless::Vec::<u8, 256>::new();
        for f in &direct.poll(100) {
            want.extend_from_slice(&slcan::encode(f).unwrap()).unwrap();
        }
        assert_eq!(out, want);
    }
}
