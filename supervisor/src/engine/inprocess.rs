//! In-process mode: the participant nodes called directly, in the order of the data flow.
//! No shared memory, no clock: samples are sealed with publish time 0.

use super::sink::Sink;
use super::{RunOptions, RunOutcome};
use crate::participant::{
    DriverModel, DriverNode, EcuModel, EcuNode, PlantModel, PlantNode, Sealer,
};
use crate::record::{CycleRecord, Received, PARTICIPANTS};
use crate::scenario::{Mode, Scenario};
use bus_types::{ParticipantId, Tick, TimingRecord};
use std::sync::atomic::Ordering;

pub(crate) fn run_with<P: PlantModel, E: EcuModel, D: DriverModel>(
    sc: &Scenario,
    opts: &RunOptions,
    plant: P,
    ecu: E,
    driver: D,
) -> anyhow::Result<RunOutcome> {
    let mut sink = Sink::new(sc, opts, Mode::Inprocess)?;
    let mut plant = PlantNode::new(plant);
    let mut ecu = EcuNode::new(ecu);
    let mut driver = DriverNode::new(driver);
    let mut tick_seal = Sealer::default();
    let period_ns = sc.timing.period_ns();
    let n = sc.cycles();
    let mut prev_truth = None;
    let mut abort = None;
    sink.start_clock();
    for k in 0..n {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            abort = Some(format!("interrupted in cycle {k}"));
            break;
        }
        let mut tick = Tick::step(k, period_ns);
        let edges = sink.schedule().fill_tick(&mut tick);
        sink.fault_edges(k, edges);
        let tick_sample = tick_seal.seal(ParticipantId::Supervisor, k, tick);

        let out = plant.step(&tick);
        let delivered = out.sensors.newest().copied();
        let act = ecu.cycle(&tick, delivered.as_ref());
        plant.receive_actuator(&tick, Some(&act));
        let cmd = driver.cycle(&tick, prev_truth.as_ref());
        plant.receive_driver(&tick, Some(&cmd));
        prev_truth = Some(out.truth);

        let timing = PARTICIPANTS.map(|p| TimingRecord {
            cycle: k,
            participant: p.code(),
            ..Default::default()
        });
        let rec = CycleRecord {
            tick: tick_sample,
            driver: Received::sealed_here(cmd),
            // After the communication-fault layer: possibly corrupted, so checked.
            sensors: Received::checked(delivered.unwrap_or_default(), 0),
            actuators: Received::sealed_here(act),
            truth: Received::sealed_here(out.truth),
            timing,
            host_wake_latency_ns: 0,
        };
        if let Some(r) = sink.push(rec) {
            abort = Some(r);
            break;
        }
    }
    sink.finish(abort, None, None)
}
