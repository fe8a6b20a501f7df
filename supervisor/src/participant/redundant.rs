//! The nodes of the fail-operational system (docs/safety.md): the plant with two sensor
//! channels and two front-wheel motor windings, and one ECU channel with its cross-link.
//! Like the single-channel nodes they seal what they send and apply the communication-fault
//! layer, and every run mode calls the same methods.
//!
//! Data flow of cycle k (channel A is the master by construction, B the follower):
//! - plant: `step(tick_k)` integrates with the commands held per winding, then measures:
//!   sensor frames of channel A (`sensors`) and B (`b/sensors`) and the truth of k;
//! - ECU A: `compute(tick_k, frame A_k)` with B's cross-link of k-1, then `finish` -> command
//!   and cross-link of k;
//! - ECU B: `compute(tick_k, frame B_k)` with A's cross-link of k-1, then, as a follower, A's
//!   cross-link of k (`receive_partner`), then `finish`;
//! - plant: `receive_actuator(tick_k, channel, ...)` for each channel, held over
//!   [t_k, t_{k+1}].
//!
//! Channel faults of the ECU's own output stage (wrong output, babbling) are applied here,
//! after the control law, as the other channel and the plant would see them.

use super::comm_faults::{CommFaultLayer, Delivery, MAX_DELIVERY};
use super::Sealer;
use bus_types::faults::{splitmix64, FaultKind, Topic};
use bus_types::{
    ActuatorCommand, ActuatorSample, ChannelRole, CrossLink, CrossLinkSample, DriverCommand,
    DriverSample, SensorFrame, Tick, TruthSample,
};
use ecu::redundancy::{ChannelId, EcuChannel, PartnerInput};
use plant::{Plant, WindingInput, WindingState};

/// The plant's outputs of one cycle.
#[derive(Debug, Clone, Copy)]
pub struct RedundantPlantCycle {
    /// Per channel, the sensor frames that reach its ECU this cycle (after comm faults).
    pub sensors: [Delivery<SensorFrame>; 2],
    /// The truth of this cycle.
    pub truth: TruthSample,
    /// The windings after the step.
    pub windings: [WindingState; 2],
}

/// The redundant plant with its sealing and its side of the communication-fault layer.
pub struct RedundantPlantNode {
    model: Plant,
    code: u32,
    sensor_seal: [Sealer; 2],
    truth_seal: Sealer,
    sensor_faults: [CommFaultLayer<SensorFrame>; 2],
    actuator_faults: [CommFaultLayer<ActuatorCommand>; 2],
    driver_faults: CommFaultLayer<DriverCommand>,
    /// Per winding: the newest intact command delivered (zero-order hold).
    held_act: [ActuatorCommand; 2],
    /// Per winding: the sequence of the held command, and whether a newer one arrived since
    /// the last step (the watchdog's refresh).
    held_sequence: [Option<u64>; 2],
    fresh: [bool; 2],
    held_driver: DriverCommand,
}

impl RedundantPlantNode {
    /// Wraps a plant built from a redundant parameter set, sealing as participant `code`.
    pub fn with_code(model: Plant, code: u32) -> Self {
        Self {
            model,
            code,
            sensor_seal: [Sealer::default(); 2],
            truth_seal: Sealer::default(),
            sensor_faults: [CommFaultLayer::new(), CommFaultLayer::new()],
            actuator_faults: [CommFaultLayer::new(), CommFaultLayer::new()],
            driver_faults: CommFaultLayer::new(),
            held_act: [ActuatorCommand::default(); 2],
            held_sequence: [None; 2],
            fresh: [false; 2],
            held_driver: DriverCommand::default(),
        }
    }

    /// The driver command sent in the cycle of `tick`, through the comm-fault layer.
    pub fn receive_driver(&mut self, tick: &Tick, sent: Option<&DriverSample>) {
        let d = self.driver_faults.apply(tick, Topic::Driver, sent);
        if let Some(s) = d.as_slice().iter().rev().find(|s| s.checksum_ok()) {
            self.held_driver = s.payload;
        }
    }

    /// The commands channel `channel` (0 = A) sent in the cycle of `tick` (more than one when
    /// it babbles), through the comm-fault layer of its link; the newest intact one with a
    /// new sequence number is held and refreshes the winding's watchdog. The power stage acts
    /// on the newest command of a cycle, so that is the one the link carries (once a cycle,
    /// as the single-channel plant's).
    pub fn receive_actuator(&mut self, tick: &Tick, channel: usize, sent: &[ActuatorSample]) {
        let d = self.actuator_faults[channel].apply_channel(
            tick,
            Topic::Actuators,
            channel as u32,
            sent.last(),
        );
        let newest = d.as_slice().iter().rev().find(|s| s.checksum_ok()).copied();
        if let Some(s) = newest {
            if self.held_sequence[channel].is_none_or(|q| s.stamp.sequence > q) {
                self.fresh[channel] = true;
            }
            self.held_sequence[channel] = Some(s.stamp.sequence);
            self.held_act[channel] = s.payload;
        }
    }

    /// One plant cycle with the held inputs.
    pub fn step(&mut self, tick: &Tick) -> RedundantPlantCycle {
        let windings = [
            WindingInput {
                command: &self.held_act[0],
                fresh: self.fresh[0],
            },
            WindingInput {
                command: &self.held_act[1],
                fresh: self.fresh[1],
            },
        ];
        let out = self.model.step_redundant(tick, &self.held_driver, windings);
        self.fresh = [false; 2];
        let k = tick.cycle;
        let truth = self.truth_seal.seal(self.code, k, out.truth);
        let sensors = [0, 1].map(|c| {
            let s = self.sensor_seal[c].seal(self.code, k, out.sensors[c]);
            self.sensor_faults[c].apply_channel(tick, Topic::Sensors, c as u32, Some(&s))
        });
        RedundantPlantCycle {
            sensors,
            truth,
            windings: out.windings,
        }
    }
}

/// What one ECU channel sends in a cycle: its command and its cross-link sample, more than one
/// of each when its output stage babbles.
#[derive(Debug, Clone, Copy, Default)]
pub struct ChannelOutput {
    /// Commands, in send order (the last is the newest).
    pub act: [ActuatorSample; MAX_DELIVERY],
    /// Cross-link samples, in send order.
    pub xlink: [CrossLinkSample; MAX_DELIVERY],
    /// How many of each were sent (1 unless babbling).
    pub count: usize,
}

impl ChannelOutput {
    /// The commands sent.
    pub fn commands(&self) -> &[ActuatorSample] {
        &self.act[..self.count]
    }
    /// The cross-link samples sent.
    pub fn cross_links(&self) -> &[CrossLinkSample] {
        &self.xlink[..self.count]
    }
}

/// Cross-link samples delivered to a channel, by the cycle they were sent in.
#[derive(Debug, Clone, Copy, Default)]
struct Delivered {
    cycle: Option<u64>,
    newest: Option<CrossLinkSample>,
    arrivals: u32,
}

/// One ECU channel with its sealing, its output-stage faults and the receiving side of the
/// cross-link's communication-fault layer.
pub struct EcuChannelNode {
    model: EcuChannel,
    code: u32,
    /// Participant codes of the two channels, A first: process and channel faults name them.
    channel_codes: [u32; 2],
    act_seal: Sealer,
    xlink_seal: Sealer,
    xlink_faults: CommFaultLayer<CrossLink>,
    /// The partner's samples delivered in the last two cycles (k-1 and k).
    ring: [Delivered; 2],
    /// The last cycle whose arrivals were handed to the model: a follower reads the
    /// master's sample of k in phase 2 of k and again as "k-1" in phase 1 of k+1, and its
    /// babbling monitor must count those arrivals once.
    counted: Option<u64>,
}

impl EcuChannelNode {
    /// Wraps a channel that seals as participant `code`; `channel_codes` are A's and B's.
    pub fn with_code(model: EcuChannel, code: u32, channel_codes: [u32; 2]) -> Self {
        Self {
            model,
            code,
            channel_codes,
            act_seal: Sealer::default(),
            xlink_seal: Sealer::default(),
            xlink_faults: CommFaultLayer::new(),
            ring: [Delivered::default(); 2],
            counted: None,
        }
    }

    /// 0 for channel A, 1 for B.
    pub fn index(&self) -> usize {
        match self.model.id() {
            ChannelId::A => 0,
            ChannelId::B => 1,
        }
    }

    /// The channel's role after its last cycle.
    pub fn role(&self) -> ChannelRole {
        self.model.role()
    }

    /// The partner's cross-link samples sent in the cycle of `tick` (none when it sent
    /// nothing), through the comm-fault layer of the partner's link (`cross-link.a` is A's
    /// link as B receives it).
    pub fn receive_partner(&mut self, tick: &Tick, sent: &[CrossLinkSample]) {
        let partner_channel = 1 - self.index() as u32;
        let mut d = Delivered {
            cycle: Some(tick.cycle),
            ..Delivered::default()
        };
        let mut offer = |s: Option<&CrossLinkSample>, d: &mut Delivered| {
            let out = self
                .xlink_faults
                .apply_channel(tick, Topic::CrossLink, partner_channel, s);
            for s in out.as_slice() {
                d.newest = Some(*s);
                d.arrivals += 1;
            }
        };
        if sent.is_empty() {
            offer(None, &mut d);
        }
        for s in sent {
            offer(Some(s), &mut d);
        }
        self.ring[(tick.cycle % 2) as usize] = d;
    }

    /// The partner's newest sample delivered in `cycle` and how many arrived, counted at the
    /// first read only (copied out of the ring so the model can be borrowed mutably next to
    /// it).
    fn partner_of(&mut self, cycle: Option<u64>) -> (Option<CrossLinkSample>, u32) {
        match cycle.map(|c| (c, self.ring[(c % 2) as usize])) {
            Some((c, d)) if d.cycle == Some(c) => {
                let first_read = self.counted.is_none_or(|n| n < c);
                self.counted = Some(c);
                (d.newest, if first_read { d.arrivals } else { 0 })
            }
            _ => (None, 0),
        }
    }

    /// Phase 1 of the cycle of `tick`: the channel's own frame and the partner's cross-link
    /// of the cycle before.
    pub fn compute(&mut self, tick: &Tick, sensors: Option<&bus_types::SensorSample>) {
        let prev = tick.cycle.checked_sub(1);
        let (copied, arrivals) = self.partner_of(prev);
        self.model.compute(
            tick,
            sensors,
            PartnerInput {
                sample: copied.as_ref(),
                arrivals,
            },
        );
    }

    /// True when the channel waits for the partner's cross-link of this cycle (a follower).
    pub fn needs_partner_now(&self) -> bool {
        self.model.needs_partner_now()
    }

    /// Phase 2: the command and cross-link sample of the cycle of `tick`, sealed, with the
    /// output-stage faults of the tick applied.
    pub fn finish(&mut self, tick: &Tick) -> ChannelOutput {
        let (copied, arrivals) = self.partner_of(Some(tick.cycle));
        let (mut act, mut xlink) = self.model.finish(PartnerInput {
            sample: copied.as_ref(),
            arrivals,
        });
        let me = self.channel_codes[self.index()];
        let mut babble = None;
        for f in tick.faults() {
            if f.target != me {
                continue;
            }
            match FaultKind::try_from(f.kind) {
                Ok(FaultKind::ChannelWrongOutput) => {
                    act.fw_motor_voltage_v += f.param0;
                    xlink.fw_voltage_applied_v += f.param0;
                }
                Ok(FaultKind::ChannelBabbling) => babble = Some(*f),
                _ => {}
            }
        }
        let k = tick.cycle;
        let mut out = ChannelOutput {
            count: 1,
            ..ChannelOutput::default()
        };
        out.act[0] = self.act_seal.seal(self.code, k, act);
        out.xlink[0] = self.xlink_seal.seal(self.code, k, xlink);
        if let Some(f) = babble {
            let copies = (f.param0.max(1.0) as usize).min(MAX_DELIVERY - 1);
            for i in 1..=copies {
                // Seeded random voltages within the supply range, sealed like real samples:
                // only their rate and content give the babbler away.
                let h = splitmix64(f.seed ^ splitmix64(k.wrapping_mul(8) + i as u64));
                let v = ((h >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 24.0;
                let mut a = act;
                a.fw_motor_voltage_v = v;
                a.sw_motor_voltage_v = -v;
                let mut x = xlink;
                x.fw_voltage_applied_v = v;
                x.fw_voltage_computed_v = -v;
                out.act[i] = self.act_seal.seal(self.code, k, a);
                out.xlink[i] = self.xlink_seal.seal(self.code, k, x);
            }
            out.count = 1 + copies;
        }
        out
    }
}

/// The channel in command: the first (A before B) whose role is Master or Sole and whose
/// winding is connected; A when neither is (both passive: the car is not steered).
pub fn arbitrated(commands: [&ActuatorCommand; 2], connected: [bool; 2]) -> usize {
    let commanding = |c: &ActuatorCommand| {
        matches!(
            ChannelRole::try_from(c.channel_status & bus_types::channel_status::ROLE_MASK),
            Ok(ChannelRole::Master | ChannelRole::Sole)
        )
    };
    (0..2)
        .find(|&i| connected[i] && commanding(commands[i]))
        .unwrap_or(0)
}
