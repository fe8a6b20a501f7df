//! End-to-end protection: CRC and the receiver-side check of a sample's stamp.
//!
//! A consumer keeps one [`E2eMonitor`] per topic and calls [`E2eMonitor::check`] with every
//! sample it takes (or with `None` when nothing arrived). The verdict says whether the data can
//! be used; it never panics and never allocates.

use crate::{Payload, Sample};

// Slice-by-16 tables: about 4x faster than the byte-wise table on 100-byte payloads; the ECU
// checks a CRC every cycle.
const CRC: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_AUTOSAR);

/// CRC-32/AUTOSAR over data id, cycle, sequence, source and payload bytes.
pub fn checksum(data_id: u32, cycle: u64, sequence: u64, source: u32, payload: &[u8]) -> u32 {
    let mut d = CRC.digest();
    d.update(&data_id.to_le_bytes());
    d.update(&cycle.to_le_bytes());
    d.update(&sequence.to_le_bytes());
    d.update(&source.to_le_bytes());
    d.update(payload);
    d.finalize()
}

/// Verdict on one sample (or its absence).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eStatus {
    /// Fresh, in order, intact.
    Ok,
    /// Fresh and intact, but `lost` samples were skipped since the last good one.
    OkSomeLost {
        /// Number of sequence numbers skipped.
        lost: u64,
    },
    /// No sample was available at all.
    NoData,
    /// The sample's cycle is older than expected: nothing new arrived in time.
    Stale {
        /// Expected cycle minus the sample's cycle.
        age_cycles: u64,
    },
    /// Same sequence number as the last accepted sample.
    Repeated,
    /// Sequence number older than the last accepted sample.
    OutOfOrder,
    /// CRC mismatch.
    BadChecksum,
}

impl E2eStatus {
    /// True if the payload may be used.
    pub fn usable(self) -> bool {
        matches!(self, E2eStatus::Ok | E2eStatus::OkSomeLost { .. })
    }
}

/// Receiver-side state for one topic.
#[derive(Debug, Clone, Copy, Default)]
pub struct E2eMonitor {
    last_sequence: Option<u64>,
}

impl E2eMonitor {
    /// A monitor that has seen nothing yet.
    pub const fn new() -> Self {
        Self {
            last_sequence: None,
        }
    }

    /// Checks `sample` against the cycle the consumer expects it to belong to. A sample of a
    /// later cycle than expected is accepted (a faster producer is not an error).
    pub fn check<T: Payload>(
        &mut self,
        sample: Option<&Sample<T>>,
        expected_cycle: u64,
    ) -> E2eStatus {
        let Some(s) = sample else {
            return E2eStatus::NoData;
        };
        if !s.checksum_ok() {
            return E2eStatus::BadChecksum;
        }
        let seq = s.stamp.sequence;
        let lost = match self.last_sequence {
            Some(last) if seq == last => return E2eStatus::Repeated,
            Some(last) if seq < last => return E2eStatus::OutOfOrder,
            Some(last) => seq - last - 1,
            None => 0,
        };
        if s.stamp.cycle < expected_cycle {
            // Accept its sequence so a later fresh sample is not judged "lost" twice.
            self.last_sequence = Some(seq);
            return E2eStatus::Stale {
                age_cycles: expected_cycle - s.stamp.cycle,
            };
        }
        self.last_sequence = Some(seq);
        if lost == 0 {
            E2eStatus::Ok
        } else {
            E2eStatus::OkSomeLost { lost }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ParticipantId, SensorFrame};

    fn sample(cycle: u64, seq: u64) -> Sample<SensorFrame> {
        let mut s = Sample::new(SensorFrame {
            speed_m_s: 27.0,
            ..Default::default()
        });
        s.seal(ParticipantId::Plant, cycle, seq, 0);
        s
    }

    #[test]
    fn classifies_each_failure() {
        let mut m = E2eMonitor::new();
        assert_eq!(m.check::<SensorFrame>(None, 0), E2eStatus::NoData);
        assert_eq!(m.check(Some(&sample(0, 0)), 0), E2eStatus::Ok);
        assert_eq!(m.check(Some(&sample(1, 1)), 1), E2eStatus::Ok);
        assert_eq!(m.check(Some(&sample(1, 1)), 2), E2eStatus::Repeated);
        assert_eq!(m.check(Some(&sample(0, 0)), 2), E2eStatus::OutOfOrder);
        assert_eq!(
            m.check(Some(&sample(4, 4)), 4),
            E2eStatus::OkSomeLost { lost: 2 }
        );
        assert_eq!(
            m.check(Some(&sample(3, 5)), 5),
            E2eStatus::Stale { age_cycles: 2 }
        );
        let mut bad = sample(6, 6);
        bad.payload.speed_m_s = 1.0;
        assert_eq!(m.check(Some(&bad), 6), E2eStatus::BadChecksum);
        assert_eq!(m.check(Some(&sample(6, 6)), 6), E2eStatus::Ok);
    }

    /// The CRC detects corruption: a million random multi-bit corruptions, none accepted.
    #[test]
    fn checksum_detects_a_million_random_corruptions() {
        let base = sample(12345, 678);
        // xorshift64*: deterministic, dependency-free
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            x.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        let n = core::mem::size_of::<SensorFrame>();
        let mut undetected = 0u32;
        for _ in 0..1_000_000 {
            let mut c = base;
            let flips = 1 + (next() % 4) as usize;
            for _ in 0..flips {
                let r = next();
                let byte = (r % n as u64) as usize;
                let bit = ((r >> 32) % 8) as u8;
                c.payload.as_bytes_mut()[byte] ^= 1 << bit;
            }
            if c.payload.as_bytes() != base.payload.as_bytes() && c.checksum_ok() {
                undetected += 1;
            }
        }
        // CRC-32 detects every burst/flip pattern of up to 4 bits in this message length.
        assert_eq!(undetected, 0);
    }
}
