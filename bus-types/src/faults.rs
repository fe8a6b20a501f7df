//! Fault codes carried in the [`crate::Tick`], and their targets.
//!
//! The supervisor owns the schedule; each fault is applied where it physically happens:
//! sensor and actuator faults inside the plant's sensor and actuator models, communication
//! faults in the plant-side bus adapter (outgoing sensor frames, incoming actuator commands),
//! process faults by the supervisor (signals to the participant process).

use crate::bus_enum;

bus_enum! {
    /// Kind of a fault (code 0 = empty slot).
    FaultKind {
        None = 0,
        // --- sensor (target: SensorChannel) ---
        /// Sensor reports invalid; value 0.
        SensorDropout = 1,
        /// Value frozen at the value of the onset cycle.
        SensorStuck = 2,
        /// Value + param0.
        SensorBias = 3,
        /// Value * param0.
        SensorGain = 4,
        /// Value + N(0, param0^2), seeded.
        SensorNoise = 5,
        /// Value + param0 * (t - t_start) [unit/s].
        SensorDrift = 6,
        /// Value + param0 for one cycle every param1 cycles (param1 = 0: only once).
        SensorSpike = 7,
        /// Value quantised to steps of param0.
        SensorQuantisation = 8,
        /// Value replaced by param0 (outside the plausible range).
        SensorOutOfRange = 9,
        // --- communication (target: Topic) ---
        /// Sample not delivered.
        MessageLoss = 20,
        /// Sample delivered param0 cycles late.
        MessageDelay = 21,
        /// The previous sample is delivered again instead of the new one.
        MessageRepeat = 22,
        /// Sequence counter replaced (re-sealed, so only the counter check can find it).
        SequenceCorruption = 23,
        /// Checksum field corrupted.
        ChecksumCorruption = 24,
        /// param0 random payload bit flips (seeded), checksum left as sent.
        BitFlip = 25,
        /// param0 extra copies of the sample published in the cycle.
        Babbling = 26,
        // --- actuator (target: Actuator) ---
        /// Motor open circuit: no current, no torque.
        MotorOpenCircuit = 40,
        /// Motor shaft stuck at its onset angle.
        MotorStuck = 41,
        /// Motor voltage clamped to +/- param0 \[V\].
        VoltageSaturation = 42,
        /// Motor torque clamped to +/- param0 [N m].
        TorqueLimit = 43,
        /// One winding of the redundant front-wheel motor open (target `fw-motor.a` / `.b`).
        WindingOpen = 44,
        /// One winding's inverter stuck: it applies param0 \[V\] whatever it is commanded.
        WindingStuck = 45,
        /// A winding's disable switch stuck closed: requests to open it have no effect.
        DisableStuckClosed = 46,
        /// A winding's watchdog dead: it never disconnects a silent channel.
        WatchdogDead = 47,
        // --- process (target: ParticipantId) ---
        /// SIGSTOP for the fault's duration, then SIGCONT.
        ProcessFreeze = 60,
        /// SIGKILL (optional restart per the scenario's policy).
        ProcessCrash = 61,
        /// The participant burns CPU for param0 \[ms\] per cycle.
        DeadlineOverrun = 62,
        /// The driver process disappears (SIGKILL of the driver).
        DriverLoss = 63,
        /// A redundant ECU channel babbles: param0 extra samples per cycle on its command and
        /// cross-link topics, with seeded random voltages (sealed: only their content and
        /// rate give it away).
        ChannelBabbling = 64,
        /// A redundant ECU channel's output stage is wrong: param0 \[V\] added to the
        /// front-wheel voltage it applies and reports.
        ChannelWrongOutput = 65,
    }
}

impl FaultKind {
    /// True for kinds applied by the plant's sensor model.
    pub fn is_sensor(self) -> bool {
        (1..20).contains(&self.code())
    }
    /// True for kinds applied by the communication fault layer.
    pub fn is_communication(self) -> bool {
        (20..40).contains(&self.code())
    }
    /// True for kinds applied by the plant's actuator model.
    pub fn is_actuator(self) -> bool {
        (40..60).contains(&self.code())
    }
    /// True for kinds the supervisor applies to a process.
    pub fn is_process(self) -> bool {
        self.code() >= 60
    }
    /// True for the process faults that stop the participant's process (freeze, crash,
    /// driver loss): they need real processes, the supervisor acts on them, and the
    /// participant's consumers do not wait for its outputs meanwhile. A deadline overrun is a
    /// process fault that does not.
    pub fn stops_process(self) -> bool {
        matches!(
            self,
            FaultKind::ProcessFreeze | FaultKind::ProcessCrash | FaultKind::DriverLoss
        )
    }
}

bus_enum! {
    /// A sensor of the [`crate::SensorFrame`]; the code is also its bit in `valid_mask`.
    SensorChannel {
        SteerWheelAngle = 0,
        SteerWheelRate = 1,
        ColumnTorque = 2,
        RoadWheelAngle = 3,
        RoadWheelRate = 4,
        YawRate = 5,
        LateralAccel = 6,
        Speed = 7,
        AligningTorque = 8,
        SwMotorCurrent = 9,
        FwMotorCurrent = 10,
    }
}

impl SensorChannel {
    /// `valid_mask` with every sensor valid.
    pub const ALL_VALID: u32 = (1 << Self::ALL.len()) - 1;

    /// Bit of this channel in `valid_mask`.
    pub const fn bit(self) -> u32 {
        1 << (self as u32)
    }
}

bus_enum! {
    /// A topic a communication fault acts on.
    Topic {
        /// Plant -> ECU sensor frames.
        Sensors = 0,
        /// ECU -> plant actuator commands.
        Actuators = 1,
        /// Driver -> plant commands.
        Driver = 2,
        /// The cross-link between redundant ECU channels (`cross-link.a`: A's samples as B
        /// receives them; `.b` the other way).
        CrossLink = 3,
    }
}

bus_enum! {
    /// A motor an actuator fault acts on.
    Actuator {
        /// Steering-wheel (feedback) motor.
        SwMotor = 0,
        /// Front-wheel (steering) motor.
        FwMotor = 1,
    }
}

/// SplitMix64 (Steele, Lea, Flood 2014, the finaliser of `java.util.SplittableRandom`): a
/// counter-based hash. Fault seeds are derived with it, and randomised faults draw their effect
/// in cycle k from `splitmix64(seed ^ splitmix64(k))`, so no state carries from cycle to cycle
/// and every mode draws the same bits.
pub const fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod splitmix_tests {
    use super::splitmix64;

    /// The reference generator seeded with 0 (state += 0x9E3779B97F4A7C15, then the finaliser)
    /// gives 0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F (Vigna's
    /// splitmix64.c): our function of the state before the increment must give the same.
    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        let golden = 0x9E37_79B9_7F4A_7C15u64;
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(golden), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(splitmix64(golden.wrapping_mul(2)), 0x06C4_5D18_8009_454F);
    }
}
