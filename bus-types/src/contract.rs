//! What a participant of another program agrees to when it joins a run: the contract version,
//! the layout hash and the ready handshake (docs/participants.md is the page for a reader).
//!
//! The layout hash is FNV-1a (64 bit) over a canonical text of every sample layout: type name,
//! size, then each field's name, offset and type in declaration order. A participant written in
//! another language computes the same text from its own structure definitions (the Python ECU
//! does, from its `ctypes` structures), so equal hashes mean equal layouts field by field, not
//! only equal sizes.

use crate::{
    ActuatorCommand, CrossLink, DriverCommand, FaultSlot, PlantTruth, SensorFrame, Stamp, Tick,
    TimingRecord, MAX_ACTIVE_FAULTS,
};
use core::mem::{offset_of, size_of};

/// Version of the participant protocol (handshake, cycle rules, services); bump on any change
/// a foreign participant must follow. Independent of [`crate::BUS_LAYOUT_VERSION`], which the
/// layout hash supersedes for checking.
pub const CONTRACT_VERSION: u32 = 3;

/// Cycle number of the ready record a participant sends once, when its ports are open.
pub const READY_CYCLE: u64 = u64::MAX;

/// The canonical layout text (see the module docs), e.g. `Stamp:32{cycle@0:u64,...};...`.
pub fn layout_text() -> String {
    let mut s = String::new();
    macro_rules! ty {
        ($t:ident { $($f:ident : $k:expr),+ $(,)? }) => {{
            if !s.is_empty() {
                s.push(';');
            }
            s.push_str(&format!("{}:{}{{", stringify!($t), size_of::<$t>()));
            let fields: &[(&str, usize, String)] = &[$((stringify!($f), offset_of!($t, $f), $k.to_string())),+];
            let body: Vec<String> = fields.iter().map(|(n, o, k)| format!("{n}@{o}:{k}")).collect();
            s.push_str(&body.join(","));
            s.push('}');
        }};
    }
    let slots = format!("FaultSlot[{MAX_ACTIVE_FAULTS}]");
    ty!(Stamp {
        cycle: "u64",
        sequence: "u64",
        publish_time_ns: "u64",
        source: "u32",
        checksum: "u32"
    });
    ty!(FaultSlot {
        kind: "u32",
        target: "u32",
        schedule_index: "u32",
        channel: "u32",
        start_cycle: "u64",
        param0: "f64",
        param1: "f64",
        seed: "u64",
    });
    ty!(Tick {
        cycle: "u64",
        time_s: "f64",
        period_ns: "u64",
        release_time_ns: "u64",
        command: "u32",
        active_faults: "u32",
        faults: slots,
    });
    ty!(DriverCommand {
        driver_torque_nm: "f64",
        steer_wheel_angle_target_rad: "f64",
        speed_target_m_s: "f64"
    });
    ty!(SensorFrame {
        steer_wheel_angle_rad: "f64",
        steer_wheel_rate_rad_s: "f64",
        column_torque_nm: "f64",
        road_wheel_angle_rad: "f64",
        road_wheel_rate_rad_s: "f64",
        yaw_rate_rad_s: "f64",
        lateral_accel_m_s2: "f64",
        speed_m_s: "f64",
        aligning_torque_nm: "f64",
        sw_motor_current_a: "f64",
        fw_motor_current_a: "f64",
        valid_mask: "u32",
        actuator_status: "u32",
    });
    ty!(ActuatorCommand {
        sw_motor_voltage_v: "f64",
        fw_motor_voltage_v: "f64",
        yaw_rate_ref_rad_s: "f64",
        steer_wheel_angle_ref_rad: "f64",
        road_wheel_angle_ref_rad: "f64",
        afs_correction_rad: "f64",
        lateral_velocity_est_m_s: "f64",
        ecu_state: "u32",
        ecu_mode: "u32",
        monitor_flags: "u32",
        channel_status: "u32",
    });
    ty!(PlantTruth {
        time_s: "f64",
        x_m: "f64",
        y_m: "f64",
        psi_rad: "f64",
        vx_m_s: "f64",
        vy_m_s: "f64",
        yaw_rate_rad_s: "f64",
        ay_m_s2: "f64",
        roll_rad: "f64",
        driver_torque_nm: "f64",
        steer_wheel_angle_rad: "f64",
        steer_wheel_rate_rad_s: "f64",
        road_wheel_angle_rad: "f64",
        sw_motor_torque_nm: "f64",
        fw_motor_torque_nm: "f64",
        aligning_torque_nm: "f64",
        sw_motor_voltage_v: "f64",
        fw_motor_voltage_v: "f64",
        status: "u32",
        bad_state_index: "u32",
    });
    ty!(TimingRecord {
        cycle: "u64",
        wake_time_ns: "u64",
        wake_latency_ns: "u64",
        exec_ns: "u64",
        e2e_latency_ns: "u64",
        input_wait_ns: "u64",
        start_latency_ns: "u64",
        participant: "u32",
        flags: "u32",
    });
    ty!(CrossLink {
        steer_wheel_angle_rad: "f64",
        steer_wheel_rate_rad_s: "f64",
        column_torque_nm: "f64",
        road_wheel_angle_rad: "f64",
        road_wheel_rate_rad_s: "f64",
        yaw_rate_rad_s: "f64",
        lateral_accel_m_s2: "f64",
        speed_m_s: "f64",
        fw_voltage_computed_v: "f64",
        fw_voltage_applied_v: "f64",
        sw_voltage_computed_v: "f64",
        road_wheel_angle_ref_rad: "f64",
        steer_wheel_angle_ref_rad: "f64",
        reserved_f: "f64",
        valid_mask: "u32",
        suspect_mask: "u32",
        role: "u32",
        partner_findings: "u32",
    });
    s
}

/// FNV-1a, 64 bit.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The layout hash of this build's samples.
pub fn layout_hash() -> u64 {
    fnv1a64(layout_text().as_bytes())
}

/// What a ready record says about its sender (see [`ReadyRecord::of`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadyRecord {
    /// Participant code (`Stamp::source`, `TimingRecord::participant`).
    pub participant: u32,
    /// The sender's [`CONTRACT_VERSION`].
    pub contract_version: u32,
    /// The sender's layout hash.
    pub layout_hash: u64,
    /// The sender's process id (0 = not given).
    pub pid: u32,
    /// The scheduling the sender's cycle thread obtained, when it says (a participant that
    /// leaves the fields 0 says nothing).
    pub scheduling: Option<Scheduling>,
}

/// The real-time scheduling a participant's cycle thread obtained (what it asked for and the
/// kernel granted: SCHED_FIFO and mlockall may be refused without privileges).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Scheduling {
    /// SCHED_FIFO priority in effect; None = SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    /// mlockall succeeded.
    pub memory_locked: bool,
    /// CPU the thread is pinned to.
    pub cpu: Option<u32>,
}

/// Bits of a ready record's `flags`: the scheduling fields are filled in, SCHED_FIFO in effect
/// (priority in `e2e_latency_ns`), memory locked; the pinned CPU + 1 is in `start_latency_ns`.
pub mod ready_flags {
    /// The record reports its scheduling.
    pub const SCHEDULING: u32 = 1 << 0;
    /// SCHED_FIFO in effect.
    pub const FIFO: u32 = 1 << 1;
    /// mlockall succeeded.
    pub const MEMORY_LOCKED: u32 = 1 << 2;
}

impl ReadyRecord {
    /// The ready record of this build for participant `code`.
    pub fn this_build(code: u32) -> Self {
        Self {
            participant: code,
            contract_version: CONTRACT_VERSION,
            layout_hash: layout_hash(),
            pid: std::process::id(),
            scheduling: None,
        }
    }

    /// As a [`TimingRecord`] on the `timing` topic: cycle [`READY_CYCLE`], the layout hash in
    /// `wake_time_ns`, the contract version in `wake_latency_ns`, the pid in `exec_ns`, the
    /// scheduling in `flags` ([`ready_flags`]), `e2e_latency_ns` (priority) and
    /// `start_latency_ns` (pinned CPU + 1).
    pub fn to_timing(self) -> TimingRecord {
        let mut r = TimingRecord {
            cycle: READY_CYCLE,
            wake_time_ns: self.layout_hash,
            wake_latency_ns: u64::from(self.contract_version),
            exec_ns: u64::from(self.pid),
            participant: self.participant,
            ..TimingRecord::default()
        };
        if let Some(s) = self.scheduling {
            r.flags = ready_flags::SCHEDULING;
            if let Some(p) = s.fifo_priority {
                r.flags |= ready_flags::FIFO;
                r.e2e_latency_ns = u64::from(p);
            }
            if s.memory_locked {
                r.flags |= ready_flags::MEMORY_LOCKED;
            }
            r.start_latency_ns = s.cpu.map_or(0, |c| u64::from(c) + 1);
        }
        r
    }

    /// The ready record carried by `r`, if `r` is one.
    pub fn of(r: &TimingRecord) -> Option<Self> {
        let scheduling = (r.flags & ready_flags::SCHEDULING != 0).then(|| Scheduling {
            fifo_priority: (r.flags & ready_flags::FIFO != 0)
                .then(|| u8::try_from(r.e2e_latency_ns).unwrap_or(u8::MAX)),
            memory_locked: r.flags & ready_flags::MEMORY_LOCKED != 0,
            cpu: r
                .start_latency_ns
                .checked_sub(1)
                .and_then(|c| u32::try_from(c).ok()),
        });
        (r.cycle == READY_CYCLE).then(|| Self {
            participant: r.participant,
            contract_version: u32::try_from(r.wake_latency_ns).unwrap_or(u32::MAX),
            layout_hash: r.wake_time_ns,
            pid: u32::try_from(r.exec_ns).unwrap_or(0),
            scheduling,
        })
    }

    /// None if the sender speaks this build's contract, else the sentence that says why not.
    pub fn mismatch(&self) -> Option<String> {
        if self.contract_version != CONTRACT_VERSION {
            Some(format!(
                "speaks contract version {} but this sbw speaks version {CONTRACT_VERSION}",
                self.contract_version
            ))
        } else if self.layout_hash != layout_hash() {
            Some(format!(
                "has sample layout hash {:#018x} but this sbw's is {:#018x} (docs/participants.md, `layout_text`)",
                self.layout_hash,
                layout_hash()
            ))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Test vectors of the FNV reference (Fowler, Noll, Vo): "" and "a".
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn layout_text_names_every_type_and_ends_each_at_its_size() {
        let t = layout_text();
        assert!(t.starts_with("Stamp:32{cycle@0:u64,"), "{t}");
        assert!(t.contains("Tick:424{"), "{t}");
        assert!(t.contains("faults@40:FaultSlot[8]"), "{t}");
        assert_eq!(t.matches(';').count(), 8);
        assert!(t.contains("CrossLink:128{"), "{t}");
    }

    #[test]
    fn the_worked_checksum_example_of_docs_participants_md_holds() {
        let mut s = crate::Sample::new(crate::ActuatorCommand {
            fw_motor_voltage_v: 1.0,
            ecu_state: 1,
            ecu_mode: 1,
            ..Default::default()
        });
        s.seal(3u32, 5, 5, 0);
        assert_eq!(s.stamp.checksum, 0x7166_ee8b);
        // The same bytes through the plain CRC: header (data id, cycle, sequence, source, all
        // little-endian) then the 72 payload bytes.
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&0x5B04u32.to_le_bytes());
        bytes.extend_from_slice(&5u64.to_le_bytes());
        bytes.extend_from_slice(&5u64.to_le_bytes());
        bytes.extend_from_slice(&3u32.to_le_bytes());
        bytes.extend_from_slice(crate::Payload::as_bytes(&s.payload));
        assert_eq!(bytes.len(), 24 + 72);
        assert_eq!(crate::e2e::crc32_autosar(&bytes), 0x7166_ee8b);
    }

    #[test]
    fn ready_record_round_trips_and_names_a_mismatch() {
        let r = ReadyRecord::this_build(7);
        assert_eq!(ReadyRecord::of(&r.to_timing()), Some(r));
        assert_eq!(r.mismatch(), None);
        for scheduling in [
            Scheduling::default(),
            Scheduling {
                fifo_priority: Some(80),
                memory_locked: true,
                cpu: Some(0),
            },
            Scheduling {
                fifo_priority: Some(1),
                memory_locked: false,
                cpu: Some(63),
            },
        ] {
            let with = ReadyRecord {
                scheduling: Some(scheduling),
                ..r
            };
            assert_eq!(ReadyRecord::of(&with.to_timing()), Some(with));
        }
        let old = ReadyRecord {
            contract_version: 0,
            ..r
        };
        assert!(old.mismatch().unwrap().contains("version 0"));
        let other = ReadyRecord {
            layout_hash: 1,
            ..r
        };
        assert!(other.mismatch().unwrap().contains("layout hash"));
        assert_eq!(ReadyRecord::of(&TimingRecord::default()), None);
    }
}
