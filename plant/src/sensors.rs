//! The sensors the ECU reads: true value -> configured noise and quantisation -> sensor faults
//! of the tick -> `SensorFrame` with its `valid_mask`.
//!
//! Configured noise (`[vehicle.sensors]`, off by default) draws from the plant's own ChaCha8
//! stream, seeded by the run seed. A `SensorNoise` fault draws from a ChaCha8 stream seeded by the
//! fault's own seed and positioned by the cycle offset from its onset, so its samples depend only
//! on (seed, cycle) and not on what else ran. Fault parameters follow `bus_types::faults::FaultKind`.

use bus_types::faults::{FaultKind, SensorChannel};
use bus_types::{FaultSlot, SensorFrame};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

/// Number of sensor channels: those of the bus contract (`SensorChannel`), written once.
pub const N_CHANNELS: usize = bus_types::faults::SensorChannel::ALL.len();

/// Noise and resolution of one channel, in the channel's unit (0 = off).
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// Standard deviation of white Gaussian noise.
    #[serde(default)]
    pub noise_sigma: f64,
    /// Quantisation step (resolution).
    #[serde(default)]
    pub quantisation: f64,
}

/// `[vehicle.sensors]`: one optional sub-table per channel, named as `SensorChannel` in
/// snake case, e.g. `[vehicle.sensors.yaw_rate] noise_sigma = 0.001`.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SensorConfig {
    #[serde(default)]
    pub steer_wheel_angle: ChannelConfig,
    #[serde(default)]
    pub steer_wheel_rate: ChannelConfig,
    #[serde(default)]
    pub column_torque: ChannelConfig,
    #[serde(default)]
    pub road_wheel_angle: ChannelConfig,
    #[serde(default)]
    pub road_wheel_rate: ChannelConfig,
    #[serde(default)]
    pub yaw_rate: ChannelConfig,
    #[serde(default)]
    pub lateral_accel: ChannelConfig,
    #[serde(default)]
    pub speed: ChannelConfig,
    #[serde(default)]
    pub aligning_torque: ChannelConfig,
    #[serde(default)]
    pub sw_motor_current: ChannelConfig,
    #[serde(default)]
    pub fw_motor_current: ChannelConfig,
}

/// Snake-case names of the channels, in `SensorChannel` code order.
pub const CHANNEL_NAMES: [&str; N_CHANNELS] = [
    "steer_wheel_angle",
    "steer_wheel_rate",
    "column_torque",
    "road_wheel_angle",
    "road_wheel_rate",
    "yaw_rate",
    "lateral_accel",
    "speed",
    "aligning_torque",
    "sw_motor_current",
    "fw_motor_current",
];

impl SensorConfig {
    /// The channels in code order.
    pub fn channels(&self) -> [ChannelConfig; N_CHANNELS] {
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

    /// Checks that every sigma and step is finite and >= 0; keys like `vehicle.sensors.yaw_rate.noise_sigma`.
    pub fn validate(&self) -> Result<(), crate::ConfigError> {
        self.validate_at("vehicle.sensors")
    }

    /// [`Self::validate`] for a table at dotted key `prefix` (e.g. `vehicle.redundancy.sensors_b`).
    pub fn validate_at(&self, prefix: &str) -> Result<(), crate::ConfigError> {
        for (name, c) in CHANNEL_NAMES.iter().zip(self.channels()) {
            crate::params::non_negative(&format!("{prefix}.{name}.noise_sigma"), c.noise_sigma)?;
            crate::params::non_negative(&format!("{prefix}.{name}.quantisation"), c.quantisation)?;
        }
        Ok(())
    }
}

/// True values of the channels, in code order.
pub type TrueValues = [f64; N_CHANNELS];

/// The sensor model.
#[derive(Debug, Clone)]
pub struct Sensors {
    channels: [ChannelConfig; N_CHANNELS],
    rng: ChaCha8Rng,
    /// Per channel: (schedule index + 1 of the stuck fault that captured it, captured value).
    stuck: [(u32, f64); N_CHANNELS],
    /// Redundant sensor channel this instance is (`FaultSlot::channel`): it applies only the
    /// fault slots of its own channel. 0 = channel A and the single-channel system.
    channel: u32,
    /// Constant calibration offsets added to the true values (0 = none, and then not added, so
    /// a true -0.0 stays -0.0 and channel A keeps the single-channel bits).
    offsets: TrueValues,
}

/// A standard normal sample by Box-Muller (two uniforms, one `ln`, one `sqrt`, one `cos`).
fn std_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - rng.gen::<f64>(); // (0, 1]
    let u2 = rng.gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

impl Sensors {
    /// A sensor model with configuration `cfg` and noise seed `seed`.
    pub fn new(cfg: &SensorConfig, seed: u64) -> Self {
        // A distinct stream from any other user of the run seed.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0x5e75);
        Self {
            channels: cfg.channels(),
            rng,
            stuck: [(0, 0.0); N_CHANNELS],
            channel: 0,
            offsets: [0.0; N_CHANNELS],
        }
    }

    /// The sensors of redundant channel `channel` (0 = A, 1 = B) with calibration `offsets`
    /// (added to the true values before noise and quantisation).
    pub fn for_channel(cfg: &SensorConfig, seed: u64, channel: u32, offsets: &TrueValues) -> Self {
        Self {
            channel,
            offsets: *offsets,
            ..Self::new(cfg, seed)
        }
    }

    /// Measures `truth` in cycle `cycle` at time `time_s` under the sensor faults in `faults`.
    pub fn measure(
        &mut self,
        truth: &TrueValues,
        faults: &[FaultSlot],
        cycle: u64,
        time_s: f64,
        period_s: f64,
    ) -> SensorFrame {
        let mut v = [0.0; N_CHANNELS];
        let mut valid = SensorChannel::ALL_VALID;
        for ch in 0..N_CHANNELS {
            let cfg = self.channels[ch];
            let mut x = truth[ch];
            if self.offsets[ch] != 0.0 {
                x += self.offsets[ch];
            }
            if cfg.noise_sigma > 0.0 {
                x += cfg.noise_sigma * std_normal(&mut self.rng);
            }
            if cfg.quantisation > 0.0 {
                x = (x / cfg.quantisation).round() * cfg.quantisation;
            }
            v[ch] = x;
        }
        // Release stuck values whose fault is no longer active.
        for ch in 0..N_CHANNELS {
            let tag = self.stuck[ch].0;
            if tag != 0
                && !faults.iter().any(|f| {
                    f.channel == self.channel
                        && f.kind == FaultKind::SensorStuck.code()
                        && f.target as usize == ch
                        && f.schedule_index + 1 == tag
                })
            {
                self.stuck[ch] = (0, 0.0);
            }
        }
        for f in faults {
            let Ok(kind) = FaultKind::try_from(f.kind) else {
                continue;
            };
            if !kind.is_sensor() || f.channel != self.channel {
                continue;
            }
            let Ok(channel) = SensorChannel::try_from(f.target) else {
                continue;
            };
            let ch = channel.code() as usize;
            let since = cycle.saturating_sub(f.start_cycle);
            let x = &mut v[ch];
            match kind {
                FaultKind::SensorDropout => {
                    valid &= !channel.bit();
                }
                FaultKind::SensorStuck => {
                    let tag = f.schedule_index + 1;
                    if self.stuck[ch].0 != tag {
                        self.stuck[ch] = (tag, *x);
                    }
                    *x = self.stuck[ch].1;
                }
                FaultKind::SensorBias => *x += f.param0,
                FaultKind::SensorGain => *x *= f.param0,
                FaultKind::SensorNoise => {
                    let mut r = ChaCha8Rng::seed_from_u64(f.seed);
                    r.set_word_pos(since as u128 * 4);
                    *x += f.param0 * std_normal(&mut r);
                }
                FaultKind::SensorDrift => {
                    *x += f.param0 * (time_s - f.start_cycle as f64 * period_s)
                }
                FaultKind::SensorSpike => {
                    let every = f.param1;
                    let fire = if every >= 1.0 {
                        since % (every as u64) == 0
                    } else {
                        since == 0
                    };
                    if fire {
                        *x += f.param0;
                    }
                }
                FaultKind::SensorQuantisation if f.param0 > 0.0 => {
                    *x = (*x / f.param0).round() * f.param0;
                }
                FaultKind::SensorOutOfRange => *x = f.param0,
                _ => {}
            }
        }
        for (ch, x) in v.iter_mut().enumerate() {
            if valid & (1 << ch) == 0 {
                *x = 0.0;
            }
        }
        SensorFrame {
            steer_wheel_angle_rad: v[0],
            steer_wheel_rate_rad_s: v[1],
            column_torque_nm: v[2],
            road_wheel_angle_rad: v[3],
            road_wheel_rate_rad_s: v[4],
            yaw_rate_rad_s: v[5],
            lateral_accel_m_s2: v[6],
            speed_m_s: v[7],
            aligning_torque_nm: v[8],
            sw_motor_current_a: v[9],
            fw_motor_current_a: v[10],
            valid_mask: valid,
            actuator_status: 0,
        }
    }
}
