//! What the main loop drives: a sans-IO node fed received frames with their
//! time and polled once per cycle for the frames to send.
//!
//! [`StandIn`] is a stand-in used until `firmware::controller` lands: each
//! cycle it runs the embedded policy once on [`STANDIN_STATE`], sends a
//! heartbeat frame (cycle count, policy id, the policy's command) and echoes
//! the frames received since the last cycle, so the UART, SLCAN, timer and
//! policy path can be tested end to end.

use firmware::policy::{Kernel, Policy};
use firmware::wire::CanFrame;
use heapless::{Deque, Vec};

/// Most frames one cycle may send.
pub const MAX_TX: usize = 8;

/// Frames to send in one cycle.
pub type TxFrames = Vec<CanFrame, MAX_TX>;

/// A sans-IO node: the controller, or the stand-in.
pub trait Node {
    /// A frame arrived at `now_ms`.
    fn on_frame(&mut self, now_ms: u32, frame: &CanFrame);
    /// The 10 Hz cycle at `now_ms`: push the frames to send into `out`.
    fn cycle(&mut self, now_ms: u32, out: &mut TxFrames);
}

/// Identifier of the stand-in's heartbeat frame.
pub const HEARTBEAT_ID: u16 = 0x7F0;

/// The car-following state `[v, Δv, S, T]` (m/s, m/s, m, s) the stand-in
/// feeds the policy each cycle.
pub const STANDIN_STATE: [f32; 4] = [20.0, -1.0, 30.0, 1.5];

/// Heartbeat `AccelCmd` field when there is no valid policy (Fault).
pub const NO_POLICY_ACCEL: i16 = i16::MIN;

/// Stand-in node: heartbeat plus echo (see the module docs).
pub struct StandIn<'a> {
    policy: Option<Policy<'a>>,
    cycles: u16,
    queue: Deque<CanFrame, { MAX_TX - 1 }>,
}

impl<'a> StandIn<'a> {
    /// A stand-in running `policy` (`None`: the boot check failed, Fault).
    pub fn new(policy: Option<Policy<'a>>) -> Self {
        Self {
            policy,
            cycles: 0,
            queue: Deque::new(),
        }
    }
}

impl Node for StandIn<'_> {
    fn on_frame(&mut self, _now_ms: u32, frame: &CanFrame) {
        // A full queue drops the newest frame.
        let _ = self.queue.push_back(*frame);
    }

    fn cycle(&mut self, _now_ms: u32, out: &mut TxFrames) {
        self.cycles = self.cycles.wrapping_add(1);
        let (id, accel) = match &self.policy {
            Some(p) => (
                p.id(),
                p.forward_with(Kernel::best(), &STANDIN_STATE)
                    .map(|o| {
                        o.accel_milli
                            .clamp(i32::from(i16::MIN + 1), i32::from(i16::MAX))
                            as i16
                    })
                    .unwrap_or(NO_POLICY_ACCEL),
            ),
            None => (0, NO_POLICY_ACCEL),
        };
        let [c0, c1] = self.cycles.to_le_bytes();
        let [i0, i1, i2, i3] = id.to_le_bytes();
        let [a0, a1] = accel.to_le_bytes();
        if let Ok(hb) = CanFrame::try_new(HEARTBEAT_ID, &[c0, c1, i0, i1, i2, i3, a0, a1]) {
            let _ = out.push(hb);
        }
        while let Some(f) = self.queue.pop_front() {
            if out.push(f).is_err() {
                break;
            }
        }
    }
}
