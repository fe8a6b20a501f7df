//! The ECU's degradation state machine over `bus_types::EcuState`.
//!
//! | state | entered when (N consecutive cycles) | ECU does | left when |
//! |---|---|---|---|
//! | Init | start | 0 V on both motors | first usable frame |
//! | Normal | all inputs good | full function of the mode | - |
//! | DegradedNoAfs | yaw rate, lateral accel or speed bad for `yaw_loss_cycles` (mode sbw-afs only) | AFS off: delta = delta_f (plain ratio); feel and front-wheel loops unchanged | M clean cycles |
//! | HoldAndRamp | SW angle bad for `steer_wheel_loss_cycles` | road-wheel command held `hold_cycles`, then ramped at `ramp_rate_rad_s` to the SW angle integrated from the SW-rate sensor / OSR (to 0 if that is bad too); feel loop on the integrated angle (0 V if none) | M clean cycles |
//! | SafeState | road-wheel angle bad for `road_wheel_loss_cycles`, or no usable frame for `frame_loss_cycles` | both motors 0 V: the wheels self-align | M clean cycles |
//! | Passive | conventional / open-loop mode, after the first frame | observe only (open-loop: fixed voltages) | never |
//!
//! Severity order SafeState > HoldAndRamp > DegradedNoAfs > Normal. A more severe state is
//! entered at once when its condition has held for its N cycles (detection latency N cycles
//! counting the first faulty one). A less severe state is entered only after `recovery_cycles`
//! consecutive cycles in which nothing worse than it was seen at all (a single bad sample
//! restarts the count). Channel counters count usable frames only, so a lost frame is judged
//! by the frame counter alone.

use crate::config::StateConfig;
use bus_types::{EcuMode, EcuState};

/// What the monitor found this cycle, as the state machine needs it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Conditions {
    /// A usable frame arrived.
    pub frame_usable: bool,
    /// Road-wheel angle usable.
    pub road_wheel_ok: bool,
    /// Steering-wheel angle usable.
    pub steer_wheel_ok: bool,
    /// Yaw rate, lateral acceleration and speed usable.
    pub yaw_ok: bool,
}

fn severity(s: EcuState) -> u8 {
    match s {
        EcuState::Normal | EcuState::Passive => 0,
        EcuState::DegradedNoAfs => 1,
        EcuState::HoldAndRamp => 2,
        EcuState::SafeState => 3,
        EcuState::Init => 4,
    }
}

/// The state machine.
#[derive(Debug, Clone, Copy)]
pub struct StateMachine {
    cfg_frame: u32,
    cfg_rw: u32,
    cfg_sw: u32,
    cfg_yaw: u32,
    cfg_recovery: u32,
    mode: EcuMode,
    state: EcuState,
    bad_frame: u32,
    bad_rw: u32,
    bad_sw: u32,
    bad_yaw: u32,
    clean: u32,
    cycles_in_state: u32,
}

impl StateMachine {
    /// Starts in Init.
    pub fn new(c: &StateConfig, mode: EcuMode) -> Self {
        Self {
            cfg_frame: c.frame_loss_cycles,
            cfg_rw: c.road_wheel_loss_cycles,
            cfg_sw: c.steer_wheel_loss_cycles,
            cfg_yaw: c.yaw_loss_cycles,
            cfg_recovery: c.recovery_cycles,
            mode,
            state: EcuState::Init,
            bad_frame: 0,
            bad_rw: 0,
            bad_sw: 0,
            bad_yaw: 0,
            clean: 0,
            cycles_in_state: 0,
        }
    }

    /// Current state.
    pub fn state(&self) -> EcuState {
        self.state
    }

    /// Cycles spent in the current state before this one (0 in the cycle it was entered).
    pub fn cycles_in_state(&self) -> u32 {
        self.cycles_in_state
    }

    fn target(&self, frame: bool, rw: bool, sw: bool, yaw: bool) -> EcuState {
        if frame || rw {
            EcuState::SafeState
        } else if sw {
            EcuState::HoldAndRamp
        } else if yaw && self.mode == EcuMode::SbwAfs {
            EcuState::DegradedNoAfs
        } else {
            EcuState::Normal
        }
    }

    /// Advances one cycle; returns the state for this cycle.
    pub fn update(&mut self, c: &Conditions) -> EcuState {
        let before = self.state;
        let passive = matches!(self.mode, EcuMode::Conventional | EcuMode::OpenLoop);
        if self.state == EcuState::Init {
            if c.frame_usable {
                self.state = if passive {
                    EcuState::Passive
                } else {
                    EcuState::Normal
                };
            }
        } else if !passive {
            self.bad_frame = if c.frame_usable {
                0
            } else {
                self.bad_frame.saturating_add(1)
            };
            if c.frame_usable {
                let bump = |n: u32, ok: bool| if ok { 0 } else { n.saturating_add(1) };
                self.bad_rw = bump(self.bad_rw, c.road_wheel_ok);
                self.bad_sw = bump(self.bad_sw, c.steer_wheel_ok);
                self.bad_yaw = bump(self.bad_yaw, c.yaw_ok);
            }
            let confirmed = self.target(
                self.bad_frame >= self.cfg_frame,
                self.bad_rw >= self.cfg_rw,
                self.bad_sw >= self.cfg_sw,
                self.bad_yaw >= self.cfg_yaw,
            );
            // What the inputs allow if every fault were cleared right now.
            let clean_target = self.target(
                self.bad_frame > 0,
                self.bad_rw > 0 && c.frame_usable,
                self.bad_sw > 0 && c.frame_usable,
                self.bad_yaw > 0 && c.frame_usable,
            );
            let clean_target = if c.frame_usable {
                clean_target
            } else {
                EcuState::SafeState
            };
            if severity(confirmed) > severity(self.state) {
                self.state = confirmed;
                self.clean = 0;
            } else if severity(clean_target) < severity(self.state) {
                self.clean += 1;
                if self.clean >= self.cfg_recovery {
                    self.state = clean_target;
                    self.clean = 0;
                }
            } else {
                self.clean = 0;
            }
        }
        if self.state == before {
            self.cycles_in_state = self.cycles_in_state.saturating_add(1);
        } else {
            self.cycles_in_state = 0;
        }
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: Conditions = Conditions {
        frame_usable: true,
        road_wheel_ok: true,
        steer_wheel_ok: true,
        yaw_ok: true,
    };

    #[test]
    fn passive_modes_never_degrade() {
        let mut sm = StateMachine::new(&StateConfig::default(), EcuMode::Conventional);
        assert_eq!(sm.update(&Conditions::default()), EcuState::Init);
        assert_eq!(sm.update(&GOOD), EcuState::Passive);
        for _ in 0..100 {
            assert_eq!(sm.update(&Conditions::default()), EcuState::Passive);
        }
    }

    #[test]
    fn yaw_loss_does_not_degrade_plain_sbw() {
        let mut sm = StateMachine::new(&StateConfig::default(), EcuMode::Sbw);
        sm.update(&GOOD);
        for _ in 0..100 {
            assert_eq!(
                sm.update(&Conditions {
                    yaw_ok: false,
                    ..GOOD
                }),
                EcuState::Normal
            );
        }
    }

    #[test]
    fn worst_fault_wins_and_recovery_steps_down() {
        let c = StateConfig::default();
        let mut sm = StateMachine::new(&c, EcuMode::SbwAfs);
        sm.update(&GOOD);
        let both = Conditions {
            yaw_ok: false,
            steer_wheel_ok: false,
            ..GOOD
        };
        for _ in 0..c.steer_wheel_loss_cycles {
            sm.update(&both);
        }
        assert_eq!(sm.state(), EcuState::HoldAndRamp);
        // SW angle back, yaw still bad: after M clean-of-SW cycles, DegradedNoAfs.
        let yaw_bad = Conditions {
            yaw_ok: false,
            ..GOOD
        };
        for _ in 0..c.recovery_cycles - 1 {
            assert_eq!(sm.update(&yaw_bad), EcuState::HoldAndRamp);
        }
        assert_eq!(sm.update(&yaw_bad), EcuState::DegradedNoAfs);
        // One bad sample during recovery restarts the count.
        for _ in 0..10 {
            sm.update(&GOOD);
        }
        sm.update(&yaw_bad);
        for _ in 0..c.recovery_cycles - 1 {
            assert_eq!(sm.update(&GOOD), EcuState::DegradedNoAfs);
        }
        assert_eq!(sm.update(&GOOD), EcuState::Normal);
    }
}
