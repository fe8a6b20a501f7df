//! Reaction of the redundant system to a fault (docs/safety.md): who of the two ECU channels
//! noticed it, when the healthy channel was in sole command, and whether the car stayed in
//! its corridor around the fault-free run. Read from what the channels published (their
//! command's role, their cross-link's findings), never from the fault schedule itself.

use crate::record::CycleRecord;
use bus_types::channel_status::ROLE_MASK;
use bus_types::faults::FaultKind;
use bus_types::{actuator_status, ChannelRole};

use super::schedule::ScheduledFault;
use super::spec::REDUNDANT_CHANNELS;

/// Half-width of the corridor around the fault-free run a fail-operational system keeps the
/// car in after any single fault \[m\] (docs/safety.md).
pub const CORRIDOR_M: f64 = 0.3;

/// What the two channels said in one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelObservation {
    /// Cycle.
    pub cycle: u64,
    /// Each channel's role (`ChannelRole` code), A first.
    pub roles: [u32; 2],
    /// Each channel's findings about the other (cross-link `partner_findings`).
    pub findings: [u32; 2],
    /// Each channel's own sensors judged wrong (cross-link `suspect_mask`).
    pub suspects: [u32; 2],
    /// Each winding connected (its channel's frame `actuator_status`).
    pub connected: [bool; 2],
    /// Channel whose command was applied (0 = A).
    pub in_command: u8,
    /// Each channel published its command of this cycle (a dead or frozen one did not: what
    /// it "says" then is no finding).
    pub published: [bool; 2],
}

impl ChannelObservation {
    /// The observation of a redundant run's cycle record.
    pub fn of(rec: &CycleRecord) -> Self {
        let red = &rec.redundancy;
        let connected = [&rec.sensors, &red.sensors_b]
            .map(|s| s.sample.payload.actuator_status & actuator_status::WINDING_CONNECTED != 0);
        Self {
            cycle: rec.tick.payload.cycle,
            roles: red
                .commands
                .map(|c| c.sample.payload.channel_status & ROLE_MASK),
            findings: red.cross_links.map(|x| x.sample.payload.partner_findings),
            suspects: red.cross_links.map(|x| x.sample.payload.suspect_mask),
            connected,
            in_command: red.in_command,
            published: red
                .commands
                .map(|c| c.checksum_ok && c.sample.stamp.cycle == rec.tick.payload.cycle),
        }
    }

    /// Degraded operation for good: a channel in sole command or passive, or a latched finding
    /// of a channel that published this cycle. A one-cycle substitution (a frame late in
    /// realtime, replaced by the partner's reading) is not: the driver warning flickers then,
    /// the system has lost nothing.
    pub fn degraded(&self) -> bool {
        let lost = self
            .roles
            .iter()
            .any(|r| *r == ChannelRole::Sole.code() || *r == ChannelRole::Passive.code());
        let latched = (0..2).any(|c| {
            self.published[c] && self.findings[c] & !ecu::redundancy::findings::SUBSTITUTED != 0
        });
        lost || latched
    }

    fn sole(&self, channel: usize) -> bool {
        self.roles[channel] == ChannelRole::Sole.code() && usize::from(self.in_command) == channel
    }
}

/// The channel a fault acts on (0 = A, 1 = B).
pub fn faulty_channel(f: &ScheduledFault) -> usize {
    if f.kind.is_process() {
        usize::from(f.target == REDUNDANT_CHANNELS[1].1)
    } else {
        f.channel.min(1) as usize
    }
}

/// True for faults after which the healthy channel must take sole command: the faulty
/// channel's ECU, its winding, or its cross-link is lost. A sensor fault is masked by
/// substitution instead.
fn needs_switch_over(f: &ScheduledFault) -> bool {
    use FaultKind as K;
    f.kind.is_process()
        || matches!(
            f.kind,
            K::ChannelBabbling | K::ChannelWrongOutput | K::WindingStuck | K::WindingOpen
        )
}

/// The monitor that raised the finding bits `new` (`ecu::redundancy::findings`): the partner
/// monitor (alive, babbling, command, passive), the sensor vote, the own winding's checks, or
/// the periodic switch test.
fn mechanism(new: u32) -> &'static str {
    use ecu::redundancy::findings as f;
    if new & (f::PARTNER_LOST | f::PARTNER_BABBLING | f::PARTNER_COMMAND | f::PARTNER_PASSIVE) != 0
    {
        "partner-monitor"
    } else if new & (f::OWN_WINDING_FAULT | f::OWN_WINDING_LOST) != 0 {
        "winding-monitor"
    } else if new & f::LATENT_SWITCH != 0 {
        "switch-test"
    } else {
        // PARTNER_SENSOR, OWN_SENSOR, UNATTRIBUTABLE, SUBSTITUTED, OWN_INPUTS_LOST
        "sensor-vote"
    }
}

/// Per-fault state of the redundant reaction analysis.
#[derive(Debug, Clone, Copy, Default)]
pub struct ChannelTrack {
    /// The observation of the cycle before onset (what "no finding" means).
    before: Option<ChannelObservation>,
    /// First cycle a channel showed something new, and which channel.
    pub detected: Option<(u64, usize, &'static str)>,
    /// First cycle the healthy channel was in sole command.
    pub switch_over: Option<u64>,
}

impl ChannelTrack {
    /// Takes one cycle's observation for fault `f` (`prev` is the cycle before's).
    pub fn observe(
        &mut self,
        f: &ScheduledFault,
        obs: &ChannelObservation,
        prev: Option<&ChannelObservation>,
    ) {
        if !f.occurs || obs.cycle < f.start_cycle {
            return;
        }
        if obs.cycle == f.start_cycle {
            self.before = prev.copied();
        }
        let Some(before) = self.before else {
            return;
        };
        let ended = f.end_cycle.is_some_and(|e| obs.cycle >= e);
        if self.detected.is_none() && !ended {
            self.detected = (0..2).filter(|c| obs.published[*c]).find_map(|c| {
                let new = obs.findings[c] & !before.findings[c];
                let what = if new != 0 {
                    Some(mechanism(new))
                } else if obs.suspects[c] & !before.suspects[c] != 0 {
                    Some("sensor-vote")
                } else if obs.roles[c] != before.roles[c] {
                    Some("role")
                } else {
                    None
                };
                what.map(|w| (obs.cycle, c, w))
            });
        }
        let healthy = 1 - faulty_channel(f);
        if self.switch_over.is_none() && needs_switch_over(f) && obs.sole(healthy) {
            self.switch_over = Some(obs.cycle);
        }
    }

    /// `ecu_b-partner-monitor`: who detected it, by which mechanism.
    pub fn detected_by(&self) -> Option<String> {
        self.detected
            .map(|(_, c, what)| format!("{}-{what}", REDUNDANT_CHANNELS[c].0))
    }
}
