//! The shell roles of the redundant system: the plant with two sensor channels and two
//! windings, and one ECU channel (the data flow is in [`super::redundant`]).
//!
//! Waits: every input is waited for with the cycle's input deadline (realtime) or the hang
//! timeout (lockstep), and not at all while its producer is stopped by a scheduled process
//! fault (it will not come); a channel that died unscheduled is noticed by its partner's
//! timeout in realtime, where the deadlines bound every wait.

use super::redundant::{EcuChannelNode, RedundantPlantNode};
use super::shell::{
    input_topic, output_topic, producer_faulted, run, wait_plant_done, Common, CycleEnd, ShellExit,
    ShellOptions, ShellRole,
};
use bus_types::services::{Service, Topic};
use bus_types::{
    ActuatorCommand, ActuatorSample, CrossLink, CrossLinkSample, DriverCommand, ParticipantId,
    PlantTruth, SensorFrame, Tick, TimingFlag,
};
use std::sync::atomic::AtomicBool;
use transport::{wait_until, Publisher, Subscriber, WaitOutcome, Waker};

/// Participant codes of channel A and B (the redundant topology's).
const CHANNEL_CODES: [u32; 2] = [
    crate::topology::CHANNELS[0].1,
    crate::topology::CHANNELS[1].1,
];

/// The redundant plant's shell.
pub fn run_redundant_plant(
    opts: &ShellOptions,
    model: plant::Plant,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    run(opts, stop, |c| RedundantPlantRole::open(c, opts, model))
}

/// An ECU channel's shell.
pub fn run_channel(
    opts: &ShellOptions,
    model: ecu::redundancy::EcuChannel,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    run(opts, stop, |c| ChannelShell::open(c, opts, model))
}

/// The deadline to wait for an output of `producer` in the cycle of `tick`.
fn deadline_for(c: &Common<'_>, tick: &Tick, producer: u32) -> u64 {
    if producer_faulted(tick, producer) {
        0
    } else {
        c.input_deadline(tick)
    }
}

/// Waits until `sub` has a sample of `cycle` (or the deadline passes); returns every sample
/// of that cycle that arrived after `mark`, oldest first, and the new mark.
fn wait_cycle<T: bus_types::Payload, const N: usize>(
    c: &mut Common<'_>,
    sub: &mut Subscriber<T>,
    waker: &Waker,
    cycle: u64,
    deadline: u64,
    mark: u64,
) -> ([bus_types::Sample<T>; N], usize, u64, bool) {
    let policy = c.policy();
    let out = wait_until(
        waker,
        policy,
        deadline,
        || {
            sub.poll();
            sub.find_cycle(cycle).is_some()
        },
        || c.alive() && !c.stop_seen(),
    );
    sub.poll();
    let mut got = [bus_types::Sample::<T>::default(); N];
    let mut n = 0;
    let mut at = 0;
    for a in sub.since(mark) {
        if a.sample.stamp.cycle == cycle && n < N {
            got[n] = a.sample;
            n += 1;
            at = at.max(a.sample.stamp.publish_time_ns);
        }
    }
    let ready = out == WaitOutcome::Ready;
    c.input_available(if ready { at } else { crate::clock::now_ns() });
    (got, n, sub.arrivals(), ready)
}

struct RedundantPlantRole {
    node: RedundantPlantNode,
    driver_in: Subscriber<DriverCommand>,
    driver_waker: Waker,
    act_in: [Subscriber<ActuatorCommand>; 2],
    act_waker: [Waker; 2],
    act_mark: [u64; 2],
    sensors_out: [Publisher<SensorFrame>; 2],
    truth_out: Publisher<PlantTruth>,
    prev_tick: Option<Tick>,
}

impl RedundantPlantRole {
    fn open(c: &mut Common<'_>, opts: &ShellOptions, model: plant::Plant) -> anyhow::Result<Self> {
        let me = &opts.participant;
        let driver_topic = input_topic(me, Service::Driver);
        let act_topics: Vec<&Topic> = me
            .subscribes
            .iter()
            .filter(|t| t.kind() == Service::Actuators)
            .collect();
        let sensor_topics: Vec<&Topic> = me
            .publishes
            .iter()
            .filter(|t| t.kind() == Service::Sensors)
            .collect();
        anyhow::ensure!(
            act_topics.len() == 2 && sensor_topics.len() == 2,
            "the redundant plant needs two actuator and two sensor topics"
        );
        Ok(Self {
            node: RedundantPlantNode::with_code(model, me.code),
            driver_in: c.bus.subscriber(driver_topic.clone())?,
            driver_waker: c.bus.waker(driver_topic)?,
            act_in: [
                c.bus.subscriber(act_topics[0].clone())?,
                c.bus.subscriber(act_topics[1].clone())?,
            ],
            act_waker: [
                c.bus.waker(act_topics[0].clone())?,
                c.bus.waker(act_topics[1].clone())?,
            ],
            act_mark: [0; 2],
            sensors_out: [
                c.bus.publisher(sensor_topics[0].clone(), true)?,
                c.bus.publisher(sensor_topics[1].clone(), true)?,
            ],
            truth_out: c.bus.publisher(output_topic(me, Service::Truth), true)?,
            prev_tick: None,
        })
    }
}

impl ShellRole for RedundantPlantRole {
    fn wakes_on_tick(_: &ShellOptions) -> bool {
        true
    }

    fn warm_up(&mut self) {
        self.sensors_out.iter().for_each(Publisher::warm_up);
        self.truth_out.warm_up();
        self.driver_in.warm_up();
        self.act_in.iter().for_each(Subscriber::warm_up);
    }

    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, _first: bool) -> anyhow::Result<CycleEnd> {
        let mut flags = 0;
        if let Some(pt) = self.prev_tick {
            let deadline = if producer_faulted(tick, ParticipantId::Driver.code())
                || c.faulted_before(tick, ParticipantId::Driver)
            {
                0
            } else {
                c.previous_cycle_input_deadline(tick)
            };
            let (got, exact) = super::shell::wait_input(
                c,
                &mut self.driver_in,
                &self.driver_waker,
                pt.cycle,
                deadline,
            );
            if !exact {
                flags |= TimingFlag::InputMissing.code();
            }
            self.node
                .receive_driver(&pt, got.as_ref().map(|a| &a.sample));
        }
        c.step_starts();
        let out = self.node.step(tick);
        for (c_ix, d) in out.sensors.iter().enumerate() {
            for s in d.as_slice() {
                let mut s = *s;
                self.sensors_out[c_ix].send(&mut s)?;
            }
        }
        let mut truth = out.truth;
        self.truth_out.send(&mut truth)?;
        self.sensors_out.iter().for_each(Publisher::notify);
        self.truth_out.notify();
        c.outputs_sent();
        // Each channel's command of this cycle (A's first: B's comes after A's).
        for (ch, code) in CHANNEL_CODES.into_iter().enumerate() {
            let deadline = deadline_for(c, tick, code);
            let (got, n, mark, exact) =
                wait_cycle::<ActuatorCommand, { super::comm_faults::MAX_DELIVERY }>(
                    c,
                    &mut self.act_in[ch],
                    &self.act_waker[ch],
                    tick.cycle,
                    deadline,
                    self.act_mark[ch],
                );
            self.act_mark[ch] = mark;
            if !exact && !producer_faulted(tick, code) {
                flags |= TimingFlag::InputMissing.code();
            }
            let got: &[ActuatorSample] = &got[..n];
            self.node.receive_actuator(tick, ch, got);
        }
        self.prev_tick = Some(*tick);
        Ok(CycleEnd { e2e_ns: 0, flags })
    }
}

struct ChannelShell {
    node: EcuChannelNode,
    sensors_in: Subscriber<SensorFrame>,
    sensors_waker: Waker,
    plant_done: Subscriber<PlantTruth>,
    partner_in: Subscriber<CrossLink>,
    partner_waker: Waker,
    partner_mark: u64,
    /// The last cycle whose partner samples were taken.
    partner_taken: Option<u64>,
    partner_code: u32,
    act_out: Publisher<ActuatorCommand>,
    xlink_out: Publisher<CrossLink>,
    sensor_mark: u64,
}

impl ChannelShell {
    fn open(
        c: &mut Common<'_>,
        opts: &ShellOptions,
        model: ecu::redundancy::EcuChannel,
    ) -> anyhow::Result<Self> {
        let me = &opts.participant;
        let sensors_topic = input_topic(me, Service::Sensors);
        let partner_topic = input_topic(me, Service::CrossLink);
        let node = EcuChannelNode::with_code(model, me.code, CHANNEL_CODES);
        let partner_code = CHANNEL_CODES[1 - node.index()];
        Ok(Self {
            node,
            sensors_in: c.bus.subscriber(sensors_topic.clone())?,
            sensors_waker: c.bus.waker(sensors_topic)?,
            plant_done: c.bus.subscriber(input_topic(me, Service::Truth))?,
            partner_in: c.bus.subscriber(partner_topic.clone())?,
            partner_waker: c.bus.waker(partner_topic)?,
            partner_mark: 0,
            partner_taken: None,
            partner_code,
            act_out: c
                .bus
                .publisher(output_topic(me, Service::Actuators), true)?,
            xlink_out: c
                .bus
                .publisher(output_topic(me, Service::CrossLink), true)?,
            sensor_mark: 0,
        })
    }

    /// Takes the partner's samples of the cycle of `tick` (waiting for them up to the
    /// deadline) into the node, once per cycle.
    fn take_partner(&mut self, c: &mut Common<'_>, tick: &Tick) -> bool {
        if self.partner_taken == Some(tick.cycle) {
            return true;
        }
        let deadline = deadline_for(c, tick, self.partner_code);
        let (got, n, mark, exact) = wait_cycle::<CrossLink, { super::comm_faults::MAX_DELIVERY }>(
            c,
            &mut self.partner_in,
            &self.partner_waker,
            tick.cycle,
            deadline,
            self.partner_mark,
        );
        self.partner_mark = mark;
        let got: &[CrossLinkSample] = &got[..n];
        self.node.receive_partner(tick, got);
        self.partner_taken = Some(tick.cycle);
        exact
    }
}

impl ShellRole for ChannelShell {
    fn wakes_on_tick(_: &ShellOptions) -> bool {
        true
    }

    fn warm_up(&mut self) {
        self.act_out.warm_up();
        self.xlink_out.warm_up();
        self.sensors_in.warm_up();
        self.plant_done.warm_up();
        self.partner_in.warm_up();
    }

    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, _first: bool) -> anyhow::Result<CycleEnd> {
        let k = tick.cycle;
        let mut flags = 0;
        // The partner's cross-link of the previous cycle (a follower took it then already).
        if k > 0 {
            let before = c.tick_of(k - 1).unwrap_or(Tick {
                cycle: k - 1,
                ..*tick
            });
            if !self.take_partner(c, &before) && !producer_faulted(&before, self.partner_code) {
                flags |= TimingFlag::InputMissing.code();
            }
        }
        // The own sensor frame of k: after the plant's truth of k says all of k is sent.
        let deadline = deadline_for(c, tick, ParticipantId::Plant.code());
        if !wait_plant_done(c, &self.sensors_waker, &mut self.plant_done, k, deadline) {
            flags |= TimingFlag::InputMissing.code();
        }
        self.sensors_in.poll();
        let frame = self.sensors_in.newest_since(self.sensor_mark).copied();
        self.sensor_mark = self.sensors_in.arrivals();
        c.step_starts();
        self.node.compute(tick, frame.as_ref().map(|a| &a.sample));
        if self.node.needs_partner_now() && !self.take_partner(c, tick) {
            flags |= TimingFlag::InputMissing.code();
        }
        let sent = self.node.finish(tick);
        for s in sent.commands() {
            let mut s = *s;
            self.act_out.send(&mut s)?;
        }
        for s in sent.cross_links() {
            let mut s = *s;
            self.xlink_out.send(&mut s)?;
        }
        self.act_out.notify();
        self.xlink_out.notify();
        c.outputs_sent();
        Ok(CycleEnd { e2e_ns: 0, flags })
    }
}
