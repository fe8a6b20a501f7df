//! Two redundant channels A and B in closed loop on the test car of tests/common (100 km/h,
//! one lane change), each with its own noisy sensor frame, cross-links exchanged as in the
//! real data flow (A reads B's k-1; B reads A's k-1 in phase 1 and A's k in phase 2), and a
//! test power stage: two windings, torques summed (model input = mean of the two winding
//! voltages, an open winding contributes 0), disable switches latched open by OPEN_OWN of
//! their channel or OPEN_PARTNER of the other, TEST_SWITCH opening for one cycle with
//! SWITCH_TEST_OPENED in the next frame, and a silent channel's last command kept applied.

mod common;

use bus_types::faults::SensorChannel;
use bus_types::{
    actuator_status, channel_status, ActuatorCommand, ChannelRole, CrossLink, CrossLinkSample,
    ParticipantId, Sample, SensorFrame, Tick,
};
use common::*;
use ecu::redundancy::findings;
use ecu::{ChannelId, Ecu, EcuChannel, EcuConfig, PartnerInput};

const N: usize = 5000;
const PERIOD_NS: u64 = 1_000_000;

/// xorshift64* with Box-Muller: deterministic, independent per channel.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// Sensor noise (1 sigma) per SensorChannel code.
const SIGMA: [f64; 11] = [
    5e-4, 5e-3, 0.02, 5e-5, 2e-3, 5e-4, 0.02, 0.01, 0.5, 0.05, 0.05,
];

fn noisy(truth: &SensorFrame, rng: &mut Rng) -> SensorFrame {
    let mut f = *truth;
    let v = [
        &mut f.steer_wheel_angle_rad,
        &mut f.steer_wheel_rate_rad_s,
        &mut f.column_torque_nm,
        &mut f.road_wheel_angle_rad,
        &mut f.road_wheel_rate_rad_s,
        &mut f.yaw_rate_rad_s,
        &mut f.lateral_accel_m_s2,
        &mut f.speed_m_s,
        &mut f.aligning_torque_nm,
        &mut f.sw_motor_current_a,
        &mut f.fw_motor_current_a,
    ];
    for (x, s) in v.into_iter().zip(SIGMA) {
        *x += s * rng.gauss();
    }
    f
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Fault {
    None,
    /// A's process killed at cycle c: no computation, no cross-link from c on.
    KillA(usize),
    /// A frozen at c: its last cross-link sample is offered again every cycle.
    FreezeA(usize),
    /// A babbles from c: `n` samples per cycle, random content if `garbage`.
    BabbleA(usize, u32, bool),
    /// Channel's applied voltage (command and cross-link) + V from c.
    WrongOutput(ChannelId, usize, f64),
    /// Channel's steering-wheel angle sensor frozen from c.
    StuckSteerAngle(ChannelId, usize),
    /// Channel's yaw-rate sensor + bias from c.
    YawBias(ChannelId, usize, f64),
    /// Channel B's disable switch stuck closed (the test never opens it).
    SwitchStuckB,
}

struct Run {
    a: Vec<ActuatorCommand>,
    b: Vec<ActuatorCommand>,
    link_a: Vec<CrossLink>,
    link_b: Vec<CrossLink>,
    y: Vec<f64>,
    sw_truth: Vec<f64>,
    ch_a: EcuChannel,
    ch_b: EcuChannel,
    /// A's own-sensor frames (for the single-ECU comparison).
    frames_a: Vec<SensorFrame>,
}

fn role(c: &ActuatorCommand) -> ChannelRole {
    ChannelRole::try_from(c.channel_status & channel_status::ROLE_MASK).unwrap()
}

fn driver_torque(k: usize) -> f64 {
    let t = k as f64 * 1e-3;
    if (0.5..2.5).contains(&t) {
        0.8 * (std::f64::consts::PI * (t - 0.5)).sin()
    } else {
        0.0
    }
}

fn seal(l: CrossLink, k: usize, seq: &mut u64) -> CrossLinkSample {
    let mut s = Sample::new(l);
    s.seal(ParticipantId::Ecu, k as u64, *seq, 0);
    *seq += 1;
    s
}

fn run(cfg: &EcuConfig, fault: Fault) -> Run {
    let mut ch_a = EcuChannel::new(cfg, ChannelId::A).unwrap();
    let mut ch_b = EcuChannel::new(cfg, ChannelId::B).unwrap();
    let mut car = MiniCar::new(UNLADEN, 100.0 / 3.6, 5.0);
    let (mut rng_a, mut rng_b, mut rng_babble) = (Rng(0x1234_5678), Rng(0x9abc_def1), Rng(77));
    let (mut seq_a, mut seq_b) = (0u64, 0u64);
    let mut link_a_prev: Option<CrossLinkSample> = None;
    let mut link_b_prev: Option<CrossLinkSample> = None;
    // power stage
    let (mut open_a, mut open_b) = (false, false);
    let (mut tested_a, mut tested_b) = (false, false);
    let mut last_a = ActuatorCommand::default();
    let mut last_b;
    let (mut stuck_a, mut stuck_b) = (None::<f64>, None::<f64>);
    let (mut psi, mut y) = (0.0, 0.0);
    let mut out = Run {
        a: Vec::new(),
        b: Vec::new(),
        link_a: Vec::new(),
        link_b: Vec::new(),
        y: Vec::new(),
        sw_truth: Vec::new(),
        ch_a: ch_a.clone(),
        ch_b: ch_b.clone(),
        frames_a: Vec::new(),
    };
    for k in 0..N {
        let tick = Tick::step(k as u64, PERIOD_NS);
        let truth = car.frame();
        let mut fa = noisy(&truth, &mut rng_a);
        let mut fb = noisy(&truth, &mut rng_b);
        // The test car's motor is the pair driven with the mean voltage (one state): each of
        // the two windings carries half its current, which is what each channel measures
        // (and what its winding-current check expects).
        fa.fw_motor_current_a *= 0.5;
        fb.fw_motor_current_a *= 0.5;
        for (f, open, tested) in [
            (&mut fa, open_a, &mut tested_a),
            (&mut fb, open_b, &mut tested_b),
        ] {
            f.actuator_status = if open {
                0
            } else {
                actuator_status::WINDING_CONNECTED
            };
            if std::mem::take(tested) {
                f.actuator_status = actuator_status::SWITCH_TEST_OPENED;
            }
        }
        match fault {
            Fault::StuckSteerAngle(id, c) if k >= c => {
                let (f, s) = match id {
                    ChannelId::A => (&mut fa, &mut stuck_a),
                    ChannelId::B => (&mut fb, &mut stuck_b),
                };
                f.steer_wheel_angle_rad = *s.get_or_insert(f.steer_wheel_angle_rad);
            }
            Fault::YawBias(id, c, bias) if k >= c => match id {
                ChannelId::A => fa.yaw_rate_rad_s += bias,
                ChannelId::B => fb.yaw_rate_rad_s += bias,
            },
            _ => {}
        }
        out.frames_a.push(fa);
        let (sa, sb) = (sealed(fa, k as u64), sealed(fb, k as u64));
        let a_dead = matches!(fault, Fault::KillA(c) | Fault::FreezeA(c) if k >= c);

        // Phase 1.
        if !a_dead {
            ch_a.compute(
                &tick,
                Some(&sa),
                PartnerInput {
                    sample: link_b_prev.as_ref(),
                    arrivals: u32::from(link_b_prev.is_some()),
                },
            );
        }
        ch_b.compute(
            &tick,
            Some(&sb),
            PartnerInput {
                sample: link_a_prev.as_ref(),
                arrivals: 0,
            },
        );
        // Phase 2: A first, its cross-link of k goes to B.
        let mut arrivals_a = 1;
        let link_a_now = if a_dead {
            if matches!(fault, Fault::FreezeA(_)) {
                link_a_prev // the last sample, again
            } else {
                None
            }
        } else {
            let (mut cmd, mut link) = ch_a.finish(PartnerInput::default());
            if let Fault::WrongOutput(ChannelId::A, c, dv) = fault {
                if k >= c {
                    cmd.fw_motor_voltage_v += dv;
                    link.fw_voltage_applied_v += dv;
                }
            }
            last_a = cmd;
            let mut s = seal(link, k, &mut seq_a);
            if let Fault::BabbleA(c, n, garbage) = fault {
                if k >= c {
                    arrivals_a = n;
                    if garbage {
                        for b in bus_types::Payload::as_bytes_mut(&mut s.payload) {
                            *b = rng_babble.next() as u8;
                        }
                    }
                }
            }
            Some(s)
        };
        let now = PartnerInput {
            sample: link_a_now.as_ref(),
            arrivals: if link_a_now.is_some() { arrivals_a } else { 0 },
        };
        let (mut cmd_b, mut link_b) = ch_b.finish(if ch_b.needs_partner_now() {
            now
        } else {
            PartnerInput::default()
        });
        if let Fault::WrongOutput(ChannelId::B, c, dv) = fault {
            if k >= c {
                cmd_b.fw_motor_voltage_v += dv;
                link_b.fw_voltage_applied_v += dv;
            }
        }
        last_b = cmd_b;
        let link_b_now = seal(link_b, k, &mut seq_b);

        // Power stage.
        let (ra, rb) = (role(&last_a), role(&last_b));
        open_a |= last_a.channel_status & channel_status::OPEN_OWN != 0
            || last_b.channel_status & channel_status::OPEN_PARTNER != 0;
        open_b |= last_b.channel_status & channel_status::OPEN_OWN != 0
            || last_a.channel_status & channel_status::OPEN_PARTNER != 0;
        let test_b = last_b.channel_status & channel_status::TEST_SWITCH != 0;
        let test_a = last_a.channel_status & channel_status::TEST_SWITCH != 0;
        let switch_works = fault != Fault::SwitchStuckB;
        tested_a = test_a;
        tested_b = test_b && switch_works;
        let va = if open_a || test_a {
            0.0
        } else {
            last_a.fw_motor_voltage_v
        };
        let vb = if open_b || (test_b && switch_works) {
            0.0
        } else {
            last_b.fw_motor_voltage_v
        };
        let v_sw = match (ra, rb) {
            (_, ChannelRole::Sole) => last_b.sw_motor_voltage_v,
            (ChannelRole::Master | ChannelRole::Sole, _) => last_a.sw_motor_voltage_v,
            _ => 0.0,
        };
        out.sw_truth.push(car.sw.angle());
        car.step(v_sw, 0.5 * (va + vb), driver_torque(k));
        psi += car.car.r * 1e-3;
        y += (car.car.v * psi.sin() + car.car.vy * psi.cos()) * 1e-3;
        out.y.push(y);
        out.a.push(last_a);
        out.b.push(last_b);
        out.link_a
            .push(link_a_now.map_or_else(CrossLink::default, |s| s.payload));
        out.link_b.push(link_b_now.payload);
        link_a_prev = link_a_now;
        link_b_prev = Some(link_b_now);
    }
    out.ch_a = ch_a;
    out.ch_b = ch_b;
    out
}

fn first(v: &[ActuatorCommand], from: usize, p: impl Fn(&ActuatorCommand) -> bool) -> usize {
    (from..v.len())
        .find(|&k| p(&v[k]))
        .unwrap_or_else(|| panic!("condition never met after cycle {from}"))
}

fn max_dev(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn sole_with_open_partner(c: &ActuatorCommand) -> bool {
    role(c) == ChannelRole::Sole
        && c.channel_status & channel_status::OPEN_PARTNER != 0
        && c.channel_status & channel_status::DEGRADED != 0
}

#[test]
fn fault_free_b_follows_a_bit_for_bit_and_a_drives_like_a_single_ecu() {
    let cfg = EcuConfig::default();
    let r = run(&cfg, Fault::None);
    let tol = cfg.redundancy.command_tolerance_v;
    for k in 1..N {
        assert_eq!(role(&r.a[k]), ChannelRole::Master, "A at {k}");
        assert_eq!(role(&r.b[k]), ChannelRole::Follower, "B at {k}");
        assert_eq!(
            r.b[k].fw_motor_voltage_v.to_bits(),
            r.a[k].fw_motor_voltage_v.to_bits(),
            "cycle {k}"
        );
        assert_eq!(r.a[k].channel_status & channel_status::DEGRADED, 0);
        assert_eq!(r.b[k].channel_status & channel_status::DEGRADED, 0);
    }
    assert_eq!(r.ch_a.findings(), 0);
    assert_eq!(r.ch_b.findings(), 0);
    // the switch test ran every 1000 cycles in the follower and passed
    assert_eq!(r.ch_b.switch_tests_passed(), (N as u32 - 1) / 1000);
    let worst = r.ch_b.worst_command_difference_v();
    println!("normal disagreement A applied vs B computed: {worst:.3} V (tolerance {tol} V)");
    assert!(worst < 0.5 * tol, "normal disagreement {worst} V");
    // A's commands are those of a single ECU fed A's frames.
    let mut single = Ecu::new(&cfg).unwrap();
    for (k, f) in r.frames_a.iter().enumerate() {
        let c = single.step(
            &Tick::step(k as u64, PERIOD_NS),
            Some(&sealed(*f, k as u64)),
        );
        assert_eq!(
            c.fw_motor_voltage_v.to_bits(),
            r.a[k].fw_motor_voltage_v.to_bits()
        );
        assert_eq!(
            c.sw_motor_voltage_v.to_bits(),
            r.a[k].sw_motor_voltage_v.to_bits()
        );
    }
}

fn takeover(fault: Fault, c: usize) -> usize {
    let cfg = EcuConfig::default();
    let r = run(&cfg, fault);
    let k = first(&r.b, c, sole_with_open_partner);
    assert!(
        r.b[c..k].iter().all(|x| role(x) == ChannelRole::Follower),
        "{fault:?}: B left Follower early"
    );
    assert!(
        r.b[k..].iter().all(sole_with_open_partner),
        "{fault:?}: B left Sole"
    );
    k - c + 1
}

#[test]
fn killed_or_frozen_master_is_replaced_within_the_timeout() {
    let t = EcuConfig::default().redundancy.partner_timeout_cycles as usize;
    for f in [Fault::KillA(2000), Fault::FreezeA(2000)] {
        let n = takeover(f, 2000);
        println!("{f:?}: B Sole with OPEN_PARTNER in cycle {n} of the fault");
        assert!(n <= t + 1, "{f:?}: {n} cycles");
        assert_eq!(n, t, "{f:?}");
        assert!(n as f64 * 1e-3 <= 0.010);
    }
}

#[test]
fn babbling_master_is_detected() {
    let cfg = EcuConfig::default();
    let nb = cfg.redundancy.babble_cycles as usize;
    for f in [
        Fault::BabbleA(2000, 6, true),
        Fault::BabbleA(2000, 3, false),
    ] {
        let r = run(&cfg, f);
        let k = first(&r.b, 2000, sole_with_open_partner);
        println!("{f:?}: B Sole in cycle {} of the fault", k - 2000 + 1);
        assert_eq!(k - 2000 + 1, nb, "{f:?}");
        assert!(r.ch_b.findings() & findings::PARTNER_BABBLING != 0);
    }
}

#[test]
fn wrong_master_output_makes_b_take_over() {
    let cfg = EcuConfig::default();
    let n = takeover(Fault::WrongOutput(ChannelId::A, 2000, 10.0), 2000);
    println!("A +10 V: B Sole in cycle {n} of the fault");
    assert_eq!(n, cfg.redundancy.confirm_cycles as usize);
    let r = run(&cfg, Fault::WrongOutput(ChannelId::A, 2000, 10.0));
    assert!(r.ch_b.findings() & findings::PARTNER_COMMAND != 0);
    // B opened A; A sees its winding lost and passivates itself.
    let p = first(&r.a, 2000, |c| role(c) == ChannelRole::Passive);
    assert!(r.a[p].channel_status & channel_status::OPEN_OWN != 0);
    assert!(p < 2000 + n + 5, "A passive at {p}");
}

#[test]
fn wrong_follower_output_makes_a_open_b() {
    let cfg = EcuConfig::default();
    let r = run(&cfg, Fault::WrongOutput(ChannelId::B, 2000, 3.0));
    let k = first(&r.a, 2000, sole_with_open_partner);
    let n = k - 2000 + 1;
    println!("B +3 V: A Sole with OPEN_PARTNER in cycle {n} of the fault");
    // B's applied of c is compared in cycle c+1
    assert_eq!(n, cfg.redundancy.confirm_cycles as usize + 1);
    assert!(r.ch_a.findings() & findings::PARTNER_COMMAND != 0);
    assert!(r.a[k..].iter().all(sole_with_open_partner));
    // B loses its winding and goes Passive.
    first(&r.b, k, |c| role(c) == ChannelRole::Passive);
}

/// The must-show case: a stuck steering-wheel angle sensor on either channel during the
/// 100 km/h lane change is detected, substituted, and the path stays within 0.3 m of the
/// fault-free run; the single-channel ECU with the same fault deviates far more.
#[test]
fn stuck_steering_angle_on_either_channel_is_masked() {
    let mut measured = EcuConfig::default();
    measured.reference.steer_source = ecu::config::SteerSource::Measured;
    // With the default reference source the test car's torque driver steers through the
    // feel model and a stuck angle only disturbs the feel loop; with the measured source it
    // freezes the road-wheel command.
    for (name, cfg, severe) in [
        ("measured", measured, true),
        ("reference", EcuConfig::default(), false),
    ] {
        stuck_steering_angle_case(name, &cfg, severe);
    }
}

fn stuck_steering_angle_case(name: &str, cfg: &EcuConfig, severe: bool) {
    let free = run(cfg, Fault::None);
    let onset = 900; // t = 0.9 s, the wheel turning
                     // Single channel with the same stuck sensor (A's frames).
    let mut single = Ecu::new(cfg).unwrap();
    let mut car = MiniCar::new(UNLADEN, 100.0 / 3.6, 5.0);
    let mut rng = Rng(0x1234_5678);
    let (mut psi, mut y, mut ys) = (0.0, 0.0, Vec::new());
    let mut frozen = None;
    for k in 0..N {
        let mut f = noisy(&car.frame(), &mut rng);
        f.actuator_status = actuator_status::WINDING_CONNECTED;
        if k >= onset {
            f.steer_wheel_angle_rad = *frozen.get_or_insert(f.steer_wheel_angle_rad);
        }
        let c = single.step(&Tick::step(k as u64, PERIOD_NS), Some(&sealed(f, k as u64)));
        car.step(c.sw_motor_voltage_v, c.fw_motor_voltage_v, driver_torque(k));
        psi += car.car.r * 1e-3;
        y += (car.car.v * psi.sin() + car.car.vy * psi.cos()) * 1e-3;
        ys.push(y);
    }
    let single_dev = max_dev(&ys, &free.y);
    println!("[{name}] single channel, stuck SW angle: path deviation {single_dev:.3} m");
    if severe {
        assert!(
            single_dev > 0.5,
            "the fault is not severe enough to show anything"
        );
    }
    for id in [ChannelId::A, ChannelId::B] {
        let r = run(cfg, Fault::StuckSteerAngle(id, onset));
        let (faulty_link, other_link, faulty_ch, other_ch) = match id {
            ChannelId::A => (&r.link_a, &r.link_b, &r.ch_a, &r.ch_b),
            ChannelId::B => (&r.link_b, &r.link_a, &r.ch_b, &r.ch_a),
        };
        let bit = SensorChannel::SteerWheelAngle.bit();
        let det = (onset..N)
            .find(|&k| faulty_link[k].suspect_mask & bit != 0)
            .expect("stuck angle not detected");
        assert!(faulty_ch.findings() & findings::OWN_SENSOR != 0);
        assert!(other_ch.findings() & findings::PARTNER_SENSOR != 0);
        assert_eq!(other_link[N - 1].suspect_mask, 0, "healthy side blamed");
        // Roles unchanged, DEGRADED shown from detection on.
        assert!(r.a.iter().skip(1).all(|c| role(c) == ChannelRole::Master));
        assert!(r.b.iter().skip(1).all(|c| role(c) == ChannelRole::Follower));
        assert!(r.a[det + 1..]
            .iter()
            .all(|c| c.channel_status & channel_status::DEGRADED != 0));
        let dev = max_dev(&r.y, &free.y);
        let sw_dev = max_dev(&r.sw_truth, &free.sw_truth);
        println!(
            "[{name}] stuck SW angle on {id:?}: detected {} cycles after onset; path deviation {dev:.3} m; true SW angle deviation {sw_dev:.4} rad",
            det - onset
        );
        assert!(dev < 0.3, "{id:?}: path deviation {dev} m");
        assert!(
            sw_dev < 0.05,
            "{id:?}: steering angle deviation {sw_dev} rad"
        );
    }
}

#[test]
fn yaw_rate_bias_is_attributed_to_the_biased_channel() {
    let cfg = EcuConfig::default();
    for id in [ChannelId::B, ChannelId::A] {
        let r = run(&cfg, Fault::YawBias(id, 1200, 0.05));
        let bit = SensorChannel::YawRate.bit();
        let (faulty, healthy) = match id {
            ChannelId::A => (&r.link_a, &r.link_b),
            ChannelId::B => (&r.link_b, &r.link_a),
        };
        let det = (1200..N)
            .find(|&k| faulty[k].suspect_mask & bit != 0)
            .expect("yaw bias not attributed");
        println!(
            "yaw bias on {id:?}: attributed {} cycles after onset",
            det - 1200
        );
        assert!(healthy.iter().all(|l| l.suspect_mask & bit == 0), "{id:?}");
        assert!(det - 1200 < 50);
    }
}

#[test]
fn latent_stuck_closed_switch_is_found_by_the_periodic_test() {
    let cfg = EcuConfig::default();
    let r = run(&cfg, Fault::SwitchStuckB);
    let period = cfg.redundancy.switch_test_period_cycles as usize;
    let window = cfg.redundancy.switch_test_window_cycles as usize;
    let req = first(&r.b, 0, |c| {
        c.channel_status & channel_status::TEST_SWITCH != 0
    });
    let found = first(&r.b, 0, |c| {
        c.channel_status & channel_status::DEGRADED != 0
    });
    println!("switch test requested at {req}, latent fault reported at {found}");
    // B follows from cycle 0: its 1000th cycle as follower is cycle 999.
    assert_eq!(req, period - 1);
    assert_eq!(found, req + window);
    assert!(r.link_b[found].partner_findings & findings::LATENT_SWITCH != 0);
    assert_eq!(role(&r.b[N - 1]), ChannelRole::Follower); // latent only: keeps following
}
