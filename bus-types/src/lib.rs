//! # bus-types: the sbw-cosim bus contract
//!
//! Every sample that crosses a process boundary in a co-simulation is defined here, once:
//! fixed-layout `#[repr(C)]` structs that iceoryx2 can send without copying, each wrapped in a
//! [`Stamp`] that lets a consumer detect stale, lost, repeated, out-of-order or corrupted data
//! (the idea of AUTOSAR E2E protection, profile-4-like: data id, counter, CRC-32/AUTOSAR).
//!
//! The crate is the contract and nothing else: the samples and stamps (this module), the E2E
//! checks and CRC ([`e2e`]), the fault codes a [`Tick`] carries ([`faults`]), the service and
//! topic names of a run ([`services`]), and the contract version and layout hash a participant
//! reports ([`contract`]); `include/sbw_bus.h` is the same contract for C. How sbw's processes
//! move the samples (the iceoryx2 adapter) is the `transport` crate; the communication-fault
//! layer is in the supervisor's participant nodes, which apply it.
//!
//! The same structs are the inputs and outputs of the pure step functions in `plant`, `ecu`
//! and `driver`, so the in-process mode and the multi-process modes run the very same data
//! through the very same code; only the transport differs.
//!
//! ```
//! use bus_types::{Sample, SensorFrame, Stamp, ParticipantId};
//! let mut s = Sample::new(SensorFrame { yaw_rate_rad_s: 0.1, ..Default::default() });
//! s.seal(ParticipantId::Plant, 7, 7, 123);
//! assert!(s.checksum_ok());
//! s.payload.yaw_rate_rad_s = 0.2; // corrupted in flight
//! assert!(!s.checksum_ok());
//! ```
//!
//! One 1 ms cycle `k` (see ARCHITECTURE.md):
//! supervisor `Tick{k}` -> driver `DriverCommand{k}` and plant `SensorFrame{k}` + `PlantTruth{k}`
//! -> ECU `ActuatorCommand{k}` (computed from `SensorFrame{k}`) -> plant consumes
//! `ActuatorCommand{k}` and `DriverCommand{k}` in cycle `k+1`.

pub mod contract;
pub mod e2e;
pub mod faults;
pub mod services;

use core::fmt;
use iceoryx2::prelude::ZeroCopySend;

/// Version of the sample layouts; bump on any layout change (also in `include/sbw_bus.h`).
pub const BUS_LAYOUT_VERSION: u32 = 1;

/// Maximum number of faults active in one cycle, carried in every [`Tick`].
pub const MAX_ACTIVE_FAULTS: usize = 8;

/// A problem with one key of a configuration: the dotted key (`vehicle.mu`, `ecu.mode`,
/// `participants.ecu_b.role`) and the reason, one line each. Every crate that reads a part of a
/// scenario reports its problems as these, so the supervisor can print them all alike.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct KeyError {
    /// Dotted key, or `line N` for a syntax error.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl KeyError {
    /// A problem; key and reason are made one line each (a message is one line per problem),
    /// an empty key is `scenario`, an empty reason `invalid`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        fn one_line(s: String) -> String {
            s.split('\n')
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect::<Vec<_>>()
                .join("; ")
        }
        let (key, reason) = (one_line(key.into()), one_line(reason.into()));
        Self {
            key: if key.is_empty() {
                "scenario".into()
            } else {
                key
            },
            reason: if reason.is_empty() {
                "invalid".into()
            } else {
                reason
            },
        }
    }
}

/// Error of decoding an integer that crossed the bus into an enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("invalid {what} code {code}")]
pub struct DecodeError {
    /// Which enum was being decoded.
    pub what: &'static str,
    /// The offending integer.
    pub code: u32,
}

/// Declares a `#[repr(u32)]` enum that crosses the bus as a `u32` and is decoded with `TryFrom`.
macro_rules! bus_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $var:ident = $val:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u32)]
        pub enum $name { $($(#[$vm])* $var = $val),+ }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [$name] = &[$($name::$var),+];
            /// The integer that crosses the bus.
            pub const fn code(self) -> u32 { self as u32 }
            /// Lower-case name used in files and on the command line.
            pub fn name(self) -> &'static str {
                match self { $($name::$var => stringify!($var)),+ }
            }
        }

        impl TryFrom<u32> for $name {
            type Error = $crate::DecodeError;
            fn try_from(code: u32) -> Result<Self, $crate::DecodeError> {
                match code {
                    $(x if x == $val => Ok($name::$var),)+
                    _ => Err($crate::DecodeError { what: stringify!($name), code }),
                }
            }
        }

        impl From<$name> for u32 {
            fn from(v: $name) -> u32 { v as u32 }
        }

        impl ::core::fmt::Display for $name {
            fn fmt(&self, f: &mut ::core::fmt::Formatter<'_>) -> ::core::fmt::Result { f.write_str(self.name()) }
        }
    };
}
pub(crate) use bus_enum;

bus_enum! {
    /// Who published a sample.
    ParticipantId {
        Supervisor = 0,
        Driver = 1,
        Plant = 2,
        Ecu = 3,
    }
}

bus_enum! {
    /// What the supervisor asks of the participants in a [`Tick`].
    TickCommand {
        /// Compute cycle `tick.cycle`.
        Step = 0,
        /// The run is over: exit cleanly.
        Stop = 1,
    }
}

bus_enum! {
    /// Which controller set the ECU runs (scenario key `ecu.mode`).
    EcuMode {
        /// The paper's full system: AFS yaw control + steering-feel PID + front-wheel SMC.
        SbwAfs = 0,
        /// Steer-by-wire with a fixed ratio, no AFS.
        Sbw = 1,
        /// Mechanical steering in the plant; the ECU only observes.
        Conventional = 2,
        /// Fixed motor voltages, for plant identification.
        OpenLoop = 3,
    }
}

bus_enum! {
    /// The ECU's state machine state, published every cycle as `ecu_state` (see docs/faults.md).
    EcuState {
        /// Waiting for the first valid sensor frame.
        Init = 0,
        /// All inputs valid, full function of the selected mode.
        Normal = 1,
        /// Yaw-rate (or lateral-acceleration) data lost: AFS off, plain ratio steering.
        DegradedNoAfs = 2,
        /// Steering-wheel angle lost: hold the last road-wheel command and ramp it to the
        /// angle estimated from other signals.
        HoldAndRamp = 3,
        /// Road-wheel angle or the sensor frame lost: front motor off (0 V), wheels self-align.
        SafeState = 4,
        /// Nothing to control (conventional or open-loop mode).
        Passive = 5,
    }
}

bus_enum! {
    /// A plant status, reported as data (never a panic).
    PlantStatus {
        Ok = 0,
        /// A state variable went non-finite; `PlantTruth::bad_state_index` names it.
        NonFinite = 1,
        /// A state variable left its physically plausible range (for example |vy| > 100 m/s).
        Exploded = 2,
    }
}

/// The E2E header of every sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("sbw::Stamp")]
pub struct Stamp {
    /// Cycle number this sample belongs to (cycle 0 starts at t = 0).
    pub cycle: u64,
    /// Per-publisher counter, +1 for every sample sent, wraps.
    pub sequence: u64,
    /// CLOCK_MONOTONIC at publish \[ns\]; 0 in the in-process mode (no clock reads in step code).
    pub publish_time_ns: u64,
    /// [`ParticipantId`] code of the publisher.
    pub source: u32,
    /// CRC-32/AUTOSAR over data id, cycle, sequence, source and payload bytes.
    pub checksum: u32,
}
const _: () = assert!(core::mem::size_of::<Stamp>() == 32);

/// A payload that can be sealed: plain data with no padding, so its bytes are well defined.
///
/// # Safety
/// Implementors must be `#[repr(C)]`, contain only `f64`/`u64`/`u32`/`i32` fields (or arrays
/// of them) and have **no padding bytes**; a compile-time size assertion beside each
/// implementation checks the last condition.
pub unsafe trait Payload: Copy + Default + ZeroCopySend + fmt::Debug + 'static {
    /// E2E data id: distinguishes topics, so a sample delivered to the wrong topic fails its CRC.
    const DATA_ID: u32;
    /// Stable cross-process type name (also used in recordings).
    const TYPE_NAME: &'static str;
    /// Type name of `Sample<Self>` on the bus, e.g. `sbw::Sample<SensorFrame>`.
    const SAMPLE_TYPE_NAME: &'static str;

    /// The payload as bytes (sound because there is no padding, see the trait's contract).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: Self is repr(C), Copy, with no padding (trait contract), so every byte is
        // initialised and the slice lives as long as &self.
        unsafe {
            core::slice::from_raw_parts(
                self as *const Self as *const u8,
                core::mem::size_of::<Self>(),
            )
        }
    }

    /// The bytes the checksum protects: all of them, except where a payload has an unused
    /// tail that no consumer reads (the empty fault slots of a [`Tick`]).
    fn protected_bytes(&self) -> &[u8] {
        self.as_bytes()
    }

    /// Mutable bytes, for fault injection (bit flips).
    fn as_bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as above; every bit pattern of f64/u32/u64 is a valid value, so any write
        // leaves a valid Self (enums cross as u32 and are decoded with TryFrom).
        unsafe {
            core::slice::from_raw_parts_mut(
                self as *mut Self as *mut u8,
                core::mem::size_of::<Self>(),
            )
        }
    }
}

/// A stamped sample: what actually travels over iceoryx2.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample<T: Payload> {
    /// E2E header.
    pub stamp: Stamp,
    /// The data.
    pub payload: T,
}

// SAFETY: repr(C) of a ZeroCopySend stamp and a ZeroCopySend payload. Implemented by hand
// (not derived) so that the cross-process type name is stable and language-neutral
// ("sbw::Sample<SensorFrame>"), which a C/C++ participant must use verbatim.
unsafe impl<T: Payload> ZeroCopySend for Sample<T> {
    unsafe fn type_name() -> &'static str {
        T::SAMPLE_TYPE_NAME
    }
}

impl<T: Payload> Sample<T> {
    /// An unsealed sample (checksum 0) carrying `payload`.
    pub fn new(payload: T) -> Self {
        Self {
            stamp: Stamp::default(),
            payload,
        }
    }

    /// Fills the stamp and computes the checksum.
    /// `source` is the publisher's participant code: a [`ParticipantId`] for the built-in
    /// participants, or the code a run assigned to an added one.
    pub fn seal(
        &mut self,
        source: impl Into<u32>,
        cycle: u64,
        sequence: u64,
        publish_time_ns: u64,
    ) {
        self.stamp = Stamp {
            cycle,
            sequence,
            publish_time_ns,
            source: source.into(),
            checksum: 0,
        };
        self.stamp.checksum = self.compute_checksum();
    }

    /// CRC-32/AUTOSAR over the protected fields (publish time is not protected: it is a
    /// measurement, and the relay may restamp it).
    pub fn compute_checksum(&self) -> u32 {
        e2e::checksum(
            T::DATA_ID,
            self.stamp.cycle,
            self.stamp.sequence,
            self.stamp.source,
            self.payload.protected_bytes(),
        )
    }

    /// True if the stored checksum matches the content.
    pub fn checksum_ok(&self) -> bool {
        self.stamp.checksum == self.compute_checksum()
    }
}

/// One active fault, as carried in the [`Tick`]. Codes are [`faults::FaultKind`] and the
/// target enum that goes with the kind ([`faults::SensorChannel`], [`faults::Topic`],
/// [`faults::Actuator`] or [`ParticipantId`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::FaultSlot")]
pub struct FaultSlot {
    /// [`faults::FaultKind`] code; 0 = empty slot.
    pub kind: u32,
    /// Target code (meaning depends on kind).
    pub target: u32,
    /// Index of the fault in the scenario's schedule (for reports).
    pub schedule_index: u32,
    /// Redundant channel the fault acts on: 0 = channel A (and the single-channel system),
    /// 1 = channel B (scenario target suffix `.b`).
    pub channel: u32,
    /// Cycle at which this fault became active.
    pub start_cycle: u64,
    /// First parameter (bias value, gain, sigma, delay cycles, ...; see docs/faults.md).
    pub param0: f64,
    /// Second parameter.
    pub param1: f64,
    /// Per-fault seed for randomised faults (noise, bit flips).
    pub seed: u64,
}
const _: () = assert!(core::mem::size_of::<FaultSlot>() == 48);

/// Supervisor -> all: release of cycle `cycle`, with the faults active in it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::Tick")]
pub struct Tick {
    /// Cycle number, 0-based.
    pub cycle: u64,
    /// Simulated time at the start of the cycle, `cycle * period` \[s\].
    pub time_s: f64,
    /// Cycle period \[ns\].
    pub period_ns: u64,
    /// Scheduled release time (CLOCK_MONOTONIC) \[ns\]; 0 in lockstep and in-process modes.
    pub release_time_ns: u64,
    /// [`TickCommand`] code.
    pub command: u32,
    /// Number of valid entries in `faults`.
    pub active_faults: u32,
    /// Active faults this cycle.
    pub faults: [FaultSlot; MAX_ACTIVE_FAULTS],
}
const _: () = assert!(core::mem::size_of::<Tick>() == 40 + 48 * MAX_ACTIVE_FAULTS);

impl Tick {
    /// A step tick without faults (in-process mode and tests).
    pub fn step(cycle: u64, period_ns: u64) -> Self {
        Self {
            cycle,
            time_s: cycle as f64 * period_ns as f64 * 1e-9,
            period_ns,
            command: TickCommand::Step.code(),
            ..Default::default()
        }
    }

    /// Cycle period \[s\].
    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 * 1e-9
    }

    /// The active faults.
    pub fn faults(&self) -> &[FaultSlot] {
        let n = (self.active_faults as usize).min(MAX_ACTIVE_FAULTS);
        &self.faults[..n]
    }
}

/// Driver -> plant: what the driver does to the steering wheel and the pedals.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::DriverCommand")]
pub struct DriverCommand {
    /// Torque the driver applies to the steering wheel rim [N m], positive = left (CCW).
    pub driver_torque_nm: f64,
    /// The steering-wheel angle the driver aims for \[rad\] (informative: angle profiles are
    /// turned into torque by the driver's arm model; 0 for pure torque profiles).
    pub steer_wheel_angle_target_rad: f64,
    /// Target speed for the plant's speed controller [m/s].
    pub speed_target_m_s: f64,
}
const _: () = assert!(core::mem::size_of::<DriverCommand>() == 24);

/// Plant -> ECU: the sensor frame, what an ECU can measure. Values are as measured (noise,
/// quantisation, faults applied); `valid_mask` bit `SensorChannel as u32` is 0 when a sensor
/// reports itself invalid (dropout).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::SensorFrame")]
pub struct SensorFrame {
    /// Steering-wheel angle \[rad\], positive = left.
    pub steer_wheel_angle_rad: f64,
    /// Steering-wheel angular rate [rad/s].
    pub steer_wheel_rate_rad_s: f64,
    /// Column torque-sensor reading (torsion bar between wheel and SW motor) [N m].
    pub column_torque_nm: f64,
    /// Road-wheel (front) steer angle \[rad\], positive = left.
    pub road_wheel_angle_rad: f64,
    /// Road-wheel steer rate [rad/s].
    pub road_wheel_rate_rad_s: f64,
    /// Yaw rate [rad/s], positive = left (ISO 8855, z up).
    pub yaw_rate_rad_s: f64,
    /// Lateral acceleration [m/s^2], positive = left.
    pub lateral_accel_m_s2: f64,
    /// Longitudinal speed [m/s].
    pub speed_m_s: f64,
    /// Self-aligning torque about the kingpins, both front wheels, from the rack-force
    /// sensor [N m], positive = restoring for a left turn.
    pub aligning_torque_nm: f64,
    /// Steering-wheel motor current \[A\].
    pub sw_motor_current_a: f64,
    /// Front-wheel motor current \[A\].
    pub fw_motor_current_a: f64,
    /// Bit i set = [`faults::SensorChannel`] code i is valid.
    pub valid_mask: u32,
    /// Redundant actuation only (0 in the single-channel system): the power stage's feedback
    /// to this sensor channel's ECU about its own winding (bits of [`actuator_status`]).
    pub actuator_status: u32,
}
const _: () = assert!(core::mem::size_of::<SensorFrame>() == 11 * 8 + 8);

/// ECU -> plant: motor voltages and the ECU's state, plus the ECU's internal references so
/// that runs can be recorded and compared (not used by the plant).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::ActuatorCommand")]
pub struct ActuatorCommand {
    /// Steering-wheel (feedback) motor voltage v_s \[V\].
    pub sw_motor_voltage_v: f64,
    /// Front-wheel (steering) motor voltage v_w \[V\].
    pub fw_motor_voltage_v: f64,
    /// Reference yaw rate gamma_d [rad/s] (eq 63).
    pub yaw_rate_ref_rad_s: f64,
    /// Steering-wheel reference angle from the feel model (eq 69) \[rad\].
    pub steer_wheel_angle_ref_rad: f64,
    /// Road-wheel angle command delta = delta_f + delta_c \[rad\].
    pub road_wheel_angle_ref_rad: f64,
    /// AFS correction delta_c \[rad\].
    pub afs_correction_rad: f64,
    /// Estimated lateral velocity used by the AFS [m/s].
    pub lateral_velocity_est_m_s: f64,
    /// [`EcuState`] code.
    pub ecu_state: u32,
    /// [`EcuMode`] code.
    pub ecu_mode: u32,
    /// Bit set of input-monitoring findings this cycle (see `ecu::monitor`).
    pub monitor_flags: u32,
    /// Redundant ECU channel status (see [`channel_status`]): role code in the low byte, then
    /// the passivation requests and the driver warning. 0 for a single-channel ECU.
    pub channel_status: u32,
}
const _: () = assert!(core::mem::size_of::<ActuatorCommand>() == 7 * 8 + 16);

/// The bits of [`SensorFrame::actuator_status`].
pub mod actuator_status {
    /// The channel's winding is connected (disable switch closed, watchdog not tripped).
    pub const WINDING_CONNECTED: u32 = 1 << 0;
    /// The disable switch opened on the channel's test request of the previous cycle.
    pub const SWITCH_TEST_OPENED: u32 = 1 << 1;
    /// The winding's watchdog has tripped.
    pub const WATCHDOG_TRIPPED: u32 = 1 << 2;
}

/// The bits of [`ActuatorCommand::channel_status`].
pub mod channel_status {
    /// Mask of the [`crate::ChannelRole`] code.
    pub const ROLE_MASK: u32 = 0xff;
    /// The channel asks its own winding's disable switch to open (self-passivation).
    pub const OPEN_OWN: u32 = 1 << 8;
    /// The channel asks the other channel's winding disable switch to open.
    pub const OPEN_PARTNER: u32 = 1 << 9;
    /// Degraded operation: the driver is warned (one channel or sensor lost).
    pub const DEGRADED: u32 = 1 << 10;
    /// Periodic test of the channel's own disable switch: open it for this cycle only (the
    /// power stage reports the outcome in the next sensor frame).
    pub const TEST_SWITCH: u32 = 1 << 11;
}

bus_enum! {
    /// The role of a redundant ECU channel in a cycle.
    ChannelRole {
        /// Not yet synchronised with the other channel (also every single-channel ECU).
        Init = 0,
        /// In command; the other channel follows its command.
        Master = 1,
        /// Healthy shadow: computes its own command and applies the master's.
        Follower = 2,
        /// In sole command: the other channel is lost and passivated.
        Sole = 3,
        /// Passivated: its winding is (asked to be) disconnected.
        Passive = 4,
    }
}

/// ECU channel -> the other ECU channel, every cycle, on `<channel>/xlink`: what this channel
/// measured, computed and applied, and what it thinks of itself and of the other. The
/// receiver reads the sample of cycle k-1 to cross-check its own readings of k-1, and a
/// follower reads the master's of cycle k for the command it applies.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::CrossLink")]
pub struct CrossLink {
    /// Own steering-wheel angle reading \[rad\].
    pub steer_wheel_angle_rad: f64,
    /// Own steering-wheel rate reading [rad/s].
    pub steer_wheel_rate_rad_s: f64,
    /// Own column-torque reading [N m].
    pub column_torque_nm: f64,
    /// Own road-wheel angle reading \[rad\].
    pub road_wheel_angle_rad: f64,
    /// Own road-wheel rate reading [rad/s].
    pub road_wheel_rate_rad_s: f64,
    /// Own yaw-rate reading [rad/s].
    pub yaw_rate_rad_s: f64,
    /// Own lateral-acceleration reading [m/s^2].
    pub lateral_accel_m_s2: f64,
    /// Own speed reading [m/s].
    pub speed_m_s: f64,
    /// Front-wheel motor voltage its own control law computed \[V\].
    pub fw_voltage_computed_v: f64,
    /// Front-wheel voltage it applies to its own winding \[V\] (the master's when following).
    pub fw_voltage_applied_v: f64,
    /// Steering-wheel motor voltage it computed \[V\].
    pub sw_voltage_computed_v: f64,
    /// Its road-wheel angle command \[rad\].
    pub road_wheel_angle_ref_rad: f64,
    /// Its steering-wheel angle reference \[rad\].
    pub steer_wheel_angle_ref_rad: f64,
    /// Reserved, 0.
    pub reserved_f: f64,
    /// Own sensors valid after its own input monitor (bit = [`faults::SensorChannel`] code).
    pub valid_mask: u32,
    /// Own sensors it judged wrong by the cross-check (same bits).
    pub suspect_mask: u32,
    /// Its [`ChannelRole`] code.
    pub role: u32,
    /// Its findings about the other channel (bits of `ecu::redundancy`'s partner monitor).
    pub partner_findings: u32,
}
const _: () = assert!(core::mem::size_of::<CrossLink>() == 14 * 8 + 16);

/// Plant -> driver and supervisor: the true vehicle state, for the closed-loop driver and
/// for recording. An ECU must not read it (it is not a sensor).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sbw::PlantTruth")]
pub struct PlantTruth {
    /// Simulated time at the end of the step \[s\].
    pub time_s: f64,
    /// Global position of the CG \[m\] (x forward at t = 0, y left).
    pub x_m: f64,
    /// Global position of the CG \[m\].
    pub y_m: f64,
    /// Heading \[rad\].
    pub psi_rad: f64,
    /// Body-frame longitudinal velocity [m/s].
    pub vx_m_s: f64,
    /// Body-frame lateral velocity [m/s].
    pub vy_m_s: f64,
    /// Yaw rate [rad/s].
    pub yaw_rate_rad_s: f64,
    /// Lateral acceleration at the CG [m/s^2].
    pub ay_m_s2: f64,
    /// Roll angle \[rad\], positive = body rolls to the right (outward in a left turn).
    pub roll_rad: f64,
    /// Driver torque applied [N m].
    pub driver_torque_nm: f64,
    /// Steering-wheel angle \[rad\].
    pub steer_wheel_angle_rad: f64,
    /// Steering-wheel rate [rad/s].
    pub steer_wheel_rate_rad_s: f64,
    /// Road-wheel steer angle \[rad\].
    pub road_wheel_angle_rad: f64,
    /// Steering-wheel motor torque [N m] (at the motor shaft).
    pub sw_motor_torque_nm: f64,
    /// Front-wheel motor torque [N m] (at the motor shaft).
    pub fw_motor_torque_nm: f64,
    /// Self-aligning torque about the kingpins, both wheels [N m].
    pub aligning_torque_nm: f64,
    /// Steering-wheel motor voltage actually applied \[V\] (after actuator faults).
    pub sw_motor_voltage_v: f64,
    /// Front-wheel motor voltage actually applied \[V\].
    pub fw_motor_voltage_v: f64,
    /// [`PlantStatus`] code.
    pub status: u32,
    /// Index into `plant::STATE_NAMES` of the first bad state when status != Ok.
    pub bad_state_index: u32,
}
const _: () = assert!(core::mem::size_of::<PlantTruth>() == 18 * 8 + 8);

bus_enum! {
    /// Flags of a [`TimingRecord`].
    TimingFlag {
        /// The participant finished after its deadline (release + period).
        DeadlineMiss = 1,
        /// An input of the expected cycle was missing; the newest older one was used.
        InputMissing = 2,
        /// The participant slept on its own timer to its scheduled release (the release was
        /// still ahead when it went to sleep): `wake_latency_ns` is a timer wake-up latency,
        /// comparable with the host probe's (cyclictest's). Without it the participant found
        /// its release already past (it was busy or woken late) and did not sleep.
        TimerWake = 4,
    }
}

/// Participant -> supervisor, once per cycle: "cycle k done", with its timing.
///
/// In realtime every participant has a scheduled release (the tick's `release_time_ns` plus
/// its own offset) and its cycle has phases measured from it: the timer wake-up (only when it
/// slept on its own timer, [`TimingFlag::TimerWake`]), the wait for its input, the start of
/// its step, the step itself. In lockstep only `wake_time_ns` and `exec_ns` mean something.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("sbw::TimingRecord")]
pub struct TimingRecord {
    /// Cycle that was completed.
    pub cycle: u64,
    /// When the participant woke for this cycle (CLOCK_MONOTONIC) \[ns\].
    pub wake_time_ns: u64,
    /// Timer wake-up minus scheduled release \[ns\]; meaningful only with
    /// [`TimingFlag::TimerWake`] (0 when the mode has no schedule).
    pub wake_latency_ns: u64,
    /// Start of the step (inputs in hand) to output published \[ns\].
    pub exec_ns: u64,
    /// For the plant: receipt of the ECU command for this cycle minus publish of the sensor
    /// frame it answers \[ns\] (end-to-end latency); 0 for others or when unknown.
    pub e2e_latency_ns: u64,
    /// Realtime: scheduled release to the step's input being available (the input sample's
    /// publish stamp; 0 when it was there before the release; the wait's end when it never
    /// came) \[ns\].
    pub input_wait_ns: u64,
    /// Realtime: scheduled release to the start of the step \[ns\].
    pub start_latency_ns: u64,
    /// [`ParticipantId`] code.
    pub participant: u32,
    /// Bit set of [`TimingFlag`] codes.
    pub flags: u32,
}
const _: () = assert!(core::mem::size_of::<TimingRecord>() == 64);

macro_rules! impl_payload {
    ($t:ident, $id:expr) => {
        // SAFETY: repr(C), only 8- and 4-byte scalar fields in pairs, size asserted above.
        unsafe impl Payload for $t {
            const DATA_ID: u32 = $id;
            const TYPE_NAME: &'static str = concat!("sbw::", stringify!($t));
            const SAMPLE_TYPE_NAME: &'static str = concat!("sbw::Sample<", stringify!($t), ">");
        }
    };
}
// SAFETY: as for impl_payload! (repr(C), 8/4-byte fields in pairs, size asserted).
unsafe impl Payload for Tick {
    const DATA_ID: u32 = 0x5B01;
    const TYPE_NAME: &'static str = "sbw::Tick";
    const SAMPLE_TYPE_NAME: &'static str = "sbw::Sample<Tick>";

    /// The header and the active fault slots only: consumers read no slot past
    /// `active_faults` (itself protected), and skipping the usually empty 384 bytes makes the
    /// tick's CRC, computed five times per cycle, about ten times cheaper.
    fn protected_bytes(&self) -> &[u8] {
        let n = (self.active_faults as usize).min(MAX_ACTIVE_FAULTS);
        let len = core::mem::offset_of!(Tick, faults) + n * core::mem::size_of::<FaultSlot>();
        &self.as_bytes()[..len]
    }
}
impl_payload!(DriverCommand, 0x5B02);
impl_payload!(SensorFrame, 0x5B03);
impl_payload!(ActuatorCommand, 0x5B04);
impl_payload!(PlantTruth, 0x5B05);
impl_payload!(TimingRecord, 0x5B06);
impl_payload!(CrossLink, 0x5B07);

/// Stamped samples as they travel.
pub type TickSample = Sample<Tick>;
/// Stamped [`DriverCommand`].
pub type DriverSample = Sample<DriverCommand>;
/// Stamped [`SensorFrame`].
pub type SensorSample = Sample<SensorFrame>;
/// Stamped [`ActuatorCommand`].
pub type ActuatorSample = Sample<ActuatorCommand>;
/// Stamped [`PlantTruth`].
pub type TruthSample = Sample<PlantTruth>;
/// Stamped [`TimingRecord`].
pub type TimingSample = Sample<TimingRecord>;
/// Stamped [`CrossLink`].
pub type CrossLinkSample = Sample<CrossLink>;

/// Outputs of one plant step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantOutput {
    /// What the ECU will see.
    pub sensors: SensorFrame,
    /// The truth, for the driver and the recording.
    pub truth: PlantTruth,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_round_trip_and_reject_unknown_codes() {
        for m in EcuMode::ALL {
            assert_eq!(EcuMode::try_from(m.code()), Ok(*m));
        }
        for s in EcuState::ALL {
            assert_eq!(EcuState::try_from(s.code()), Ok(*s));
        }
        assert!(EcuState::try_from(99).is_err());
        assert!(ParticipantId::try_from(4).is_err());
    }

    #[test]
    fn bus_type_names_are_stable_and_language_neutral() {
        // SAFETY: type_name only returns a static string.
        let n = unsafe { <SensorSample as ZeroCopySend>::type_name() };
        assert_eq!(n, "sbw::Sample<SensorFrame>");
        assert_eq!(<Tick as Payload>::TYPE_NAME, "sbw::Tick");
    }

    #[test]
    fn seal_then_corrupt_any_byte_is_detected() {
        let mut s = Sample::new(ActuatorCommand {
            sw_motor_voltage_v: 1.5,
            fw_motor_voltage_v: -3.0,
            ..Default::default()
        });
        s.seal(ParticipantId::Ecu, 10, 11, 999);
        assert!(s.checksum_ok());
        let n = core::mem::size_of::<ActuatorCommand>();
        for i in 0..n {
            let mut c = s;
            c.payload.as_bytes_mut()[i] ^= 0x10;
            assert!(!c.checksum_ok(), "flip in byte {i} not detected");
        }
        let mut c = s;
        c.stamp.cycle += 1;
        assert!(!c.checksum_ok());
    }

    #[test]
    fn tick_checksum_covers_header_and_active_slots_only() {
        let mut t = Tick::step(5, 1_000_000);
        t.active_faults = 1;
        t.faults[0].kind = faults::FaultKind::SensorDropout.code();
        let mut s = Sample::new(t);
        s.seal(ParticipantId::Supervisor, 5, 5, 0);
        let active_end = core::mem::offset_of!(Tick, faults) + core::mem::size_of::<FaultSlot>();
        for i in 0..active_end {
            let mut c = s;
            c.payload.as_bytes_mut()[i] ^= 0x01;
            assert!(!c.checksum_ok(), "flip in protected byte {i} not detected");
        }
        // An unused slot is not read by anyone (Tick::faults stops at active_faults).
        let mut c = s;
        c.payload.faults[3].param0 = 1.0;
        assert!(c.checksum_ok());
        assert_eq!(c.payload.faults().len(), 1);
    }
}
