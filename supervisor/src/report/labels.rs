//! What the summary.json keys mean, in words with their units, for the tables of
//! report.html. The keys themselves are the contract scripts read and stay as they are; the
//! page shows a phrase and keeps the key in a tooltip or a small code column.

/// What `max_lateral_deviation_m` is measured against (`metrics.lateral_deviation_reference`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LateralReference {
    /// `y=0`: the straight line the car started on.
    StartLine,
    /// `driver_path`: the path the driver follows.
    DriverPath,
}

impl LateralReference {
    /// From the value of `metrics.lateral_deviation_reference`; the start line unless it says
    /// `driver_path`.
    pub fn from_summary(v: Option<&str>) -> Self {
        if v == Some("driver_path") {
            LateralReference::DriverPath
        } else {
            LateralReference::StartLine
        }
    }

    /// The phrase for `max_lateral_deviation_m`.
    pub fn peak_phrase(self) -> &'static str {
        match self {
            LateralReference::StartLine => "peak lateral offset from the start line (y = 0)",
            LateralReference::DriverPath => "peak lateral deviation from the driver's desired path",
        }
    }

    /// The phrase for the value of `lateral_deviation_reference`.
    pub fn what(self) -> &'static str {
        match self {
            LateralReference::StartLine => "the start line (y = 0)",
            LateralReference::DriverPath => "the driver's desired path",
        }
    }
}

/// A quantity as a reader sees it: a phrase and its unit ("" for none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Label {
    /// What it is, in words.
    pub phrase: &'static str,
    /// Its unit as printed in brackets ("" for a count or a word).
    pub unit: &'static str,
}

impl Label {
    /// `phrase [unit]`, or the phrase alone.
    pub fn text(&self) -> String {
        if self.unit.is_empty() {
            self.phrase.to_string()
        } else {
            format!("{} [{}]", self.phrase, self.unit)
        }
    }
}

const fn l(phrase: &'static str, unit: &'static str) -> Label {
    Label { phrase, unit }
}

/// A key of summary.json's `metrics` object, or of a scenario's `[criteria]` table (a
/// criterion names its bound, `max_`/`min_`, which the limit column shows), in words.
/// None for a key this page does not know (see [`fallback`]).
pub fn quantity(key: &str, lateral: LateralReference) -> Option<Label> {
    Some(match key {
        // metrics (Metrics::KEYS)
        "rms_yaw_rate_error" | "rms_yaw_rate_error_rad_s" => {
            l("RMS yaw-rate error (yaw rate - ECU reference)", "rad/s")
        }
        "max_abs_yaw_rate_error" | "max_abs_yaw_rate_error_rad_s" => {
            l("peak yaw-rate error (yaw rate - ECU reference)", "rad/s")
        }
        "max_abs_ay" | "max_abs_ay_m_s2" => l("peak lateral acceleration", "m/s²"),
        "max_lateral_deviation_m" => l(lateral.peak_phrase(), "m"),
        "max_sw_motor_torque_nm" => l("peak steering-wheel motor torque", "N m"),
        "max_fw_motor_torque_nm" => l("peak front-wheel motor torque", "N m"),
        "lateral_deviation_reference" => l("lateral deviation measured from", ""),
        "max_abs_yaw_rate_rad_s" => l("peak yaw rate", "rad/s"),
        "max_abs_roll_rad" => l("peak roll angle", "rad"),
        "max_abs_steer_wheel_angle_error_rad" => l(
            "peak steering-wheel angle error (angle - ECU reference)",
            "rad",
        ),
        "max_abs_road_wheel_angle_error_rad" => {
            l("peak road-wheel angle error (angle - command)", "rad")
        }
        "max_abs_afs_correction_rad" => l("peak AFS correction", "rad"),
        "max_abs_driver_torque_nm" => l("peak driver torque", "N m"),
        "distance_m" | "min_distance_m" => l("distance covered by the centre of gravity", "m"),
        "yaw_rate_at_3s_rad_s" => l("yaw rate at 3 s", "rad/s"),
        "ay_at_3s_m_s2" => l("lateral acceleration at 3 s", "m/s²"),
        "distance_at_3s_m" => l("distance covered at 3 s", "m"),
        "x_at_3s_m" => l("x position at 3 s", "m"),
        "final_t_s" => l("simulated time of the last row", "s"),
        "nonfinite_rows" => l("rows with a non-finite value", ""),
        // criteria only
        "max_deadline_misses" => l("deadline misses", ""),
        "max_dropped_records" => l("records the recorder dropped", ""),
        "max_e2e_latency_p99_us" => l("end-to-end latency, 99th percentile", "µs"),
        "min_distance_fraction" => l("distance covered / (initial speed × duration)", ""),
        "max_fault_detection_s" => l("slowest fault detection after onset", "s"),
        "max_fault_deviation_m" => l(
            "peak lateral deviation from the fault-free run after a fault's onset",
            "m",
        ),
        _ => return None,
    })
}

/// A key this page has no phrase for, readable anyway: words instead of underscores.
pub fn fallback(key: &str) -> String {
    key.replace('_', " ")
}

/// [`quantity`]'s text, or the [`fallback`].
pub fn text(key: &str, lateral: LateralReference) -> String {
    quantity(key, lateral).map_or_else(|| fallback(key), |q| q.text())
}

/// A `who` of summary.json's `timing` object in words: `e2e_latency_us`,
/// `host_baseline[_pre][...]`, or a participant's name as it is.
pub fn timing_who(who: &str) -> String {
    if who == "e2e_latency_us" {
        return "control loop (sensor publish to command receipt at the plant)".into();
    }
    if let Some(rest) = who.strip_prefix("host_baseline") {
        let (when, rest) = match rest.strip_prefix("_pre") {
            Some(r) => ("before the run", r),
            None => ("during the run", rest),
        };
        let rest = rest.trim_start_matches('_');
        return if rest.is_empty() {
            format!("host timer probe, {when}")
        } else {
            format!("host timer probe {}, {when}", fallback(rest))
        };
    }
    who.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::Metrics;

    /// Snake_case as a key has it: two or more words joined by underscores.
    pub(crate) fn looks_like_a_key(text: &str) -> bool {
        text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .any(|w| w.contains('_') && w.split('_').filter(|p| !p.is_empty()).count() >= 2)
    }

    #[test]
    fn every_metric_and_criterion_key_has_a_phrase_with_its_unit() {
        let criteria = [
            "max_deadline_misses",
            "max_dropped_records",
            "max_e2e_latency_p99_us",
            "max_abs_yaw_rate_error_rad_s",
            "rms_yaw_rate_error_rad_s",
            "max_lateral_deviation_m",
            "max_abs_ay_m_s2",
            "max_abs_yaw_rate_rad_s",
            "max_abs_roll_rad",
            "max_sw_motor_torque_nm",
            "max_fw_motor_torque_nm",
            "max_abs_steer_wheel_angle_error_rad",
            "max_abs_road_wheel_angle_error_rad",
            "min_distance_m",
            "min_distance_fraction",
            "max_fault_detection_s",
            "max_fault_deviation_m",
        ];
        for k in Metrics::KEYS.iter().chain(&criteria) {
            let q = quantity(k, LateralReference::StartLine)
                .unwrap_or_else(|| panic!("no phrase for {k}"));
            assert!(!looks_like_a_key(&q.text()), "{k}: {}", q.text());
            // The key's unit suffix is the label's unit.
            for (suffix, unit) in [
                ("_rad_s", "rad/s"),
                ("_m_s2", "m/s²"),
                ("_nm", "N m"),
                ("_rad", "rad"),
                ("_us", "µs"),
            ] {
                if k.ends_with(suffix) {
                    assert_eq!(q.unit, unit, "{k}");
                }
            }
        }
        assert!(quantity("new_thing", LateralReference::StartLine).is_none());
        assert_eq!(text("new_thing", LateralReference::StartLine), "new thing");
    }

    #[test]
    fn the_lateral_deviation_says_what_it_is_measured_from() {
        let start = text(
            "max_lateral_deviation_m",
            LateralReference::from_summary(Some("y=0")),
        );
        assert!(
            start.contains("start line") && start.ends_with("[m]"),
            "{start}"
        );
        let path = text(
            "max_lateral_deviation_m",
            LateralReference::from_summary(Some("driver_path")),
        );
        assert!(path.contains("desired path"), "{path}");
        assert_eq!(
            LateralReference::from_summary(None),
            LateralReference::StartLine
        );
    }

    #[test]
    fn timing_rows_are_named_in_words() {
        assert_eq!(timing_who("ecu"), "ecu");
        for w in [
            "e2e_latency_us",
            "host_baseline",
            "host_baseline_pre",
            "host_baseline_cpu_3",
        ] {
            assert!(!looks_like_a_key(&timing_who(w)), "{w}: {}", timing_who(w));
        }
    }
}
