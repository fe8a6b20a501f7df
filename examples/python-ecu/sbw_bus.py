"""The sbw-cosim bus contract in Python: sample layouts, E2E sealing and the iceoryx2 transport.

Everything a Python participant needs to join a run (docs/participants.md has the rules):

* ``ctypes`` structures with the layouts of ``bus-types/src/lib.rs``, field for field, and the
  ``Sample<T>`` wrappers (``Stamp`` then payload) under the Rust iceoryx2 type names
  (``sbw::Sample<SensorFrame>``, ...), so the services open with the Rust participants' types;
* the codes of the enums that cross the bus as ``u32``;
* CRC-32/AUTOSAR and :func:`seal` / :func:`checksum_ok`, the same bytes as ``Sample::seal``;
* :func:`layout_text` / :func:`layout_hash`, computed from the ``ctypes`` definitions below in
  the canonical format of ``bus-types/src/contract.rs``: equal hashes mean equal layouts;
* :class:`Bus`, a thin iceoryx2 adapter with the Rust side's service settings.

The module imports ``iceoryx2`` only when a :class:`Bus` is made, so the layout and CRC parts
work with a bare interpreter (``python3 check_layout.py``).
"""

import ctypes
import enum
import struct
import time

# --- versions and fixed numbers ---------------------------------------------------------------

#: Version of the participant protocol (handshake, cycle rules, services), `CONTRACT_VERSION`.
CONTRACT_VERSION = 3
#: Version of the sample layouts, `BUS_LAYOUT_VERSION` (the layout hash supersedes it).
BUS_LAYOUT_VERSION = 1
#: Cycle number of the ready record a participant sends once its ports are open.
READY_CYCLE = 2**64 - 1
#: Fault slots carried in every Tick.
MAX_ACTIVE_FAULTS = 8
#: Samples a subscriber buffers (`transport::RING`).
RING = 16


# --- enum codes (bus-types/src/lib.rs, faults.rs) ---------------------------------------------


class ParticipantId(enum.IntEnum):
    """Who published a sample (`Stamp.source`, `TimingRecord.participant`)."""

    Supervisor = 0
    Driver = 1
    Plant = 2
    Ecu = 3


class TickCommand(enum.IntEnum):
    """What the supervisor asks of the participants in a Tick."""

    Step = 0
    Stop = 1


class EcuMode(enum.IntEnum):
    """Controller set of the ECU (`ActuatorCommand.ecu_mode`)."""

    SbwAfs = 0
    Sbw = 1
    Conventional = 2
    OpenLoop = 3


class EcuState(enum.IntEnum):
    """State of the ECU's degradation state machine (`ActuatorCommand.ecu_state`)."""

    Init = 0
    Normal = 1
    DegradedNoAfs = 2
    HoldAndRamp = 3
    SafeState = 4
    Passive = 5


class PlantStatus(enum.IntEnum):
    """Plant status (`PlantTruth.status`)."""

    Ok = 0
    NonFinite = 1
    Exploded = 2


class TimingFlag(enum.IntFlag):
    """Bits of `TimingRecord.flags`."""

    DeadlineMiss = 1
    InputMissing = 2
    TimerWake = 4


class SensorChannel(enum.IntEnum):
    """A sensor of the SensorFrame; bit ``1 << code`` of `valid_mask` says it is valid."""

    SteerWheelAngle = 0
    SteerWheelRate = 1
    ColumnTorque = 2
    RoadWheelAngle = 3
    RoadWheelRate = 4
    YawRate = 5
    LateralAccel = 6
    Speed = 7
    AligningTorque = 8
    SwMotorCurrent = 9
    FwMotorCurrent = 10

    @property
    def bit(self) -> int:
        """The channel's bit in `valid_mask`."""
        return 1 << int(self)


#: `valid_mask` with every sensor valid.
ALL_VALID = (1 << 11) - 1


# --- layouts ----------------------------------------------------------------------------------
# Field names and order exactly as in Rust. ctypes lays out a Structure like a C compiler (natural
# alignment), which is what #[repr(C)] does; the layout hash below checks it field by field.

u32 = ctypes.c_uint32
u64 = ctypes.c_uint64
f64 = ctypes.c_double


class _Bus(ctypes.Structure):
    """A bus structure: named in iceoryx2 as ``sbw::<Name>``."""

    @classmethod
    def type_name(cls) -> str:
        """iceoryx2 type name (the convention of the iceoryx2 Python bindings' `get_type_name`)."""
        return "sbw::" + cls.__name__

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={getattr(self, n)!r}" for n, _ in self._fields_)
        return f"{type(self).__name__}({body})"


class Stamp(_Bus):
    """The E2E header of every sample."""

    _fields_ = [
        ("cycle", u64),
        ("sequence", u64),
        ("publish_time_ns", u64),
        ("source", u32),
        ("checksum", u32),
    ]


class FaultSlot(_Bus):
    """One active fault, as carried in the Tick."""

    _fields_ = [
        ("kind", u32),
        ("target", u32),
        ("schedule_index", u32),
        ("channel", u32),
        ("start_cycle", u64),
        ("param0", f64),
        ("param1", f64),
        ("seed", u64),
    ]


class Tick(_Bus):
    """Supervisor -> all: release of a cycle, with its active faults."""

    DATA_ID = 0x5B01
    _fields_ = [
        ("cycle", u64),
        ("time_s", f64),
        ("period_ns", u64),
        ("release_time_ns", u64),
        ("command", u32),
        ("active_faults", u32),
        ("faults", FaultSlot * MAX_ACTIVE_FAULTS),
    ]

    def protected_len(self) -> int:
        """Bytes the checksum covers: the header and the active fault slots only (no consumer
        reads a slot past `active_faults`, see `protected_bytes` in lib.rs)."""
        n = min(self.active_faults, MAX_ACTIVE_FAULTS)
        return Tick.faults.offset + n * ctypes.sizeof(FaultSlot)


class DriverCommand(_Bus):
    """Driver -> plant."""

    DATA_ID = 0x5B02
    _fields_ = [
        ("driver_torque_nm", f64),
        ("steer_wheel_angle_target_rad", f64),
        ("speed_target_m_s", f64),
    ]


class SensorFrame(_Bus):
    """Plant -> ECU: what an ECU can measure."""

    DATA_ID = 0x5B03
    _fields_ = [
        ("steer_wheel_angle_rad", f64),
        ("steer_wheel_rate_rad_s", f64),
        ("column_torque_nm", f64),
        ("road_wheel_angle_rad", f64),
        ("road_wheel_rate_rad_s", f64),
        ("yaw_rate_rad_s", f64),
        ("lateral_accel_m_s2", f64),
        ("speed_m_s", f64),
        ("aligning_torque_nm", f64),
        ("sw_motor_current_a", f64),
        ("fw_motor_current_a", f64),
        ("valid_mask", u32),
        ("actuator_status", u32),
    ]


class ActuatorCommand(_Bus):
    """ECU -> plant: motor voltages, state and the ECU's references."""

    DATA_ID = 0x5B04
    _fields_ = [
        ("sw_motor_voltage_v", f64),
        ("fw_motor_voltage_v", f64),
        ("yaw_rate_ref_rad_s", f64),
        ("steer_wheel_angle_ref_rad", f64),
        ("road_wheel_angle_ref_rad", f64),
        ("afs_correction_rad", f64),
        ("lateral_velocity_est_m_s", f64),
        ("ecu_state", u32),
        ("ecu_mode", u32),
        ("monitor_flags", u32),
        ("channel_status", u32),
    ]


class PlantTruth(_Bus):
    """Plant -> driver, supervisor: the true state (an ECU uses only its cycle number)."""

    DATA_ID = 0x5B05
    _fields_ = [
        ("time_s", f64),
        ("x_m", f64),
        ("y_m", f64),
        ("psi_rad", f64),
        ("vx_m_s", f64),
        ("vy_m_s", f64),
        ("yaw_rate_rad_s", f64),
        ("ay_m_s2", f64),
        ("roll_rad", f64),
        ("driver_torque_nm", f64),
        ("steer_wheel_angle_rad", f64),
        ("steer_wheel_rate_rad_s", f64),
        ("road_wheel_angle_rad", f64),
        ("sw_motor_torque_nm", f64),
        ("fw_motor_torque_nm", f64),
        ("aligning_torque_nm", f64),
        ("sw_motor_voltage_v", f64),
        ("fw_motor_voltage_v", f64),
        ("status", u32),
        ("bad_state_index", u32),
    ]


class TimingRecord(_Bus):
    """Participant -> supervisor, once per cycle (and once as the ready record)."""

    DATA_ID = 0x5B06
    _fields_ = [
        ("cycle", u64),
        ("wake_time_ns", u64),
        ("wake_latency_ns", u64),
        ("exec_ns", u64),
        ("e2e_latency_ns", u64),
        ("input_wait_ns", u64),
        ("start_latency_ns", u64),
        ("participant", u32),
        ("flags", u32),
    ]


class CrossLink(_Bus):
    """Redundant ECU channel -> the other channel (not used by a single-channel ECU)."""

    DATA_ID = 0x5B07
    _fields_ = [
        ("steer_wheel_angle_rad", f64),
        ("steer_wheel_rate_rad_s", f64),
        ("column_torque_nm", f64),
        ("road_wheel_angle_rad", f64),
        ("road_wheel_rate_rad_s", f64),
        ("yaw_rate_rad_s", f64),
        ("lateral_accel_m_s2", f64),
        ("speed_m_s", f64),
        ("fw_voltage_computed_v", f64),
        ("fw_voltage_applied_v", f64),
        ("sw_voltage_computed_v", f64),
        ("road_wheel_angle_ref_rad", f64),
        ("steer_wheel_angle_ref_rad", f64),
        ("reserved_f", f64),
        ("valid_mask", u32),
        ("suspect_mask", u32),
        ("role", u32),
        ("partner_findings", u32),
    ]


def _sample_of(payload):
    """The ``Sample<payload>`` structure: Stamp, then the payload."""

    class _Sample(_Bus):
        _fields_ = [("stamp", Stamp), ("payload", payload)]
        PAYLOAD = payload

        @classmethod
        def type_name(cls) -> str:
            # The hand-written ZeroCopySend impl of Sample<T> in lib.rs: language neutral.
            return f"sbw::Sample<{payload.__name__}>"

    _Sample.__name__ = _Sample.__qualname__ = payload.__name__ + "Sample"
    return _Sample


TickSample = _sample_of(Tick)
DriverSample = _sample_of(DriverCommand)
SensorSample = _sample_of(SensorFrame)
ActuatorSample = _sample_of(ActuatorCommand)
TruthSample = _sample_of(PlantTruth)
TimingSample = _sample_of(TimingRecord)
CrossLinkSample = _sample_of(CrossLink)

#: Every structure, in the order of the canonical layout text.
LAYOUT_TYPES = (
    Stamp,
    FaultSlot,
    Tick,
    DriverCommand,
    SensorFrame,
    ActuatorCommand,
    PlantTruth,
    TimingRecord,
    CrossLink,
)
#: Every payload type.
PAYLOAD_TYPES = (
    Tick,
    DriverCommand,
    SensorFrame,
    ActuatorCommand,
    PlantTruth,
    TimingRecord,
    CrossLink,
)
#: Every Sample<T> wrapper.
SAMPLE_TYPES = (
    TickSample,
    DriverSample,
    SensorSample,
    ActuatorSample,
    TruthSample,
    TimingSample,
    CrossLinkSample,
)


# --- layout text and hash (bus-types/src/contract.rs) -----------------------------------------

_SCALAR_NAMES = {
    (ctypes.c_uint32, 4): "u32",
    (ctypes.c_uint64, 8): "u64",
    (ctypes.c_int32, 4): "i32",
    (ctypes.c_double, 8): "f64",
}


def _kind(ctype) -> str:
    """The canonical name of a field type: u64, f64, ..., or ``FaultSlot[8]`` for an array."""
    if issubclass(ctype, ctypes.Array):
        return f"{_kind(ctype._type_)}[{ctype._length_}]"
    if issubclass(ctype, ctypes.Structure):
        return ctype.__name__
    # ctypes aliases (c_uint64 is c_ulong on Linux): compare by identity of the base and size.
    for (base, size), name in _SCALAR_NAMES.items():
        if ctype is base or (ctype._type_ == base._type_ and ctypes.sizeof(ctype) == size):
            return name
    raise TypeError(f"no canonical name for {ctype!r}")


def layout_text() -> str:
    """The canonical layout text: ``Name:size{field@offset:type,...}`` joined by ``;``, read from
    the ctypes definitions (sizes and offsets as ctypes computes them)."""
    parts = []
    for t in LAYOUT_TYPES:
        fields = ",".join(f"{n}@{getattr(t, n).offset}:{_kind(c)}" for n, c in t._fields_)
        parts.append(f"{t.__name__}:{ctypes.sizeof(t)}{{{fields}}}")
    return ";".join(parts)


def fnv1a64(data: bytes) -> int:
    """FNV-1a, 64 bit."""
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def layout_hash() -> int:
    """FNV-1a-64 of :func:`layout_text`: equals `bus_types::contract::layout_hash()` exactly when
    every layout matches."""
    return fnv1a64(layout_text().encode("ascii"))


# --- CRC-32/AUTOSAR and sealing (bus-types/src/e2e.rs) ----------------------------------------


def _crc_table(poly_normal: int):
    # Reflected (LSB-first) table of the polynomial: AUTOSAR's CRC-32 has refin = refout = true.
    poly = int(f"{poly_normal:032b}"[::-1], 2)
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_CRC_TABLE = _crc_table(0xF4ACFB13)


def crc32_autosar_update(crc: int, data) -> int:
    """Feeds ``data`` (bytes-like) into a running, not yet finalised register ``crc``."""
    t = _CRC_TABLE
    for b in data:
        crc = t[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc


def crc32_autosar(data) -> int:
    """CRC-32/AUTOSAR (poly 0xF4ACFB13, init and xorout 0xFFFFFFFF, reflected); the check value
    of ``b"123456789"`` is 0x1697D06A."""
    return crc32_autosar_update(0xFFFFFFFF, data) ^ 0xFFFFFFFF


_HEADER = struct.Struct("<IQQI")  # data id, cycle, sequence, source: little endian, no padding


def checksum(data_id: int, cycle: int, sequence: int, source: int, payload) -> int:
    """The E2E checksum over data id, cycle, sequence, source and the payload bytes."""
    crc = crc32_autosar_update(0xFFFFFFFF, _HEADER.pack(data_id, cycle, sequence, source))
    return crc32_autosar_update(crc, payload) ^ 0xFFFFFFFF


def protected_bytes(payload) -> bytes:
    """The payload bytes the checksum covers (one copy: iterating a bytes object is the fastest
    way through a pure-Python CRC loop)."""
    n = payload.protected_len() if isinstance(payload, Tick) else ctypes.sizeof(payload)
    return ctypes.string_at(ctypes.addressof(payload), n)


def compute_checksum(sample) -> int:
    """`Sample::compute_checksum`: the checksum the sample's stamp should carry."""
    s = sample.stamp
    return checksum(
        sample.PAYLOAD.DATA_ID, s.cycle, s.sequence, s.source, protected_bytes(sample.payload)
    )


def checksum_ok(sample) -> bool:
    """`Sample::checksum_ok`: True if the stored checksum matches the content."""
    return sample.stamp.checksum == compute_checksum(sample)


def seal(sample, source: int, cycle: int, sequence: int, publish_time_ns: int = 0):
    """`Sample::seal`: fills the stamp and computes the checksum (publish time is not covered:
    it is a measurement, written again just before sending). Returns ``sample``."""
    s = sample.stamp
    s.cycle = cycle
    s.sequence = sequence
    s.publish_time_ns = publish_time_ns
    s.source = int(source)
    s.checksum = 0
    s.checksum = compute_checksum(sample)
    return sample


def copy_into(dst, src) -> None:
    """Copies structure ``src`` into ``dst`` of the same type, in place (no new object)."""
    ctypes.memmove(ctypes.addressof(dst), ctypes.addressof(src), ctypes.sizeof(dst))


def ready_record(participant: int, pid: int, sequence: int = 0):
    """The sealed ready record of this build (`ReadyRecord::to_timing`): the layout hash in
    `wake_time_ns`, the contract version in `wake_latency_ns`, the pid in `exec_ns`;
    ``sequence`` is the publisher's next sequence number."""
    s = TimingSample()
    r = s.payload
    r.cycle = READY_CYCLE
    r.wake_time_ns = layout_hash()
    r.wake_latency_ns = CONTRACT_VERSION
    r.exec_ns = pid
    r.participant = int(participant)
    return seal(s, participant, READY_CYCLE, sequence)


# --- time -------------------------------------------------------------------------------------


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC [ns], the clock of every time on the bus."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


try:
    _libc = ctypes.CDLL(None, use_errno=True)
    _clock_nanosleep = _libc.clock_nanosleep
    _clock_nanosleep.argtypes = [
        ctypes.c_int,
        ctypes.c_int,
        ctypes.POINTER(_Timespec),
        ctypes.POINTER(_Timespec),
    ]
    _clock_nanosleep.restype = ctypes.c_int
except (OSError, AttributeError):  # not Linux/glibc: fall back to relative sleeps
    _clock_nanosleep = None

_TIMER_ABSTIME = 1
_EINTR = 4


def sleep_until_ns(at_ns: int, keep_going=lambda: True) -> None:
    """Sleeps until CLOCK_MONOTONIC reaches ``at_ns``: an absolute ``clock_nanosleep``, so the
    wake-up does not drift with the time spent computing it. A signal ends the sleep early when
    ``keep_going()`` turns false."""
    if _clock_nanosleep is not None:
        ts = _Timespec(at_ns // 1_000_000_000, at_ns % 1_000_000_000)
        while _clock_nanosleep(time.CLOCK_MONOTONIC, _TIMER_ABSTIME, ts, None) == _EINTR:
            if not keep_going():
                return
        return
    while keep_going():
        left = at_ns - monotonic_ns()
        if left <= 0:
            return
        time.sleep(left * 1e-9)


def minimise_timer_slack() -> bool:
    """Asks the kernel for 1 ns timer slack (``prctl(PR_SET_TIMERSLACK)``), as the Rust shells
    do in realtime: the default 50 us would be added to every sleep's wake-up. True if granted."""
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    pr_set_timerslack = 29
    zero = ctypes.c_ulong(0)
    return prctl(pr_set_timerslack, ctypes.c_ulong(1), zero, zero, zero) == 0


# --- transport (transport/src/lib.rs) ---------------------------------------------------------


class Publisher:
    """A publisher with the event notifier of its topic: :meth:`send` stamps the publish time,
    sends a copy and notifies, as every participant must (the others may be waiting on the
    event)."""

    def __init__(self, port, notifier):
        self._port = port
        self._notifier = notifier
        self.sent = 0

    def next_sequence(self) -> int:
        """The sequence number of the next sample (+1 per sample sent, from 0)."""
        return self.sent

    def send(self, sample) -> int:
        """Sends a sealed ``sample``; returns its publish time [ns]."""
        t = monotonic_ns()
        sample.stamp.publish_time_ns = t
        self._port.send_copy(sample)
        self.sent += 1
        self._notifier.notify()
        return t

    def close(self):
        self._notifier.delete()
        self._port.delete()


class Subscriber:
    """A subscriber that copies each pending sample into a caller-owned structure."""

    def __init__(self, port, sample_type):
        self._port = port
        self._size = ctypes.sizeof(sample_type)
        self.arrivals = 0

    def receive_into(self, dst) -> bool:
        """Copies the oldest pending sample into ``dst``; False if none is pending. The loan is
        returned at once: the service allows each subscriber only two borrowed samples."""
        s = self._port.receive()
        if s is None:
            return False
        ctypes.memmove(ctypes.addressof(dst), s.payload_ptr, self._size)
        s.delete()
        self.arrivals += 1
        return True

    def close(self):
        self._port.delete()


class Bus:
    """One node of run ``prefix``: iceoryx2 ``global.prefix`` = the run prefix, services named
    ``<prefix>/<topic>``, every setting as the Rust participants open them (`Bus::pubsub` and
    `Bus::event` in transport.rs), so whoever comes first creates and the rest open."""

    def __init__(self, prefix: str, name: str):
        import iceoryx2 as iox2  # only here: the layout and CRC parts need no iceoryx2

        self._iox2 = iox2
        self.prefix = prefix
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(prefix)
        # Signals stay with the program (it exits cleanly on SIGTERM by itself).
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(name))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        self._ports = []
        self._waitset = iox2.WaitSetBuilder.new().signal_handling_mode(
            iox2.SignalHandlingMode.Disabled
        ).create(iox2.ServiceType.Ipc)
        self._listeners = []
        self._guards = []

    def _name(self, topic: str):
        return self._iox2.ServiceName.new(f"{self.prefix}/{topic}")

    def _pubsub(self, topic: str, sample_type):
        return (
            self.node.service_builder(self._name(topic))
            .publish_subscribe(sample_type)
            .history_size(0)
            .subscriber_max_buffer_size(RING)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(True)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
        )

    def _event(self, topic: str):
        return (
            self.node.service_builder(self._name(topic))
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
        )

    def publisher(self, topic: str, sample_type) -> Publisher:
        """A publisher on ``topic`` that notifies the topic's event after every send."""
        port = self._pubsub(topic, sample_type).publisher_builder().max_loaned_samples(2).create()
        notifier = self._event(topic).notifier_builder().create()
        p = Publisher(port, notifier)
        self._ports.append(p)
        return p

    def subscriber(self, topic: str, sample_type, wake: bool = True) -> Subscriber:
        """A subscriber on ``topic``; with ``wake`` the topic's event wakes :meth:`wait`."""
        port = self._pubsub(topic, sample_type).subscriber_builder().buffer_size(RING).create()
        if wake:
            listener = self._event(topic).listener_builder().create()
            self._guards.append(self._waitset.attach_notification(listener))
            self._listeners.append(listener)
        s = Subscriber(port, sample_type)
        self._ports.append(s)
        return s

    def wait(self, timeout_ns: int) -> None:
        """Blocks until an event of a subscribed topic arrives or ``timeout_ns`` passed, then
        consumes every pending event. The caller must re-check its data after every return:
        events merge (one wake-up may stand for many samples) and a wake-up may be lost, so the
        timeout is what bounds a wait, not the event.

        Why a WaitSet and not ``Listener.timed_wait``: the listener's own timeout is a socket
        timeout in jiffies (measured 8 ms for a 1 ms request here); the WaitSet's epoll wakes
        within about a millisecond."""
        d = self._iox2.Duration.from_nanos(max(int(timeout_ns), 0))
        self._waitset.wait_and_process_with_timeout(d)
        for listener in self._listeners:
            listener.try_wait()

    def close(self):
        """Releases every port, then the node, so iceoryx2 removes what it made."""
        for g in self._guards:
            g.delete()
        self._guards.clear()
        self._waitset.delete()
        for listener in self._listeners:
            listener.delete()
        self._listeners.clear()
        for p in self._ports:
            p.close()
        self._ports.clear()
        self.node = None
