"""A :class:`~peg_envs.robots.base.Robot` on the other end of a TCP connection, and the protocol it speaks.

The robot-side server is :class:`peg_envs.robots.server.RobotServer` (console command ``peg-robot-server``);
the client is :class:`RemoteRobot`. Only the standard library is used for networking.

Protocol, version 1
-------------------

Framing
    Every message, in both directions, is a 4-byte big-endian unsigned length ``n`` followed by ``n``
    bytes of UTF-8 JSON holding one object. ``n`` is at most :data:`MAX_MESSAGE_BYTES` (64 KiB) unless the
    server is started with another limit, and at most :data:`PRE_AUTH_MAX_BYTES` (1 KiB) until the connection
    has sent one request with a valid token. Arrays and objects nest at most :data:`MAX_DEPTH` (32) levels.
    Numbers are finite: ``NaN``, ``Infinity``, floats that overflow (``1e999``) and integers beyond 64 bits
    are refused, in both directions (:mod:`peg_envs.robots.protocol`).

Request (client to server)
    ``{"v": 1, "id": <int>, "op": <str>, "token": <str or null>, "args": {...}}``

    ``v`` is the protocol version, the integer 1 (not ``1.0``, not ``true``); ``id`` an integer, echoed in the
    reply; ``token`` must equal the server's shared token when the server has one (compared in constant time).
    Operations and their ``args``:

    ============== ============================================== ==============================
    op             args                                           result
    ============== ============================================== ==============================
    hello          ``{}``                                         ``{"protocol", "control_period",
                                                                  "watchdog", "robot", "extensions"}``
    read_state     ``{}``                                         ``{"state": S}``
    command_twist  ``{"twist": [vx, vy, vz, wx, wy, wz]}``        ``{"state": S}``
    stop           ``{}``                                         ``{"state": S}``
    move_to        ``{"position": [x, y, z],                      ``{"state": S}``
                   "quaternion": [w, x, y, z]}``
    tare           ``{}``                                         ``{"state": S}``
    reset_fault    ``{}``                                         ``{"state": S}``
    configure      ``{...}`` keyword arguments                    ``{"state": S}``
    ============== ============================================== ==============================

    ``tare``, ``reset_fault`` and ``configure`` are forwarded to the served robot's optional methods of the
    same name (zero the F/T sensor; clear a latched :class:`~peg_envs.robots.safety.SafetyRobot` fault; set
    the MuJoCo digital twin's true hole pose); ``hello`` lists those the robot has in ``extensions``, and a
    robot without the method answers ``unsupported``.

Reply (server to client)
    ``{"v": 1, "id": <int or null>, "ok": true, "result": {...}}`` or
    ``{"v": 1, "id": <int or null>, "ok": false, "error": {"code": <str>, "message": <str>}}``.

    A state ``S`` is ``{"position": [3], "quaternion": [4], "linear_velocity": [3],
    "angular_velocity": [3], "force": [3], "torque": [3], "time": float, "extras": {...}}``
    in SI units and the robot's base frame, exactly the fields of :class:`~peg_envs.robots.base.ToolState`.

Error codes
    ``bad_message`` (not JSON, not an object, nested too deep, a non-finite number, missing or ill-typed
    fields), ``too_large`` (length over the limit; the server then closes that connection, because the stream
    can no longer be trusted), ``bad_version``, ``unauthorized`` (missing or wrong token; wrong tokens and
    malformed frames before login count per host, over all its connections: after ``max_auth_failures`` of them
    the host's connections waiting to log in are closed and the host is refused for ``auth_lockout`` seconds,
    twice as long at each further lockout, up to 64 times; a valid login forgives the host),
    ``unknown_op``, ``out_of_range`` (wrong vector length, a non-finite value, a speed over the server's
    protocol limit, a quaternion far from unit norm), ``busy`` (another client holds the robot, or too many
    connections wait to log in; the connection is closed; the holder is not named), ``timeout`` (no valid
    login within ``login_timeout``, or no request within ``idle_timeout``; the connection is closed),
    ``unsupported``, ``fault`` (the robot raised :class:`~peg_envs.robots.base.RobotFault`, or reported a
    non-finite state, which the server treats as a fault and answers with a stop; the client raises
    RobotFault again), ``internal``. After any error other than ``too_large``, ``busy`` and ``timeout`` the
    connection stays open and the server keeps serving. Error messages carry no tracebacks and are at most
    300 characters long.

Connections
    Only a connection that has sent a request with a valid token (any request, when the server has no token)
    holds the robot; until then it is one of at most ``max_pending`` connections waiting to log in, each for
    at most ``login_timeout`` seconds, so a silent or slow stranger cannot take the slot. The holder is dropped
    (and the robot stopped) after ``idle_timeout`` seconds without a whole request, or when a reply has waited
    ``send_timeout`` seconds for it to read. Replies are sent without blocking; while a reply waits, the
    server reads no further requests from that client.

Watchdog
    Whenever the last command moved the robot (``command_twist`` with a non-zero twist) and no further
    ``command_twist`` arrives within the watchdog period (default :data:`DEFAULT_WATCHDOG` = 0.25 s, server
    option ``--watchdog``), the server calls ``stop()`` on the robot. The server never blocks on a socket, so
    this holds whatever the client does (silent, not reading its replies, sending garbage or half a frame):
    ``stop()`` is called within the period plus a margin, measured by ``benchmarks/watchdog_latency.py``
    (see docs/real_robot.md), provided the driver's calls other than ``move_to`` return within a control
    period. A client that disconnects also stops the robot.

Client guarantees
    :class:`RemoteRobot` does not trust its server. Each request has one deadline (``timeout``, ``move_timeout``
    for ``move_to``) for sending it and receiving the whole reply, however the reply trickles in. Every reply is
    checked: the envelope (``v``, ``id``, ``ok``, ``result`` / ``error`` and their types), ``hello``'s fields
    (``control_period`` and ``watchdog`` finite, above 0 and at most 10 s and 3600 s), and each state (every
    vector a list of the right length of finite numbers, ``time`` finite, ``extras`` an object). The robot
    clock must advance with every ``command_twist`` and may never go back, except across ``configure`` and
    ``reset_fault``, which may reset a digital twin's clock: a frozen clock means stale state. A reply that
    breaks any of this drops the connection (so the server stops the robot) and raises :class:`BadServerError`,
    a :class:`RobotConnectionError` whose message and ``__cause__`` say what was wrong. The client also keeps
    its own monotonic clock: a run of ``command_twist`` calls without a stop that lasts longer than
    ``max_motion_time`` is ended with a ``stop`` and :class:`~peg_envs.robots.base.RobotFault`, which ends the
    primitive with a fault whatever the robot clock says.
"""

from __future__ import annotations

import math
import socket
import time
from typing import Any, NoReturn

import numpy as np

from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.protocol import (
    DEFAULT_PORT,
    DEFAULT_WATCHDOG,
    HEADER,
    MAX_DEPTH,
    MAX_MESSAGE_BYTES,
    PRE_AUTH_MAX_BYTES,
    PROTOCOL_VERSION,
    ProtocolError,
    decode_payload,
    encode_message,
    frame_length,
    state_from_dict,
    state_to_dict,
    to_json,
)

__all__ = [
    "DEFAULT_PORT",
    "DEFAULT_WATCHDOG",
    "MAX_DEPTH",
    "MAX_MESSAGE_BYTES",
    "PRE_AUTH_MAX_BYTES",
    "PROTOCOL_VERSION",
    "BadServerError",
    "ProtocolError",
    "RemoteRobot",
    "RemoteRobotError",
    "RobotConnectionError",
    "decode_payload",
    "encode_message",
    "frame_length",
    "parse_address",
    "recv_exact",
    "state_from_dict",
    "state_to_dict",
]


class RemoteRobotError(RuntimeError):
    """The server refused a request (any error code except ``fault``, which raises RobotFault)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"robot server refused the request ({code}): {message}")
        self.code = code


class RobotConnectionError(ConnectionError):
    """The connection to the robot server failed or was lost; the robot's state is unknown."""


class BadServerError(RobotConnectionError):
    """The server's reply broke the protocol (malformed, ill-typed, wrongly shaped, non-finite, a robot clock that
    does not advance): the connection is dropped, so the server stops the robot, and the robot's state is unknown.
    The message says what was wrong; ``__cause__`` holds the underlying error, if any."""


#: largest control period and watchdog (s) a client accepts from a server's hello
_MAX_CONTROL_PERIOD = 10.0
_MAX_WATCHDOG = 3600.0
#: the fields of a state and their lengths
_STATE_SHAPES = {"position": 3, "quaternion": 4, "linear_velocity": 3, "angular_velocity": 3, "force": 3, "torque": 3}
#: operations after which a robot clock may go back (a digital twin resets its physics)
_CLOCK_RESETS = frozenset({"configure", "reset_fault"})


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_state(data: Any) -> None:
    """Raise ValueError unless ``data`` is a state of the protocol: each vector a list of the right length of finite
    numbers, ``time`` a finite number, ``extras`` (if present) an object."""
    if not isinstance(data, dict):
        raise ValueError(f"state is {type(data).__name__}, not an object")
    for name, size in _STATE_SHAPES.items():
        vector = data.get(name)
        if not isinstance(vector, list) or len(vector) != size or not all(_is_number(item) for item in vector):
            raise ValueError(f"state field {name!r} is not a list of {size} finite numbers: {str(vector)[:80]}")
    if not _is_number(data.get("time")):
        raise ValueError(f"state field 'time' is not a finite number: {str(data.get('time'))[:40]}")
    if not isinstance(data.get("extras", {}), dict):
        raise ValueError("state field 'extras' is not an object")


def _recv_until(sock: socket.socket, count: int, deadline: float) -> bytes:
    """Read exactly ``count`` bytes by the monotonic ``deadline`` (one deadline however the bytes trickle in)."""
    chunks = bytearray()
    while len(chunks) < count:
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            raise TimeoutError("no whole reply in time")
        sock.settimeout(remaining)
        chunk = sock.recv(count - len(chunks))
        if not chunk:
            raise ConnectionError("connection closed by peer")
        chunks.extend(chunk)
    return bytes(chunks)


def parse_address(address: str | tuple[str, int], default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """``"host:port"``, ``"host"`` or ``(host, port)`` to ``(host, port)``."""
    if isinstance(address, tuple):
        return str(address[0]), int(address[1])
    host, _, port = address.rpartition(":")
    if not host:
        return address, default_port
    return host.strip("[]"), int(port)


def recv_exact(sock: socket.socket, count: int) -> bytes:
    """Read exactly ``count`` bytes; raise ConnectionError if the peer closes first."""
    chunks = bytearray()
    while len(chunks) < count:
        chunk = sock.recv(count - len(chunks))
        if not chunk:
            raise ConnectionError("connection closed by peer")
        chunks.extend(chunk)
    return bytes(chunks)


class RemoteRobot(Robot):
    """Client side of the robot protocol: a Robot whose commands run on a ``peg-robot-server``.

    Each method is one request and one reply, so a command's state is the robot's state at the end of its
    control period, as with a local robot. A lost connection or a timed-out reply raises
    :class:`RobotConnectionError`; a server-side fault raises :class:`~peg_envs.robots.base.RobotFault`.

    :param address: ``"host:port"`` or ``(host, port)`` of the server
    :param token: the server's shared token, or None if it has none
    :param timeout: seconds to wait for a reply (and for the connection) before giving up; ``move_to`` on
        a real arm can be slow, hence the separate ``move_timeout``
    :param move_timeout: seconds to wait for the reply to ``move_to``
    :param max_message_bytes: largest reply accepted (bytes)
    :param max_motion_time: longest run of ``command_twist`` calls without a stop, by this client's monotonic clock
        (s); past it the client stops the robot and raises RobotFault (see "Client guarantees")

    A server that breaks the protocol raises :class:`BadServerError` (see "Client guarantees" in this module).
    """

    def __init__(
        self,
        address: str | tuple[str, int],
        token: str | None = None,
        timeout: float = 5.0,
        move_timeout: float = 60.0,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        max_motion_time: float = 60.0,
    ) -> None:
        for name, value in (("timeout", timeout), ("move_timeout", move_timeout), ("max_motion_time", max_motion_time)):
            if not (_is_number(value) and value > 0):
                raise ValueError(f"{name} must be a finite number of seconds above 0, got {value!r}")
        self.address = parse_address(address)
        self.token = token
        self.timeout = timeout
        self.move_timeout = move_timeout
        self.max_message_bytes = max_message_bytes
        self.max_motion_time = float(max_motion_time)
        self._next_id = 0
        self._last_time: float | None = None  # robot clock of the last state
        self._moving_since: float | None = None  # own monotonic clock at the first twist since the last stop
        try:
            self._sock: socket.socket | None = socket.create_connection(self.address, timeout=timeout)
        except OSError as error:
            raise RobotConnectionError(f"cannot connect to robot server at {self._where}: {error}") from error
        # Each control period is one small request: Nagle's algorithm would add tens of ms to every one.
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            hello = self._request("hello", {})
        except BaseException:
            self._drop()
            raise
        if type(hello.get("protocol")) is not int or hello["protocol"] != PROTOCOL_VERSION:
            self.close()
            raise RemoteRobotError("bad_version", f"server speaks protocol {str(hello.get('protocol'))[:20]}, "
                                   f"not {PROTOCOL_VERSION}")
        period: Any = hello.get("control_period")
        watchdog: Any = hello.get("watchdog")
        extensions: Any = hello.get("extensions", [])
        robot: Any = hello.get("robot", "")
        if not (_is_number(period) and 0.0 < period <= _MAX_CONTROL_PERIOD):
            self._bad_server("hello", f"control_period {str(period)[:40]} is not a number above 0 and at most "
                             f"{_MAX_CONTROL_PERIOD:g} s")
        if not (_is_number(watchdog) and 0.0 < watchdog <= _MAX_WATCHDOG):
            self._bad_server("hello", f"watchdog {str(watchdog)[:40]} is not a number above 0 and at most {_MAX_WATCHDOG:g} s")
        if not isinstance(robot, str) or not isinstance(extensions, list) or not all(isinstance(e, str) for e in extensions):
            self._bad_server("hello", "'robot' must be a string and 'extensions' a list of strings")
        self.control_period = float(period)
        #: the server's watchdog period (s): leave no longer gap between commands while moving
        self.watchdog = float(watchdog)
        self.server_robot = robot
        #: optional methods (tare, reset_fault, configure) the served robot has
        self.extensions = frozenset(extensions)

    @property
    def _where(self) -> str:
        return f"{self.address[0]}:{self.address[1]}"

    def _request(self, op: str, args: dict[str, Any], timeout: float | None = None) -> dict[str, Any]:
        if self._sock is None:
            raise RobotConnectionError(f"connection to robot server at {self._where} is closed")
        self._next_id += 1
        request = {"v": PROTOCOL_VERSION, "id": self._next_id, "op": op, "token": self.token, "args": args}
        # Encoded before anything is sent: a NaN argument raises ProtocolError here and the connection stays usable.
        frame = encode_message(request)
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        try:
            self._sock.settimeout(self.timeout if timeout is None else timeout)
            self._sock.sendall(frame)  # the timeout bounds the whole call
            length = frame_length(_recv_until(self._sock, HEADER.size, deadline), self.max_message_bytes)
            reply = decode_payload(_recv_until(self._sock, length, deadline))
        except (OSError, ProtocolError) as error:
            self._drop()
            reason = "no reply in time" if isinstance(error, TimeoutError) else str(error) or type(error).__name__
            raise RobotConnectionError(
                f"lost the robot server at {self._where} during '{op}' ({reason}); the robot's state is unknown"
            ) from error
        if type(reply.get("v")) is not int or reply["v"] != PROTOCOL_VERSION or type(reply.get("ok")) is not bool:
            self._bad_server(op, "the reply lacks 'v': 1 or a boolean 'ok'")
        # A refusal before the server could read our id (busy, too_large) carries id null.
        if not (type(reply.get("id")) is int and reply["id"] == self._next_id) and not (
            reply.get("id") is None and not reply["ok"]
        ):
            self._drop()
            raise RobotConnectionError(
                f"robot server at {self._where} answered request {str(reply.get('id'))[:40]}, not {self._next_id}"
            )
        if not reply["ok"]:
            refusal = reply.get("error")
            if not (isinstance(refusal, dict) and isinstance(refusal.get("code"), str)
                    and isinstance(refusal.get("message"), str)):
                self._bad_server(op, "a refusal without an 'error' object of a string 'code' and 'message'")
            code, message = refusal["code"], refusal["message"]
            if code == "fault":
                raise RobotFault(message)
            raise RemoteRobotError(code, message)
        result = reply.get("result")
        if not isinstance(result, dict):
            self._bad_server(op, "the reply's 'result' is not an object")
        return result

    def _bad_server(self, op: str, what: str, cause: BaseException | None = None) -> NoReturn:
        self._drop()
        raise BadServerError(
            f"robot server at {self._where} broke the protocol in its reply to '{op}': {what}; dropped the connection, "
            "the robot's state is unknown"
        ) from cause

    def _state(self, op: str, args: dict[str, Any] | None = None, timeout: float | None = None) -> ToolState:
        data: Any = self._request(op, args or {}, timeout).get("state")
        try:
            check_state(data)
        except ValueError as error:
            self._bad_server(op, str(error), error)
        clock = float(data["time"])
        last = self._last_time
        if last is not None and op not in _CLOCK_RESETS:
            if op == "command_twist" and not clock > last:
                self._bad_server(op, f"the robot clock did not advance ({clock!r} after {last!r}): stale state")
            if clock < last:
                self._bad_server(op, f"the robot clock went back ({clock!r} after {last!r})")
        self._last_time = clock
        return state_from_dict(data)

    def read_state(self) -> ToolState:
        return self._state("read_state")

    def command_twist(self, twist: np.ndarray) -> ToolState:
        values = np.asarray(twist, dtype=float).tolist()
        now = time.monotonic()
        if not any(values):
            self._moving_since = None
        elif self._moving_since is None:
            self._moving_since = now
        elif now - self._moving_since > self.max_motion_time:
            # this client's own clock ends the motion, whatever the robot clock says
            self._moving_since = None
            self.stop()
            raise RobotFault(f"moving for over {self.max_motion_time:g} s by the client's clock without a stop; stopped")
        return self._state("command_twist", {"twist": values})

    def stop(self) -> ToolState:
        self._moving_since = None
        return self._state("stop")

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        args = {
            "position": np.asarray(position, dtype=float).tolist(),
            "quaternion": np.asarray(quaternion, dtype=float).tolist(),
        }
        self._moving_since = None
        return self._state("move_to", args, timeout=self.move_timeout)

    def tare(self) -> ToolState:
        """Zero the served robot's F/T sensor (at rest, free of contact); only reads the state if it has none."""
        return self._state("tare" if "tare" in self.extensions else "read_state")

    def reset_fault(self) -> ToolState:
        """Clear a latched fault of the served robot (a safety layer on the server side)."""
        return self._state("reset_fault")

    def configure(self, **kwargs: Any) -> ToolState:
        """Forward keyword arguments to the served robot's ``configure`` (the digital twin's hole pose)."""
        return self._state("configure", to_json(kwargs))

    def _drop(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def close(self) -> None:
        """Close the connection; the server stops the robot when its client leaves."""
        self._drop()

    def __enter__(self) -> RemoteRobot:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
