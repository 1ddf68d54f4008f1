//! [`Controller`]: the supervisor wired to the CAN frames of `headway.dbc`,
//! the E2E receivers and the policy blob, smoltcp style: the caller hands in
//! every received frame with its time ([`Controller::receive`]) and asks, once
//! per 100 ms cycle, for the frames to send ([`Controller::poll`]).

use heapless::Vec;

use super::supervisor::{
    AccelPolicy, ControllerConfig, CycleInputs, CycleOutput, EgoInput, PolicyState, RadarInput,
    Supervisor,
};
use crate::e2e::E2eBank;
use crate::envelope::{InterventionCounters, MilliAccel, Mode};
use crate::plausibility::Plausibility;
use crate::policy::{BlobError, Policy};
use crate::wire::signals::{ego_motion, radar_target};
use crate::wire::{
    AccelCommandRepr, CanFrame, EcuStatusRepr, Frame, Message, MessageKind, TargetStatus,
};

/// Most frames one [`Controller::poll`] returns: `AccelCommand` and `EcuStatus`.
///
/// ```
/// assert_eq!(headway_firmware::controller::MAX_TX_FRAMES, 2);
/// ```
pub const MAX_TX_FRAMES: usize = 2;

/// The frames of one cycle, in send order (`AccelCommand` first).
pub type TxFrames = Vec<CanFrame, MAX_TX_FRAMES>;

/// The policy of a blob, as an [`AccelPolicy`]: `None` (a blob that failed
/// its checks) never produces a command.
///
/// ```
/// use headway_firmware::controller::{AccelPolicy, BlobPolicy, PolicyState};
/// let mut none = BlobPolicy(None);
/// let s = PolicyState { v_cms: 0, dv_cms: 0, gap_cm: 1_000, t_ds: 15 };
/// assert_eq!(none.accel_milli(&s), None);
/// ```
#[derive(Clone, Debug)]
pub struct BlobPolicy<'a>(pub Option<Policy<'a>>);

impl AccelPolicy for BlobPolicy<'_> {
    /// The fixed-point forward pass on `(v, Δv, S, T)` in SI units.
    fn accel_milli(&mut self, state: &PolicyState) -> Option<MilliAccel> {
        let policy = self.0.as_ref()?;
        policy
            .forward(&state.physical())
            .ok()
            .map(|o| o.accel_milli)
    }

    /// The blob's validated domain.
    fn domain(&self) -> Option<&crate::policy::InputDomain> {
        self.0.as_ref().map(|p| &p.header().domain)
    }

    /// The blob's command lag (`None` when it has no stage).
    fn command_lag(&self) -> Option<&crate::policy::CommandLag> {
        self.0
            .as_ref()
            .map(|p| &p.header().command_lag)
            .filter(|lag| !lag.is_none())
    }
}

/// The last usable `RadarTarget` and its status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct RadarSample {
    input: RadarInput,
    status: TargetStatus,
}

/// The sans-IO 10 Hz controller.
///
/// ```
/// use headway_firmware::controller::{Controller, ControllerConfig};
/// use headway_firmware::envelope::Mode;
/// use headway_firmware::policy::{AlignedBuf, BlobBuilder, BlobSpec, LayerParams};
/// use headway_firmware::wire::{EgoMotionRepr, Message, RadarTargetRepr, TargetStatus};
///
/// // A 4-2-1 policy (a real one comes from policy_export).
/// let spec = BlobSpec::spec_default(&[2]).unwrap();
/// let (w1, b1) = ([0.5f32, -0.25, 0.0, 0.125, 0.25, 0.5, -0.5, 0.0], [0.0f32, 0.1]);
/// let (w2, b2) = ([0.75f32, -0.5], [0.05f32]);
/// let layers = [LayerParams { weights: &w1, biases: &b1 }, LayerParams { weights: &w2, biases: &b2 }];
/// let mut buf = AlignedBuf([0u8; 512]);
/// let n = BlobBuilder::new(&spec).build(&layers, &mut buf.0).unwrap();
///
/// let mut ecu = Controller::new(ControllerConfig::default(), &buf.0[..n]);
/// let radar = Message::RadarTarget(RadarTargetRepr { gap: Some(30.0), rel_speed: 0.0, status: TargetStatus::Tracked });
/// let ego = Message::EgoMotion(EgoMotionRepr { ego_speed: 15.0, ego_accel: 0.0, time_gap: 1.5, engage: true });
/// for k in 0..3u8 {
///     let now = 100 * u64::from(k);
///     ecu.receive(now, &radar.emit(k));
///     ecu.receive(now, &ego.emit(k));
///     let frames = ecu.poll(now + 10);
///     assert_eq!(frames[0].raw_id(), 0x100); // AccelCommand, every cycle
/// }
/// assert_eq!(ecu.mode(), Mode::Active);
/// ```
#[derive(Clone, Debug)]
pub struct Controller<P> {
    supervisor: Supervisor,
    policy: P,
    policy_id: u32,
    blob_error: Option<BlobError>,
    bank: E2eBank,
    plausibility: Plausibility,
    radar: Option<RadarSample>,
    ego: Option<EgoInput>,
    command_counter: u8,
    status_counter: u8,
    cycles: u32,
    last: Option<CycleOutput>,
}

impl<'a> Controller<BlobPolicy<'a>> {
    /// A controller running the policy of `blob` (read in place). A blob that
    /// fails [`Policy::load`] puts the controller in [`Mode::Fault`] for good
    /// ([`Controller::blob_error`] says why); so does a configuration that
    /// fails [`crate::envelope::EnvelopeConfig::validate`].
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig};
    /// let ecu = Controller::new(ControllerConfig::default(), b"not a blob");
    /// assert_eq!(ecu.mode(), headway_firmware::envelope::Mode::Fault);
    /// assert!(ecu.blob_error().is_some());
    /// assert_eq!(ecu.policy_id(), 0);
    /// ```
    pub fn new(config: ControllerConfig, blob: &'a [u8]) -> Self {
        match Policy::load(blob) {
            Ok(policy) => {
                let id = policy.id();
                Self::with_policy(config, BlobPolicy(Some(policy)), id)
            }
            Err(e) => {
                let mut c = Self::build(config, BlobPolicy(None), 0, false);
                c.blob_error = Some(e);
                c
            }
        }
    }
}

impl<P: AccelPolicy> Controller<P> {
    /// A controller with any [`AccelPolicy`] (experiments, other models);
    /// `policy_id` is reported as `PolicyId`.
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 7);
    /// assert_eq!((ecu.mode(), ecu.policy_id()), (headway_firmware::envelope::Mode::Standby, 7));
    /// ```
    pub fn with_policy(config: ControllerConfig, policy: P, policy_id: u32) -> Self {
        Self::build(config, policy, policy_id, true)
    }

    fn build(config: ControllerConfig, policy: P, policy_id: u32, policy_ok: bool) -> Self {
        Self {
            supervisor: Supervisor::new(config, policy_ok),
            policy,
            policy_id,
            blob_error: None,
            bank: E2eBank::new(&config.e2e),
            plausibility: Plausibility::new(config.plausibility),
            radar: None,
            ego: None,
            command_counter: 0,
            status_counter: 0,
            cycles: 0,
            last: None,
        }
    }

    /// Feed one received frame and the time it arrived. Frames of other
    /// identifiers are ignored; frames failing their E2E checks are counted
    /// (`RxErrors`) and not used.
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// use headway_firmware::wire::CanFrame;
    /// let mut ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// ecu.receive(0, &CanFrame::try_new(0x110, &[0; 8]).unwrap()); // bad CRC
    /// assert_eq!(ecu.rx_errors(), 1);
    /// ```
    pub fn receive(&mut self, now_ms: u64, frame: &CanFrame) {
        // The E2E clock is a wrapping u32 ms clock: truncation is its wrap.
        let now = now_ms as u32;
        let view = Frame::new_unchecked(frame.data());
        // The plausibility's stuck rules apply while engaged.
        let engaged = matches!(self.supervisor.mode(), Mode::Active | Mode::Fallback);
        match self.bank.on_frame(now, frame) {
            Ok(Message::RadarTarget(repr)) => {
                let gap_raw = view.get(&radar_target::GAP);
                let no_target =
                    repr.status == TargetStatus::NoTarget || gap_raw == radar_target::GAP_NO_TARGET;
                let gap_cm = if no_target {
                    None
                } else {
                    u32::try_from(gap_raw).ok()
                };
                let rel_speed_cms = i32::try_from(view.get(&radar_target::REL_SPEED)).unwrap_or(0);
                // An implausible frame is not used, and the last one no
                // longer counts: the radar is lost this cycle.
                self.radar = self
                    .plausibility
                    .check_radar(gap_cm, rel_speed_cms, engaged)
                    .ok()
                    .map(|()| RadarSample {
                        input: RadarInput {
                            gap_cm,
                            rel_speed_cms,
                        },
                        status: repr.status,
                    });
            }
            Ok(Message::EgoMotion(repr)) => {
                let speed_cms = u32::try_from(view.get(&ego_motion::EGO_SPEED)).unwrap_or(0);
                let accel_milli = i32::try_from(view.get(&ego_motion::EGO_ACCEL)).unwrap_or(0);
                self.ego = self
                    .plausibility
                    .check_ego(speed_cms, accel_milli, engaged)
                    .ok()
                    .map(|()| EgoInput {
                        speed_cms,
                        time_gap_ds: u32::try_from(view.get(&ego_motion::TIME_GAP)).unwrap_or(0),
                        engage: repr.engage,
                        accel_milli,
                    });
            }
            // Our own messages echoed by the bus, and rejected frames
            // (counted by the receivers): nothing to use.
            Ok(_) | Err(_) => {}
        }
    }

    /// Run one control cycle at `now_ms` and return the frames to send:
    /// `AccelCommand` every cycle, then `EcuStatus` every
    /// `status_period_cycles` cycles (from the first; 0: never).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// use headway_firmware::wire::{Message, MessageKind};
    /// let mut ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 9);
    /// let frames = ecu.poll(0);
    /// assert_eq!(frames.len(), 2);
    /// match Message::parse(&frames[1]) {
    ///     Ok(Message::EcuStatus(s)) => assert_eq!((s.policy_id, s.cycle_count), (9, 0)),
    ///     other => panic!("{other:?}"),
    /// }
    /// assert_eq!(ecu.poll(100).len(), 1);
    /// ```
    pub fn poll(&mut self, now_ms: u64) -> TxFrames {
        self.bank.poll(now_ms as u32);
        let inputs = self.inputs();
        let out = self.supervisor.step(&inputs, &mut self.policy);
        self.last = Some(out);

        let mut frames = TxFrames::new();
        // Capacity MAX_TX_FRAMES = 2 holds both pushes of a cycle.
        let _ = frames.push(command_frame(&out, self.command_counter));
        self.command_counter = next_counter(self.command_counter);

        let period = u32::from(self.supervisor.config().status_period_cycles);
        if self.cycles.checked_rem(period) == Some(0) {
            let status = Message::EcuStatus(EcuStatusRepr {
                policy_id: self.policy_id,
                // Only the low bits of the cycle go on the wire (wraps);
                // the two counts saturate (emit saturates further to the
                // signal's maximum).
                cycle_count: (self.cycles & 0xffff) as u16,
                rx_errors: u8::try_from(self.rx_errors()).unwrap_or(u8::MAX),
                interventions: u8::try_from(self.interventions().total()).unwrap_or(u8::MAX),
            });
            let _ = frames.push(status.emit(self.status_counter));
            self.status_counter = next_counter(self.status_counter);
        }
        self.cycles = self.cycles.wrapping_add(1);
        frames
    }

    /// The inputs of this cycle: each only if its receiver is valid (fresh,
    /// last frame used); a radar reporting `sensor_fault` is not usable.
    fn inputs(&self) -> CycleInputs {
        let radar_valid = self.bank.receiver(MessageKind::RadarTarget).is_valid();
        let ego_valid = self.bank.receiver(MessageKind::EgoMotion).is_valid();
        CycleInputs {
            radar: self
                .radar
                .filter(|r| radar_valid && r.status != TargetStatus::SensorFault)
                .map(|r| r.input),
            ego: self.ego.filter(|_| ego_valid),
        }
    }

    /// The current mode.
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert_eq!(ecu.mode(), headway_firmware::envelope::Mode::Standby);
    /// ```
    pub fn mode(&self) -> Mode {
        self.supervisor.mode()
    }

    /// `PolicyId`: the blob's CRC-32 (0 when the blob failed to load).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 42);
    /// assert_eq!(ecu.policy_id(), 42);
    /// ```
    pub fn policy_id(&self) -> u32 {
        self.policy_id
    }

    /// Why the blob was refused, if it was.
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig};
    /// use headway_firmware::policy::BlobError;
    /// let ecu = Controller::new(ControllerConfig::default(), &[]);
    /// assert_eq!(ecu.blob_error(), Some(BlobError::TooShort { len: 0 }));
    /// ```
    pub fn blob_error(&self) -> Option<BlobError> {
        self.blob_error
    }

    /// Cycles run so far (`CycleCount` sends the low 6 bits).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let mut ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// ecu.poll(0);
    /// assert_eq!(ecu.cycles(), 1);
    /// ```
    pub fn cycles(&self) -> u32 {
        self.cycles
    }

    /// Receive errors of every E2E receiver, summed (`RxErrors` saturates at 63).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert_eq!(ecu.rx_errors(), 0);
    /// ```
    pub fn rx_errors(&self) -> u32 {
        self.bank.total_errors()
    }

    /// The envelope's intervention counters, per rule (`EcuStatus.Interventions`
    /// sends their total, saturating at 255).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert_eq!(ecu.interventions().total(), 0);
    /// ```
    pub fn interventions(&self) -> &InterventionCounters {
        self.supervisor.interventions()
    }

    /// What the last [`Controller::poll`] decided (`None` before the first).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let mut ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert!(ecu.last_output().is_none());
    /// ecu.poll(0);
    /// assert_eq!(ecu.last_output().unwrap().command_milli, 0);
    /// ```
    pub fn last_output(&self) -> Option<CycleOutput> {
        self.last
    }

    /// The policy in use.
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig};
    /// let ecu = Controller::new(ControllerConfig::default(), &[]);
    /// assert!(ecu.policy().0.is_none()); // refused blob
    /// ```
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The plausibility checker (frames it rejected so far).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert_eq!(ecu.plausibility().rejected(), [0, 0]);
    /// ```
    pub fn plausibility(&self) -> &Plausibility {
        &self.plausibility
    }

    /// The E2E receivers (their states and error counters).
    ///
    /// ```
    /// use headway_firmware::controller::{Controller, ControllerConfig, PolicyState};
    /// use headway_firmware::{e2e::E2eState, wire::MessageKind};
    /// let ecu = Controller::with_policy(ControllerConfig::default(), |_: &PolicyState| Some(0), 0);
    /// assert_eq!(ecu.receivers().receiver(MessageKind::EgoMotion).state(), E2eState::NoData);
    /// ```
    pub fn receivers(&self) -> &E2eBank {
        &self.bank
    }
}

/// The protected `AccelCommand` frame of one cycle. `AccelCmd` is exact:
/// `milli as f32` is exact below 2^24 and `/ 1000`, `* 1000` are correctly
/// rounded, so the wire's round-to-nearest gives back `milli` (tested over
/// the whole signal range); beyond it, the signal saturates.
pub(super) fn command_frame(out: &CycleOutput, counter: u8) -> CanFrame {
    Message::AccelCommand(AccelCommandRepr {
        accel_cmd: out.command_milli as f32 / 1000.0,
        mode: out.mode,
        faults: out.faults.bits(),
    })
    .emit(counter)
}

/// The next alive counter, modulo 16.
fn next_counter(c: u8) -> u8 {
    c.wrapping_add(1) & 0x0f
}
