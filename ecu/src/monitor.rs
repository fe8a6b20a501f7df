//! Input monitoring: the E2E check of every received sensor sample and the plausibility of each
//! signal, summarised in the `monitor_flags` bit set published in every `ActuatorCommand`.
//!
//! Frame level (bits 0-7): the stamp is checked by `bus_types::e2e::E2eMonitor` against the
//! cycle the ECU expects (the tick's cycle): no data, stale, some lost, repeated, out of order,
//! bad checksum; and the publisher must be the plant. A frame that is not usable is not read.
//!
//! Signal level, for a usable frame (bit 8 + channel: the sensor reports itself invalid in
//! `valid_mask`; bit 19 + channel: implausible): a value is implausible if it is not finite, if
//! |x| exceeds its range, or if it moved more than `max_rate * dt + jump_margin` since the last
//! received value of that channel (`dt` from the stamps' cycles). The rate check compares with
//! the previous *received* value, so a spike is flagged on the way up and on the way down,
//! while a persistent step (a bias) is flagged once and then accepted: a rate check cannot tell
//! a bias from the truth. Bit 30 is the model cross-check of the yaw rate (`observer`), which
//! catches a stuck, drifting or biased gyro that passes range and rate checks.

use crate::config::{ChannelLimits, MonitorConfig};
use bus_types::e2e::{E2eMonitor, E2eStatus};
use bus_types::faults::SensorChannel;
use bus_types::{ParticipantId, SensorFrame, SensorSample};

/// `monitor_flags` bits.
pub mod flags {
    /// No sample arrived this cycle.
    pub const NO_DATA: u32 = 1 << 0;
    /// The sample belongs to an older cycle than expected.
    pub const STALE: u32 = 1 << 1;
    /// Sequence numbers were skipped since the last accepted sample (the sample is used).
    pub const SOME_LOST: u32 = 1 << 2;
    /// The same sample again.
    pub const REPEATED: u32 = 1 << 3;
    /// Sequence number older than the last accepted one.
    pub const OUT_OF_ORDER: u32 = 1 << 4;
    /// CRC mismatch.
    pub const BAD_CHECKSUM: u32 = 1 << 5;
    /// Publisher is not the plant.
    pub const WRONG_SOURCE: u32 = 1 << 6;
    /// The frame was not used this cycle (any of the above except SOME_LOST).
    pub const FRAME_REJECTED: u32 = 1 << 7;
    /// The yaw rate disagrees with the nominal bicycle model for too long (`observer::YawCrossCheck`).
    pub const YAW_MODEL_MISMATCH: u32 = 1 << 30;
    /// First bit of "channel reports itself invalid" (bit = this + channel code).
    pub const REPORTED_INVALID_BASE: u32 = 8;
    /// First bit of "channel implausible" (bit = this + channel code).
    pub const IMPLAUSIBLE_BASE: u32 = 19;

    /// Bit for channel `ch` reporting itself invalid.
    pub const fn reported_invalid(ch: bus_types::faults::SensorChannel) -> u32 {
        1 << (REPORTED_INVALID_BASE + ch as u32)
    }
    /// Bit for channel `ch` being implausible.
    pub const fn implausible(ch: bus_types::faults::SensorChannel) -> u32 {
        1 << (IMPLAUSIBLE_BASE + ch as u32)
    }
}

/// Number of sensor channels.
pub const CHANNELS: usize = 11;

/// Value of channel `i` (SensorChannel code order) in a frame.
pub fn channel_value(f: &SensorFrame, i: usize) -> f64 {
    match i {
        0 => f.steer_wheel_angle_rad,
        1 => f.steer_wheel_rate_rad_s,
        2 => f.column_torque_nm,
        3 => f.road_wheel_angle_rad,
        4 => f.road_wheel_rate_rad_s,
        5 => f.yaw_rate_rad_s,
        6 => f.lateral_accel_m_s2,
        7 => f.speed_m_s,
        8 => f.aligning_torque_nm,
        9 => f.sw_motor_current_a,
        _ => f.fw_motor_current_a,
    }
}

/// Sets channel `i` (SensorChannel code order) of a frame.
pub fn set_channel_value(f: &mut SensorFrame, i: usize, v: f64) {
    let slot = match i {
        0 => &mut f.steer_wheel_angle_rad,
        1 => &mut f.steer_wheel_rate_rad_s,
        2 => &mut f.column_torque_nm,
        3 => &mut f.road_wheel_angle_rad,
        4 => &mut f.road_wheel_rate_rad_s,
        5 => &mut f.yaw_rate_rad_s,
        6 => &mut f.lateral_accel_m_s2,
        7 => &mut f.speed_m_s,
        8 => &mut f.aligning_torque_nm,
        9 => &mut f.sw_motor_current_a,
        _ => &mut f.fw_motor_current_a,
    };
    *slot = v;
}

/// Result of inspecting one cycle's input.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Inspection {
    /// Bits of [`flags`].
    pub flags: u32,
    /// True if the frame may be read.
    pub frame_usable: bool,
    /// Bit i set = channel i usable (frame usable, reported valid, plausible).
    pub channels_ok: u32,
}

impl Inspection {
    /// True if `ch` is usable this cycle.
    pub fn ok(&self, ch: SensorChannel) -> bool {
        self.channels_ok & ch.bit() != 0
    }
}

/// The input monitor (one per ECU).
#[derive(Debug, Clone, Copy)]
pub struct InputMonitor {
    e2e: E2eMonitor,
    limits: [ChannelLimits; CHANNELS],
    previous: [f64; CHANNELS],
    previous_cycle: [u64; CHANNELS],
    has_previous: u32,
}

impl InputMonitor {
    /// From the limits.
    pub fn new(c: &MonitorConfig) -> Self {
        Self {
            e2e: E2eMonitor::new(),
            limits: c.as_array(),
            previous: [0.0; CHANNELS],
            previous_cycle: [0; CHANNELS],
            has_previous: 0,
        }
    }

    /// Inspects the sample received in cycle `cycle` (period `period_s`).
    pub fn inspect(
        &mut self,
        sample: Option<&SensorSample>,
        cycle: u64,
        period_s: f64,
    ) -> Inspection {
        let status = self.e2e.check(sample, cycle);
        let mut fl = match status {
            E2eStatus::Ok => 0,
            E2eStatus::OkSomeLost { .. } => flags::SOME_LOST,
            E2eStatus::NoData => flags::NO_DATA,
            E2eStatus::Stale { .. } => flags::STALE,
            E2eStatus::Repeated => flags::REPEATED,
            E2eStatus::OutOfOrder => flags::OUT_OF_ORDER,
            E2eStatus::BadChecksum => flags::BAD_CHECKSUM,
        };
        let mut usable = status.usable();
        let s = match sample {
            Some(s) if usable => s,
            _ => {
                return Inspection {
                    flags: fl | flags::FRAME_REJECTED,
                    frame_usable: false,
                    channels_ok: 0,
                };
            }
        };
        if s.stamp.source != ParticipantId::Plant.code() {
            fl |= flags::WRONG_SOURCE | flags::FRAME_REJECTED;
            usable = false;
        }
        if !usable {
            return Inspection {
                flags: fl,
                frame_usable: false,
                channels_ok: 0,
            };
        }
        let frame = &s.payload;
        let sample_cycle = s.stamp.cycle;
        let mut ok = 0u32;
        for i in 0..CHANNELS {
            let bit = 1u32 << i;
            if frame.valid_mask & bit == 0 {
                fl |= 1 << (flags::REPORTED_INVALID_BASE + i as u32);
                continue;
            }
            let x = channel_value(frame, i);
            let lim = &self.limits[i];
            let mut plausible = x.is_finite() && x.abs() <= lim.max_abs;
            if x.is_finite() {
                if self.has_previous & bit != 0 {
                    let cycles = sample_cycle.saturating_sub(self.previous_cycle[i]).max(1);
                    let allowed = lim.max_rate_per_s * cycles as f64 * period_s + lim.jump_margin;
                    if (x - self.previous[i]).abs() > allowed {
                        plausible = false;
                    }
                }
                self.previous[i] = x;
                self.previous_cycle[i] = sample_cycle;
                self.has_previous |= bit;
            }
            if plausible {
                ok |= bit;
            } else {
                fl |= 1 << (flags::IMPLAUSIBLE_BASE + i as u32);
            }
        }
        Inspection {
            flags: fl,
            frame_usable: true,
            channels_ok: ok,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::Sample;

    fn frame() -> SensorFrame {
        SensorFrame {
            speed_m_s: 27.0,
            valid_mask: SensorChannel::ALL_VALID,
            ..Default::default()
        }
    }

    fn sealed(f: SensorFrame, cycle: u64) -> SensorSample {
        let mut s = Sample::new(f);
        s.seal(ParticipantId::Plant, cycle, cycle, 0);
        s
    }

    #[test]
    fn flags_each_frame_failure() {
        let mut m = InputMonitor::new(&MonitorConfig::default());
        let i = m.inspect(Some(&sealed(frame(), 0)), 0, 1e-3);
        assert!(i.frame_usable && i.flags == 0 && i.channels_ok == SensorChannel::ALL_VALID);
        assert_eq!(
            m.inspect(None, 1, 1e-3).flags,
            flags::NO_DATA | flags::FRAME_REJECTED
        );
        let s1 = sealed(frame(), 1);
        assert!(m.inspect(Some(&s1), 1, 1e-3).frame_usable);
        assert_eq!(
            m.inspect(Some(&s1), 2, 1e-3).flags,
            flags::REPEATED | flags::FRAME_REJECTED
        );
        let mut bad = sealed(frame(), 2);
        bad.payload.yaw_rate_rad_s = 0.3;
        assert_eq!(
            m.inspect(Some(&bad), 2, 1e-3).flags,
            flags::BAD_CHECKSUM | flags::FRAME_REJECTED
        );
        let late = sealed(frame(), 3);
        let i = m.inspect(Some(&late), 4, 1e-3);
        assert_eq!(i.flags, flags::STALE | flags::FRAME_REJECTED);
        let i = m.inspect(Some(&sealed(frame(), 6)), 6, 1e-3);
        assert_eq!(i.flags, flags::SOME_LOST);
        assert!(i.frame_usable);
        assert_eq!(
            m.inspect(Some(&sealed(frame(), 5)), 7, 1e-3).flags & flags::OUT_OF_ORDER,
            flags::OUT_OF_ORDER
        );
        let mut foreign = Sample::new(frame());
        foreign.seal(ParticipantId::Driver, 8, 7, 0);
        assert_eq!(
            m.inspect(Some(&foreign), 8, 1e-3).flags,
            flags::WRONG_SOURCE | flags::FRAME_REJECTED
        );
    }

    #[test]
    fn flags_invalid_out_of_range_and_spiking_signals() {
        let mut m = InputMonitor::new(&MonitorConfig::default());
        m.inspect(Some(&sealed(frame(), 0)), 0, 1e-3);
        let mut f = frame();
        f.valid_mask &= !SensorChannel::YawRate.bit();
        f.road_wheel_angle_rad = 3.0; // outside +/-0.7 rad
        let i = m.inspect(Some(&sealed(f, 1)), 1, 1e-3);
        assert!(!i.ok(SensorChannel::YawRate) && !i.ok(SensorChannel::RoadWheelAngle));
        assert!(i.flags & flags::reported_invalid(SensorChannel::YawRate) != 0);
        assert!(i.flags & flags::implausible(SensorChannel::RoadWheelAngle) != 0);
        assert!(i.ok(SensorChannel::Speed));
        // A 0.5 rad/s yaw-rate spike for one cycle: flagged up and down, then fine.
        let mut f = frame();
        f.yaw_rate_rad_s = 0.5;
        assert!(!m
            .inspect(Some(&sealed(f, 2)), 2, 1e-3)
            .ok(SensorChannel::YawRate));
        assert!(!m
            .inspect(Some(&sealed(frame(), 3)), 3, 1e-3)
            .ok(SensorChannel::YawRate));
        assert!(m
            .inspect(Some(&sealed(frame(), 4)), 4, 1e-3)
            .ok(SensorChannel::YawRate));
        let mut f = frame();
        f.lateral_accel_m_s2 = f64::NAN;
        assert!(!m
            .inspect(Some(&sealed(f, 5)), 5, 1e-3)
            .ok(SensorChannel::LateralAccel));
    }
}
