//! The three built-in roles of the participant shell: which topics each reads and writes,
//! which cycle's samples it consumes, and when it publishes (docs/participants.md, section 3).
//! The loop around them (ticks, wake, timing record, exit) is [`super::shell::run`], one for
//! all.
//!
//! - plant: driver command of k-1 in, step, sensor frame and truth of k out, then the ECU's
//!   command of k in (held for the integration over [t_k, t_{k+1}]);
//! - ECU: the newest sensor frame of k (after the plant's truth of k says "all sent"), command
//!   of k out;
//! - driver: truth of k-1 in, driver command of k out.

use super::shell::{
    input_topic, output_topic, producer_faulted, run, wait_input, wait_plant_done, Common,
    CycleEnd, ShellExit, ShellOptions, ShellRole,
};
use super::{DriverModel, DriverNode, EcuModel, EcuNode, PlantModel, PlantNode};
use crate::scenario::Mode;
use bus_types::services::Service;
use bus_types::{
    ActuatorCommand, DriverCommand, ParticipantId, PlantTruth, SensorFrame, Tick, TimingFlag,
};
use std::sync::atomic::AtomicBool;
use transport::{Publisher, Subscriber, Waker};

/// The plant's shell.
pub fn run_plant<P: PlantModel>(
    opts: &ShellOptions,
    model: P,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    run(opts, stop, |c| PlantRole::open(c, opts, model))
}

/// The ECU's shell.
pub fn run_ecu<E: EcuModel>(
    opts: &ShellOptions,
    model: E,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    run(opts, stop, |c| EcuRole::open(c, opts, model))
}

/// The driver's shell.
pub fn run_driver<D: DriverModel>(
    opts: &ShellOptions,
    model: D,
    stop: &AtomicBool,
) -> anyhow::Result<ShellExit> {
    run(opts, stop, |c| DriverRole::open(c, opts, model))
}

struct PlantRole<P: PlantModel> {
    node: PlantNode<P>,
    driver_in: Subscriber<DriverCommand>,
    driver_waker: Waker,
    act_in: Subscriber<ActuatorCommand>,
    act_waker: Waker,
    sensors_out: Publisher<SensorFrame>,
    truth_out: Publisher<PlantTruth>,
    prev_tick: Option<Tick>,
    last_act_index: u64,
    last_driver_index: u64,
}

impl<P: PlantModel> PlantRole<P> {
    fn open(c: &mut Common<'_>, opts: &ShellOptions, model: P) -> anyhow::Result<Self> {
        let me = &opts.participant;
        let driver_topic = input_topic(me, Service::Driver);
        let act_topic = input_topic(me, Service::Actuators);
        Ok(Self {
            node: PlantNode::with_code(model, me.code),
            driver_in: c.bus.subscriber(driver_topic.clone())?,
            driver_waker: c.bus.waker(driver_topic)?,
            act_in: c.bus.subscriber(act_topic.clone())?,
            act_waker: c.bus.waker(act_topic)?,
            sensors_out: c.bus.publisher(output_topic(me, Service::Sensors), true)?,
            // The driver may wait for the truth in every mode: in realtime when the plant is
            // late, in lockstep when the supervisor has released ticks ahead and the driver
            // runs in front.
            truth_out: c.bus.publisher(output_topic(me, Service::Truth), true)?,
            prev_tick: None,
            last_act_index: 0,
            last_driver_index: 0,
        })
    }
}

impl<P: PlantModel> ShellRole for PlantRole<P> {
    fn wakes_on_tick(_: &ShellOptions) -> bool {
        true
    }

    fn warm_up(&mut self) {
        self.sensors_out.warm_up();
        self.truth_out.warm_up();
        self.driver_in.warm_up();
        self.act_in.warm_up();
    }

    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, _first: bool) -> anyhow::Result<CycleEnd> {
        let deadline = c.input_deadline(tick);
        // The command consumed is the driver's of the previous cycle.
        let driver_deadline = if producer_faulted(tick, ParticipantId::Driver)
            || c.faulted_before(tick, ParticipantId::Driver)
        {
            0
        } else {
            c.previous_cycle_input_deadline(tick)
        };
        let ecu_deadline = if producer_faulted(tick, ParticipantId::Ecu) {
            0
        } else {
            deadline
        };
        let mut flags = 0;
        // Resumed after a freeze (a jump over closed cycles): the previous cycle is the one
        // before this tick, whose command the driver sent meanwhile, not the last one done here.
        let before_tick = self.prev_tick.map(|pt| match tick.cycle.checked_sub(1) {
            Some(before) if before != pt.cycle => c.tick_of(before).unwrap_or(Tick {
                cycle: before,
                ..pt
            }),
            _ => pt,
        });
        // The driver command of the previous cycle, through the comm-fault layer.
        if let Some(pt) = before_tick {
            let (got, exact) = wait_input(
                c,
                &mut self.driver_in,
                &self.driver_waker,
                pt.cycle,
                driver_deadline,
            );
            if !exact {
                flags |= TimingFlag::InputMissing.code();
            }
            let got = got.filter(|a| a.index > self.last_driver_index);
            if let Some(a) = &got {
                self.last_driver_index = a.index;
            }
            self.node
                .receive_driver(&pt, got.as_ref().map(|a| &a.sample));
        }
        c.step_starts();
        let out = self.node.step(tick);
        let mut sensor_publish_ns = 0;
        for s in out.sensors.as_slice() {
            let mut s = *s;
            sensor_publish_ns = self.sensors_out.send(&mut s)?;
        }
        let mut truth = out.truth;
        self.truth_out.send(&mut truth)?;
        self.sensors_out.notify();
        self.truth_out.notify();
        c.outputs_sent();
        // The ECU's answer to this cycle's frame: end-to-end latency, then hold it.
        let (got, exact) = wait_input(
            c,
            &mut self.act_in,
            &self.act_waker,
            tick.cycle,
            ecu_deadline,
        );
        let mut e2e_ns = 0;
        if exact {
            if let Some(a) = &got {
                if sensor_publish_ns > 0 {
                    e2e_ns = a.receive_time_ns.saturating_sub(sensor_publish_ns);
                }
            }
        } else {
            flags |= TimingFlag::InputMissing.code();
        }
        let got = got.filter(|a| a.index > self.last_act_index);
        if let Some(a) = &got {
            self.last_act_index = a.index;
        }
        self.node
            .receive_actuator(tick, got.as_ref().map(|a| &a.sample));
        self.prev_tick = Some(*tick);
        Ok(CycleEnd { e2e_ns, flags })
    }
}

struct EcuRole<E: EcuModel> {
    node: EcuNode<E>,
    sensors_in: Subscriber<SensorFrame>,
    sensors_waker: Waker,
    /// Only the cycle number of the truth is used: it tells the ECU that the plant has sent
    /// everything it will send this cycle (zero frames under message loss, several when
    /// babbling). The ECU never reads the truth's content.
    plant_done: Subscriber<PlantTruth>,
    act_out: Publisher<ActuatorCommand>,
    /// Arrivals on `sensors_in` up to the last cycle.
    mark: u64,
    /// Ticks released ahead in lockstep (see `lockstep_window`).
    window: u64,
}

impl<E: EcuModel> EcuRole<E> {
    fn open(c: &mut Common<'_>, opts: &ShellOptions, model: E) -> anyhow::Result<Self> {
        let me = &opts.participant;
        let sensors_topic = input_topic(me, Service::Sensors);
        Ok(Self {
            node: EcuNode::with_code(model, me.code),
            sensors_in: c.bus.subscriber(sensors_topic.clone())?,
            sensors_waker: c.bus.waker(sensors_topic)?,
            plant_done: c.bus.subscriber(input_topic(me, Service::Truth))?,
            act_out: c
                .bus
                .publisher(output_topic(me, Service::Actuators), true)?,
            mark: 0,
            window: opts.lockstep_window,
        })
    }
}

impl<E: EcuModel> ShellRole for EcuRole<E> {
    /// In lockstep the ECU has nothing to do before the plant's frame: it is woken by the
    /// sensor event (tick k is on the bus before the plant starts k), which saves the tick
    /// wake-up of one process per cycle.
    fn wakes_on_tick(opts: &ShellOptions) -> bool {
        opts.mode == Mode::Realtime
    }

    fn tick_source(&self) -> Option<&Waker> {
        Some(&self.sensors_waker)
    }

    fn warm_up(&mut self) {
        self.act_out.warm_up();
        self.sensors_in.warm_up();
        self.plant_done.warm_up();
    }

    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, _first: bool) -> anyhow::Result<CycleEnd> {
        let deadline = if producer_faulted(tick, ParticipantId::Plant) {
            0
        } else {
            c.input_deadline(tick)
        };
        let k = tick.cycle;
        let mut flags = 0;
        if !wait_plant_done(c, &self.sensors_waker, &mut self.plant_done, k, deadline) {
            flags |= TimingFlag::InputMissing.code();
        }
        self.sensors_in.poll();
        // With ticks released ahead (a lockstep window, only without communication faults,
        // so cycle k's frame is the one stamped k) a plant that does not wait for this ECU
        // (it is a shadow) may already have published later frames: take the one of k.
        let delivered = if self.window > 1 {
            self.sensors_in.find_cycle(k).copied()
        } else {
            self.sensors_in.newest_since(self.mark).copied()
        };
        self.mark = self.sensors_in.arrivals();
        c.step_starts();
        let mut act = self.node.cycle(tick, delivered.as_ref().map(|a| &a.sample));
        self.act_out.send(&mut act)?;
        self.act_out.notify();
        c.outputs_sent();
        Ok(CycleEnd { e2e_ns: 0, flags })
    }
}

struct DriverRole<D: DriverModel> {
    node: DriverNode<D>,
    truth_in: Subscriber<PlantTruth>,
    truth_waker: Waker,
    /// As for the truth: the plant may find the command late and block on it.
    cmd_out: Publisher<DriverCommand>,
}

impl<D: DriverModel> DriverRole<D> {
    fn open(c: &mut Common<'_>, opts: &ShellOptions, model: D) -> anyhow::Result<Self> {
        let me = &opts.participant;
        let truth_topic = input_topic(me, Service::Truth);
        Ok(Self {
            node: DriverNode::with_code(model, me.code),
            truth_in: c.bus.subscriber(truth_topic.clone())?,
            truth_waker: c.bus.waker(truth_topic)?,
            cmd_out: c.bus.publisher(output_topic(me, Service::Driver), true)?,
        })
    }
}

impl<D: DriverModel> ShellRole for DriverRole<D> {
    fn wakes_on_tick(_: &ShellOptions) -> bool {
        true
    }

    fn warm_up(&mut self) {
        self.cmd_out.warm_up();
        self.truth_in.warm_up();
    }

    fn cycle(&mut self, c: &mut Common<'_>, tick: &Tick, first: bool) -> anyhow::Result<CycleEnd> {
        // A driver restarted by the supervisor starts in a later cycle; the truth of the
        // cycle before was published before it subscribed (topics keep no history).
        let restarted = first && tick.cycle > 0;
        // The truth consumed is the plant's of the previous cycle.
        let deadline = if restarted
            || producer_faulted(tick, ParticipantId::Plant)
            || c.faulted_before(tick, ParticipantId::Plant)
        {
            0
        } else {
            c.previous_cycle_input_deadline(tick)
        };
        let mut flags = 0;
        let truth = if tick.cycle == 0 {
            None
        } else {
            let (got, exact) = wait_input(
                c,
                &mut self.truth_in,
                &self.truth_waker,
                tick.cycle - 1,
                deadline,
            );
            if !exact {
                flags |= TimingFlag::InputMissing.code();
            }
            got
        };
        c.step_starts();
        let mut cmd = self.node.cycle(tick, truth.as_ref().map(|a| &a.sample));
        self.cmd_out.send(&mut cmd)?;
        self.cmd_out.notify();
        c.outputs_sent();
        Ok(CycleEnd { e2e_ns: 0, flags })
    }
}
