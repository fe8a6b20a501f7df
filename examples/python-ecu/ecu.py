#!/usr/bin/env python3
"""A steer-by-wire ECU in Python: the paper's fixed-ratio steering (`ecu.mode = "sbw"`).

It joins an sbw-cosim run as the ECU participant, over the same iceoryx2 services and sample
layouts as the Rust ECU, and follows the participant contract (docs/participants.md):

* ports open -> one ready record on `timing` (contract version, layout hash, pid);
* per cycle k: take Tick k (Stop or a bad checksum ends the process, exit status 0); in
  realtime sleep to the tick's release time + offset; wait until PlantTruth k says the plant
  has sent everything of cycle k; take the newest SensorFrame that arrived since the last cycle
  (may be none); compute; publish ActuatorCommand k, then TimingRecord k; notify after each send.

The control law (README.md gives the derivation of the gains):

* road-wheel reference delta_ref = theta_sw / ratio (ratio 17.4), clamped to 35 deg;
* front-wheel motor: v_w = K_P e + K_I int(e) + K_D e' + K_V delta_ref' + K_TA T_a with
  e = delta_ref - delta, then the motor's current limit (a window around its back-EMF) and the
  42 V supply;
* steering-wheel motor (feel): v_s = G_FF (K_S theta + B_S theta' + K_A T_a), clamped to 12 V: a
  centring spring, a damper and a share of the aligning torque, held against the driver.

    ecu.py --prefix P --name NAME --code N [--scenario FILE] [--mode lockstep|realtime]
           [--offset-us U] [--ratio 17.4] [--lockstep-window 4]
"""

import argparse
import math
import os
import signal
import sys
import time

# Run from the repository: leave no __pycache__ beside the sources.
sys.dont_write_bytecode = True
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import sbw_bus as sb  # noqa: E402  (after the path set-up above)

# --- calibration ------------------------------------------------------------------------------
# The plant's front-wheel subsystem as the Rust ECU calibrates it (ecu/src/config.rs
# FrontWheelConfig, from Table 6 of the paper): delta'' = B v - A delta' - T_a / J_W.

R_S = 17.4  # motor-to-kingpin ratio [-]
J_W = 2.44  # steer inertia at the kingpin [kg m^2]
B_W = 41.7  # mechanical damping at the kingpin [N m s/rad]
K_WB = 0.65  # motor constant [N m/A = V s/rad]
R_WA = 0.21  # armature resistance [ohm]
KAPPA = 1.0  # motor efficiency [-]: the plant's motor is lossless (torque = K_wb i)
B = R_S * KAPPA * K_WB / (R_WA * J_W)  # input gain, 19.87 rad/s^2 per V
A = (B_W + R_S**2 * KAPPA * K_WB**2 / R_WA) / J_W  # damping incl. back-EMF, 241.8 1/s

# Front-wheel position loop [V/rad, V/(rad s), V s/rad]. A/B = 12.2 V per rad/s: the plant is
# nearly a rate source (time constant 1/A = 4 ms), so K_P sets the position bandwidth
# B K_P / A = 25 rad/s (the Rust SMC's lambda_2 is 20 1/s). The limit is the tie-rod mode at
# 84 rad/s: on the plant crate K_P = 600 rings it at 15 Hz after a step, 300 leaves a factor 2.
K_P = 300.0
K_I = 1000.0  # integral zero at 3.3 rad/s: the tie-rod twist under a changing T_a, friction
K_D = 1.0  # on e' = delta_ref' - delta': B K_D = 20 1/s on top of the motor's 242 1/s
I_LIMIT_V = 5.0  # bound of the integral term [V]
# Feedforwards: the voltage that moves the wheel at the reference rate against its damping, and
# the one that holds the aligning torque.
K_V = A / B  # 12.2 V per rad/s
K_TA = 1.0 / (J_W * B)  # 0.0206 V per N m
# Current limit: the motor torque stays below its 15 N m rating when the voltage stays within
# R I_max of the back-EMF K r_s delta' (as the Rust ECU does).
EMF_PER_RATE = K_WB * R_S  # 11.3 V per rad/s
WINDOW_V = R_WA * 15.0 / K_WB  # 4.85 V
FW_LIMIT_V = 42.0  # front motor supply [V]
ANGLE_LIMIT_RAD = 0.61  # road-wheel command limit, 35 deg

# Steering feel [N m/rad, N m s/rad, -] and the SW motor's volts per N m held at the column
# (R_sa G / K_sb = 0.1685 x 0.49 / 0.045, Table 6). With the paper's gyrator signs a positive
# voltage turns the wheel negatively (plant sign -1), so +v_s is a restoring torque for theta > 0.
K_S = 0.5  # centring: the Rust ECU's feel-model K_s
B_S = 0.05  # extra damping: as much again as the shorted motor's own back-EMF damping
K_A = 0.006  # aligning-torque share: the Rust ECU's k_a (0.46 N m at the motor at 0.4 g)
G_FF = 0.1685 * 0.49 / 0.045  # 1.835 V per N m
SW_LIMIT_V = 12.0  # steering-wheel motor supply [V]

# Yaw-rate reference gamma_d = V delta / (l + K_u V^2) (eq 63-64, nominal unladen car), bounded
# by 0.85 mu g / V: published for the recording, not used by the fixed-ratio law.
WHEELBASE_M = 1.2247 + 1.4373
K_U = 1300.0 * (1.4373 * 165e3 - 1.2247 * 165e3) / (WHEELBASE_M * 165e3 * 165e3)
YAW_BOUND_M_S2 = 0.85 * 0.9 * 9.81

LOSS_CYCLES = 5  # frames missing in a row before the motors are switched off (SafeState)
FALLBACK_PERIOD_S = 1e-3

# monitor_flags bits (docs/ecu.md)
NO_DATA = 1 << 0
STALE = 1 << 1
SOME_LOST = 1 << 2
REPEATED = 1 << 3
OUT_OF_ORDER = 1 << 4
BAD_CHECKSUM = 1 << 5
WRONG_SOURCE = 1 << 6
FRAME_REJECTED = 1 << 7
CHANNEL_INVALID = 8  # + channel code
CHANNEL_IMPLAUSIBLE = 19  # + channel code

_CH = sb.SensorChannel
_USED = (
    (_CH.SteerWheelAngle, "steer_wheel_angle_rad"),
    (_CH.SteerWheelRate, "steer_wheel_rate_rad_s"),
    (_CH.RoadWheelAngle, "road_wheel_angle_rad"),
    (_CH.RoadWheelRate, "road_wheel_rate_rad_s"),
    (_CH.Speed, "speed_m_s"),
    (_CH.AligningTorque, "aligning_torque_nm"),
)


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class FixedRatioSbw:
    """The ECU's step: sensor sample of cycle k (or None) -> ActuatorCommand k. No I/O."""

    def __init__(self, ratio: float):
        self.ratio = ratio
        self.state = sb.EcuState.Init
        self.integral_v = 0.0
        self.last_sequence = None
        self.loss = 0
        self.prev_rw = None
        self.rw_rate_est = 0.0
        self.held_ref = 0.0
        self.last = sb.ActuatorCommand()

    def _monitor(self, s, cycle: int):
        """E2E check of the frame (as `E2eMonitor::check`): (usable, flags)."""
        if s is None:
            return False, NO_DATA
        if not sb.checksum_ok(s):
            return False, BAD_CHECKSUM | FRAME_REJECTED
        if s.stamp.source != sb.ParticipantId.Plant:
            return False, WRONG_SOURCE | FRAME_REJECTED
        seq = s.stamp.sequence
        flags = 0
        if self.last_sequence is not None:
            if seq == self.last_sequence:
                return False, REPEATED | FRAME_REJECTED
            if seq < self.last_sequence:
                return False, OUT_OF_ORDER | FRAME_REJECTED
            if seq > self.last_sequence + 1:
                flags |= SOME_LOST
        self.last_sequence = seq
        if s.stamp.cycle < cycle:
            return False, flags | STALE | FRAME_REJECTED
        return True, flags

    def step(self, s, cycle: int, dt: float, out) -> None:
        """Fills ``out`` (an ActuatorCommand) for cycle ``cycle``."""
        usable, flags = self._monitor(s, cycle)
        ok = {}
        if usable:
            f = s.payload
            for ch, field in _USED:
                v = getattr(f, field)
                if not f.valid_mask & ch.bit:
                    flags |= 1 << (CHANNEL_INVALID + ch)
                    ok[ch] = None
                elif not math.isfinite(v):
                    flags |= 1 << (CHANNEL_IMPLAUSIBLE + ch)
                    ok[ch] = None
                else:
                    ok[ch] = v
        rw = ok.get(_CH.RoadWheelAngle)
        sw = ok.get(_CH.SteerWheelAngle)

        if not usable or rw is None:
            # Nothing to steer by: repeat the last command while the loss is short, then both
            # motors off so the wheels self-align (the Rust ECU's SafeState).
            self.loss += 1
            if usable or self.loss >= LOSS_CYCLES or self.state == sb.EcuState.Init:
                if self.state != sb.EcuState.Init:
                    self.state = sb.EcuState.SafeState
                self.last.sw_motor_voltage_v = 0.0
                self.last.fw_motor_voltage_v = 0.0
                self.integral_v = 0.0
                self.prev_rw = None
            self._publish(out, flags)
            return
        self.loss = 0

        # Road-wheel rate: the sensor, else a difference of the angle (low-passed, 5 ms).
        diff = 0.0 if self.prev_rw is None else (rw - self.prev_rw) / dt
        self.rw_rate_est += (diff - self.rw_rate_est) * min(dt / 0.005, 1.0)
        self.prev_rw = rw
        rw_rate = ok.get(_CH.RoadWheelRate)
        if rw_rate is None:
            rw_rate = self.rw_rate_est
        ta = ok.get(_CH.AligningTorque) or 0.0
        sw_rate = ok.get(_CH.SteerWheelRate) or 0.0

        if sw is None:
            # The driver's angle is lost: hold the last road-wheel reference, no feel torque.
            self.state = sb.EcuState.HoldAndRamp
            ref, ref_rate = self.held_ref, 0.0
            vs = 0.0
        else:
            self.state = sb.EcuState.Normal
            ref = sw / self.ratio
            ref_rate = sw_rate / self.ratio
            if abs(ref) > ANGLE_LIMIT_RAD:
                ref, ref_rate = math.copysign(ANGLE_LIMIT_RAD, ref), 0.0
            self.held_ref = ref
            vs = clamp(G_FF * (K_S * sw + B_S * sw_rate + K_A * ta), -SW_LIMIT_V, SW_LIMIT_V)

        e = ref - rw
        v_free = K_P * e + K_D * (ref_rate - rw_rate) + K_V * ref_rate + K_TA * ta
        emf = EMF_PER_RATE * rw_rate
        lo = max(emf - WINDOW_V, -FW_LIMIT_V)
        hi = min(emf + WINDOW_V, FW_LIMIT_V)
        candidate = clamp(self.integral_v + K_I * e * dt, -I_LIMIT_V, I_LIMIT_V)
        v_try = v_free + candidate
        # Conditional integration: not while the output is limited and e pushes further out.
        if not ((v_try > hi and e > 0.0) or (v_try < lo and e < 0.0)):
            self.integral_v = candidate
        vw = clamp(v_free + self.integral_v, lo, hi)

        c = self.last
        c.sw_motor_voltage_v = vs
        c.fw_motor_voltage_v = vw
        c.road_wheel_angle_ref_rad = ref
        # No steering-wheel position loop: the wheel is the driver's; the angle the road-wheel
        # reference was made from is published as the steering-wheel reference.
        c.steer_wheel_angle_ref_rad = sw if sw is not None else c.steer_wheel_angle_ref_rad
        speed = ok.get(_CH.Speed)
        c.yaw_rate_ref_rad_s = self._yaw_ref(ref, speed) if speed is not None else 0.0
        self._publish(out, flags)

    @staticmethod
    def _yaw_ref(delta: float, speed: float) -> float:
        v = abs(speed)
        gamma = v * delta / (WHEELBASE_M + K_U * v * v)
        bound = YAW_BOUND_M_S2 / max(v, 1.0)
        return clamp(gamma, -bound, bound)

    def _publish(self, out, flags: int) -> None:
        c = self.last
        c.ecu_state = int(self.state)
        c.ecu_mode = int(sb.EcuMode.Sbw)
        c.monitor_flags = flags
        c.afs_correction_rad = 0.0
        c.lateral_velocity_est_m_s = 0.0
        c.channel_status = 0
        sb.copy_into(out, c)


# --- the participant shell --------------------------------------------------------------------

HANG_TIMEOUT_NS = 10_000_000_000  # lockstep: longest wait for the plant before going on
SLICE_NS = 1_000_000  # longest single block: stop requests and a lost wake-up are seen this fast
SPIN_SLEEP_S = 50e-6  # realtime, close to a deadline: poll with short sleeps instead of blocking


_stop_requested = False


def request_stop() -> None:
    """Ends the run for this process: every wait returns within one slice and the loop exits."""
    global _stop_requested
    _stop_requested = True


class Shell:
    """Ports, waits and the per-cycle contract around :class:`FixedRatioSbw`."""

    def __init__(self, args):
        self.args = args
        self.code = args.code
        self.realtime = args.mode == "realtime"
        self.stopping = False  # a Stop tick (or a bad one) was seen
        self.parent = os.getppid()
        self.bus = sb.Bus(args.prefix, args.name)
        self.ticks = self.bus.subscriber("tick", sb.TickSample)
        # Not woken by sensor frames: the truth follows them and says the cycle is complete.
        self.sensors = self.bus.subscriber("sensors", sb.SensorSample, wake=False)
        self.truth = self.bus.subscriber("truth", sb.TruthSample)
        self.act_out = self.bus.publisher("actuators", sb.ActuatorSample)
        self.timing_out = self.bus.publisher("timing", sb.TimingSample)
        self.law = FixedRatioSbw(args.ratio)
        if self.realtime and not sb.minimise_timer_slack():
            print("ecu.py: could not lower the timer slack", file=sys.stderr)
        # Preallocated samples: the loop allocates only what iceoryx2 and Python's ints do.
        self.pending = []  # ticks received, not yet taken (oldest first)
        self.tick_buf = sb.TickSample()
        self.sensor_buf = sb.SensorSample()
        self.sensor_new = sb.SensorSample()
        self.truth_buf = sb.TruthSample()
        self.truth_cycle = None
        self.truth_published_ns = 0
        self.act = sb.ActuatorSample()
        self.rec = sb.TimingSample()
        self.offset_ns = None if args.offset_us is None else args.offset_us * 1000

    def alive(self) -> bool:
        """False once SIGTERM/SIGINT arrived or the process that started us is gone."""
        if not _stop_requested and os.getppid() != self.parent:
            request_stop()
        return not _stop_requested

    def ready(self) -> None:
        r = sb.ready_record(self.code, os.getpid(), self.timing_out.next_sequence())
        self.timing_out.send(r)

    def _drain_ticks(self) -> None:
        """Moves arrived ticks to `pending`; a Stop tick or a corrupted one ends the run."""
        while self.ticks.receive_into(self.tick_buf):
            t = sb.TickSample()
            sb.copy_into(t, self.tick_buf)
            self.pending.append(t)
            p = self.tick_buf.payload
            if p.command == sb.TickCommand.Stop or not sb.checksum_ok(self.tick_buf):
                self.stopping = True
        del self.pending[: max(len(self.pending) - sb.RING, 0)]

    def _drain_truth(self) -> None:
        while self.truth.receive_into(self.truth_buf):
            self.truth_cycle = self.truth_buf.stamp.cycle
            self.truth_published_ns = self.truth_buf.stamp.publish_time_ns

    def _wait(self, ready, deadline_ns: int) -> bool:
        """Waits until ``ready()``; False on the deadline, a stop request or a Stop tick."""
        while True:
            if ready():
                return True
            if not self.alive() or self.stopping:
                return False
            left = deadline_ns - sb.monotonic_ns()
            if left <= 0:
                return False
            if self.realtime and left < 2 * SLICE_NS:
                # The WaitSet's timeout has millisecond granularity: too coarse this close to a
                # deadline, so poll (the event is still the fast path when it comes first).
                time.sleep(min(SPIN_SLEEP_S, left * 1e-9))
            else:
                self.bus.wait(min(left, SLICE_NS))

    def next_tick(self):
        """The next tick to compute, or None when the run is over for this process."""

        def have():
            self._drain_ticks()
            return bool(self.pending) or self.stopping

        if not self._wait(have, 2**63) or self.stopping:
            return None
        if self.realtime:
            # Realtime takes the newest tick (the ones never seen are closed cycles).
            t = self.pending[-1]
            self.pending.clear()
        else:
            # Lockstep takes every tick in order. The supervisor releases at most a window
            # ahead of the cycle it collects, so a backlog of a whole window means this process
            # was stopped meanwhile (a freeze): those cycles are closed, take the newest.
            behind = self.pending[-1].payload.cycle - self.pending[0].payload.cycle
            if behind >= self.args.lockstep_window:
                del self.pending[:-1]
            t = self.pending.pop(0)
        return t.payload

    def run(self) -> None:
        self.ready()
        while True:
            tick = self.next_tick()
            if tick is None:
                return
            k = tick.cycle
            period_ns = tick.period_ns or int(FALLBACK_PERIOD_S * 1e9)
            # Wake: realtime sleeps to its own slot of the cycle (offset, default 10 %).
            if self.realtime and tick.release_time_ns > 0:
                offset = period_ns // 10 if self.offset_ns is None else self.offset_ns
                at = tick.release_time_ns + offset
                # A timer wake-up only when the release is still ahead (TimerWake flag).
                timer = sb.monotonic_ns() < at
                if timer:
                    sb.sleep_until_ns(at, self.alive)
                wake = sb.monotonic_ns()
                latency = max(wake - at, 0)
                # Inputs are waited for until 80 % into the cycle (the Rust shells: 90 %), so
                # that this slower step and its two sends still end inside the cycle.
                deadline = tick.release_time_ns + period_ns * 8 // 10
            else:
                at = 0
                timer = False
                wake = sb.monotonic_ns()
                latency = 0
                deadline = wake + HANG_TIMEOUT_NS
            flags = sb.TimingFlag.TimerWake if timer else 0

            # The truth of cycle k: the plant has sent every frame of k (none under a loss,
            # several when babbling).
            def plant_done():
                self._drain_truth()
                self._drain_ticks()  # sees a Stop while waiting
                return self.truth_cycle is not None and self.truth_cycle >= k

            if not self._wait(plant_done, deadline):
                if not self.alive() or self.stopping:
                    return
                flags |= sb.TimingFlag.InputMissing
                input_at = sb.monotonic_ns()
            else:
                input_at = self.truth_published_ns
            start = sb.monotonic_ns()
            got = False
            while self.sensors.receive_into(self.sensor_buf):
                got = True
                sb.copy_into(self.sensor_new, self.sensor_buf)

            dt = period_ns * 1e-9
            self.law.step(self.sensor_new if got else None, k, dt, self.act.payload)
            sb.seal(self.act, self.code, k, self.act_out.next_sequence())
            self.act_out.send(self.act)
            sent = sb.monotonic_ns()

            end = sb.monotonic_ns()
            if tick.release_time_ns > 0 and end > tick.release_time_ns + period_ns:
                flags |= sb.TimingFlag.DeadlineMiss
            r = self.rec.payload
            r.cycle = k
            r.wake_time_ns = wake
            r.wake_latency_ns = latency
            r.exec_ns = sent - start
            r.e2e_latency_ns = 0
            # Phases from the scheduled release (realtime only).
            r.input_wait_ns = max(input_at - at, 0) if at else 0
            r.start_latency_ns = max(start - at, 0) if at else 0
            r.participant = self.code
            r.flags = int(flags)
            sb.seal(self.rec, self.code, k, self.timing_out.next_sequence())
            self.timing_out.send(self.rec)

    def close(self) -> None:
        self.bus.close()


def scenario_defaults(path):
    """(mode, ratio) from a scenario file: `timing.mode`, `ecu.vehicle.overall_steering_ratio`;
    None for what it does not say."""
    if not path:
        return None, None
    try:
        import tomllib
    except ImportError:  # Python < 3.11: the command line must say it
        print("ecu.py: no tomllib, scenario not read", file=sys.stderr)
        return None, None
    with open(path, "rb") as f:
        s = tomllib.load(f)
    mode = s.get("timing", {}).get("mode")
    ecu = s.get("ecu", {})
    ratio = ecu.get("vehicle", {}).get("overall_steering_ratio")
    if ecu.get("mode", "sbw") != "sbw":
        print(
            f"ecu.py: scenario asks for ecu.mode = {ecu.get('mode')!r}; this ECU runs 'sbw'",
            file=sys.stderr,
        )
    return mode, ratio


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Fixed-ratio steer-by-wire ECU for sbw-cosim")
    ap.add_argument("--prefix", required=True, help="run prefix (iceoryx2 global.prefix)")
    ap.add_argument("--name", default="ecu", help="iceoryx2 node name")
    ap.add_argument("--code", type=int, default=int(sb.ParticipantId.Ecu), help="participant code")
    ap.add_argument("--scenario", help="scenario file (timing.mode, the steering ratio)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"))
    ap.add_argument("--offset-us", type=int, help="realtime: wake this long after the release")
    ap.add_argument("--ratio", type=float, help="steering ratio (default 17.4)")
    ap.add_argument(
        "--lockstep-window",
        type=int,
        default=4,
        help="ticks the supervisor releases ahead in lockstep (default 4, its largest)",
    )
    args = ap.parse_args(argv)
    mode, ratio = scenario_defaults(args.scenario)
    args.mode = args.mode or (mode if mode in ("lockstep", "realtime") else "lockstep")
    args.ratio = args.ratio or ratio or 17.4
    if not args.ratio > 0.0:
        ap.error("--ratio must be positive")
    if args.lockstep_window < 1:
        ap.error("--lockstep-window must be at least 1")

    # Before the ports open, so a SIGTERM during start-up is not lost either.
    signal.signal(signal.SIGTERM, lambda _sig, _frame: request_stop())
    signal.signal(signal.SIGINT, lambda _sig, _frame: request_stop())
    shell = Shell(args)
    try:
        shell.run()
    finally:
        shell.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
