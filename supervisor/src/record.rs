//! What the engine hands the recorder once per cycle: every sample of the cycle with its
//! stamps. Produced by every run mode; consumed by `output` on its writer thread. Fixed size
//! (it is copied through a preallocated pool at 1 kHz): per-participant arrays have room for
//! [`MAX_PARTICIPANTS`], of which the run's topology uses the first `len()`.

use bus_types::{
    ActuatorSample, CrossLinkSample, DriverSample, SensorSample, TickSample, TimingRecord,
    TruthSample,
};

pub use crate::topology::{MAX_PARTICIPANTS, MAX_SHADOWS};

/// A received sample with the supervisor's receive time [ns, CLOCK_MONOTONIC] (0 in-process).
#[derive(Debug, Clone, Copy, Default)]
pub struct Received<T: Copy + Default> {
    /// The sample as received.
    pub sample: T,
    /// Receive time \[ns\]; 0 when not measured.
    pub receive_time_ns: u64,
    /// The sample's E2E checksum holds, checked once where the cycle was collected (the
    /// recorder writes it instead of computing every CRC again on its thread).
    pub checksum_ok: bool,
}

impl<P: bus_types::Payload> Received<bus_types::Sample<P>> {
    /// A sample taken from the bus (or from a communication-fault layer): its checksum is
    /// checked here.
    pub fn checked(sample: bus_types::Sample<P>, receive_time_ns: u64) -> Self {
        Self {
            sample,
            receive_time_ns,
            checksum_ok: sample.checksum_ok(),
        }
    }

    /// A sample this process has just sealed itself (in-process mode): valid by construction.
    pub fn sealed_here(sample: bus_types::Sample<P>) -> Self {
        debug_assert!(sample.checksum_ok());
        Self {
            sample,
            receive_time_ns: 0,
            checksum_ok: true,
        }
    }
}

/// Most host probes of a run (one per CPU it uses, at most this many).
pub const MAX_HOST_PROBES: usize = 8;

/// Everything that happened in one cycle.
#[derive(Debug, Clone, Copy, Default)]
pub struct CycleRecord {
    /// The tick that released the cycle (faults included).
    pub tick: TickSample,
    /// Driver output of this cycle.
    pub driver: Received<DriverSample>,
    /// Sensor frame of this cycle as the ECU received it (after communication faults).
    pub sensors: Received<SensorSample>,
    /// ECU output of this cycle.
    pub actuators: Received<ActuatorSample>,
    /// Plant truth of this cycle.
    pub truth: Received<TruthSample>,
    /// Commands of the shadow ECUs (actuator topics no one applies), in the order of
    /// [`Topology::shadows`](crate::topology::Topology::shadows); unused entries default.
    pub shadows: [Received<ActuatorSample>; MAX_SHADOWS],
    /// Timing of each participant, in the run's record order
    /// ([`Topology::participants`](crate::topology::Topology::participants)); unused entries
    /// default.
    pub timing: [TimingRecord; MAX_PARTICIPANTS],
    /// Wake latency of the host-baseline probe for this cycle \[ns\] (the newest probe sample
    /// when the cycle was recorded); 0 when no probe runs (lockstep, in-process).
    pub host_wake_latency_ns: u64,
    /// Per host probe (one per CPU the run uses, in `TimingLayout::probe_cpus` order), its
    /// newest wake latency when the cycle was recorded \[ns\]; `host_wake_latency_ns` is
    /// the largest of them.
    pub host_cpu_wake_latency_ns: [u64; MAX_HOST_PROBES],
    /// The redundant system's channels (default in a single-channel run).
    pub redundancy: RedundancyRecord,
}

/// What a redundant run records beyond the single-channel samples. `CycleRecord::sensors`
/// and `actuators` hold channel A's frame and the arbitrated command (the channel in
/// command's, see `participant::redundant::arbitrated`). Each winding's state is what the
/// power stage reports in its channel's frame (`actuator_status`, the winding current), so
/// every mode records it from the same samples.
#[derive(Debug, Clone, Copy, Default)]
pub struct RedundancyRecord {
    /// Channel B's sensor frame as its ECU received it.
    pub sensors_b: Received<SensorSample>,
    /// Each channel's command as sent (A first).
    pub commands: [Received<ActuatorSample>; 2],
    /// Each channel's cross-link sample as sent.
    pub cross_links: [Received<CrossLinkSample>; 2],
    /// The channel whose command is in `CycleRecord::actuators` (0 = A, 1 = B).
    pub in_command: u8,
}
