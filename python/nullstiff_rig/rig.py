"""A rig program's publishers on the services ``nullstiff/<rig>/<role>``."""

import ctypes
import math
import numbers
import re
import time
from dataclasses import dataclass

import iceoryx2 as iox2

from .payloads import (
    FRAME_ID_BYTES,
    JOINT_NAME_BYTES,
    LOAD_STEP_BYTES,
    MAX_JOINTS,
    NOTE_BYTES,
    JointStateSample,
    TcpDisplacementSample,
    TcpPoseSample,
    TrialEventSample,
    WrenchSample,
)

SERVICE_PREFIX = "nullstiff"
MAX_RIG_NAME_LEN = 64
# Seconds of samples a subscriber's buffer absorbs, and the headroom on top (schemas::service).
DEFAULT_STALL_S = 2.0
BUFFER_MARGIN = 16
# The rate each role's buffer is sized for by default (schemas::service::nominal_rate_hz).
NOMINAL_RATE_HZ = {
    "joint_state": 1000.0,
    "wrench": 7000.0,
    "tcp_pose": 1000.0,
    "tcp_displacement": 1000.0,
    "events": 10.0,
}
# How far a quaternion's norm may be from 1 (float noise of a normalised quaternion is ~1e-16).
UNIT_QUATERNION_TOLERANCE = 1e-6
_U64_MAX = (1 << 64) - 1


@dataclass(frozen=True)
class ServiceSettings:
    """The settings a role's service is opened with: exactly those of ``schemas::service``.

    iceoryx2 refuses to open an existing service with other settings, so a Python publisher and
    ``acquire record`` must agree on every one of them.
    """

    subscriber_max_buffer_size: int
    subscriber_max_borrowed_samples: int = 4
    history_size: int = 0
    max_publishers: int = 2
    max_subscribers: int = 4
    max_nodes: int = 16


def service_settings(role, rate_hz=None):
    """``ServiceSettings::for_role_at``: a buffer for ``DEFAULT_STALL_S`` at ``rate_hz`` (default the
    role's nominal rate), and more publishers on the events service (for ``acquire mark``)."""
    if role not in NOMINAL_RATE_HZ:
        raise ValueError(f"role: expected one of {sorted(NOMINAL_RATE_HZ)}, got {role!r}")
    rate_hz = NOMINAL_RATE_HZ[role] if rate_hz is None else float(rate_hz)
    samples = math.ceil(max(rate_hz, 0.0) * DEFAULT_STALL_S)
    buffer = min(samples, 1 << 20) + BUFFER_MARGIN
    return ServiceSettings(
        subscriber_max_buffer_size=buffer,
        max_publishers=8 if role == "events" else 2,
    )


def _stamp(stamp_ns):
    """A stamp in ns since the Unix epoch: the rig clock's now if None, else an integer in u64."""
    if stamp_ns is None:
        return time.time_ns()
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, numbers.Integral):
        raise ValueError(
            f"stamp_ns: expected an integer number of ns since the Unix epoch, got {stamp_ns!r}"
        )
    stamp_ns = int(stamp_ns)
    if not 0 <= stamp_ns <= _U64_MAX:
        raise ValueError(f"stamp_ns: expected 0 to 2**64 - 1 ns, got {stamp_ns}")
    return stamp_ns


def _floats(field, values, length=None, max_length=None):
    """Finite floats from a list, tuple or 1-D numpy array (numpy is not needed to call this)."""
    if isinstance(values, (str, bytes)):
        raise ValueError(f"{field}: expected a sequence of numbers, got {values!r}")
    try:
        items = list(values)
    except TypeError:
        raise ValueError(f"{field}: expected a sequence of numbers, got {values!r}") from None
    if length is not None and len(items) != length:
        raise ValueError(f"{field}: expected {length} values, got {len(items)}")
    if max_length is not None and len(items) > max_length:
        raise ValueError(f"{field}: expected at most {max_length} values, got {len(items)}")
    out = []
    for i, v in enumerate(items):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ValueError(f"{field}[{i}]: expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"{field}[{i}]: expected a finite number, got {v}")
        out.append(v)
    return out


def _text(field, value, size):
    """UTF-8 bytes of ``value`` for a NUL-padded field of ``size`` bytes (at most ``size - 1``)."""
    if not isinstance(value, str):
        raise ValueError(f"{field}: expected a string, got {value!r}")
    data = value.encode("utf-8")
    if len(data) > size - 1:
        raise ValueError(f"{field}: expected at most {size - 1} bytes of UTF-8, got {len(data)}")
    return data


def _fill(array, data):
    for i, b in enumerate(data):
        array[i] = b


class Rig:
    """Publishers onto the services of one rig, ``nullstiff/<rig>/<role>``.

    Each method builds one sample, numbers it (``sequence`` +1 per sample and role, from 0) and
    sends it. It returns how many subscribers received it; a sample that reached no subscriber (no
    recorder) or not every subscriber (a full buffer) is counted in ``undelivered[role]`` and keeps
    its sequence number, so the recorder sees the gap too. Bad input raises ``ValueError`` naming the
    field, and then nothing is sent and no number is used.

    A role's service and publisher are opened on its first sample (or by ``wait_for_subscribers``),
    with the settings of ``service_settings`` at ``rates_hz[role]`` if given.
    """

    def __init__(
        self,
        rig,
        *,
        joint_names=None,
        position_side="link",
        frame_id="",
        rates_hz=None,
    ):
        if (
            not isinstance(rig, str)
            or not 1 <= len(rig) <= MAX_RIG_NAME_LEN
            or not re.fullmatch(r"[A-Za-z0-9_-]+", rig)
        ):
            raise ValueError(
                f"rig: expected 1 to {MAX_RIG_NAME_LEN} characters of [A-Za-z0-9_-], got {rig!r}"
            )
        if position_side not in ("link", "motor"):
            raise ValueError(f"position_side: expected 'link' or 'motor', got {position_side!r}")
        self.rig = rig
        self._side = 0 if position_side == "link" else 1
        self._frame_id = _text("frame_id", frame_id, FRAME_ID_BYTES)
        self._joint_names = None
        if joint_names is not None:
            names = list(joint_names)
            if len(names) > MAX_JOINTS:
                raise ValueError(f"joint_names: expected at most {MAX_JOINTS}, got {len(names)}")
            self._joint_names = [
                _text(f"joint_names[{i}]", n, JOINT_NAME_BYTES) for i, n in enumerate(names)
            ]
        self._joint_count = None if self._joint_names is None else len(self._joint_names)
        self._rates_hz = dict(rates_hz or {})
        self._node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        self._ports = {}
        self._next_sequence = {}
        #: Samples sent per role.
        self.sent = {role: 0 for role in NOMINAL_RATE_HZ}
        #: Samples per role that reached no subscriber, or not every subscriber.
        self.undelivered = {role: 0 for role in NOMINAL_RATE_HZ}

    def service_name(self, role):
        """``nullstiff/<rig>/<role>``."""
        return f"{SERVICE_PREFIX}/{self.rig}/{role}"

    def _port(self, payload):
        role = payload.ROLE
        if role not in self._ports:
            s = service_settings(role, self._rates_hz.get(role))
            name = self.service_name(role)
            try:
                service = (
                    self._node.service_builder(iox2.ServiceName.new(name))
                    .publish_subscribe(payload)
                    .enable_safe_overflow(False)
                    .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
                    .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
                    .history_size(s.history_size)
                    .max_publishers(s.max_publishers)
                    .max_subscribers(s.max_subscribers)
                    .max_nodes(s.max_nodes)
                    .open_or_create()
                )
            except iox2.PublishSubscribeOpenOrCreateError as e:
                raise RuntimeError(
                    f"open service {name} for payload {payload.type_name()} "
                    f"({ctypes.sizeof(payload)} bytes, alignment {ctypes.alignment(payload)}) "
                    f"with {s}: {e}. Another process on this rig created it with other "
                    f"settings or another payload (a nullstiff of another version?); compare "
                    f"with include/nullstiff/layout.json and the Rust side's ServiceSettings"
                ) from e
            # A full subscriber loses the sample at once (the Rust rig drivers' default: a rig
            # must not wait for its recorder); `send` then reports fewer recipients.
            publisher = (
                service.publisher_builder()
                .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
                .create()
            )
            self._ports[role] = (service, publisher)
        return self._ports[role]

    def subscribers(self, role):
        """How many subscribers (recorders, viewers) the role's service has now."""
        payload = _PAYLOAD_OF[role]
        service, _ = self._port(payload)
        return service.dynamic_config.number_of_subscribers

    def wait_for_subscribers(self, roles, timeout_s=30.0):
        """Opens ``roles``' services and waits until each has a subscriber; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while not all(self.subscribers(role) > 0 for role in roles):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def _send(self, sample):
        role = sample.ROLE
        service, publisher = self._port(type(sample))
        sample.sequence = self._next_sequence.get(role, 0)
        # The number is used even if the sample is lost, so the loss shows as a gap.
        self._next_sequence[role] = sample.sequence + 1
        subscribers = service.dynamic_config.number_of_subscribers
        recipients = publisher.send_copy(sample)
        self.sent[role] += 1
        if recipients == 0 or recipients < subscribers:
            self.undelivered[role] += 1
        return recipients

    def joint_state(
        self,
        positions_rad,
        stamp_ns=None,
        *,
        velocities_rad_per_s=None,
        efforts_nm=None,
    ):
        """Sends joint positions (rad), with velocities (rad/s) and efforts (N·m) if measured.

        Every message of a publisher has the joint count of its first (or of ``joint_names``)."""
        stamp = _stamp(stamp_ns)
        positions = _floats("positions_rad", positions_rad, max_length=MAX_JOINTS)
        count = len(positions)
        if self._joint_count is not None and count != self._joint_count:
            raise ValueError(
                f"positions_rad: expected {self._joint_count} joints, as in this publisher's "
                f"first message, got {count}"
            )
        velocities = (
            None
            if velocities_rad_per_s is None
            else _floats("velocities_rad_per_s", velocities_rad_per_s, length=count)
        )
        efforts = None if efforts_nm is None else _floats("efforts_nm", efforts_nm, length=count)
        sample = JointStateSample(stamp_ns=stamp, count=count, position_side=self._side)
        for i, v in enumerate(positions):
            sample.position_rad[i] = v
        if velocities is not None:
            sample.has_velocity = 1
            for i, v in enumerate(velocities):
                sample.velocity_rad_per_s[i] = v
        if efforts is not None:
            sample.has_effort = 1
            for i, v in enumerate(efforts):
                sample.effort_nm[i] = v
        for i, name in enumerate(self._joint_names or []):
            _fill(sample.names[i], name)
        self._joint_count = count
        return self._send(sample)

    def wrench(self, force_n, torque_nm, stamp_ns=None, *, status=0):
        """Sends a force (N) and torque (N·m) in the rig's ``frame_id``; ``status`` non-zero flags
        the sample (saturation, ...)."""
        stamp = _stamp(stamp_ns)
        force = _floats("force_n", force_n, length=3)
        torque = _floats("torque_nm", torque_nm, length=3)
        if isinstance(status, bool) or not isinstance(status, numbers.Integral) or not (
            0 <= int(status) < 1 << 32
        ):
            raise ValueError(f"status: expected an integer 0 to 2**32 - 1, got {status!r}")
        sample = WrenchSample(stamp_ns=stamp, status=int(status))
        sample.force_n[:] = force
        sample.torque_nm[:] = torque
        _fill(sample.frame_id, self._frame_id)
        return self._send(sample)

    def tcp_pose(self, position_m, orientation_xyzw, stamp_ns=None):
        """Sends the TCP position (m) and orientation (unit quaternion x y z w)."""
        stamp = _stamp(stamp_ns)
        position = _floats("position_m", position_m, length=3)
        q = _floats("orientation_xyzw", orientation_xyzw, length=4)
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise ValueError(
                f"orientation_xyzw: expected a unit quaternion (norm 1 ± "
                f"{UNIT_QUATERNION_TOLERANCE}), got norm {norm}"
            )
        sample = TcpPoseSample(stamp_ns=stamp)
        sample.position_m[:] = position
        sample.orientation_xyzw[:] = q
        _fill(sample.frame_id, self._frame_id)
        return self._send(sample)

    def tcp_displacement(self, displacement_m, stamp_ns=None):
        """Sends the TCP displacement (m) from the current posture's reference position."""
        stamp = _stamp(stamp_ns)
        d = _floats("displacement_m", displacement_m, length=3)
        sample = TcpDisplacementSample(stamp_ns=stamp)
        sample.displacement_m[:] = d
        _fill(sample.frame_id, self._frame_id)
        return self._send(sample)

    def event(
        self,
        posture=-1,
        load_step="",
        note="",
        *,
        commanded_force_n=(0.0, 0.0, 0.0),
        stamp_ns=None,
    ):
        """Sends a trial event: a new posture (its index; -1 for none), a new load step (its label)
        and/or a note, with the commanded TCP force (N) in the rig's ``frame_id``."""
        stamp = _stamp(stamp_ns)
        if isinstance(posture, bool) or not isinstance(posture, numbers.Integral) or not (
            -(1 << 31) <= int(posture) < 1 << 31
        ):
            raise ValueError(f"posture: expected an integer index (-1 for none), got {posture!r}")
        force = _floats("commanded_force_n", commanded_force_n, length=3)
        step = _text("load_step", load_step, LOAD_STEP_BYTES)
        text = _text("note", note, NOTE_BYTES)
        sample = TrialEventSample(stamp_ns=stamp, posture_index=int(posture))
        sample.commanded_force_n[:] = force
        _fill(sample.frame_id, self._frame_id)
        _fill(sample.load_step, step)
        _fill(sample.note, text)
        return self._send(sample)


_PAYLOAD_OF = {
    p.ROLE: p
    for p in (
        JointStateSample,
        WrenchSample,
        TcpPoseSample,
        TcpDisplacementSample,
        TrialEventSample,
    )
}
