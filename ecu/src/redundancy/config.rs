//! Scenario table `[ecu.redundancy]`: thresholds and timeouts of the two-channel ECU.
//! Every timeout is in cycles of the ECU period (1 ms in the paper's set-up).

use crate::ConfigError;
use serde::Deserialize;

/// Scenario table `[ecu.redundancy]`; missing keys take the defaults (docs/ecu.md,
/// "Redundant channels", gives the measurements behind them).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RedundancyConfig {
    /// Consecutive cycles without a fresh, intact partner cross-link of the expected cycle
    /// before the partner is lost \[cycles\]. 4: a killed or frozen partner is replaced within
    /// 5 cycles (5 ms at 1 kHz), while one late sample is tolerated.
    pub partner_timeout_cycles: u32,
    /// Consecutive cycles with more than one partner sample, or with a corrupted or
    /// nonsensical one, before the partner is judged babbling \[cycles\].
    pub babble_cycles: u32,
    /// Consecutive cycles a command mismatch or a sensor disagreement must last before it is
    /// acted upon \[cycles\].
    pub confirm_cycles: u32,
    /// Follower: largest plausible |master's applied fw voltage - own computed| \[V\]. Measured
    /// normal disagreement from independent sensor noise in the closed-loop lane change of
    /// tests/redundancy.rs: 0.23 V peak (docs/ecu.md); 2 V leaves a factor of about 9.
    pub command_tolerance_v: f64,
    /// Follower: consecutive cycles the two channels' readings must have been close (within
    /// half the vote's tolerance) before the command comparison resumes \[cycles\]. The
    /// follower's own states (driver-torque estimate, feel model, command filters) integrate
    /// its own readings: after a sensor disagreement they need time to come back to the
    /// master's, and until then a command difference is ours, not the master's. 200 (the
    /// attribution timeout): a stuck column torque at a steering reversal left the commands
    /// apart by 2.2 V for 350 ms although the readings were within tolerance (docs/ecu.md).
    pub command_settle_cycles: u32,
    /// Master: largest |follower's reported applied voltage - what the master sent| \[V\]
    /// (nominally 0: the follower applies the master's value bit for bit).
    pub applied_tolerance_v: f64,
    /// Sensor cross-check tolerance, steering-wheel angle \[rad\].
    pub steer_wheel_angle_tolerance_rad: f64,
    /// Sensor cross-check tolerance, column torque [N m].
    pub column_torque_tolerance_nm: f64,
    /// Column torque per ampere of the steering-wheel motor, the independent reference of the
    /// column-torque cross-check: the torsion bar carries the feel motor's torque through the
    /// gear, K_sb / G = 0.045 / 0.49 (paper T6) [N m/A]. Measured on the fault-free lane
    /// change: column torque = 2.04 x motor torque with 0.14 N m rms left (inertia, damping).
    pub column_torque_per_amp_nm_a: f64,
    /// L / R of the front-wheel motor, the time constant of each winding's current: paper
    /// T6, 0.52 mH / 0.21 ohm [s].
    pub winding_time_constant_s: f64,
    /// Own-winding current check: largest |measured - expected| current [A] (a winding
    /// carries about 10 A in the lane change).
    pub winding_current_tolerance_a: f64,
    /// Sensor cross-check tolerance, road-wheel angle \[rad\].
    pub road_wheel_angle_tolerance_rad: f64,
    /// Sensor cross-check tolerance, yaw rate [rad/s].
    pub yaw_rate_tolerance_rad_s: f64,
    /// Attribution is made when the candidate closer to the reference is closer than this
    /// fraction of the other's distance [-] (else it waits for a clearer picture).
    pub attribution_ratio: f64,
    /// Cycles after confirmation without a clear attribution before the disagreement is
    /// declared unattributable \[cycles\].
    pub attribution_timeout_cycles: u32,
    /// Follower: period of the latent-fault test of its own winding's disable switch \[cycles\].
    pub switch_test_period_cycles: u32,
    /// Frames after the test request in which SWITCH_TEST_OPENED must be reported \[cycles\]
    /// (1 = the very next frame; 2 tolerates one frame of plant latency).
    pub switch_test_window_cycles: u32,
    /// Consecutive frames reporting the own winding disconnected (outside a switch test)
    /// before the channel goes Passive \[cycles\].
    pub winding_loss_cycles: u32,
    /// AFS correction authority in degraded operation, fraction of `afs.max_correction_rad` [-].
    pub degraded_afs_authority: f64,
}

impl Default for RedundancyConfig {
    fn default() -> Self {
        Self {
            partner_timeout_cycles: 4,
            babble_cycles: 3,
            confirm_cycles: 5,
            command_tolerance_v: 2.0,
            command_settle_cycles: 200,
            applied_tolerance_v: 0.05,
            steer_wheel_angle_tolerance_rad: 0.02,
            column_torque_tolerance_nm: 0.3,
            column_torque_per_amp_nm_a: 0.045 / 0.49,
            winding_time_constant_s: 0.52e-3 / 0.21,
            winding_current_tolerance_a: 7.0,
            road_wheel_angle_tolerance_rad: 0.002,
            yaw_rate_tolerance_rad_s: 0.015,
            attribution_ratio: 0.5,
            attribution_timeout_cycles: 200,
            switch_test_period_cycles: 1000,
            switch_test_window_cycles: 2,
            winding_loss_cycles: 2,
            degraded_afs_authority: 0.5,
        }
    }
}

fn err(key: &str, reason: &str) -> ConfigError {
    ConfigError::new(format!("ecu.redundancy.{key}"), reason)
}

impl RedundancyConfig {
    /// Checks every value; the first error names its dotted key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (key, n) in [
            ("partner_timeout_cycles", self.partner_timeout_cycles),
            ("babble_cycles", self.babble_cycles),
            ("confirm_cycles", self.confirm_cycles),
            ("command_settle_cycles", self.command_settle_cycles),
            (
                "attribution_timeout_cycles",
                self.attribution_timeout_cycles,
            ),
            ("switch_test_period_cycles", self.switch_test_period_cycles),
            ("switch_test_window_cycles", self.switch_test_window_cycles),
            ("winding_loss_cycles", self.winding_loss_cycles),
        ] {
            if n == 0 {
                return Err(err(key, "must be at least 1 cycle"));
            }
        }
        if self.switch_test_window_cycles >= self.switch_test_period_cycles {
            return Err(err(
                "switch_test_window_cycles",
                "must be shorter than switch_test_period_cycles",
            ));
        }
        for (key, v) in [
            ("command_tolerance_v", self.command_tolerance_v),
            ("applied_tolerance_v", self.applied_tolerance_v),
            (
                "steer_wheel_angle_tolerance_rad",
                self.steer_wheel_angle_tolerance_rad,
            ),
            (
                "column_torque_tolerance_nm",
                self.column_torque_tolerance_nm,
            ),
            (
                "column_torque_per_amp_nm_a",
                self.column_torque_per_amp_nm_a,
            ),
            ("winding_time_constant_s", self.winding_time_constant_s),
            (
                "winding_current_tolerance_a",
                self.winding_current_tolerance_a,
            ),
            (
                "road_wheel_angle_tolerance_rad",
                self.road_wheel_angle_tolerance_rad,
            ),
            ("yaw_rate_tolerance_rad_s", self.yaw_rate_tolerance_rad_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(err(key, &format!("must be a positive number, got {v}")));
            }
        }
        if !(self.attribution_ratio.is_finite()
            && self.attribution_ratio > 0.0
            && self.attribution_ratio < 1.0)
        {
            return Err(err("attribution_ratio", "must be in (0, 1)"));
        }
        if !(self.degraded_afs_authority.is_finite()
            && (0.0..=1.0).contains(&self.degraded_afs_authority))
        {
            return Err(err("degraded_afs_authority", "must be in [0, 1]"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EcuConfig;

    #[test]
    fn defaults_validate_and_bad_values_name_their_key() {
        assert_eq!(RedundancyConfig::default().validate(), Ok(()));
        let c = RedundancyConfig {
            partner_timeout_cycles: 0,
            ..Default::default()
        };
        assert_eq!(
            c.validate().unwrap_err().key,
            "ecu.redundancy.partner_timeout_cycles"
        );
        let c = RedundancyConfig {
            degraded_afs_authority: 1.5,
            ..Default::default()
        };
        assert_eq!(
            c.validate().unwrap_err().key,
            "ecu.redundancy.degraded_afs_authority"
        );
        let mut e = EcuConfig::default();
        e.redundancy.command_tolerance_v = f64::NAN;
        assert_eq!(
            e.validate().unwrap_err().key,
            "ecu.redundancy.command_tolerance_v"
        );
    }

    #[test]
    fn table_is_optional_partial_and_strict() {
        let c: EcuConfig = toml::from_str("mode = \"sbw\"\n").unwrap();
        assert_eq!(c.redundancy, RedundancyConfig::default());
        let c: EcuConfig = toml::from_str("[redundancy]\npartner_timeout_cycles = 7\n").unwrap();
        assert_eq!(c.redundancy.partner_timeout_cycles, 7);
        assert_eq!(c.redundancy.confirm_cycles, 5);
        assert!(toml::from_str::<EcuConfig>("[redundancy]\ntimeout = 3\n").is_err());
    }
}
