//! In-process mode of the redundant system (docs/safety.md): the plant, the two ECU channels
//! and the driver called directly, in the order of the data flow of
//! [`participant::redundant`](crate::participant::redundant).
//!
//! A channel's process faults are emulated here, exactly as the other channel and the plant
//! would see them: a frozen channel (`process-freeze`) sends nothing during the freeze and
//! continues where it stopped; a crashed one (`process-crash`) sends nothing from the fault's
//! cycle on, for the rest of the run. Real kills and stops are the multi-process modes'.

use super::sink::Sink;
use super::{RunOptions, RunOutcome};
use crate::participant::redundant::{
    arbitrated, ChannelOutput, EcuChannelNode, RedundantPlantNode,
};
use crate::participant::{DriverNode, Sealer};
use crate::record::{CycleRecord, Received, RedundancyRecord, MAX_PARTICIPANTS};
use crate::scenario::{Mode, Scenario};
use bus_types::faults::FaultKind;
use bus_types::{ParticipantId, Tick, TimingRecord};
use ecu::redundancy::ChannelId;

/// Participant codes of the redundant topology, in record order.
const CODES: [u32; 4] = [
    ParticipantId::Driver as u32,
    ParticipantId::Plant as u32,
    ParticipantId::Ecu as u32,
    ParticipantId::Ecu as u32 + 1,
];
/// Codes of channel A and B.
const CHANNEL_CODES: [u32; 2] = [
    crate::topology::CHANNELS[0].1,
    crate::topology::CHANNELS[1].1,
];

/// Runs a redundant scenario in process.
pub(crate) fn run(sc: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    let mut sink = Sink::new(sc, opts, Mode::Inprocess, &[])?;
    let mut plant = RedundantPlantNode::with_code(sc.plant()?, CODES[1]);
    let mut channels = [
        EcuChannelNode::with_code(sc.ecu_channel(ChannelId::A)?, CODES[2], CHANNEL_CODES),
        EcuChannelNode::with_code(sc.ecu_channel(ChannelId::B)?, CODES[3], CHANNEL_CODES),
    ];
    let mut driver = DriverNode::with_code(sc.driver()?, CODES[0]);
    let mut tick_seal = Sealer::default();
    let period_ns = sc.timing.period_ns();
    // A crash is for good: once seen, the channel stays silent after its window.
    let mut crashed = [false; 2];
    let mut prev_truth = None;
    let mut abort = None;
    sink.start_clock();
    for k in 0..sc.cycles() {
        if super::stop_requested(opts) {
            abort = Some(super::Abort::anonymous(
                Some(k),
                super::AbortCause::Interrupted,
            ));
            break;
        }
        let (tick, tick_sample) = sink.release_in_process(k, period_ns, &mut tick_seal);

        let out = plant.step(&tick);
        let frames = out.sensors.map(|d| d.newest().copied());
        for (c, code) in CHANNEL_CODES.iter().enumerate() {
            crashed[c] |= tick
                .faults()
                .iter()
                .any(|f| f.target == *code && f.kind == FaultKind::ProcessCrash.code());
        }
        let live = [0, 1].map(|c| {
            !crashed[c] && !crate::participant::shell::producer_faulted(&tick, CHANNEL_CODES[c])
        });
        if live == [false, false] {
            abort = Some(super::Abort {
                participants: vec!["ecu_a".into(), "ecu_b".into()],
                cycle: Some(k),
                cause: super::AbortCause::ChannelsLost,
            });
            break;
        }
        let sent = channel_cycle(&mut channels, &tick, &frames, live);
        for (c, o) in sent.iter().enumerate() {
            plant.receive_actuator(&tick, c, o.commands());
        }
        let cmd = driver.cycle(&tick, prev_truth.as_ref());
        plant.receive_driver(&tick, Some(&cmd));
        prev_truth = Some(out.truth);

        let rec = record(&tick_sample, cmd, &out, &frames, &sent);
        if let Some(reason) = sink.push(&rec) {
            abort = Some(super::Abort::of(
                "plant",
                Some(k),
                super::AbortCause::PlantState(reason),
            ));
            break;
        }
    }
    sink.finish(abort, None, None, &[], None)
}

/// One cycle of both channels: A computes and sends, B receives A's cross-link of this cycle
/// (a follower applies it) and sends, then A receives B's for its next cycle. A channel that
/// is not `live` sends nothing; its partner still sees the cycle pass.
fn channel_cycle(
    channels: &mut [EcuChannelNode; 2],
    tick: &Tick,
    frames: &[Option<bus_types::SensorSample>; 2],
    live: [bool; 2],
) -> [ChannelOutput; 2] {
    let mut sent = [ChannelOutput::default(); 2];
    let [a, b] = channels;
    if live[0] {
        a.compute(tick, frames[0].as_ref());
        sent[0] = a.finish(tick);
    }
    b.receive_partner(tick, sent[0].cross_links());
    if live[1] {
        b.compute(tick, frames[1].as_ref());
        sent[1] = b.finish(tick);
    }
    a.receive_partner(tick, sent[1].cross_links());
    sent
}

/// The cycle's record: channel A's frame and the arbitrated command in the single-channel
/// fields, both channels in `redundancy`.
fn record(
    tick: &bus_types::TickSample,
    driver: bus_types::DriverSample,
    out: &crate::participant::redundant::RedundantPlantCycle,
    frames: &[Option<bus_types::SensorSample>; 2],
    sent: &[ChannelOutput; 2],
) -> CycleRecord {
    let k = tick.payload.cycle;
    let last = |o: &ChannelOutput| o.commands().last().copied().unwrap_or_default();
    let commands = [last(&sent[0]), last(&sent[1])];
    let connected = frames.map(|f| {
        f.is_some_and(|s| {
            s.payload.actuator_status & bus_types::actuator_status::WINDING_CONNECTED != 0
        })
    });
    let in_command = arbitrated([&commands[0].payload, &commands[1].payload], connected);
    let mut timing = [TimingRecord::default(); MAX_PARTICIPANTS];
    for (t, code) in timing.iter_mut().zip(CODES) {
        *t = TimingRecord {
            cycle: k,
            participant: code,
            ..Default::default()
        };
    }
    let checked = |s: Option<bus_types::SensorSample>| Received::checked(s.unwrap_or_default(), 0);
    // Sealed here by the channel nodes (valid by construction, no CRC to compute again), or
    // nothing sent (a stopped channel: an empty, invalid sample).
    let sent_here = |o: &ChannelOutput| match o.commands().last() {
        Some(s) => Received::sealed_here(*s),
        None => Received::default(),
    };
    let link_here = |o: &ChannelOutput| match o.cross_links().last() {
        Some(s) => Received::sealed_here(*s),
        None => Received::default(),
    };
    CycleRecord {
        tick: *tick,
        driver: Received::sealed_here(driver),
        sensors: checked(frames[0]),
        actuators: sent_here(&sent[in_command]),
        truth: Received::sealed_here(out.truth),
        shadows: Default::default(),
        timing,
        host_wake_latency_ns: 0,
        host_cpu_wake_latency_ns: [0; crate::rows::MAX_HOST_PROBES],
        redundancy: RedundancyRecord {
            sensors_b: checked(frames[1]),
            commands: [sent_here(&sent[0]), sent_here(&sent[1])],
            cross_links: [link_here(&sent[0]), link_here(&sent[1])],
            in_command: in_command as u8,
        },
    }
}
