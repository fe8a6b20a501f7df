//! # ecu: the steer-by-wire controller
//!
//! The controller side of the paper (section 5) as pure, allocation-free step code: the ECU
//! process (or the in-process runner) calls [`Ecu::step`] once per 1 ms cycle with the sensor
//! sample of that cycle and sends back the [`ActuatorCommand`] that the plant applies over the
//! next period.
//!
//! One cycle, in order:
//! 1. [`monitor`]: E2E check of the sample's stamp and plausibility of each signal.
//! 2. [`state`]: the degradation state machine picks Normal / DegradedNoAfs / HoldAndRamp /
//!    SafeState (or Init / Passive).
//! 3. [`reference`](mod@reference): the steering-feel reference angle delta_sd (eq 69, driven by the measured
//!    column torque and aligning torque) and the yaw-rate reference gamma_d (eq 63-64).
//! 4. [`observer`]: the lateral-velocity estimate the AFS needs.
//! 5. [`afs`]: the sliding-mode yaw controller gives the road-wheel command
//!    delta = delta_f + delta_c (sbw-afs mode); otherwise delta = delta_f.
//! 6. [`fw_smc`]: a command filter makes a smooth desired trajectory, the front-wheel SMC
//!    (eq 72-85) turns it into the front motor voltage v_w.
//! 7. [`sw_pid`]: the steering-wheel PID makes the wheel follow delta_sd (voltage v_s).
//!
//! ```
//! use bus_types::{faults::SensorChannel, ParticipantId, Sample, SensorFrame, Tick};
//! use ecu::{Ecu, EcuConfig};
//! let mut ecu = Ecu::new(&EcuConfig::default()).unwrap();
//! let mut s = Sample::new(SensorFrame {
//!     speed_m_s: 27.8,
//!     valid_mask: SensorChannel::ALL_VALID,
//!     ..Default::default()
//! });
//! s.seal(ParticipantId::Plant, 0, 0, 0);
//! let cmd = ecu.step(&Tick::step(0, 1_000_000), Some(&s));
//! assert_eq!(cmd.ecu_state, bus_types::EcuState::Normal.code());
//! ```
//!
//! The calibration is the ECU's own ([`EcuConfig`]); docs/ecu.md gives the laws as implemented,
//! the deviations from the paper, the state table and the gain derivations.

pub mod afs;
pub mod config;
pub mod fw_smc;
pub mod monitor;
pub mod observer;
pub mod redundancy;
pub mod reference;
pub mod state;
pub mod sw_pid;
pub mod util;

pub use config::EcuConfig;
pub use redundancy::{ChannelId, EcuChannel, PartnerInput, RedundancyConfig};

use bus_types::faults::SensorChannel;
use bus_types::{ActuatorCommand, EcuMode, EcuState, SensorSample, Tick};
use config::{SteerSource, VySource};
use monitor::{channel_value, InputMonitor, Inspection, CHANNELS};
use util::{clamp_abs, LowPass};

/// A configuration error naming the key (`ecu.mode`): the workspace's one key-error type.
pub use bus_types::KeyError as ConfigError;

/// Period assumed if a tick carries none \[s\].
const FALLBACK_PERIOD_S: f64 = 1e-3;

/// Sensor values that replace (or invalidate) the own frame's after the input monitor: the
/// redundant channel's cross-check substitutes the partner's reading for a signal judged
/// wrong or dropped out. Bits are `SensorChannel` codes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Substitution {
    /// Channels whose value is replaced by `values[i]` and treated as valid.
    pub replace_mask: u32,
    /// Channels treated as invalid whatever the frame says.
    pub invalidate_mask: u32,
    /// Replacement values in `SensorChannel` code order.
    pub values: [f64; CHANNELS],
}

/// The ECU.
#[derive(Debug, Clone)]
pub struct Ecu {
    mode: EcuMode,
    osr: f64,
    steer_source: SteerSource,
    vy_source: VySource,
    angle_limit_rad: f64,
    hold_cycles: u32,
    ramp_rate_rad_s: f64,
    open_loop: config::OpenLoopConfig,
    // aligning-torque estimate (eq 71 with the nominal C_f), for a lost rack-force sensor
    cf: f64,
    lf: f64,
    trail_m: f64,
    monitor: InputMonitor,
    sm: state::StateMachine,
    yaw_ref: reference::YawReference,
    feel: reference::SteerFeelModel,
    driver_torque: reference::DriverTorqueEstimator,
    afs: afs::Afs,
    observer: observer::LateralVelocityObserver,
    yaw_check: observer::YawCrossCheck,
    pid: sw_pid::SteerWheelPid,
    smc: fw_smc::FrontWheelSmc,
    /// The same law for one winding of the redundant motor (twice the resistance), used by a
    /// redundant channel in sole command ([`Ecu::set_single_winding`]).
    smc_single: fw_smc::FrontWheelSmc,
    single_winding: bool,
    cmd_filter: fw_smc::CommandFilter,
    sw_rate_filter: LowPass,
    rw_rate_fallback: LowPass,
    values: [f64; CHANNELS],
    prev_rw_angle: Option<f64>,
    sw_angle_estimate: Option<f64>,
    hold_value_rad: f64,
    pid_active: bool,
    fw_active: bool,
    period_s: f64,
    last: ActuatorCommand,
}

/// The references of one cycle.
#[derive(Debug, Clone, Copy, Default)]
struct Refs {
    sw_angle: Option<f64>,
    delta_f: f64,
    yaw: reference::YawRef,
    vy: f64,
    aligning_torque: f64,
    speed: f64,
}

impl Ecu {
    /// Builds the ECU.
    pub fn new(cfg: &EcuConfig) -> Result<Ecu, ConfigError> {
        let mode = cfg.validate()?;
        let period_s = FALLBACK_PERIOD_S;
        Ok(Ecu {
            mode,
            osr: cfg.vehicle.overall_steering_ratio,
            steer_source: cfg.reference.steer_source,
            vy_source: cfg.afs.lateral_velocity_source,
            angle_limit_rad: cfg.front_wheel.angle_limit_rad,
            hold_cycles: cfg.state.hold_cycles,
            ramp_rate_rad_s: cfg.state.ramp_rate_rad_s,
            open_loop: cfg.open_loop.clone(),
            cf: cfg.vehicle.front_cornering_stiffness_n_rad,
            lf: cfg.vehicle.cg_to_front_axle_m,
            trail_m: cfg.vehicle.total_trail_m,
            monitor: InputMonitor::new(&cfg.monitor),
            sm: state::StateMachine::new(&cfg.state, mode),
            yaw_ref: reference::YawReference::new(&cfg.vehicle),
            feel: reference::SteerFeelModel::new(&cfg.reference, period_s),
            driver_torque: reference::DriverTorqueEstimator::new(&cfg.reference),
            afs: afs::Afs::new(&cfg.vehicle, &cfg.afs),
            observer: observer::LateralVelocityObserver::new(&cfg.vehicle, &cfg.observer),
            yaw_check: observer::YawCrossCheck::new(&cfg.vehicle, &cfg.observer),
            pid: sw_pid::SteerWheelPid::new(&cfg.sw_pid),
            smc: fw_smc::FrontWheelSmc::new(&cfg.front_wheel),
            smc_single: fw_smc::FrontWheelSmc::new(&config::FrontWheelConfig {
                armature_resistance_ohm: 2.0 * cfg.front_wheel.armature_resistance_ohm,
                ..cfg.front_wheel.clone()
            }),
            single_winding: false,
            cmd_filter: fw_smc::CommandFilter::new(&cfg.front_wheel),
            sw_rate_filter: LowPass::new(cfg.reference.rate_filter_tau_s),
            rw_rate_fallback: LowPass::new(cfg.front_wheel.rate_fallback_tau_s),
            values: [0.0; CHANNELS],
            prev_rw_angle: None,
            sw_angle_estimate: None,
            hold_value_rad: 0.0,
            pid_active: false,
            fw_active: false,
            period_s,
            last: ActuatorCommand::default(),
        })
    }

    /// The mode this ECU runs.
    pub fn mode(&self) -> EcuMode {
        self.mode
    }

    /// Redundant motor: true when only this channel's winding drives the rack (twice the
    /// resistance of the pair, so twice the voltage per ampere). False (the default) is the
    /// paper's motor.
    pub fn set_single_winding(&mut self, single: bool) {
        self.single_winding = single;
    }

    /// Degraded-mode limit: the AFS correction authority as a fraction of
    /// `afs.max_correction_rad` (clamped to [0, 1]). 1 (the default) leaves the single-channel
    /// behaviour unchanged.
    pub fn set_afs_authority(&mut self, fraction: f64) {
        self.afs.set_authority(fraction);
    }

    /// The AFS authority fraction in force.
    pub fn afs_authority(&self) -> f64 {
        self.afs.authority()
    }

    /// One cycle: `sensors` is the newest sample received (None if nothing arrived).
    pub fn step(&mut self, tick: &Tick, sensors: Option<&SensorSample>) -> ActuatorCommand {
        self.step_substituted(tick, sensors, &Substitution::default())
    }

    /// One cycle as [`Ecu::step`], with some sensor values replaced or invalidated after the
    /// input monitor (only when the frame itself is usable: a rejected frame stays rejected).
    /// An empty substitution is exactly `step`.
    pub fn step_substituted(
        &mut self,
        tick: &Tick,
        sensors: Option<&SensorSample>,
        subst: &Substitution,
    ) -> ActuatorCommand {
        let dt = tick.period_s();
        let dt = if dt > 0.0 && dt.is_finite() {
            dt
        } else {
            FALLBACK_PERIOD_S
        };
        if dt != self.period_s {
            self.feel.discretise(dt);
            self.period_s = dt;
        }
        let mut insp = self.monitor.inspect(sensors, tick.cycle, dt);
        if let (true, Some(s)) = (insp.frame_usable, sensors) {
            let mut frame = s.payload;
            if subst.replace_mask | subst.invalidate_mask != 0 {
                for i in 0..CHANNELS {
                    if subst.replace_mask & (1 << i) != 0 {
                        monitor::set_channel_value(&mut frame, i, subst.values[i]);
                    }
                }
                insp.channels_ok = (insp.channels_ok | subst.replace_mask) & !subst.invalidate_mask;
            }
            // Model cross-check of the gyro; a confirmed mismatch makes the yaw rate unusable.
            let read = |ch: SensorChannel| insp.ok(ch).then(|| channel_value(&frame, ch as usize));
            let rw = read(SensorChannel::RoadWheelAngle).unwrap_or(f64::NAN);
            let speed = read(SensorChannel::Speed).unwrap_or(f64::NAN);
            let gyro = read(SensorChannel::YawRate);
            if self.yaw_check.step(rw, speed, gyro, dt) {
                insp.flags |= monitor::flags::YAW_MODEL_MISMATCH;
                insp.channels_ok &= !SensorChannel::YawRate.bit();
            }
            // Usable channels update the held values; the others keep their last good value.
            for i in 0..CHANNELS {
                if insp.channels_ok & (1 << i) != 0 {
                    self.values[i] = channel_value(&frame, i);
                }
            }
        }
        let ok = |ch: SensorChannel| insp.ok(ch);
        let conditions = state::Conditions {
            frame_usable: insp.frame_usable,
            road_wheel_ok: ok(SensorChannel::RoadWheelAngle),
            steer_wheel_ok: ok(SensorChannel::SteerWheelAngle),
            yaw_ok: ok(SensorChannel::YawRate)
                && ok(SensorChannel::LateralAccel)
                && ok(SensorChannel::Speed),
        };
        let state = self.sm.update(&conditions);

        let mut cmd = if insp.frame_usable {
            let refs = self.references(&insp, dt);
            match state {
                EcuState::Init | EcuState::SafeState => self.idle(&refs, &insp),
                EcuState::Passive => self.passive(&refs, tick),
                _ => self.active(state, &refs, &insp, dt),
            }
        } else {
            // No data this cycle: keep the last command while the loss is being confirmed;
            // SafeState / Init / Passive have their own fixed outputs.
            let mut c = self.last;
            match state {
                EcuState::SafeState | EcuState::Init => {
                    c.sw_motor_voltage_v = 0.0;
                    c.fw_motor_voltage_v = 0.0;
                    self.pid_active = false;
                    self.fw_active = false;
                }
                EcuState::Passive => {
                    let (vs, vw) = self.passive_voltages(tick);
                    c.sw_motor_voltage_v = vs;
                    c.fw_motor_voltage_v = vw;
                }
                _ => {}
            }
            c
        };
        cmd.ecu_state = state.code();
        cmd.ecu_mode = self.mode.code();
        cmd.monitor_flags = insp.flags;
        cmd.channel_status = 0;
        self.last = cmd;
        cmd
    }

    fn value(&self, ch: SensorChannel) -> f64 {
        self.values[ch as usize]
    }

    /// Feel model, delta_f, gamma_d, observer: computed in every state with a usable frame.
    fn references(&mut self, insp: &Inspection, dt: f64) -> Refs {
        let ok = |ch: SensorChannel| insp.ok(ch);
        let speed = self.value(SensorChannel::Speed);
        // SW angle: measured, else integrated from the SW-rate sensor from the last good angle.
        let sw_rate =
            ok(SensorChannel::SteerWheelRate).then(|| self.value(SensorChannel::SteerWheelRate));
        let sw_angle = if ok(SensorChannel::SteerWheelAngle) {
            Some(self.value(SensorChannel::SteerWheelAngle))
        } else {
            match (self.sw_angle_estimate, sw_rate) {
                (Some(a), Some(r)) => Some(a + r * dt),
                _ => None,
            }
        };
        self.sw_angle_estimate = sw_angle;
        let sw_rate_filtered = match sw_rate {
            Some(r) => self.sw_rate_filter.step(r, dt),
            None => {
                self.sw_rate_filter.clear();
                0.0
            }
        };

        // Road-wheel angle and rate (fallback: filtered derivative of the angle).
        let rw = self.value(SensorChannel::RoadWheelAngle);
        if ok(SensorChannel::RoadWheelAngle) {
            let d = self.prev_rw_angle.map_or(0.0, |p| (rw - p) / dt);
            self.rw_rate_fallback.step(d, dt);
            self.prev_rw_angle = Some(rw);
        }

        // Observer on the nominal bicycle.
        let yaw_ok = ok(SensorChannel::YawRate)
            && ok(SensorChannel::LateralAccel)
            && ok(SensorChannel::Speed);
        let gamma = self.value(SensorChannel::YawRate);
        let vy = if yaw_ok && ok(SensorChannel::RoadWheelAngle) {
            self.observer.step(
                rw,
                speed,
                gamma,
                self.value(SensorChannel::LateralAccel),
                dt,
            )
        } else {
            self.observer.reset(gamma);
            0.0
        };

        // Aligning torque: the rack-force sensor, else eq 71 with the nominal front axle.
        let aligning_torque = if ok(SensorChannel::AligningTorque) {
            self.value(SensorChannel::AligningTorque)
        } else if yaw_ok && speed.abs() > 2.0 {
            let alpha_f = (vy + self.lf * gamma) / speed.abs() - rw;
            -self.trail_m * self.cf * alpha_f
        } else {
            0.0
        };

        // Feel model: bumpless re-sync when the feel loop restarts, or slaved to the wheel
        // when the torque sensor is lost (no feel, but steering by angle keeps working).
        let restart = !self.pid_active;
        if let Some(a) = sw_angle {
            if restart || !ok(SensorChannel::ColumnTorque) {
                self.feel.resync(a, sw_rate_filtered);
            }
        }
        if ok(SensorChannel::ColumnTorque) {
            let td =
                self.driver_torque
                    .estimate(self.value(SensorChannel::ColumnTorque), sw_rate, dt);
            self.feel.step(td, aligning_torque);
        }

        let (df, dfr) = match (self.steer_source, sw_angle) {
            (SteerSource::Measured, Some(a)) => (a / self.osr, sw_rate_filtered / self.osr),
            _ => (
                self.feel.angle_rad() / self.osr,
                self.feel.rate_rad_s() / self.osr,
            ),
        };
        let yaw = if ok(SensorChannel::Speed) {
            self.yaw_ref.evaluate(df, dfr, speed)
        } else {
            reference::YawRef::default()
        };
        Refs {
            sw_angle,
            delta_f: df,
            yaw,
            vy,
            aligning_torque,
            speed,
        }
    }

    fn base_command(&self, r: &Refs) -> ActuatorCommand {
        ActuatorCommand {
            yaw_rate_ref_rad_s: r.yaw.yaw_rate_rad_s,
            steer_wheel_angle_ref_rad: self.feel.angle_rad(),
            road_wheel_angle_ref_rad: clamp_abs(r.delta_f, self.angle_limit_rad),
            lateral_velocity_est_m_s: r.vy,
            ..Default::default()
        }
    }

    /// Init and SafeState: both motors off, loops prepared for a bumpless restart.
    fn idle(&mut self, r: &Refs, insp: &Inspection) -> ActuatorCommand {
        self.pid.reset();
        self.pid_active = false;
        self.fw_active = false;
        if insp.ok(SensorChannel::RoadWheelAngle) {
            let rate = self.road_wheel_rate(insp);
            self.cmd_filter
                .reset_to(self.value(SensorChannel::RoadWheelAngle), rate);
        }
        let mut c = self.base_command(r);
        c.road_wheel_angle_ref_rad = self.cmd_filter.angle_rad();
        c
    }

    fn passive_voltages(&self, tick: &Tick) -> (f64, f64) {
        if self.mode == EcuMode::OpenLoop && tick.time_s >= self.open_loop.start_s {
            (
                self.open_loop.sw_motor_voltage_v,
                self.open_loop.fw_motor_voltage_v,
            )
        } else {
            (0.0, 0.0)
        }
    }

    /// Conventional / open-loop: observe, publish references, fixed voltages.
    fn passive(&mut self, r: &Refs, tick: &Tick) -> ActuatorCommand {
        let mut c = self.base_command(r);
        let (vs, vw) = self.passive_voltages(tick);
        c.sw_motor_voltage_v = vs;
        c.fw_motor_voltage_v = vw;
        c
    }

    fn road_wheel_rate(&self, insp: &Inspection) -> f64 {
        if insp.ok(SensorChannel::RoadWheelRate) {
            self.value(SensorChannel::RoadWheelRate)
        } else {
            self.rw_rate_fallback.value()
        }
    }

    /// Normal, DegradedNoAfs, HoldAndRamp.
    fn active(&mut self, state: EcuState, r: &Refs, insp: &Inspection, dt: f64) -> ActuatorCommand {
        let mut c = self.base_command(r);
        let delta_f = clamp_abs(r.delta_f, self.angle_limit_rad);
        let (delta, correction) = match state {
            EcuState::Normal if self.mode == EcuMode::SbwAfs => {
                let vy = match self.vy_source {
                    VySource::Observer => r.vy,
                    VySource::Zero => 0.0,
                };
                let o = self.afs.evaluate(&afs::AfsInput {
                    yaw_rate_rad_s: self.value(SensorChannel::YawRate),
                    yaw_rate_ref_rad_s: r.yaw.yaw_rate_rad_s,
                    yaw_accel_ref_rad_s2: r.yaw.yaw_accel_rad_s2,
                    lateral_velocity_m_s: vy,
                    speed_m_s: r.speed,
                    driver_angle_rad: r.delta_f,
                    angle_limit_rad: self.angle_limit_rad,
                });
                (o.road_wheel_angle_rad, o.correction_rad)
            }
            EcuState::HoldAndRamp => {
                if self.sm.cycles_in_state() == 0 {
                    self.hold_value_rad = self.last.road_wheel_angle_ref_rad;
                }
                if self.sm.cycles_in_state() >= self.hold_cycles {
                    let target = r
                        .sw_angle
                        .map_or(0.0, |a| clamp_abs(a / self.osr, self.angle_limit_rad));
                    let step = self.ramp_rate_rad_s * dt;
                    self.hold_value_rad += clamp_abs(target - self.hold_value_rad, step);
                }
                (self.hold_value_rad, 0.0)
            }
            _ => (delta_f, 0.0),
        };
        c.road_wheel_angle_ref_rad = delta;
        c.afs_correction_rad = correction;

        // Front wheel: desired trajectory, then the SMC.
        let rw = self.value(SensorChannel::RoadWheelAngle);
        let rw_rate = self.road_wheel_rate(insp);
        if !self.fw_active {
            self.cmd_filter.reset_to(rw, rw_rate);
        }
        let (dd, ddr, dda) = self.cmd_filter.step(delta, dt);
        let smc = if self.single_winding {
            &self.smc_single
        } else {
            &self.smc
        };
        let o = smc.step(&fw_smc::FwSmcInput {
            angle_rad: rw,
            rate_rad_s: rw_rate,
            aligning_torque_nm: r.aligning_torque,
            ref_angle_rad: dd,
            ref_rate_rad_s: ddr,
            ref_accel_rad_s2: dda,
        });
        c.fw_motor_voltage_v = o.voltage_v;
        self.fw_active = true;

        // Steering wheel: follow delta_sd.
        c.sw_motor_voltage_v = match r.sw_angle {
            Some(a) => {
                self.pid_active = true;
                let hold = self.feel.holding_torque_nm(r.aligning_torque);
                self.pid.step(self.feel.angle_rad(), a, hold, dt).voltage_v
            }
            None => {
                self.pid.reset();
                self.pid_active = false;
                0.0
            }
        };
        c
    }
}
