//! The fail-operational plant: two sensor channels, a two-winding front-wheel motor and the
//! passivation paths of each winding (disable switch, watchdog), as a parameter set of the one
//! plant (`[vehicle.redundancy]`), not a second copy of it.
//!
//! This module holds the configuration, the step's inputs and outputs and the per-winding
//! passivation logic; the electrical model of the two windings is [`crate::dual_winding`], the
//! wiring is `Plant::step_redundant`. docs/model.md, "Dual-winding front-wheel motor", derives
//! the equations.

use crate::sensors::{SensorConfig, TrueValues, CHANNEL_NAMES};
use crate::ConfigError;
use bus_types::faults::{Actuator, FaultKind, SensorChannel};
use bus_types::{
    actuator_status, channel_status, ActuatorCommand, ChannelRole, FaultSlot, PlantTruth,
    SensorFrame,
};
use serde::Deserialize;

/// Default watchdog timeout [cycles].
pub const DEFAULT_WATCHDOG_CYCLES: u32 = 5;

/// Default current limit of one winding \[A\]: the stall current of one winding (2 R_wa) at the
/// front-wheel supply limit of the bundled parameter sets, 42 V / (2 x 0.21 Ohm) = 100 A. The
/// fault-free lane change (`scenarios/lane-change.toml`) peaks at 12.4 N m of motor torque,
/// 19 A in total, under 10 A per winding, so it never gets near the limit; with one winding lost
/// the torque available at stall halves (100 A x K instead of 200 A x K).
pub const DEFAULT_WINDING_CURRENT_LIMIT_A: f64 = 100.0;

/// Constant calibration offsets of channel B's sensors (`[vehicle.redundancy.offset_b]`), one
/// per signal in the signal's unit, named like the `[vehicle.sensors]` tables; default 0.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct SensorOffsets {
    pub steer_wheel_angle: f64,
    pub steer_wheel_rate: f64,
    pub column_torque: f64,
    pub road_wheel_angle: f64,
    pub road_wheel_rate: f64,
    pub yaw_rate: f64,
    pub lateral_accel: f64,
    pub speed: f64,
    pub aligning_torque: f64,
    pub sw_motor_current: f64,
    pub fw_motor_current: f64,
}

impl SensorOffsets {
    /// The offsets in `SensorChannel` code order.
    pub fn values(&self) -> TrueValues {
        [
            self.steer_wheel_angle,
            self.steer_wheel_rate,
            self.column_torque,
            self.road_wheel_angle,
            self.road_wheel_rate,
            self.yaw_rate,
            self.lateral_accel,
            self.speed,
            self.aligning_torque,
            self.sw_motor_current,
            self.fw_motor_current,
        ]
    }
}

/// `[vehicle.redundancy]`: the redundant plant's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundancyConfig {
    /// A winding's watchdog trips after this many consecutive cycles without a fresh command
    /// from its channel (default 5).
    pub watchdog_cycles: u32,
    /// Current limit of each winding \[A\] (a current-limited inverter per winding).
    pub winding_current_limit_a: f64,
    /// Noise and resolution of channel B's sensors (default: channel A's `[vehicle.sensors]`).
    pub sensors_b: SensorConfig,
    /// Constant offsets of channel B's sensors (calibration differences).
    pub offset_b: SensorOffsets,
}

impl RedundancyConfig {
    /// Defaults, with channel B's sensors configured as `sensors_a`.
    pub fn with_sensors(sensors_a: &SensorConfig) -> Self {
        Self {
            watchdog_cycles: DEFAULT_WATCHDOG_CYCLES,
            winding_current_limit_a: DEFAULT_WINDING_CURRENT_LIMIT_A,
            sensors_b: *sensors_a,
            offset_b: SensorOffsets::default(),
        }
    }

    /// Checks the values; keys `vehicle.redundancy.*`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.watchdog_cycles == 0 {
            return Err(ConfigError::new(
                "vehicle.redundancy.watchdog_cycles",
                "must be >= 1 (a watchdog that trips without missing a command)",
            ));
        }
        crate::params::positive(
            "vehicle.redundancy.winding_current_limit_a",
            self.winding_current_limit_a,
        )?;
        self.sensors_b.validate_at("vehicle.redundancy.sensors_b")?;
        for (name, v) in CHANNEL_NAMES.iter().zip(self.offset_b.values()) {
            if !v.is_finite() {
                return Err(ConfigError::new(
                    format!("vehicle.redundancy.offset_b.{name}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// `[vehicle.redundancy]` as written: `sensors_b` absent means "as channel A", which only
/// the enclosing `[vehicle]` table knows (see `PlantConfig`'s conversion).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub(crate) struct RedundancyToml {
    #[serde(default = "default_watchdog_cycles")]
    watchdog_cycles: u32,
    #[serde(default = "default_winding_current_limit_a")]
    winding_current_limit_a: f64,
    #[serde(default)]
    sensors_b: Option<SensorConfig>,
    #[serde(default)]
    offset_b: SensorOffsets,
}
fn default_watchdog_cycles() -> u32 {
    DEFAULT_WATCHDOG_CYCLES
}
fn default_winding_current_limit_a() -> f64 {
    DEFAULT_WINDING_CURRENT_LIMIT_A
}

impl RedundancyToml {
    /// The configuration, with channel B's sensors defaulting to `sensors_a`.
    pub(crate) fn resolve(self, sensors_a: &SensorConfig) -> RedundancyConfig {
        RedundancyConfig {
            watchdog_cycles: self.watchdog_cycles,
            winding_current_limit_a: self.winding_current_limit_a,
            sensors_b: self.sensors_b.unwrap_or(*sensors_a),
            offset_b: self.offset_b,
        }
    }
}

/// One channel's input to a redundant step: the command the plant holds for channel X
/// (the last one received; A = index 0) and whether a new intact one arrived since the last
/// step (what the winding's watchdog sees).
#[derive(Debug, Clone, Copy)]
pub struct WindingInput<'a> {
    /// The held command of the channel.
    pub command: &'a ActuatorCommand,
    /// A new intact command arrived since the last step.
    pub fresh: bool,
}

/// What one winding did in the step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WindingState {
    /// Connected during the step just integrated (switch closed, watchdog not tripped, no
    /// `WindingOpen`; a switch test does not disconnect it).
    pub connected: bool,
    /// Disable switch latched open.
    pub switch_open: bool,
    /// Watchdog tripped (latched).
    pub watchdog_tripped: bool,
    /// Winding current at the end of the step \[A\].
    pub current_a: f64,
    /// Voltage applied to the winding in the step \[V\] (0 when disconnected).
    pub voltage_v: f64,
}

/// Outputs of one redundant step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RedundantOutput {
    /// What channel A (index 0) and channel B (index 1) measure.
    pub sensors: [SensorFrame; 2],
    /// The truth (`fw_motor_torque_nm` total, `fw_motor_voltage_v` the mean over connected
    /// windings).
    pub truth: PlantTruth,
    /// The two windings.
    pub windings: [WindingState; 2],
}

/// The winding faults of a tick (target `Actuator::FwMotor`, `FaultSlot::channel` = winding).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct WindingFaults {
    /// `WindingOpen`.
    pub open: bool,
    /// `WindingStuck`: the voltage the inverter applies \[V\].
    pub stuck_voltage_v: Option<f64>,
    /// `DisableStuckClosed`.
    pub switch_stuck_closed: bool,
    /// `WatchdogDead`.
    pub watchdog_dead: bool,
}

impl WindingFaults {
    /// The faults of both windings in `faults`; slots of channels other than 0 and 1 are ignored.
    pub(crate) fn of_tick(faults: &[FaultSlot]) -> [WindingFaults; 2] {
        let mut w = [WindingFaults::default(); 2];
        for s in faults {
            let Some(f) = w.get_mut(s.channel as usize) else {
                continue;
            };
            if s.target != Actuator::FwMotor.code() {
                continue;
            }
            match FaultKind::try_from(s.kind) {
                Ok(FaultKind::WindingOpen) => f.open = true,
                Ok(FaultKind::WindingStuck) => f.stuck_voltage_v = Some(s.param0),
                Ok(FaultKind::DisableStuckClosed) => f.switch_stuck_closed = true,
                Ok(FaultKind::WatchdogDead) => f.watchdog_dead = true,
                _ => {}
            }
        }
        w
    }
}

/// The passivation paths of one winding: its disable switch and its watchdog (both latch).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Passivation {
    pub switch_open: bool,
    pub watchdog_tripped: bool,
    /// Consecutive steps without a fresh command.
    silent_cycles: u32,
    /// The switch answered a test request of the step just integrated (its read-back).
    pub test_opened: bool,
}

impl Passivation {
    /// Updates the paths for one step: `own` is this channel's held command, `partner_cmd` the
    /// other channel's; returns whether the winding's switch and watchdog let it conduct.
    pub(crate) fn update(
        &mut self,
        own: &WindingInput<'_>,
        partner_cmd: &ActuatorCommand,
        faults: &WindingFaults,
        watchdog_cycles: u32,
    ) -> bool {
        let own_status = own.command.channel_status;
        let open_request = own_status & channel_status::OPEN_OWN != 0
            || partner_cmd.channel_status & channel_status::OPEN_PARTNER != 0;
        if open_request && !faults.switch_stuck_closed {
            self.switch_open = true;
        }
        // Only a new command is a new test request: a held one must not keep the switch open.
        self.test_opened = own.fresh
            && own_status & channel_status::TEST_SWITCH != 0
            && !faults.switch_stuck_closed;
        self.silent_cycles = if own.fresh {
            0
        } else {
            self.silent_cycles.saturating_add(1)
        };
        if self.silent_cycles >= watchdog_cycles && !faults.watchdog_dead {
            self.watchdog_tripped = true;
        }
        // The test pulses the switch's gate drive for far less than the winding's L/R and
        // reads back that it opened: the phase current does not notice it, so a periodic test
        // does not disturb the steering.
        !(self.switch_open || self.watchdog_tripped)
    }

    /// Latched passivation: the channel has lost its winding for good.
    pub(crate) fn passivated(&self) -> bool {
        self.switch_open || self.watchdog_tripped
    }

    /// The `actuator_status` bits of the channel's next sensor frame.
    pub(crate) fn status_bits(&self, connected: bool) -> u32 {
        let mut bits = 0;
        if connected {
            bits |= actuator_status::WINDING_CONNECTED;
        }
        if self.test_opened {
            bits |= actuator_status::SWITCH_TEST_OPENED;
        }
        if self.watchdog_tripped {
            bits |= actuator_status::WATCHDOG_TRIPPED;
        }
        bits
    }
}

/// The steering-wheel (feel) motor voltage: from the held command of the channel in command
/// (role Master or Sole) whose winding is not passivated, A preferred; 0 V if there is none.
pub(crate) fn feel_motor_voltage_v(
    windings: &[WindingInput<'_>; 2],
    paths: &[Passivation; 2],
) -> f64 {
    windings
        .iter()
        .zip(paths)
        .find(|(w, p)| {
            let role = ChannelRole::try_from(w.command.channel_status & channel_status::ROLE_MASK);
            matches!(role, Ok(ChannelRole::Master | ChannelRole::Sole)) && !p.passivated()
        })
        .map_or(0.0, |(w, _)| w.command.sw_motor_voltage_v)
}

/// Channel-specific true values: the shared ones with the front-wheel current replaced by the
/// channel's own winding current.
pub(crate) fn channel_truth(shared: &TrueValues, winding_current_a: f64) -> TrueValues {
    let mut t = *shared;
    t[SensorChannel::FwMotorCurrent.code() as usize] = winding_current_a;
    t
}
