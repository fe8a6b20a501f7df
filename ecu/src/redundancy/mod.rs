//! One channel of the fail-operational two-channel steer-by-wire ECU.
//!
//! Two processes (`ecu_a`, `ecu_b`) run an [`EcuChannel`] each around the same [`Ecu`] step
//! code. Each reads its own sensor channel and the other channel's [`CrossLink`], cross-checks
//! and decides its role ([`ChannelRole`]); docs/ecu.md "Redundant channels" has the full
//! description. One cycle k has two phases:
//!
//! 1. [`EcuChannel::compute`]: own sensor sample of k and the partner's cross-link of k-1:
//!    partner alive/babble/command checks, the sensor cross-check of k-1, substitution of
//!    faulty or dropped-out own signals, the own control law.
//! 2. [`EcuChannel::finish`]: for B as Follower, the master's cross-link of k (the voltage it
//!    applies); then the role decision, the command for the own winding and the cross-link
//!    to publish.
//!
//! Mechanisms, one file each: [`alive`] (1, timeout), [`babble`] (2), [`command`] (3),
//! [`crosscheck`] (4), [`switch_test`] (5), [`winding`] (6, own winding current).

pub mod alive;
pub mod babble;
pub mod command;
pub mod config;
pub mod crosscheck;
pub mod debounce;
pub mod switch_test;
pub mod winding;

pub use config::RedundancyConfig;

use crate::monitor::{channel_value, flags, CHANNELS};
use crate::observer::YawCrossCheck;
use crate::{ConfigError, Ecu, EcuConfig, Substitution};
use alive::{LinkVerdict, PartnerAlive};
use babble::BabbleDetector;
use bus_types::faults::SensorChannel;
use bus_types::{
    actuator_status, channel_status, ActuatorCommand, ChannelRole, CrossLink, CrossLinkSample,
    EcuState, SensorFrame, SensorSample, Tick,
};
use command::CommandCheck;
use crosscheck::{Attribution, Reference, SignalCheck};
use switch_test::SwitchTest;

/// Which of the two channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChannelId {
    /// Channel A: becomes Master.
    A,
    /// Channel B: follows A.
    B,
}

/// The partner's cross-link as one phase sees it.
#[derive(Debug, Clone, Copy, Default)]
pub struct PartnerInput<'a> {
    /// The newest partner sample (None: nothing available).
    pub sample: Option<&'a CrossLinkSample>,
    /// Number of partner samples that arrived since the previous read.
    pub arrivals: u32,
}

/// Bits of [`CrossLink::partner_findings`]: what a channel found, about the partner (low
/// byte) and about itself.
pub mod findings {
    /// Partner lost: no fresh cross-link for `partner_timeout_cycles`.
    pub const PARTNER_LOST: u32 = 1 << 0;
    /// Partner babbling (several or garbage samples per cycle).
    pub const PARTNER_BABBLING: u32 = 1 << 1;
    /// Partner's command or output implausible.
    pub const PARTNER_COMMAND: u32 = 1 << 2;
    /// Partner reported itself Passive.
    pub const PARTNER_PASSIVE: u32 = 1 << 3;
    /// A partner sensor judged wrong by the cross-check.
    pub const PARTNER_SENSOR: u32 = 1 << 4;
    /// An own sensor judged wrong (see `suspect_mask`).
    pub const OWN_SENSOR: u32 = 1 << 8;
    /// A sensor disagreement that could not be attributed.
    pub const UNATTRIBUTABLE: u32 = 1 << 9;
    /// The periodic switch test found the own disable switch stuck closed (latent fault).
    pub const LATENT_SWITCH: u32 = 1 << 10;
    /// The own winding is disconnected or its watchdog tripped.
    pub const OWN_WINDING_LOST: u32 = 1 << 11;
    /// The own inputs are unusable (own ECU in SafeState).
    pub const OWN_INPUTS_LOST: u32 = 1 << 12;
    /// An own signal is substituted from the partner this cycle (not latched).
    pub const SUBSTITUTED: u32 = 1 << 13;
    /// The own winding carries a current the applied voltage cannot explain (stuck inverter).
    pub const OWN_WINDING_FAULT: u32 = 1 << 14;
}

/// Cross-checked signals, with the rate channel whose integral is their reference.
const CHECKED: [SensorChannel; 4] = [
    SensorChannel::SteerWheelAngle,
    SensorChannel::ColumnTorque,
    SensorChannel::RoadWheelAngle,
    SensorChannel::YawRate,
];
/// Signals carried in the cross-link (bits of its masks).
const LINK_MASK: u32 = (1 << 8) - 1;

fn link_value(l: &CrossLink, i: usize) -> f64 {
    match i {
        0 => l.steer_wheel_angle_rad,
        1 => l.steer_wheel_rate_rad_s,
        2 => l.column_torque_nm,
        3 => l.road_wheel_angle_rad,
        4 => l.road_wheel_rate_rad_s,
        5 => l.yaw_rate_rad_s,
        6 => l.lateral_accel_m_s2,
        _ => l.speed_m_s,
    }
}

/// Own valid mask from the monitor flags of the own ECU's command.
fn valid_from_flags(f: u32) -> u32 {
    if f & flags::FRAME_REJECTED != 0 {
        return 0;
    }
    let mut bad = (f >> flags::REPORTED_INVALID_BASE) | (f >> flags::IMPLAUSIBLE_BASE);
    if f & flags::YAW_MODEL_MISMATCH != 0 {
        bad |= SensorChannel::YawRate.bit();
    }
    SensorChannel::ALL_VALID & !bad
}

/// One redundant ECU channel (wraps an [`Ecu`]).
#[derive(Debug, Clone)]
pub struct EcuChannel {
    id: ChannelId,
    cfg: RedundancyConfig,
    ecu: Ecu,
    role: ChannelRole,
    alive: PartnerAlive,
    babble: BabbleDetector,
    /// B: master's applied vs own computed. A: follower's applied vs own applied of k-1.
    command: CommandCheck,
    checks: [SignalCheck; 4],
    /// Consecutive cycles (up to `command_settle_cycles`) with the readings close
    /// ([`Self::readings_close`]): the follower's command comparison waits for it.
    close_cycles: u32,
    command_settle_cycles: u32,
    yaw_model: YawCrossCheck,
    switch_test: SwitchTest,
    min_speed_m_s: f64,
    /// Column torque per steering-wheel motor ampere (the column-torque reference) [N m/A].
    column_torque_per_amp: f64,
    winding_lost: u32,
    findings: u32,
    unfit: bool,
    // cycle scratch
    cycle: u64,
    dt: f64,
    own_cmd: ActuatorCommand,
    own_frame: SensorFrame,
    own_valid: u32,
    substituted: u32,
    test_request: bool,
    partner_prev: Option<CrossLink>,
    // previous cycle
    prev_frame: Option<(SensorFrame, u32)>,
    applied_prev_v: f64,
    /// The own winding's current plausibility (mechanism 6).
    winding: winding::WindingMonitor,
    role_prev: ChannelRole,
}

impl EcuChannel {
    /// Builds channel `id` (validates the whole configuration).
    pub fn new(cfg: &EcuConfig, id: ChannelId) -> Result<Self, ConfigError> {
        let ecu = Ecu::new(cfg)?;
        let r = cfg.redundancy.clone();
        let check = |tol| {
            SignalCheck::new(
                tol,
                r.confirm_cycles,
                r.attribution_timeout_cycles,
                r.attribution_ratio,
            )
        };
        let tolerance_v = match id {
            ChannelId::A => r.applied_tolerance_v,
            ChannelId::B => r.command_tolerance_v,
        };
        Ok(Self {
            id,
            ecu,
            role: ChannelRole::Init,
            alive: PartnerAlive::new(r.partner_timeout_cycles),
            babble: BabbleDetector::new(r.babble_cycles),
            command: CommandCheck::new(tolerance_v, r.confirm_cycles),
            checks: [
                check(r.steer_wheel_angle_tolerance_rad),
                check(r.column_torque_tolerance_nm),
                check(r.road_wheel_angle_tolerance_rad),
                check(r.yaw_rate_tolerance_rad_s),
            ],
            close_cycles: 0,
            command_settle_cycles: r.command_settle_cycles,
            yaw_model: YawCrossCheck::new(&cfg.vehicle, &cfg.observer),
            switch_test: SwitchTest::with_offset(
                r.switch_test_period_cycles,
                r.switch_test_window_cycles,
                if id == ChannelId::A {
                    r.switch_test_period_cycles / 2
                } else {
                    0
                },
            ),
            min_speed_m_s: cfg.observer.min_speed_m_s.max(1.0),
            column_torque_per_amp: r.column_torque_per_amp_nm_a,
            winding_lost: 0,
            findings: 0,
            unfit: false,
            cycle: 0,
            dt: 1e-3,
            own_cmd: ActuatorCommand::default(),
            own_frame: SensorFrame::default(),
            own_valid: 0,
            substituted: 0,
            test_request: false,
            partner_prev: None,
            prev_frame: None,
            applied_prev_v: 0.0,
            winding: winding::WindingMonitor::new(
                cfg.front_wheel.armature_resistance_ohm,
                r.winding_time_constant_s,
                cfg.front_wheel.motor_constant_nm_a * cfg.front_wheel.steer_ratio,
                r.winding_current_tolerance_a,
                r.confirm_cycles,
            ),
            role_prev: ChannelRole::Init,
            cfg: r,
        })
    }

    /// Which channel this is.
    pub fn id(&self) -> ChannelId {
        self.id
    }

    /// The role in force (after the last `compute` / `finish`).
    pub fn role(&self) -> ChannelRole {
        self.role
    }

    /// Findings so far (bits of [`findings`]).
    pub fn findings(&self) -> u32 {
        self.findings | self.substituted_bit()
    }

    /// Cross-check state of a checked signal (None for unchecked ones).
    pub fn cross_check(&self, ch: SensorChannel) -> Option<&SignalCheck> {
        CHECKED
            .iter()
            .position(|&c| c == ch)
            .map(|i| &self.checks[i])
    }

    /// Largest command difference seen by mechanism 3 \[V\] (for calibration).
    pub fn worst_command_difference_v(&self) -> f64 {
        self.command.worst_difference_v()
    }

    /// The wrapped single-channel ECU.
    pub fn ecu(&self) -> &Ecu {
        &self.ecu
    }

    fn substituted_bit(&self) -> u32 {
        if self.substituted != 0 {
            findings::SUBSTITUTED
        } else {
            0
        }
    }

    /// Whether to open the partner's winding on taking sole command. B always does. A does only
    /// against a partner that is alive and wrong (babbling, wrong output): a silent B is
    /// disconnected by its own watchdog, and a cross-link cut both ways (which both channels
    /// see as a silent partner) must not make both open each other: B opens A, A finds its
    /// winding gone and goes passive, B steers alone.
    fn opens_partner(&self) -> bool {
        self.id == ChannelId::B
            || self.findings & (findings::PARTNER_BABBLING | findings::PARTNER_COMMAND) != 0
    }

    /// True when both channels' readings agree, or every disagreement is attributed and
    /// substituted (both channels then compute from the same values).
    fn inputs_agree(&self) -> bool {
        self.checks.iter().all(|c| {
            matches!(
                c.state(),
                Attribution::Agree | Attribution::Own | Attribution::Partner
            )
        })
    }

    /// True when this cycle's own readings and the master's (its cross-link of the same cycle)
    /// lie within half the vote's tolerance on every cross-checked signal that both have valid
    /// and the vote has not yet attributed. Only then must the same computation give the same
    /// command: a sensor fault that is growing but not yet confirmed by the vote (a stuck
    /// sensor the wheel is moving away from) makes our own command differ for a reason of ours.
    fn readings_close(&self, m: &CrossLink) -> bool {
        let both = self.own_valid & m.valid_mask & !m.suspect_mask;
        CHECKED.iter().zip(&self.checks).all(|(ch, c)| {
            let i = *ch as usize;
            both & ch.bit() == 0
                || c.state().is_final()
                || c.close(channel_value(&self.own_frame, i), link_value(m, i))
        })
    }

    /// The winding check needs this channel's current and road-wheel rate readings.
    fn own_valid_for_winding(&self, f: &SensorFrame) -> bool {
        let need = SensorChannel::FwMotorCurrent.bit() | SensorChannel::RoadWheelRate.bit();
        f.valid_mask & need == need
    }

    fn partner_faulty(&self) -> bool {
        self.findings
            & (findings::PARTNER_LOST
                | findings::PARTNER_BABBLING
                | findings::PARTNER_COMMAND
                | findings::PARTNER_PASSIVE)
            != 0
    }

    fn suspect_mask(&self) -> u32 {
        let mut m = 0;
        for (ch, c) in CHECKED.iter().zip(&self.checks) {
            if c.state() == Attribution::Own {
                m |= ch.bit();
            }
        }
        m
    }

    fn partner_suspect_mask(&self) -> u32 {
        let mut m = 0;
        for (ch, c) in CHECKED.iter().zip(&self.checks) {
            if c.state() == Attribution::Partner {
                m |= ch.bit();
            }
        }
        m
    }

    /// Phase 1 of cycle k: own sensor sample of k (None = nothing arrived) and the partner's
    /// cross-link of cycle k-1.
    pub fn compute(
        &mut self,
        tick: &Tick,
        sensors: Option<&SensorSample>,
        partner_prev: PartnerInput<'_>,
    ) {
        let k = tick.cycle;
        let dt = tick.period_s();
        self.dt = if dt > 0.0 && dt.is_finite() { dt } else { 1e-3 };
        self.cycle = k;
        self.test_request = false;
        self.role_prev = self.role;

        // Partner's cross-link of k-1 (none expected in cycle 0).
        self.partner_prev = None;
        if k > 0 {
            let v = self.alive.check(partner_prev.sample, k - 1);
            self.babble.record(partner_prev.arrivals, v.garbage());
            if v.usable() {
                self.partner_prev = partner_prev.sample.map(|s| s.payload);
            }
        }
        let trusted = !self.partner_faulty()
            && !matches!(self.role, ChannelRole::Sole | ChannelRole::Passive);
        let partner = if trusted { self.partner_prev } else { None };

        // Master: the follower must have applied what we sent it (our applied of k-1).
        if let (Some(p), ChannelId::A, ChannelRole::Master) = (partner, self.id, self.role) {
            if p.role == ChannelRole::Follower.code() {
                if self
                    .command
                    .compare(p.fw_voltage_applied_v, self.applied_prev_v)
                {
                    self.findings |= findings::PARTNER_COMMAND;
                }
            } else {
                self.command.skip();
            }
        }

        // Sensor cross-check of k-1, then the substitution for k.
        if let (Some(p), Some((own, own_valid))) = (partner, self.prev_frame) {
            self.run_cross_check(&own, own_valid, &p);
        }
        let own_frame_valid = sensors.map_or(0, |s| s.payload.valid_mask);
        let mut subst = Substitution::default();
        let suspect = self.suspect_mask();
        let partner_suspect = self.partner_suspect_mask();
        for i in 0..8usize {
            let bit = 1u32 << i;
            let own_bad = suspect & bit != 0;
            if !(own_bad || own_frame_valid & bit == 0) {
                continue;
            }
            match partner {
                Some(p)
                    if p.valid_mask & bit != 0 && (p.suspect_mask | partner_suspect) & bit == 0 =>
                {
                    subst.replace_mask |= bit;
                    subst.values[i] = link_value(&p, i);
                }
                _ if own_bad => subst.invalidate_mask |= bit,
                _ => {}
            }
        }
        self.substituted = subst.replace_mask | subst.invalidate_mask;

        // Own winding (power-stage feedback) and the switch test.
        let status = sensors.map_or(actuator_status::WINDING_CONNECTED, |s| {
            s.payload.actuator_status
        });
        let testing = self.switch_test.observe(k, status);
        if self.switch_test.failed() {
            self.findings |= findings::LATENT_SWITCH;
        }
        let connected = status & actuator_status::WINDING_CONNECTED != 0;
        self.winding_lost = if connected || testing || sensors.is_none() {
            0
        } else {
            self.winding_lost.saturating_add(1)
        };
        if self.winding_lost >= self.cfg.winding_loss_cycles
            || status & actuator_status::WATCHDOG_TRIPPED != 0
        {
            self.findings |= findings::OWN_WINDING_LOST;
            self.unfit = true;
        }
        // Only while the partner can take over: a channel in sole command that passivated its
        // own winding would leave nothing to steer (and the switch-over transient, with the
        // rack compliance the model leaves out, is when the check is least exact).
        let can_hand_over = matches!(self.role, ChannelRole::Master | ChannelRole::Follower);
        match sensors {
            Some(s) if connected && can_hand_over && self.own_valid_for_winding(&s.payload) => {
                let f = &s.payload;
                if self.winding.step(
                    self.dt,
                    self.applied_prev_v,
                    f.road_wheel_rate_rad_s,
                    f.fw_motor_current_a,
                ) {
                    self.findings |= findings::OWN_WINDING_FAULT;
                    self.unfit = true;
                }
            }
            _ => self.winding.reset(),
        }

        // Own control law, with the degraded-mode limits.
        let degraded = self.degraded();
        self.ecu.set_afs_authority(if degraded {
            self.cfg.degraded_afs_authority
        } else {
            1.0
        });
        self.own_cmd = self.ecu.step_substituted(tick, sensors, &subst);
        self.own_valid = valid_from_flags(self.own_cmd.monitor_flags);
        if let (Some(s), true) = (sensors, self.own_valid != 0) {
            self.own_frame = s.payload;
        }
        let state = EcuState::try_from(self.own_cmd.ecu_state).unwrap_or(EcuState::SafeState);
        if state == EcuState::SafeState && self.role != ChannelRole::Init {
            self.findings |= findings::OWN_INPUTS_LOST;
            self.unfit = true;
        }
        let usable = !matches!(state, EcuState::Init | EcuState::SafeState);

        // Role decisions on what is known by now.
        if self.unfit {
            self.role = ChannelRole::Passive;
        }
        let partner_role = partner.and_then(|p| ChannelRole::try_from(p.role).ok());
        if partner_role == Some(ChannelRole::Passive) {
            self.findings |= findings::PARTNER_PASSIVE;
        }
        match (self.id, self.role) {
            (ChannelId::A, ChannelRole::Init) if usable => self.role = ChannelRole::Master,
            (ChannelId::B, ChannelRole::Init)
                if usable
                    && partner_role == Some(ChannelRole::Master)
                    && !self.partner_faulty() =>
            {
                self.role = ChannelRole::Follower;
            }
            _ => {}
        }
        // The partner has taken sole command: it passivates us.
        if matches!(self.role, ChannelRole::Master | ChannelRole::Follower)
            && partner_role == Some(ChannelRole::Sole)
        {
            self.role = ChannelRole::Passive;
        }
        self.prev_frame = Some((self.own_frame, self.own_valid));
    }

    fn degraded(&self) -> bool {
        self.findings != 0
            || self.substituted != 0
            || matches!(self.role, ChannelRole::Sole | ChannelRole::Passive)
    }

    fn run_cross_check(&mut self, own: &SensorFrame, own_valid: u32, p: &CrossLink) {
        let both = own_valid & p.valid_mask & !p.suspect_mask;
        let dt = self.dt;
        let mean = |ch: SensorChannel| {
            let i = ch as usize;
            let (a, b) = (channel_value(own, i), link_value(p, i));
            match (own_valid & ch.bit() != 0, both & ch.bit() != 0) {
                (_, true) => Some(0.5 * (a + b)),
                (true, false) => Some(a),
                (false, false) if p.valid_mask & ch.bit() != 0 => Some(b),
                _ => None,
            }
        };
        // A signal already judged wrong on one side is taken from the other for references.
        let pick = |this: &Self, ch: SensorChannel| {
            let i = CHECKED.iter().position(|&c| c == ch);
            match i.map(|i| this.checks[i].state()) {
                Some(Attribution::Own) => Some(link_value(p, ch as usize)),
                Some(Attribution::Partner) => Some(channel_value(own, ch as usize)),
                _ => mean(ch),
            }
        };
        let speed = mean(SensorChannel::Speed);
        let rw = pick(self, SensorChannel::RoadWheelAngle);
        // Yaw references: a_y / V and the nominal bicycle, re-anchored while the gyros agree.
        let yaw_i = SensorChannel::YawRate as usize;
        let yaw_agree = both & SensorChannel::YawRate.bit() != 0
            && self.checks[3].close(channel_value(own, yaw_i), link_value(p, yaw_i));
        let mut yaw_ref = None;
        if let (Some(v), Some(d)) = (speed, rw) {
            if yaw_agree {
                self.yaw_model
                    .set_model_yaw_rate(0.5 * (channel_value(own, yaw_i) + link_value(p, yaw_i)));
            }
            self.yaw_model.step(d, v, None, dt);
            if v.abs() >= self.min_speed_m_s {
                if let Some(ay) = mean(SensorChannel::LateralAccel) {
                    yaw_ref = Some((ay / v, self.yaw_model.model_yaw_rate_rad_s()));
                }
            }
        }
        // Column torque: the torsion bar holds the feel motor's torque through the gear, so the
        // own motor current sensor (not one of the two torque sensors) gives the reference.
        let sw_current = (own_valid & SensorChannel::SwMotorCurrent.bit() != 0)
            .then(|| channel_value(own, SensorChannel::SwMotorCurrent as usize));
        let column_ref = sw_current.map(|i| {
            let t = self.column_torque_per_amp * i;
            (t, t)
        });
        let refs = [
            Reference::Rate(mean(SensorChannel::SteerWheelRate)),
            Reference::Direct(column_ref),
            Reference::Rate(mean(SensorChannel::RoadWheelRate)),
            Reference::Direct(yaw_ref),
        ];
        for (j, ch) in CHECKED.iter().enumerate() {
            let i = *ch as usize;
            if both & ch.bit() == 0 {
                self.checks[j].skip_with(refs[j], dt);
                continue;
            }
            let a = self.checks[j].step(channel_value(own, i), link_value(p, i), refs[j], dt);
            self.findings |= match a {
                Attribution::Own => findings::OWN_SENSOR,
                Attribution::Partner => findings::PARTNER_SENSOR,
                Attribution::Unattributable => findings::UNATTRIBUTABLE,
                _ => 0,
            };
        }
    }

    /// True when this channel must wait for the partner's cross-link of cycle k before
    /// `finish` (B as Follower).
    pub fn needs_partner_now(&self) -> bool {
        // In Init too: B follows a master from the very first cycle, so the fault-free pair
        // drives the car exactly as one ECU with channel A's sensors does.
        self.id == ChannelId::B && matches!(self.role, ChannelRole::Follower | ChannelRole::Init)
    }

    /// Phase 2: the partner's cross-link of cycle k (only read when `needs_partner_now`;
    /// None if it did not come in time). Returns the command for this channel's winding and
    /// the cross-link to publish for cycle k (payloads; the shell seals them).
    pub fn finish(&mut self, partner_now: PartnerInput<'_>) -> (ActuatorCommand, CrossLink) {
        let k = self.cycle;
        let own_v = self.own_cmd.fw_motor_voltage_v;
        let mut cmd = self.own_cmd;
        let mut alive_now = self.alive.fresh_this_cycle();
        let mut followed = false;
        if self.needs_partner_now() {
            let v = self.alive.check(partner_now.sample, k);
            self.babble.record(partner_now.arrivals, v.garbage());
            alive_now = v == LinkVerdict::Fresh;
            let master = partner_now
                .sample
                .filter(|_| v.usable())
                .is_some_and(|s| s.payload.role == ChannelRole::Master.code());
            if master
                && self.role == ChannelRole::Init
                && self.ecu_usable()
                && !self.partner_faulty()
            {
                self.role = ChannelRole::Follower;
            }
            match partner_now.sample.filter(|_| v.usable()).map(|s| s.payload) {
                Some(m)
                    if m.role == ChannelRole::Master.code()
                        && self.role == ChannelRole::Follower =>
                {
                    // Only the same inputs must give the same output: while the two sensor
                    // sets disagree, our own command differs for a reason of ours.
                    self.close_cycles = if self.readings_close(&m) {
                        (self.close_cycles + 1).min(self.command_settle_cycles)
                    } else {
                        0
                    };
                    let settled = self.close_cycles >= self.command_settle_cycles;
                    let blamed = if self.inputs_agree() && settled {
                        self.command.compare(m.fw_voltage_applied_v, own_v)
                    } else {
                        self.command.skip();
                        self.command.faulty()
                    };
                    if blamed {
                        self.findings |= findings::PARTNER_COMMAND;
                    } else {
                        cmd.fw_motor_voltage_v = m.fw_voltage_applied_v;
                        cmd.sw_motor_voltage_v = m.sw_voltage_computed_v;
                        cmd.road_wheel_angle_ref_rad = m.road_wheel_angle_ref_rad;
                        cmd.steer_wheel_angle_ref_rad = m.steer_wheel_angle_ref_rad;
                        followed = true;
                    }
                }
                Some(m) if m.role == ChannelRole::Passive.code() => {
                    self.findings |= findings::PARTNER_PASSIVE;
                }
                Some(m) if m.role == ChannelRole::Sole.code() => {
                    self.role = ChannelRole::Passive;
                }
                _ => {}
            }
        }
        // Alive accounting: a follower hears the master in phase 2, the others in phase 1.
        if k > 0 && !matches!(self.role, ChannelRole::Sole | ChannelRole::Passive) {
            if self.alive.end_cycle(alive_now) {
                self.findings |= findings::PARTNER_LOST;
            }
            if self.babble.end_cycle() {
                self.findings |= findings::PARTNER_BABBLING;
            }
        }
        // Role: take sole command when the partner is lost or faulty.
        if self.partner_faulty() {
            match (self.id, self.role) {
                (_, ChannelRole::Master | ChannelRole::Follower) => self.role = ChannelRole::Sole,
                (ChannelId::B, ChannelRole::Init) if self.ecu_usable() => {
                    self.role = ChannelRole::Sole
                }
                _ => {}
            }
        }
        if self.role != ChannelRole::Follower && followed {
            // switched this cycle: apply the own command
            cmd = self.own_cmd;
        }
        let mut status = self.role.code();
        match self.role {
            ChannelRole::Sole if self.opens_partner() => status |= channel_status::OPEN_PARTNER,
            ChannelRole::Passive => {
                status |= channel_status::OPEN_OWN;
                cmd.fw_motor_voltage_v = 0.0;
                cmd.sw_motor_voltage_v = 0.0;
            }
            _ => {}
        }
        if matches!(self.role, ChannelRole::Master | ChannelRole::Follower)
            && self.switch_test.request(k)
        {
            status |= channel_status::TEST_SWITCH;
            self.test_request = true;
        }
        if self.degraded() {
            status |= channel_status::DEGRADED;
        }
        cmd.channel_status = status;
        self.applied_prev_v = cmd.fw_motor_voltage_v;
        // Alone, the channel drives one winding (2 R): its front-wheel law uses that motor
        // from the next cycle on.
        self.ecu.set_single_winding(self.role == ChannelRole::Sole);

        let f = &self.own_frame;
        let link = CrossLink {
            steer_wheel_angle_rad: f.steer_wheel_angle_rad,
            steer_wheel_rate_rad_s: f.steer_wheel_rate_rad_s,
            column_torque_nm: f.column_torque_nm,
            road_wheel_angle_rad: f.road_wheel_angle_rad,
            road_wheel_rate_rad_s: f.road_wheel_rate_rad_s,
            yaw_rate_rad_s: f.yaw_rate_rad_s,
            lateral_accel_m_s2: f.lateral_accel_m_s2,
            speed_m_s: f.speed_m_s,
            fw_voltage_computed_v: own_v,
            fw_voltage_applied_v: cmd.fw_motor_voltage_v,
            sw_voltage_computed_v: self.own_cmd.sw_motor_voltage_v,
            road_wheel_angle_ref_rad: self.own_cmd.road_wheel_angle_ref_rad,
            steer_wheel_angle_ref_rad: self.own_cmd.steer_wheel_angle_ref_rad,
            reserved_f: 0.0,
            valid_mask: self.own_valid & LINK_MASK,
            suspect_mask: self.suspect_mask(),
            role: self.role.code(),
            partner_findings: self.findings(),
        };
        (cmd, link)
    }

    fn ecu_usable(&self) -> bool {
        !matches!(
            EcuState::try_from(self.own_cmd.ecu_state),
            Ok(EcuState::Init | EcuState::SafeState) | Err(_)
        )
    }

    /// True if the last command asked for the periodic switch test.
    pub fn switch_test_requested(&self) -> bool {
        self.test_request
    }

    /// Number of switch tests passed.
    pub fn switch_tests_passed(&self) -> u32 {
        self.switch_test.passed()
    }
}

// Every valid-mask bit used above is a cross-link signal.
const _: () = assert!(CHANNELS >= 8);
