//! The runtime itself, with simple models: the transport moves bits, not physics. Lockstep
//! over iceoryx2 (participants as threads) against the in-process loop, bit for bit; a hung
//! participant aborts the run naming it and the cycle.

use super::launch::ThreadLauncher;
use super::*;
use crate::participant::roles::{run_driver, run_ecu, run_plant};
use crate::participant::testing::{LagPlant, PEcu, SineDriver};
use crate::participant::EcuModel;
use crate::scenario::Overrides;
use crate::topology::Role;
use bus_types::{ActuatorCommand, SensorSample, Tick};

fn scenario(duration_s: f64, extra: &str) -> Scenario {
    let text = format!(
        "duration_s = {duration_s}\nseed = 3\n[timing]\ncycle_timeout_s = 0.5\nconnect_timeout_s = 5\n{extra}\n\
         [vehicle]\nspeed_kmh = 50\n[driver]\nkind = \"hands-off\"\n"
    );
    Scenario::from_text(
        &text,
        std::path::Path::new("engine-test.toml"),
        &Overrides::default(),
    )
    .expect("test scenario")
}

fn threads<E: EcuModel + Send + Clone + 'static>(ecu: E) -> impl Launcher {
    ThreadLauncher::new(move |who, opts, stop| {
        let ecu = ecu.clone();
        std::thread::spawn(move || {
            let r = match who {
                Role::Plant => run_plant(&opts, LagPlant::default(), &stop),
                Role::Ecu => run_ecu(&opts, ecu, &stop),
                _ => run_driver(&opts, SineDriver, &stop),
            };
            r.expect("shell");
        })
    })
}

fn bits(o: &RunOutcome) -> Vec<[u64; 4]> {
    o.records
        .iter()
        .map(|r| {
            [
                r.truth.sample.payload.road_wheel_angle_rad.to_bits(),
                r.actuators.sample.payload.fw_motor_voltage_v.to_bits(),
                r.driver.sample.payload.driver_torque_nm.to_bits(),
                r.sensors.sample.payload.road_wheel_angle_rad.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn lockstep_over_iceoryx2_equals_inprocess_bit_for_bit() {
    let sc = scenario(0.3, "");
    let opts = RunOptions {
        keep_records: true,
        quiet: true,
        ..Default::default()
    };
    let ip = run_inprocess_with(&sc, &opts, LagPlant::default(), PEcu, SineDriver).unwrap();
    let cpus_before = crate::rt::allowed_cpus();
    let ls = run_multi_with(&sc, &opts, Mode::Lockstep, &mut threads(PEcu)).unwrap();
    assert_eq!(ls.result, RunResult::Ok, "{:?}", ls.abort_reason);
    // The run pinned this thread (`timing.lockstep_pin`) and let it go again.
    assert_eq!(crate::rt::allowed_cpus(), cpus_before);
    assert_eq!(ip.cycles, 301);
    assert_eq!(ls.cycles, 301);
    assert_eq!(bits(&ip), bits(&ls));
    // The loop is closed: the ECU drove the lag plant towards its 0.1 rad reference.
    let y = ls
        .records
        .last()
        .unwrap()
        .truth
        .sample
        .payload
        .road_wheel_angle_rad;
    assert!(y > 0.03 && y < 0.1, "y = {y}");
    // Every recorded sample passed its end-to-end check.
    assert!(ls
        .records
        .iter()
        .all(|r| r.truth.sample.checksum_ok() && r.actuators.sample.checksum_ok()));
}

/// An ECU that stops answering at cycle 40 (as a deadlocked process would).
#[derive(Clone)]
struct HangingEcu;
impl EcuModel for HangingEcu {
    fn step(&mut self, tick: &Tick, s: Option<&SensorSample>) -> ActuatorCommand {
        if tick.cycle == 40 {
            std::thread::sleep(std::time::Duration::from_secs(2));
        }
        PEcu.step(tick, s)
    }
}

#[test]
fn hung_participant_aborts_naming_it_and_the_cycle() {
    let sc = scenario(0.2, "");
    let opts = RunOptions {
        keep_records: true,
        quiet: true,
        ..Default::default()
    };
    let o = run_multi_with(&sc, &opts, Mode::Lockstep, &mut threads(HangingEcu)).unwrap();
    assert_eq!(o.result, RunResult::Aborted);
    let r = o.abort_reason.unwrap();
    assert!(
        r.contains("ecu") && r.contains("cycle 40") && r.contains("hung"),
        "{r}"
    );
    assert_eq!(o.cycles, 40);
}

#[test]
fn stop_flag_interrupts_a_run() {
    let sc = scenario(5.0, "");
    let stop = Arc::new(AtomicBool::new(true));
    let opts = RunOptions {
        stop: Some(stop),
        quiet: true,
        ..Default::default()
    };
    let o = run_inprocess_with(&sc, &opts, LagPlant::default(), PEcu, SineDriver).unwrap();
    assert_eq!(o.result, RunResult::Aborted);
    assert!(o.abort_reason.unwrap().contains("interrupted"));
}
