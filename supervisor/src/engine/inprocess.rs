//! In-process mode: the participant nodes called directly, in the order of the data flow.
//! No shared memory, no clock: samples are sealed with publish time 0.
//!
//! The run's topology decides the nodes: one plant, one driver, the commanding ECU and any
//! shadow ECUs (same step code, same sensor frames, commands recorded and not applied).
//! Foreign participants cannot run here (they are other programs); `engine::run` refuses them.

use super::sink::Sink;
use super::{RunOptions, RunOutcome};
use crate::participant::{
    DriverModel, DriverNode, EcuModel, EcuNode, PlantModel, PlantNode, Sealer,
};
use crate::record::{CycleRecord, Received, MAX_PARTICIPANTS};
use crate::scenario::{Mode, Scenario};
use crate::topology::Role;
use bus_types::{ParticipantId, TimingRecord};

/// The record-order codes of a topology, and where its plant, driver and ECUs sit.
struct Roles {
    codes: [u32; MAX_PARTICIPANTS],
    count: usize,
    plant_code: u32,
    plant_name: String,
    driver_code: u32,
    /// Code of the commanding ECU, then of each shadow (in `Topology::shadows` order).
    ecu_codes: Vec<u32>,
}

fn roles(sc: &Scenario) -> anyhow::Result<Roles> {
    let t = &sc.topology;
    let mut codes = [0; MAX_PARTICIPANTS];
    for (c, p) in codes.iter_mut().zip(t.participants()) {
        *c = p.code;
    }
    let code_of = |i: usize| t.participants()[i].code;
    let role = |r: Role| t.index_of_role(r).map(code_of);
    let (cmd, _) = t
        .commanding()
        .ok_or_else(|| anyhow::anyhow!("the plant applies no ECU's commands"))?;
    let mut ecu_codes = vec![code_of(cmd)];
    ecu_codes.extend(t.shadows().iter().map(|(i, _)| code_of(*i)));
    Ok(Roles {
        codes,
        count: t.len(),
        plant_code: role(Role::Plant).unwrap_or(ParticipantId::Plant.code()),
        plant_name: t
            .index_of_role(Role::Plant)
            .map_or("plant".into(), |i| t.participants()[i].name.clone()),
        driver_code: role(Role::Driver).unwrap_or(ParticipantId::Driver.code()),
        ecu_codes,
    })
}

pub(crate) fn run_with<P: PlantModel, E: EcuModel + Clone, D: DriverModel>(
    sc: &Scenario,
    opts: &RunOptions,
    plant: P,
    ecu: E,
    driver: D,
) -> anyhow::Result<RunOutcome> {
    let mut sink = Sink::new(sc, opts, Mode::Inprocess, &[])?;
    let r = roles(sc)?;
    let mut plant = PlantNode::with_code(plant, r.plant_code);
    // Every ECU starts from the same initial state: the shadows are clones taken now.
    let mut ecus: Vec<EcuNode<E>> = r
        .ecu_codes
        .iter()
        .map(|c| EcuNode::with_code(ecu.clone(), *c))
        .collect();
    let mut driver = DriverNode::with_code(driver, r.driver_code);
    let mut tick_seal = Sealer::default();
    let period_ns = sc.timing.period_ns();
    let n = sc.cycles();
    let mut prev_truth = None;
    let mut abort = None;
    sink.start_clock();
    for k in 0..n {
        if super::stop_requested(opts) {
            abort = Some(super::Abort::anonymous(
                Some(k),
                super::AbortCause::Interrupted,
            ));
            break;
        }
        let (tick, tick_sample) = sink.release_in_process(k, period_ns, &mut tick_seal);

        let out = plant.step(&tick);
        let delivered = out.sensors.newest().copied();
        let (commanding, shadow_nodes) = ecus.split_first_mut().expect("one commanding ECU");
        let act = commanding.cycle(&tick, delivered.as_ref());
        let mut shadows = [Received::default(); crate::record::MAX_SHADOWS];
        for (s, node) in shadows.iter_mut().zip(shadow_nodes.iter_mut()) {
            *s = Received::sealed_here(node.cycle(&tick, delivered.as_ref()));
        }
        plant.receive_actuator(&tick, Some(&act));
        let cmd = driver.cycle(&tick, prev_truth.as_ref());
        plant.receive_driver(&tick, Some(&cmd));
        prev_truth = Some(out.truth);

        let mut timing = [TimingRecord::default(); MAX_PARTICIPANTS];
        for (t, code) in timing.iter_mut().zip(&r.codes).take(r.count) {
            *t = TimingRecord {
                cycle: k,
                participant: *code,
                ..Default::default()
            };
        }
        let rec = CycleRecord {
            tick: tick_sample,
            driver: Received::sealed_here(cmd),
            // After the communication-fault layer: possibly corrupted, so checked.
            sensors: Received::checked(delivered.unwrap_or_default(), 0),
            actuators: Received::sealed_here(act),
            truth: Received::sealed_here(out.truth),
            shadows,
            timing,
            host_wake_latency_ns: 0,
            host_cpu_wake_latency_ns: [0; crate::rows::MAX_HOST_PROBES],
            redundancy: Default::default(),
        };
        if let Some(reason) = sink.push(&rec) {
            abort = Some(super::Abort::of(
                &r.plant_name,
                Some(k),
                super::AbortCause::PlantState(reason),
            ));
            break;
        }
    }
    sink.finish(abort, None, None, &[], None)
}
