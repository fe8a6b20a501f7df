//! Mechanism 1, partner alive / timeout: the E2E check of the partner's cross-link (CRC,
//! cycle exactly as expected, sequence advancing, sane content) and the count of consecutive
//! cycles without a fresh one. A killed partner sends nothing, a frozen one nothing new (or
//! its last sample again): both are misses, and `timeout` consecutive misses lose the partner.

use bus_types::{ChannelRole, CrossLinkSample};

/// Verdict on one partner sample (or its absence).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkVerdict {
    /// New, intact, of the expected cycle.
    Fresh,
    /// The very sample accepted before (a follower reads the master's cross-link of k in
    /// phase 2 of cycle k and again as "k-1" in phase 1 of k+1): usable, but not news.
    AlreadySeen,
    /// Nothing arrived.
    NoData,
    /// CRC mismatch.
    BadChecksum,
    /// Not of the expected cycle (older: stale; newer: impossible for an honest partner).
    WrongCycle,
    /// Sequence number not advancing.
    Repeated,
    /// Intact, but nonsense: unknown role code or a non-finite value.
    BadContent,
}

impl LinkVerdict {
    /// True if the payload may be read.
    pub fn usable(self) -> bool {
        matches!(self, LinkVerdict::Fresh | LinkVerdict::AlreadySeen)
    }
    /// True for a sample that arrived but is corrupt or meaningless (babbling evidence).
    pub fn garbage(self) -> bool {
        matches!(self, LinkVerdict::BadChecksum | LinkVerdict::BadContent)
    }
}

/// Partner alive monitor.
#[derive(Debug, Clone, Copy)]
pub struct PartnerAlive {
    timeout: u32,
    last: Option<(u64, u64, u32)>,
    misses: u32,
    fresh_this_cycle: bool,
}

impl PartnerAlive {
    /// Loses the partner after `timeout_cycles` consecutive missed cycles.
    pub fn new(timeout_cycles: u32) -> Self {
        Self {
            timeout: timeout_cycles,
            last: None,
            misses: 0,
            fresh_this_cycle: false,
        }
    }

    /// Checks a sample that should belong to `expected_cycle`.
    pub fn check(&mut self, s: Option<&CrossLinkSample>, expected_cycle: u64) -> LinkVerdict {
        let Some(s) = s else {
            return LinkVerdict::NoData;
        };
        if !s.checksum_ok() {
            return LinkVerdict::BadChecksum;
        }
        let key = (s.stamp.cycle, s.stamp.sequence, s.stamp.checksum);
        if self.last == Some(key) {
            return if s.stamp.cycle == expected_cycle {
                LinkVerdict::AlreadySeen
            } else {
                LinkVerdict::Repeated
            };
        }
        if let Some((_, seq, _)) = self.last {
            if s.stamp.sequence <= seq {
                return LinkVerdict::Repeated;
            }
        }
        if s.stamp.cycle != expected_cycle {
            return LinkVerdict::WrongCycle;
        }
        if !content_ok(s) {
            return LinkVerdict::BadContent;
        }
        self.last = Some(key);
        self.fresh_this_cycle = true;
        LinkVerdict::Fresh
    }

    /// Closes a cycle: `alive` says whether the cycle counts as heard from the partner.
    /// Returns true while the partner is lost (`timeout` consecutive dead cycles).
    pub fn end_cycle(&mut self, alive: bool) -> bool {
        self.misses = if alive {
            0
        } else {
            self.misses.saturating_add(1)
        };
        self.fresh_this_cycle = false;
        self.lost()
    }

    /// A fresh sample was accepted since the last `end_cycle`.
    pub fn fresh_this_cycle(&self) -> bool {
        self.fresh_this_cycle
    }

    /// Consecutive dead cycles so far.
    pub fn misses(&self) -> u32 {
        self.misses
    }

    /// True while the partner is lost.
    pub fn lost(&self) -> bool {
        self.misses >= self.timeout
    }
}

fn content_ok(s: &CrossLinkSample) -> bool {
    let p = &s.payload;
    ChannelRole::try_from(p.role).is_ok()
        && [
            p.steer_wheel_angle_rad,
            p.steer_wheel_rate_rad_s,
            p.column_torque_nm,
            p.road_wheel_angle_rad,
            p.road_wheel_rate_rad_s,
            p.yaw_rate_rad_s,
            p.lateral_accel_m_s2,
            p.speed_m_s,
            p.fw_voltage_computed_v,
            p.fw_voltage_applied_v,
            p.sw_voltage_computed_v,
        ]
        .iter()
        .all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{CrossLink, ParticipantId, Sample};

    fn link(cycle: u64, seq: u64) -> CrossLinkSample {
        let mut s = Sample::new(CrossLink {
            role: ChannelRole::Master.code(),
            ..Default::default()
        });
        s.seal(ParticipantId::Ecu, cycle, seq, 0);
        s
    }

    #[test]
    fn verdicts() {
        let mut a = PartnerAlive::new(3);
        assert_eq!(a.check(None, 0), LinkVerdict::NoData);
        let s0 = link(0, 0);
        assert_eq!(a.check(Some(&s0), 0), LinkVerdict::Fresh);
        assert_eq!(a.check(Some(&s0), 0), LinkVerdict::AlreadySeen);
        // frozen partner: the same sample offered for the next cycle
        assert_eq!(a.check(Some(&s0), 1), LinkVerdict::Repeated);
        assert_eq!(a.check(Some(&link(0, 1)), 1), LinkVerdict::WrongCycle);
        let mut bad = link(2, 2);
        bad.payload.yaw_rate_rad_s = 1.0;
        assert_eq!(a.check(Some(&bad), 2), LinkVerdict::BadChecksum);
        let mut nonsense = link(2, 2);
        nonsense.payload.role = 77;
        nonsense.seal(ParticipantId::Ecu, 2, 2, 0);
        assert_eq!(a.check(Some(&nonsense), 2), LinkVerdict::BadContent);
        assert_eq!(a.check(Some(&link(2, 1)), 2), LinkVerdict::Fresh);
        assert_eq!(a.check(Some(&link(3, 1)), 3), LinkVerdict::Repeated);
    }

    #[test]
    fn loses_the_partner_after_exactly_timeout_dead_cycles() {
        let mut a = PartnerAlive::new(3);
        for k in 0..10u64 {
            assert_eq!(a.check(Some(&link(k, k)), k), LinkVerdict::Fresh);
            assert!(!a.end_cycle(a.fresh_this_cycle()));
        }
        // killed after cycle 9: cycles 10, 11 missed, lost at the third
        assert!(!a.end_cycle(a.fresh_this_cycle()));
        assert!(!a.end_cycle(false));
        assert!(a.end_cycle(false));
        // one late sample in between restarts the count
        let mut b = PartnerAlive::new(3);
        b.end_cycle(false);
        b.end_cycle(false);
        b.end_cycle(true);
        assert!(!b.end_cycle(false) && b.misses() == 1);
    }
}
