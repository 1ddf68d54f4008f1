//! What the main loop drives: a sans-IO node fed received frames with their
//! time and polled once per cycle for the frames to send.
//!
//! [`StandIn`] is a stand-in used until `firmware::controller` lands: each
//! cycle it sends a heartbeat frame (cycle count, boot-check result) and
//! echoes the frames received since the last cycle, so the UART, SLCAN and
//! timer path can be tested end to end.

use embedded_can::{Frame, StandardId};
use firmware::slcan::SlcanFrame;
use heapless::{Deque, Vec};

/// Most frames one cycle may send.
pub const MAX_TX: usize = 8;

/// Frames to send in one cycle.
pub type TxFrames = Vec<SlcanFrame, MAX_TX>;

/// A sans-IO node: the controller, or the stand-in.
pub trait Node {
    /// A frame arrived at `now_ms`.
    fn on_frame(&mut self, now_ms: u32, frame: &SlcanFrame);
    /// The 10 Hz cycle at `now_ms`: push the frames to send into `out`.
    fn cycle(&mut self, now_ms: u32, out: &mut TxFrames);
}

/// Identifier of the stand-in's heartbeat frame.
pub const HEARTBEAT_ID: u16 = 0x7F0;

/// Stand-in node: heartbeat plus echo (see the module docs).
pub struct StandIn {
    boot_ok: bool,
    cycles: u32,
    queue: Deque<SlcanFrame, { MAX_TX - 1 }>,
    dropped: u8,
}

impl StandIn {
    /// A stand-in reporting the boot-check result `boot_ok`.
    pub fn new(boot_ok: bool) -> Self {
        Self {
            boot_ok,
            cycles: 0,
            queue: Deque::new(),
            dropped: 0,
        }
    }
}

impl Node for StandIn {
    fn on_frame(&mut self, _now_ms: u32, frame: &SlcanFrame) {
        if self.queue.push_back(*frame).is_err() {
            self.dropped = self.dropped.saturating_add(1);
        }
    }

    fn cycle(&mut self, _now_ms: u32, out: &mut TxFrames) {
        self.cycles = self.cycles.wrapping_add(1);
        let [c0, c1, c2, c3] = self.cycles.to_le_bytes();
        let payload = [c0, c1, c2, c3, u8::from(self.boot_ok), self.dropped, 0, 0];
        if let Some(hb) = StandardId::new(HEARTBEAT_ID).and_then(|id| SlcanFrame::new(id, &payload))
        {
            let _ = out.push(hb);
        }
        while let Some(f) = self.queue.pop_front() {
            if out.push(f).is_err() {
                break;
            }
        }
    }
}
