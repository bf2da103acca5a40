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
    can no longer be trusted), ``bad_version``, ``unauthorized`` (missing or wrong token; after
    ``max_auth_failures`` of them the connection is closed and its host refused for ``auth_lockout`` seconds),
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
"""

from __future__ import annotations

import socket
from typing import Any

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
    """

    def __init__(
        self,
        address: str | tuple[str, int],
        token: str | None = None,
        timeout: float = 5.0,
        move_timeout: float = 60.0,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
    ) -> None:
        self.address = parse_address(address)
        self.token = token
        self.timeout = timeout
        self.move_timeout = move_timeout
        self.max_message_bytes = max_message_bytes
        self._next_id = 0
        try:
            self._sock: socket.socket | None = socket.create_connection(self.address, timeout=timeout)
        except OSError as error:
            raise RobotConnectionError(f"cannot connect to robot server at {self._where}: {error}") from error
        # Each control period is one small request: Nagle's algorithm would add tens of ms to every one.
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        hello = self._request("hello", {})
        if hello.get("protocol") != PROTOCOL_VERSION:
            self.close()
            raise RemoteRobotError("bad_version", f"server speaks protocol {hello.get('protocol')}, not {PROTOCOL_VERSION}")
        self.control_period = float(hello["control_period"])
        #: the server's watchdog period (s): leave no longer gap between commands while moving
        self.watchdog = float(hello["watchdog"])
        self.server_robot = str(hello.get("robot", ""))
        #: optional methods (tare, reset_fault, configure) the served robot has
        self.extensions = frozenset(hello.get("extensions", ()))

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
        try:
            self._sock.settimeout(self.timeout if timeout is None else timeout)
            self._sock.sendall(frame)
            length = frame_length(recv_exact(self._sock, HEADER.size), self.max_message_bytes)
            reply = decode_payload(recv_exact(self._sock, length))
        except (OSError, ProtocolError) as error:
            self._drop()
            reason = "no reply in time" if isinstance(error, TimeoutError) else str(error) or type(error).__name__
            raise RobotConnectionError(
                f"lost the robot server at {self._where} during '{op}' ({reason}); the robot's state is unknown"
            ) from error
        # A refusal before the server could read our id (busy, too_large) carries id null.
        if reply.get("id") != self._next_id and not (reply.get("id") is None and not reply.get("ok")):
            self._drop()
            raise RobotConnectionError(
                f"robot server at {self._where} answered request {reply.get('id')}, not {self._next_id}"
            )
        if not reply.get("ok"):
            refusal = reply.get("error") or {}
            code, message = str(refusal.get("code", "internal")), str(refusal.get("message", ""))
            if code == "fault":
                raise RobotFault(message)
            raise RemoteRobotError(code, message)
        return reply.get("result", {})

    def _state(self, op: str, args: dict[str, Any] | None = None, timeout: float | None = None) -> ToolState:
        return state_from_dict(self._request(op, args or {}, timeout)["state"])

    def read_state(self) -> ToolState:
        return self._state("read_state")

    def command_twist(self, twist: np.ndarray) -> ToolState:
        return self._state("command_twist", {"twist": np.asarray(twist, dtype=float).tolist()})

    def stop(self) -> ToolState:
        return self._state("stop")

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> ToolState:
        args = {
            "position": np.asarray(position, dtype=float).tolist(),
            "quaternion": np.asarray(quaternion, dtype=float).tolist(),
        }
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
