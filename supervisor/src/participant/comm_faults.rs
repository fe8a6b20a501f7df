//! Communication faults, applied between a producer and its consumer.
//!
//! [`CommFaultLayer`] sits in the bus adapter on the plant side (outgoing sensor frames,
//! incoming actuator and driver commands) and at the same place in the in-process mode. It
//! reads the active faults of the cycle from the [`Tick`] and turns the sample that was sent
//! into the samples that arrive: none (loss), a late one (delay), an old one (repeat), a
//! corrupted one (sequence counter, checksum, payload bits) or several (babbling). Neither the
//! producer nor the consumer is changed, so a user's own ECU meets the same faults, and its E2E
//! checks ([`bus_types::e2e::E2eMonitor`]) are what finds them.
//!
//! Pure and fixed-size: no allocation, no clock, no I/O; randomised effects (bit positions,
//! checksum corruption) are a hash of the fault's seed and the cycle, so every mode gets the
//! same bits. If several faults act on one topic in a cycle they combine in a fixed order:
//! delay, loss, repeat, then sequence / checksum / bit corruption, then babbling.

use bus_types::faults::{FaultKind, Topic};
use bus_types::{FaultSlot, Payload, Sample, Tick};

/// Longest delay a [`FaultKind::MessageDelay`] can impose \[cycles\] (ring-buffer length).
pub const MAX_DELAY_CYCLES: usize = 32;

/// Most samples delivered in one cycle (the sample plus up to `MAX_DELIVERY - 1` babbled copies).
pub const MAX_DELIVERY: usize = 4;

/// The samples that arrive at the consumer in one cycle, oldest first (fixed capacity).
#[derive(Debug, Clone, Copy)]
pub struct Delivery<T: Payload> {
    samples: [Sample<T>; MAX_DELIVERY],
    len: usize,
}

impl<T: Payload> Default for Delivery<T> {
    fn default() -> Self {
        Self {
            samples: [Sample::default(); MAX_DELIVERY],
            len: 0,
        }
    }
}

impl<T: Payload> Delivery<T> {
    fn push(&mut self, s: Sample<T>) {
        if self.len < MAX_DELIVERY {
            self.samples[self.len] = s;
            self.len += 1;
        }
    }

    /// The delivered samples, in arrival order.
    pub fn as_slice(&self) -> &[Sample<T>] {
        &self.samples[..self.len]
    }

    /// What a consumer that keeps only the newest sample (iceoryx2 buffer size 1) ends up with.
    pub fn newest(&self) -> Option<&Sample<T>> {
        self.as_slice().last()
    }

    /// Number of samples delivered.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing arrives this cycle.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Per-topic state of the communication fault layer.
#[derive(Debug, Clone, Copy)]
pub struct CommFaultLayer<T: Payload> {
    /// Samples sent, indexed by `cycle % MAX_DELAY_CYCLES`, with the cycle they were sent in.
    ring: [(u64, Option<Sample<T>>); MAX_DELAY_CYCLES],
    /// The last sample delivered (what a repeat fault delivers again).
    last_delivered: Option<Sample<T>>,
    /// (start cycle, frozen counter) of the sequence-corruption fault in progress.
    frozen_sequence: Option<(u64, u64)>,
}

impl<T: Payload> Default for CommFaultLayer<T> {
    fn default() -> Self {
        Self::new()
    }
}

use bus_types::faults::splitmix64 as mix;

impl<T: Payload> CommFaultLayer<T> {
    /// A layer that has seen nothing.
    pub fn new() -> Self {
        Self {
            ring: [(u64::MAX, None); MAX_DELAY_CYCLES],
            last_delivered: None,
            frozen_sequence: None,
        }
    }

    /// Turns the sample `sent` in this cycle (None = the producer sent nothing) into what the
    /// consumer receives, given the faults of `tick` that target `topic`.
    pub fn apply(&mut self, tick: &Tick, topic: Topic, sent: Option<&Sample<T>>) -> Delivery<T> {
        self.apply_channel(tick, topic, 0, sent)
    }

    /// [`Self::apply`] for the link of redundant channel `channel` (0 = A or the only one,
    /// 1 = B): only the faults whose slot names that channel act on it.
    pub fn apply_channel(
        &mut self,
        tick: &Tick,
        topic: Topic,
        channel: u32,
        sent: Option<&Sample<T>>,
    ) -> Delivery<T> {
        let k = tick.cycle;
        self.ring[(k % MAX_DELAY_CYCLES as u64) as usize] = (k, sent.copied());

        let mut mine = [FaultSlot::default(); bus_types::MAX_ACTIVE_FAULTS];
        let mut n = 0;
        for s in tick.faults() {
            if s.target == topic.code()
                && s.channel == channel
                && FaultKind::try_from(s.kind).is_ok_and(FaultKind::is_communication)
            {
                mine[n] = *s;
                n += 1;
            }
        }
        let mine = &mine[..n];
        let mut out = Delivery::default();
        if mine.is_empty() {
            self.frozen_sequence = None;
            if let Some(s) = sent {
                out.push(*s);
                self.last_delivered = Some(*s);
            }
            return out;
        }
        let find = |kind: FaultKind| mine.iter().find(|s| s.kind == kind.code());

        // 1. Delay: deliver what was sent `d` cycles ago, but only samples sent while the delay
        //    was already active (older ones were delivered on time).
        let mut candidate = sent.copied();
        if let Some(f) = find(FaultKind::MessageDelay) {
            let d = (f.param0.max(0.0) as u64).clamp(1, MAX_DELAY_CYCLES as u64 - 1);
            candidate = match k.checked_sub(d) {
                Some(src) if src >= f.start_cycle => {
                    let (c, s) = self.ring[(src % MAX_DELAY_CYCLES as u64) as usize];
                    if c == src {
                        s
                    } else {
                        None
                    }
                }
                _ => None,
            };
        }
        // 2. Loss.
        if find(FaultKind::MessageLoss).is_some() {
            candidate = None;
        }
        // 3. Repeat: the previous delivery again, instead of the new sample.
        if find(FaultKind::MessageRepeat).is_some() {
            candidate = self.last_delivered;
        }
        let Some(mut s) = candidate else {
            return out;
        };
        // 4a. Sequence corruption: counter frozen at (counter at onset + offset), re-sealed so
        //     that only the counter check can find it.
        if let Some(f) = find(FaultKind::SequenceCorruption) {
            let base = match self.frozen_sequence {
                Some((start, v)) if start == f.start_cycle => v,
                _ => {
                    let v = s.stamp.sequence.wrapping_add_signed(f.param0 as i64);
                    self.frozen_sequence = Some((f.start_cycle, v));
                    v
                }
            };
            s.stamp.sequence = base;
            s.stamp.checksum = s.compute_checksum();
        } else {
            self.frozen_sequence = None;
        }
        // 4b. Checksum corruption: a non-zero pattern, different every cycle.
        if let Some(f) = find(FaultKind::ChecksumCorruption) {
            let pattern = (mix(f.seed ^ mix(k)) as u32) | 1;
            s.stamp.checksum ^= pattern;
        }
        // 4c. Payload bit flips: param0 distinct bits, positions from (seed, cycle, i).
        if let Some(f) = find(FaultKind::BitFlip) {
            let bytes = s.payload.as_bytes_mut();
            let nbits = (bytes.len() * 8) as u64;
            let flips = (f.param0.max(1.0) as usize).min(64).min(nbits as usize);
            let mut chosen = [u64::MAX; 64];
            let mut h = mix(f.seed ^ mix(k ^ 0xB17F_11B5));
            for i in 0..flips {
                let mut bit;
                loop {
                    h = mix(h);
                    bit = h % nbits;
                    if !chosen[..i].contains(&bit) {
                        break;
                    }
                }
                chosen[i] = bit;
                bytes[(bit / 8) as usize] ^= 1 << (bit % 8);
            }
        }
        out.push(s);
        // 5. Babbling: extra identical copies in the same cycle.
        if let Some(f) = find(FaultKind::Babbling) {
            let copies = (f.param0.max(1.0) as usize).min(MAX_DELIVERY - 1);
            for _ in 0..copies {
                out.push(s);
            }
        }
        self.last_delivered = Some(s);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::e2e::{E2eMonitor, E2eStatus};
    use bus_types::{ParticipantId, SensorFrame};

    fn tick(cycle: u64, faults: &[FaultSlot]) -> Tick {
        let mut t = Tick::step(cycle, 1_000_000);
        for (i, f) in faults.iter().enumerate() {
            t.faults[i] = *f;
        }
        t.active_faults = faults.len() as u32;
        t
    }

    fn slot(kind: FaultKind, topic: Topic, start_cycle: u64, param0: f64) -> FaultSlot {
        FaultSlot {
            kind: kind.code(),
            target: topic.code(),
            start_cycle,
            param0,
            seed: 42,
            ..Default::default()
        }
    }

    fn sent(cycle: u64) -> Sample<SensorFrame> {
        let mut s = Sample::new(SensorFrame {
            yaw_rate_rad_s: 0.01 * cycle as f64,
            speed_m_s: 27.8,
            valid_mask: bus_types::faults::SensorChannel::ALL_VALID,
            ..Default::default()
        });
        s.seal(ParticipantId::Plant, cycle, cycle, 0);
        s
    }

    /// Runs 20 cycles with `fault` active in cycles 10..15 and returns the newest-sample
    /// verdict of an E2E monitor at the consumer for every cycle, plus every delivered sample's
    /// verdict when the consumer drains all of them.
    fn run(fault: FaultSlot) -> (Vec<E2eStatus>, Vec<Vec<E2eStatus>>) {
        let mut layer = CommFaultLayer::<SensorFrame>::new();
        let mut newest_mon = E2eMonitor::new();
        let mut drain_mon = E2eMonitor::new();
        let (mut newest, mut drained) = (Vec::new(), Vec::new());
        for k in 0..20 {
            let active = (10..15).contains(&k);
            let t = if active {
                tick(k, &[fault])
            } else {
                tick(k, &[])
            };
            let d = layer.apply(&t, Topic::Sensors, Some(&sent(k)));
            newest.push(newest_mon.check(d.newest(), k));
            drained.push(
                d.as_slice()
                    .iter()
                    .map(|s| drain_mon.check(Some(s), k))
                    .collect(),
            );
        }
        (newest, drained)
    }

    fn all_ok(v: &[E2eStatus]) -> bool {
        v.iter().all(|s| *s == E2eStatus::Ok)
    }

    #[test]
    fn no_fault_delivers_the_sample_unchanged() {
        let mut layer = CommFaultLayer::<SensorFrame>::new();
        for k in 0..5 {
            let s = sent(k);
            let d = layer.apply(&tick(k, &[]), Topic::Sensors, Some(&s));
            assert_eq!(d.as_slice(), &[s]);
        }
        // A fault on another topic leaves this one alone.
        let s = sent(5);
        let d = layer.apply(
            &tick(5, &[slot(FaultKind::MessageLoss, Topic::Actuators, 0, 0.0)]),
            Topic::Sensors,
            Some(&s),
        );
        assert_eq!(d.as_slice(), &[s]);
    }

    #[test]
    fn message_loss_is_seen_as_no_data_then_lost_count() {
        let (newest, _) = run(slot(FaultKind::MessageLoss, Topic::Sensors, 10, 0.0));
        assert!(all_ok(&newest[..10]));
        assert!(newest[10..15].iter().all(|s| *s == E2eStatus::NoData));
        assert_eq!(newest[15], E2eStatus::OkSomeLost { lost: 5 });
        assert!(all_ok(&newest[16..]));
    }

    #[test]
    fn message_delay_is_seen_as_gap_then_stale_by_the_delay() {
        let d = 3;
        let (newest, _) = run(slot(FaultKind::MessageDelay, Topic::Sensors, 10, d as f64));
        assert!(all_ok(&newest[..10]));
        // Samples sent from cycle 10 on arrive 3 cycles late: a 3-cycle gap, then stale data.
        assert!(newest[10..13].iter().all(|s| *s == E2eStatus::NoData));
        assert_eq!(newest[13], E2eStatus::Stale { age_cycles: d });
        assert_eq!(newest[14], E2eStatus::Stale { age_cycles: d });
        // After the fault the in-flight samples are overtaken by the fresh one.
        assert_eq!(newest[15], E2eStatus::OkSomeLost { lost: 3 });
    }

    #[test]
    fn message_delay_delivers_the_exact_sample_of_k_minus_d() {
        let mut layer = CommFaultLayer::<SensorFrame>::new();
        let f = slot(FaultKind::MessageDelay, Topic::Sensors, 0, 7.0);
        for k in 0..40 {
            let d = layer.apply(&tick(k, &[f]), Topic::Sensors, Some(&sent(k)));
            if k >= 7 {
                assert_eq!(d.as_slice(), &[sent(k - 7)]);
            } else {
                assert!(d.is_empty());
            }
        }
    }

    #[test]
    fn message_repeat_is_seen_as_repeated() {
        let (newest, _) = run(slot(FaultKind::MessageRepeat, Topic::Sensors, 10, 0.0));
        assert!(all_ok(&newest[..10]));
        assert!(newest[10..15].iter().all(|s| *s == E2eStatus::Repeated));
        assert_eq!(newest[15], E2eStatus::OkSomeLost { lost: 5 });
    }

    #[test]
    fn sequence_corruption_passes_the_crc_but_not_the_counter_check() {
        let f = slot(FaultKind::SequenceCorruption, Topic::Sensors, 10, -1.0);
        let mut layer = CommFaultLayer::<SensorFrame>::new();
        let t = tick(10, &[f]);
        let d = layer.apply(&t, Topic::Sensors, Some(&sent(10)));
        assert!(d.as_slice()[0].checksum_ok(), "re-sealed");
        assert_eq!(d.as_slice()[0].stamp.sequence, 9);

        let (newest, _) = run(f);
        assert!(all_ok(&newest[..10]));
        assert!(
            newest[10..15].iter().all(|s| *s == E2eStatus::Repeated),
            "{newest:?}"
        );
        assert_eq!(newest[15], E2eStatus::OkSomeLost { lost: 5 });
        // A backward jump beyond the last counter is out of order.
        let (newest, _) = run(slot(
            FaultKind::SequenceCorruption,
            Topic::Sensors,
            10,
            -5.0,
        ));
        assert!(
            newest[10..15].iter().all(|s| *s == E2eStatus::OutOfOrder),
            "{newest:?}"
        );
    }

    #[test]
    fn checksum_corruption_is_seen_as_bad_checksum() {
        let (newest, _) = run(slot(FaultKind::ChecksumCorruption, Topic::Sensors, 10, 0.0));
        assert!(all_ok(&newest[..10]));
        assert!(newest[10..15].iter().all(|s| *s == E2eStatus::BadChecksum));
        assert_eq!(newest[15], E2eStatus::OkSomeLost { lost: 5 });
    }

    #[test]
    fn bit_flips_change_exactly_n_bits_and_fail_the_crc() {
        for flips in [1u32, 2, 3, 17, 64] {
            let f = slot(FaultKind::BitFlip, Topic::Sensors, 10, f64::from(flips));
            let mut layer = CommFaultLayer::<SensorFrame>::new();
            let s = sent(12);
            let d = layer.apply(&tick(12, &[f]), Topic::Sensors, Some(&s));
            let got = d.as_slice()[0];
            let changed: u32 = got
                .payload
                .as_bytes()
                .iter()
                .zip(s.payload.as_bytes())
                .map(|(a, b)| (a ^ b).count_ones())
                .sum();
            assert_eq!(changed, flips);
            assert_eq!(got.stamp, s.stamp, "stamp left as sent");
            // Same seed and cycle => same bits.
            let mut again = CommFaultLayer::<SensorFrame>::new();
            let d2 = again.apply(&tick(12, &[f]), Topic::Sensors, Some(&s));
            assert_eq!(d2.as_slice()[0].payload.as_bytes(), got.payload.as_bytes());
        }
        let (newest, _) = run(slot(FaultKind::BitFlip, Topic::Sensors, 10, 1.0));
        assert!(all_ok(&newest[..10]));
        assert!(newest[10..15].iter().all(|s| *s == E2eStatus::BadChecksum));
    }

    #[test]
    fn babbling_delivers_copies_that_a_draining_consumer_sees_as_repeated() {
        let (newest, drained) = run(slot(FaultKind::Babbling, Topic::Sensors, 10, 2.0));
        // A newest-only consumer is immune to identical copies ...
        assert!(all_ok(&newest));
        // ... a consumer that drains its queue sees each extra copy as a repeat.
        for d in &drained[10..15] {
            assert_eq!(
                d,
                &vec![E2eStatus::Ok, E2eStatus::Repeated, E2eStatus::Repeated]
            );
        }
        assert!(drained[..10].iter().all(|v| v == &vec![E2eStatus::Ok]));
    }

    #[test]
    fn nothing_sent_nothing_delivered_even_with_babbling() {
        let mut layer = CommFaultLayer::<SensorFrame>::new();
        let d = layer.apply(
            &tick(3, &[slot(FaultKind::Babbling, Topic::Sensors, 0, 3.0)]),
            Topic::Sensors,
            None,
        );
        assert!(d.is_empty());
    }
}
