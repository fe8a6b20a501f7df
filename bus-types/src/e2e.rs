//! End-to-end protection: CRC and the receiver-side check of a sample's stamp.
//!
//! A consumer keeps one [`E2eMonitor`] per topic and calls [`E2eMonitor::check`] with every
//! sample it takes (or with `None` when nothing arrived). The verdict says whether the data can
//! be used; it never panics and never allocates.

use crate::{Payload, Sample};

/// Bytes of the protected header: data id, cycle, sequence, source.
const HEADER_BYTES: usize = 4 + 8 + 8 + 4;
/// Largest payload checksummed in one contiguous buffer (every payload of the bus fits).
const MAX_PAYLOAD_BYTES: usize = 488;

/// CRC-32/AUTOSAR over data id, cycle, sequence, source and payload bytes (little endian, in
/// that order).
///
/// Header and payload are copied into one stack buffer and checksummed in a single call:
/// crc-fast's carry-less-multiply folding needs contiguous 16-byte blocks, and eight
/// checksums per cycle made the table-driven `crc` crate (one update per field) the largest
/// cost of the in-process loop after the plant.
pub fn checksum(data_id: u32, cycle: u64, sequence: u64, source: u32, payload: &[u8]) -> u32 {
    let mut header = [0u8; HEADER_BYTES];
    header[0..4].copy_from_slice(&data_id.to_le_bytes());
    header[4..12].copy_from_slice(&cycle.to_le_bytes());
    header[12..20].copy_from_slice(&sequence.to_le_bytes());
    header[20..24].copy_from_slice(&source.to_le_bytes());
    if payload.len() <= MAX_PAYLOAD_BYTES {
        // Uninitialised: zeroing 512 bytes eight times per cycle showed up in the profile.
        let mut buf = [core::mem::MaybeUninit::<u8>::uninit(); HEADER_BYTES + MAX_PAYLOAD_BYTES];
        let n = HEADER_BYTES + payload.len();
        // SAFETY: both copies stay inside `buf` (n <= its length) and do not overlap their
        // sources; the slice handed on covers exactly the n bytes just written.
        let bytes = unsafe {
            let dst = buf.as_mut_ptr().cast::<u8>();
            core::ptr::copy_nonoverlapping(header.as_ptr(), dst, HEADER_BYTES);
            core::ptr::copy_nonoverlapping(payload.as_ptr(), dst.add(HEADER_BYTES), payload.len());
            core::slice::from_raw_parts(dst.cast_const(), n)
        };
        crc32_autosar(bytes)
    } else {
        let mut d = crc_fast::Digest::new(crc_fast::CrcAlgorithm::Crc32Autosar);
        d.update(&header);
        d.update(payload);
        d.finalize() as u32
    }
}

/// CRC-32/AUTOSAR of `bytes` (check value of "123456789": 0x1697D06A).
pub fn crc32_autosar(bytes: &[u8]) -> u32 {
    crc_fast::checksum(crc_fast::CrcAlgorithm::Crc32Autosar, bytes) as u32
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

    #[test]
    fn crc_is_crc32_autosar_by_check_value_and_by_an_independent_table_implementation() {
        // Check value from the CRC catalogue (AUTOSAR SWS E2E Library, profile 4 CRC).
        assert_eq!(crc32_autosar(b"123456789"), 0x1697_D06A);
        // Byte-wise table implementation of the `crc` crate as the reference, over every
        // length the bus uses and the SIMD block boundaries around them.
        let reference = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);
        let bytes: Vec<u8> = (0..1200u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for len in (0..=MAX_PAYLOAD_BYTES + 40)
            .step_by(7)
            .chain([15, 16, 17, 63, 64, 65, 488, 489])
        {
            let payload = &bytes[3..3 + len];
            let mut d = reference.digest();
            d.update(&0x5B03u32.to_le_bytes());
            d.update(&77u64.to_le_bytes());
            d.update(&78u64.to_le_bytes());
            d.update(&2u32.to_le_bytes());
            d.update(payload);
            assert_eq!(
                checksum(0x5B03, 77, 78, 2, payload),
                d.finalize(),
                "length {len}"
            );
        }
    }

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
