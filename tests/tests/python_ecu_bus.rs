//! Conformance of the Python ECU (`examples/python-ecu/ecu.py`) with the participant contract,
//! against the real Rust transport and without the supervisor: this test plays the supervisor
//! and the plant by hand over the `transport` crate and checks every sample the ECU sends.
//!
//! * the ready record (contract version, layout hash, pid) once its ports are open;
//! * per cycle k an ActuatorCommand k (valid checksum, stamp cycle k, source 3, own sequence
//!   counter, road-wheel reference = SW angle / 17.4, front motor voltage pushing the wheel
//!   towards it) and a TimingRecord k, also when the cycle's sensor frame is missing;
//! * exit status 0 on a Stop tick and on SIGTERM;
//! * closed loop on the plant crate: the road wheel follows the steering wheel at the ratio.
//!
//! Every wait is bounded: a silent or dead ECU fails the test with what it printed.

use bus_types::contract::{ReadyRecord, READY_CYCLE};
use bus_types::faults::SensorChannel;
use bus_types::services::{RunPrefix, Service};
use bus_types::*;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};
use tests::python::{python, python_ecu_dir};
use transport::{remove_prefix_files, Bus, Publisher, Subscriber};

const ECU_CODE: u32 = 3;
const PERIOD_NS: u64 = 1_000_000;
const RATIO: f64 = 17.4;
/// Longest wait for one answer of the ECU (generous: a loaded 2-core machine).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest wait for the ECU's start (the interpreter, iceoryx2's import, the ports).
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// Removes the run's iceoryx2 files when dropped (after every port of the harness).
struct PrefixFiles(RunPrefix);

impl Drop for PrefixFiles {
    fn drop(&mut self) {
        remove_prefix_files(&self.0);
    }
}

/// The supervisor and the plant, played by the test, and the ECU process under test.
struct Harness {
    child: Option<Child>,
    stderr_path: std::path::PathBuf,
    tick: Publisher<Tick>,
    sensors: Publisher<SensorFrame>,
    truth: Publisher<PlantTruth>,
    actuators: Subscriber<ActuatorCommand>,
    timing: Subscriber<TimingRecord>,
    tick_seq: u64,
    sensor_seq: u64,
    truth_seq: u64,
    _bus: Bus,
    _dir: tempfile::TempDir,
    _files: PrefixFiles,
}

impl Drop for Harness {
    fn drop(&mut self) {
        // A failed test must not leave the ECU running: kill the process this test started.
        if let Some(mut c) = self.child.take() {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

fn unique_prefix() -> RunPrefix {
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    RunPrefix::new(&format!("tpy_{}_{n}_", std::process::id())).unwrap()
}

impl Harness {
    /// Opens the ports, starts `ecu.py` in `mode` and waits for its ready record.
    fn start(mode: &str) -> Harness {
        let python = python();
        let prefix = unique_prefix();
        let mut bus = Bus::new(&prefix, "harness").expect("bus");
        // The ECU waits on the iceoryx2 events: every notify must reach them, not only those
        // for waiters counted on our wait board (which a Python process does not use).
        bus.set_conditional_notify(false);
        let timing = bus.subscriber::<TimingRecord>(Service::Timing).unwrap();
        let actuators = bus
            .subscriber::<ActuatorCommand>(Service::Actuators)
            .unwrap();
        let tick = bus.publisher::<Tick>(Service::Tick, true).unwrap();
        let sensors = bus
            .publisher::<SensorFrame>(Service::Sensors, true)
            .unwrap();
        let truth = bus.publisher::<PlantTruth>(Service::Truth, true).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let stderr_path = dir.path().join("ecu.stderr");
        let child = Command::new(python)
            .arg(python_ecu_dir().join("ecu.py"))
            .args(["--prefix", prefix.as_str(), "--name", "ecu"])
            .args(["--code", &ECU_CODE.to_string(), "--mode", mode])
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr_path).unwrap())
            .spawn()
            .expect("start ecu.py");
        let mut h = Harness {
            child: Some(child),
            stderr_path,
            tick,
            sensors,
            truth,
            actuators,
            timing,
            tick_seq: 0,
            sensor_seq: 0,
            truth_seq: 0,
            _bus: bus,
            _dir: dir,
            _files: PrefixFiles(prefix),
        };
        h.wait("the ready record", START_TIMEOUT, |h| {
            h.timing.find_cycle(READY_CYCLE).is_some()
        });
        let a = *h.timing.find_cycle(READY_CYCLE).unwrap();
        assert!(a.sample.checksum_ok(), "ready record with a bad checksum");
        assert_eq!(a.sample.stamp.source, ECU_CODE);
        assert_eq!(a.sample.stamp.cycle, READY_CYCLE);
        assert_eq!(
            a.sample.stamp.sequence, 0,
            "first sample of its timing publisher"
        );
        let r = ReadyRecord::of(&a.sample.payload).expect("a ready record");
        assert_eq!(r.mismatch(), None, "the ECU's contract differs");
        assert_eq!(r.participant, ECU_CODE);
        assert_eq!(
            r.pid,
            h.child.as_ref().unwrap().id(),
            "pid in the ready record"
        );
        // Connect to the ECU's subscribers now rather than in the first send.
        h.tick.warm_up();
        h.sensors.warm_up();
        h.truth.warm_up();
        h
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// Polls the subscribers until `done` (panics after `timeout` or if the ECU exits).
    fn wait(&mut self, what: &str, timeout: Duration, mut done: impl FnMut(&mut Self) -> bool) {
        let t0 = Instant::now();
        loop {
            self.actuators.poll();
            self.timing.poll();
            if done(self) {
                return;
            }
            if let Some(status) = self.child.as_mut().unwrap().try_wait().unwrap() {
                panic!(
                    "ecu.py exited ({status}) while the test waited for {what}:\n{}",
                    self.stderr()
                );
            }
            if t0.elapsed() > timeout {
                panic!(
                    "timed out after {timeout:?} waiting for {what}; ecu.py said:\n{}",
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    fn send_tick(&mut self, cycle: u64, command: TickCommand) {
        self.send_tick_at(cycle, command, 0);
    }

    /// A tick with a scheduled release time (realtime; 0 = none).
    fn send_tick_at(&mut self, cycle: u64, command: TickCommand, release_time_ns: u64) {
        let mut t = Tick::step(cycle, PERIOD_NS);
        t.command = command.code();
        t.release_time_ns = release_time_ns;
        let mut s = Sample::new(t);
        s.seal(ParticipantId::Supervisor, cycle, self.tick_seq, 0);
        self.tick_seq += 1;
        self.tick.send(&mut s).unwrap();
        self.tick.notify();
    }

    /// The plant's part of cycle `cycle`: the frame (if any), then the truth (if any).
    fn send_plant(&mut self, cycle: u64, frame: Option<SensorFrame>, truth: Option<PlantTruth>) {
        if let Some(f) = frame {
            let mut s = Sample::new(f);
            s.seal(ParticipantId::Plant, cycle, self.sensor_seq, 0);
            self.sensor_seq += 1;
            self.sensors.send(&mut s).unwrap();
        }
        if let Some(t) = truth {
            let mut s = Sample::new(t);
            s.seal(ParticipantId::Plant, cycle, self.truth_seq, 0);
            self.truth_seq += 1;
            self.truth.send(&mut s).unwrap();
        }
        self.sensors.notify();
        self.truth.notify();
    }

    /// Waits for the ECU's command and timing record of `cycle`; checks their stamps.
    fn answer(&mut self, cycle: u64) -> (ActuatorCommand, TimingRecord) {
        self.wait(
            &format!("the answer of cycle {cycle}"),
            ANSWER_TIMEOUT,
            |h| h.actuators.find_cycle(cycle).is_some() && h.timing.find_cycle(cycle).is_some(),
        );
        let a = self.actuators.find_cycle(cycle).unwrap().sample;
        let t = self.timing.find_cycle(cycle).unwrap().sample;
        assert!(
            a.checksum_ok(),
            "cycle {cycle}: command with a bad checksum"
        );
        assert_eq!(a.stamp.cycle, cycle);
        assert_eq!(a.stamp.source, ECU_CODE, "cycle {cycle}: command source");
        assert!(
            t.checksum_ok(),
            "cycle {cycle}: timing record with a bad checksum"
        );
        assert_eq!(t.stamp.source, ECU_CODE);
        assert_eq!(t.payload.cycle, cycle);
        assert_eq!(t.payload.participant, ECU_CODE);
        (a.payload, t.payload)
    }

    /// Sends Stop (or SIGTERM) and waits for the ECU's exit status.
    fn finish(&mut self, how: Finish) -> ExitStatus {
        let pid = self.child.as_ref().unwrap().id();
        match how {
            Finish::StopTick(cycle) => self.send_tick(cycle, TickCommand::Stop),
            // SAFETY: kill(2) on the pid of the child this test started and has not reaped.
            Finish::Sigterm => assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGTERM) }, 0),
        }
        let t0 = Instant::now();
        loop {
            if let Some(status) = self.child.as_mut().unwrap().try_wait().unwrap() {
                return status;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(5),
                "ecu.py did not exit within 5 s of {how:?}:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Finish {
    StopTick(u64),
    Sigterm,
}

fn monotonic() -> u64 {
    transport::monotonic_ns()
}

fn frame(sw: f64, rw: f64) -> SensorFrame {
    SensorFrame {
        steer_wheel_angle_rad: sw,
        road_wheel_angle_rad: rw,
        speed_m_s: 27.78,
        valid_mask: SensorChannel::ALL_VALID,
        ..Default::default()
    }
}

fn truth(cycle: u64) -> PlantTruth {
    PlantTruth {
        time_s: cycle as f64 * 1e-3,
        vx_m_s: 27.78,
        ..Default::default()
    }
}

/// 200 scripted cycles: the road wheel 0.02 rad behind the reference in the first half and
/// ahead of it in the second, one cycle without a frame, then Stop.
#[test]
fn ecu_py_answers_every_cycle_by_the_contract() {
    let mut h = Harness::start("lockstep");
    let n = 200u64;
    let missing = 150u64;
    let mut prev: Option<ActuatorCommand> = None;
    for k in 0..n {
        let sw = 0.4 * (k as f64 * 0.05).sin() + 0.05;
        let reference = sw / RATIO;
        let rw = if k < n / 2 {
            reference - 0.02
        } else {
            reference + 0.02
        };
        h.send_tick(k, TickCommand::Step);
        let f = (k != missing).then(|| frame(sw, rw));
        h.send_plant(k, f, Some(truth(k)));
        let (a, t) = h.answer(k);
        let seq = h.actuators.find_cycle(k).unwrap().sample.stamp.sequence;
        assert_eq!(seq, k, "cycle {k}: the command publisher's own counter");
        let tseq = h.timing.find_cycle(k).unwrap().sample.stamp.sequence;
        assert_eq!(
            tseq,
            k + 1,
            "cycle {k}: timing counter (the ready record was 0)"
        );
        assert_eq!(
            t.flags, 0,
            "cycle {k}: the truth was there, nothing is missing"
        );
        assert_eq!(t.wake_latency_ns, 0, "lockstep has no schedule");
        assert!(
            t.exec_ns > 0 && t.exec_ns < 1_000_000_000,
            "exec {}",
            t.exec_ns
        );
        assert_eq!(a.ecu_state, EcuState::Normal.code(), "cycle {k}");
        assert_eq!(a.ecu_mode, EcuMode::Sbw.code());
        assert!(a.sw_motor_voltage_v.abs() <= 12.0 && a.fw_motor_voltage_v.abs() <= 42.0);
        if k == missing {
            // No frame this cycle: the last command is repeated and the finding reported.
            let p = prev.expect("a command before");
            assert_eq!(a.monitor_flags & 1, 1, "NO_DATA flag");
            assert_eq!(a.fw_motor_voltage_v, p.fw_motor_voltage_v);
            assert_eq!(a.sw_motor_voltage_v, p.sw_motor_voltage_v);
            assert_eq!(a.road_wheel_angle_ref_rad, p.road_wheel_angle_ref_rad);
        } else {
            assert_eq!(a.monitor_flags, 0, "cycle {k}: monitor flags");
            assert!(
                (a.road_wheel_angle_ref_rad - reference).abs() <= 1e-12,
                "cycle {k}: reference {} for SW {sw} (expected {reference})",
                a.road_wheel_angle_ref_rad
            );
            assert_eq!(a.steer_wheel_angle_ref_rad, sw);
            // The front motor pushes the wheel towards the reference ...
            let e = reference - rw;
            assert!(
                a.fw_motor_voltage_v * e > 0.0 && a.fw_motor_voltage_v.abs() > 0.5,
                "cycle {k}: {} V for a road-wheel error of {e} rad",
                a.fw_motor_voltage_v
            );
            // ... and the feel torque centres the steering wheel (+v_s turns it negatively).
            assert!(
                a.sw_motor_voltage_v * sw > 0.0,
                "cycle {k}: {} V at SW {sw}",
                a.sw_motor_voltage_v
            );
        }
        prev = Some(a);
    }
    let status = h.finish(Finish::StopTick(n));
    assert!(status.success(), "exit status {status}:\n{}", h.stderr());
}

/// Realtime: the ECU sleeps to release + 10 % of the period itself, reports its wake latency
/// against that instant, and answers a cycle whose truth never comes at its input deadline,
/// flagged InputMissing, with the frame that did come.
#[test]
fn ecu_py_keeps_the_realtime_schedule() {
    let mut h = Harness::start("realtime");
    let n = 100u64;
    let silent = 50u64;
    let offset = PERIOD_NS / 10;
    let t0 = monotonic() + 20_000_000;
    for k in 0..n {
        // Released on the schedule, or at once when this harness fell behind (a busy host).
        let release = (t0 + k * PERIOD_NS).max(monotonic());
        let now = monotonic();
        if release > now {
            std::thread::sleep(Duration::from_nanos(release - now));
        }
        h.send_tick_at(k, TickCommand::Step, release);
        let sw = 0.2;
        let f = Some(frame(sw, 0.0));
        let t = (k != silent).then(|| truth(k));
        h.send_plant(k, f, t);
        let truth_sent = monotonic();
        let (a, t) = h.answer(k);
        assert!(
            t.wake_time_ns >= release + offset,
            "cycle {k}: woke {} ns before release + offset",
            release + offset - t.wake_time_ns
        );
        assert_eq!(
            t.wake_latency_ns,
            t.wake_time_ns - (release + offset),
            "cycle {k}: latency is wake minus (release + offset)"
        );
        let missing = t.flags & TimingFlag::InputMissing.code() != 0;
        let input_deadline = release + PERIOD_NS * 8 / 10;
        // When this harness itself was late (a loaded host: the cycle's samples went out after
        // the ECU's input deadline, and the ECU rightly flagged it), the ECU stepped on what it
        // had: in cycle 0 nothing. Otherwise it used the frame of the cycle.
        let harness_late = missing && truth_sent > input_deadline;
        assert!(
            harness_late || (a.road_wheel_angle_ref_rad - sw / RATIO).abs() <= 1e-12,
            "cycle {k}: the frame of the cycle was used (reference {}; input missing {missing}; samples sent {} ns after the input deadline)",
            a.road_wheel_angle_ref_rad,
            truth_sent as i64 - input_deadline as i64
        );
        if k == silent {
            assert!(missing, "cycle {k} had no truth: InputMissing expected");
            // The step started when the wait gave up, and the input wait ends there too.
            let scheduled = release + offset;
            assert!(
                scheduled + t.start_latency_ns >= input_deadline,
                "cycle {k}: gave up on the truth before the input deadline"
            );
            assert!(
                t.input_wait_ns >= input_deadline - scheduled
                    && t.input_wait_ns <= t.start_latency_ns,
                "cycle {k}: input wait {} ns, start latency {} ns",
                t.input_wait_ns,
                t.start_latency_ns
            );
        } else {
            // A truth on the bus before the deadline is never reported missing (this harness
            // may itself be late on a loaded host; then the flag is right).
            assert!(
                !missing || truth_sent > input_deadline,
                "cycle {k}: InputMissing although the truth came {} ns before the deadline",
                input_deadline - truth_sent
            );
        }
    }
    let status = h.finish(Finish::StopTick(n));
    assert!(status.success(), "exit status {status}:\n{}", h.stderr());
}

/// SIGTERM between cycles ends the ECU cleanly (status 0), as the supervisor ends processes.
#[test]
fn ecu_py_exits_cleanly_on_sigterm() {
    let mut h = Harness::start("lockstep");
    for k in 0..3 {
        h.send_tick(k, TickCommand::Step);
        h.send_plant(k, Some(frame(0.1, 0.0)), Some(truth(k)));
        h.answer(k);
    }
    let status = h.finish(Finish::Sigterm);
    assert!(status.success(), "exit status {status}:\n{}", h.stderr());
}

/// Closed loop on the real plant (stepped here, in-process): a driver-torque sine turns the
/// steering wheel; the ECU's front-wheel loop must make the road wheel follow it at 1/17.4.
#[test]
fn ecu_py_steers_the_plant_at_the_fixed_ratio() {
    let mut h = Harness::start("lockstep");
    let mut plant = plant::Plant::new(&plant::PlantConfig::at_speed(100.0), 0).unwrap();
    let speed = 100.0 / 3.6;
    let n = 1500u64;
    let mut act = ActuatorCommand::default();
    let mut driver = DriverCommand::default();
    let (mut max_sw, mut max_err, mut sum_err2) = (0.0f64, 0.0f64, 0.0f64);
    let mut counted = 0u32;
    let (mut max_vw, mut max_vs) = (0.0f64, 0.0f64);
    for k in 0..n {
        let tick = Tick::step(k, PERIOD_NS);
        // The plant integrates cycle k with the commands of cycle k-1 (ARCHITECTURE.md).
        let out = plant.step(&tick, &driver, &act);
        assert_eq!(
            out.truth.status,
            PlantStatus::Ok.code(),
            "cycle {k}: plant status"
        );
        h.send_tick(k, TickCommand::Step);
        h.send_plant(k, Some(out.sensors), Some(out.truth));
        let (a, _) = h.answer(k);
        act = a;
        let t = tick.time_s;
        let torque = if t >= 0.1 {
            0.8 * (std::f64::consts::TAU * 0.5 * (t - 0.1)).sin()
        } else {
            0.0
        };
        driver = DriverCommand {
            driver_torque_nm: torque,
            steer_wheel_angle_target_rad: 0.0,
            speed_target_m_s: speed,
        };
        let sw = out.truth.steer_wheel_angle_rad;
        let err = out.truth.road_wheel_angle_rad - sw / RATIO;
        max_sw = max_sw.max(sw.abs());
        max_vw = max_vw.max(a.fw_motor_voltage_v.abs());
        max_vs = max_vs.max(a.sw_motor_voltage_v.abs());
        if k >= 300 {
            max_err = max_err.max(err.abs());
            sum_err2 += err * err;
            counted += 1;
        }
    }
    let rms = (sum_err2 / f64::from(counted)).sqrt();
    eprintln!(
        "closed loop: max |SW| {max_sw:.4} rad, road-wheel error max {max_err:.2e} rms {rms:.2e} \
         rad, max |v_w| {max_vw:.2} V, max |v_s| {max_vs:.2} V"
    );
    assert!(
        max_sw > 0.05,
        "the driver hardly moved the wheel ({max_sw} rad)"
    );
    // Measured 0.96 mrad and 0.62 mrad (of a 20 mrad amplitude): the tie-rod twist under the
    // changing aligning torque, which the slow integral follows late.
    assert!(
        max_err < 2e-3,
        "road wheel off the ratio by up to {max_err} rad"
    );
    assert!(rms < 1e-3, "rms road-wheel error {rms} rad");
    assert!(max_vw <= 42.0 && max_vs <= 12.0);
    let status = h.finish(Finish::StopTick(n));
    assert!(status.success(), "exit status {status}:\n{}", h.stderr());
}
