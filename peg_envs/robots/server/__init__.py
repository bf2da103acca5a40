"""The robot-side server of the protocol in :mod:`peg_envs.robots.remote` (its command line, ``peg-robot-server``
or ``python -m peg_envs.robots.server``, is :mod:`peg_envs.robots.server_cli`).

The server wraps any local :class:`~peg_envs.robots.base.Robot` (a driver for a physical arm, the MuJoCo
robot as a digital twin, either behind a :class:`~peg_envs.robots.safety.SafetyRobot`). It serves one client
at a time from a single thread, so the robot is only ever touched from that thread. That thread never waits
on a socket (every socket is non-blocking and replies are queued), so the watchdog fires on time whatever a
client does; see "Connections" and "Watchdog" in :mod:`peg_envs.robots.remote`.
"""

from __future__ import annotations

import functools
import hmac
import ipaddress
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.limits import non_finite_fields
from peg_envs.robots.protocol import (
    DEFAULT_PORT,
    DEFAULT_WATCHDOG,
    HEADER,
    MAX_MESSAGE_BYTES,
    PRE_AUTH_MAX_BYTES,
    PROTOCOL_VERSION,
    STATE_VECTORS,
    ProtocolError,
    decode_payload,
    encode_message,
    error_reply,
    frame_length,
    state_to_dict,
    token_problem,
)

logger = logging.getLogger("peg_envs.robots.server")

#: optional Robot methods the protocol forwards when the served robot has them
_EXTENSIONS = ("tare", "reset_fault", "configure")
#: most hosts remembered as locked out at once (the table must not grow with an attacker's addresses)
_MAX_LOCKOUTS = 1024
#: each further lockout of a host doubles, up to this multiple of ``auth_lockout``
_MAX_LOCKOUT_FACTOR = 64
#: most bytes read and discarded from a connection being closed (so that the kernel does not reset it
#: before the peer has read the error reply)
_DRAIN_BYTES = 256 * 1024


def _vector(args: dict[str, Any], name: str, size: int) -> np.ndarray:
    value = args.get(name)
    if not isinstance(value, list) or len(value) != size:
        raise ProtocolError("out_of_range", f"'{name}' must be a list of {size} numbers")
    if not all(isinstance(item, (int, float)) and not isinstance(item, bool) for item in value):
        raise ProtocolError("out_of_range", f"'{name}' must hold numbers only")
    vector = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(vector)):
        raise ProtocolError("out_of_range", f"'{name}' must be finite")
    return vector


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number above 0, got {value}")
    return value


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` accepts connections from this machine only (every address it names is loopback)."""
    if not host:
        return False  # all interfaces
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(str(info[4][0]).split("%")[0]).is_loopback for info in infos)


class _Connection:
    """One accepted socket: its buffers, whether it has logged in, and its clocks (monotonic seconds)."""

    def __init__(self, sock: socket.socket, peer: str, host: str, now: float) -> None:
        self.sock = sock
        self.peer = peer
        self.host = host
        self.inbox = bytearray()
        self.outbox = bytearray()
        self.authenticated = False
        self.auth_failures = 0
        self.opened = now
        self.last_request = now
        self.blocked_since: float | None = None  # since when a reply has waited for the peer to read
        self.closed = False


class _Host:
    """What the server remembers of a peer address that sent wrong tokens or malformed frames before login."""

    __slots__ = ("failures", "last_failure", "locked_until", "strikes")

    def __init__(self) -> None:
        self.failures = 0  # since the last lockout (or login)
        self.strikes = 0  # lockouts so far: each one lasts twice the one before
        self.locked_until = 0.0
        self.last_failure = 0.0


class RobotServer:
    """Serve a local Robot over TCP with the protocol of :mod:`peg_envs.robots.remote`.

    The socket is bound in the constructor, so :attr:`address` is known (also with ``port=0``) before
    :meth:`serve_forever` runs.

    :param robot: the robot to serve; the server closes it on :meth:`close`
    :param host: interface to bind; the default accepts connections from this machine only
    :param port: TCP port; 0 picks a free one
    :param token: shared token every request must carry, or None for none (at least
        :data:`~peg_envs.robots.protocol.MIN_TOKEN_LENGTH` characters, valid UTF-8)
    :param watchdog: seconds without a ``command_twist``, while the robot moves, after which it is stopped (s)
    :param max_message_bytes: largest request payload accepted once logged in (bytes, at least 1024)
    :param max_linear_speed: requests commanding a faster linear twist are refused as out of range (m/s)
    :param max_angular_speed: requests commanding a faster angular twist are refused as out of range (rad/s)
    :param quaternion_tolerance: largest accepted deviation of a ``move_to`` quaternion's norm from 1
    :param poll_interval: longest sleep of the event loop, which bounds how late :meth:`shutdown` and the
        login / idle timeouts are seen (s)
    :param login_timeout: seconds a new connection has to send a request with a valid token before it is closed
    :param idle_timeout: seconds without a whole request after which the client is dropped and the robot stopped
    :param send_timeout: seconds a reply may wait for the client to read it before the client is dropped and the
        robot stopped
    :param max_auth_failures: missing or wrong tokens, and malformed frames before login, from one host (over all
        its connections) before its connections waiting to log in are closed and the host is locked out
    :param auth_lockout: seconds the first lockout of a host lasts; each further one lasts twice as long, up to
        64 times this; a login with the right token forgives the host (0: no lockout, only the closing)
    :param max_pending: connections that may wait to log in at once; more are refused as ``busy``
    :param allow_remote_without_token: permit binding beyond loopback without a token (anyone who can reach the
        port can then move the robot); refused otherwise
    """

    def __init__(
        self,
        robot: Robot,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        token: str | None = None,
        watchdog: float = DEFAULT_WATCHDOG,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        max_linear_speed: float = 0.1,
        max_angular_speed: float = 1.0,
        quaternion_tolerance: float = 1e-3,
        poll_interval: float = 0.05,
        login_timeout: float = 5.0,
        idle_timeout: float = 60.0,
        send_timeout: float = 2.0,
        max_auth_failures: int = 3,
        auth_lockout: float = 10.0,
        max_pending: int = 4,
        allow_remote_without_token: bool = False,
    ) -> None:
        if token is not None and (not isinstance(token, str) or not token):
            raise ValueError("token must be a non-empty string, or None for no token")
        if token is not None and (problem := token_problem(token)) is not None:
            raise ValueError(problem)
        self.watchdog = _positive("watchdog", watchdog)
        self.max_linear_speed = _positive("max_linear_speed", max_linear_speed)
        self.max_angular_speed = _positive("max_angular_speed", max_angular_speed)
        self.quaternion_tolerance = _positive("quaternion_tolerance", quaternion_tolerance)
        self.poll_interval = _positive("poll_interval", poll_interval)
        self.login_timeout = _positive("login_timeout", login_timeout)
        self.idle_timeout = _positive("idle_timeout", idle_timeout)
        self.send_timeout = _positive("send_timeout", send_timeout)
        if not (math.isfinite(auth_lockout) and auth_lockout >= 0.0):
            raise ValueError(f"auth_lockout must be a finite number of seconds, at least 0, got {auth_lockout}")
        self.auth_lockout = float(auth_lockout)
        for name, count, least in (("max_message_bytes", max_message_bytes, PRE_AUTH_MAX_BYTES),
                                   ("max_auth_failures", max_auth_failures, 1), ("max_pending", max_pending, 1)):
            if not isinstance(count, int) or isinstance(count, bool) or count < least:
                raise ValueError(f"{name} must be an integer of at least {least}, got {count!r}")
        if token is None and not allow_remote_without_token and not is_loopback(host):
            raise ValueError(
                f"binding {host!r} exposes the robot beyond this machine: give a token, or pass "
                "allow_remote_without_token=True to let anyone who reaches the port move the robot"
            )
        self.robot = robot
        self.token = token
        self.max_message_bytes = max_message_bytes
        self.max_auth_failures = max_auth_failures
        self.max_pending = max_pending
        #: how often the watchdog has stopped the robot
        self.watchdog_stops = 0
        #: missing or wrong tokens received, over all connections
        self.auth_failures = 0
        self._listener = socket.create_server((host, port))
        self._listener.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._connections: list[_Connection] = []
        self._client: _Connection | None = None  # the connection holding the robot
        self._hosts: dict[str, _Host] = {}  # peer address -> its failed logins and lockouts
        self._moving_since: float | None = None
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
            "hello": self._hello,
            "read_state": lambda args: self._result(self.robot.read_state()),
            "command_twist": self._command_twist,
            "stop": self._stop,
            "move_to": self._move_to,
            **{name: functools.partial(self._forward, name) for name in _EXTENSIONS},
        }

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)`` the server listens on."""
        host, port = self._listener.getsockname()[:2]
        return host, port

    # --- operations -------------------------------------------------------------------------------------

    def _result(self, state: ToolState) -> dict[str, Any]:
        data = state_to_dict(state)
        # one sum over plain floats per reply: NaN and infinities survive addition, finite values do not overflow
        total = data["time"]
        for name in STATE_VECTORS:
            total += sum(data[name])
        if not math.isfinite(total) or (state.extras and non_finite_fields(state, extras=True)):
            bad = non_finite_fields(state, extras=True) or ["state"]
            # A NaN force would read as "no force" to every check downstream: stop now, and say why.
            self._moving_since = None
            self._safe_stop()
            raise RobotFault(f"robot reported a non-finite {', '.join(bad)}; stopped it")
        return {"state": data}

    def _hello(self, args: dict[str, Any]) -> dict[str, Any]:
        return {
            "protocol": PROTOCOL_VERSION,
            "control_period": float(self.robot.control_period),
            "watchdog": self.watchdog,
            "robot": type(self.robot).__name__,
            "extensions": [name for name in _EXTENSIONS if callable(getattr(self.robot, name, None))],
        }

    def _command_twist(self, args: dict[str, Any]) -> dict[str, Any]:
        twist = _vector(args, "twist", 6)
        if np.linalg.norm(twist[:3]) > self.max_linear_speed:
            raise ProtocolError("out_of_range", f"linear speed above the server's limit of {self.max_linear_speed} m/s")
        if np.linalg.norm(twist[3:]) > self.max_angular_speed:
            raise ProtocolError("out_of_range", f"angular speed above the server's limit of {self.max_angular_speed} rad/s")
        state = self.robot.command_twist(twist)
        self._moving_since = time.monotonic() if np.any(twist) else None
        return self._result(state)

    def _stop(self, args: dict[str, Any]) -> dict[str, Any]:
        state = self.robot.stop()
        self._moving_since = None
        return self._result(state)

    def _move_to(self, args: dict[str, Any]) -> dict[str, Any]:
        position = _vector(args, "position", 3)
        quaternion = _vector(args, "quaternion", 4)
        if abs(np.linalg.norm(quaternion) - 1.0) > self.quaternion_tolerance:
            raise ProtocolError("out_of_range", "'quaternion' must have unit norm")
        return self._result(self.robot.move_to(position, quaternion / np.linalg.norm(quaternion)))

    def _forward(self, name: str, args: dict[str, Any]) -> dict[str, Any]:
        method = getattr(self.robot, name, None)
        if method is None:
            raise ProtocolError("unsupported", f"{type(self.robot).__name__} has no '{name}'")
        try:
            state = method(**args)
        except NotImplementedError as error:
            raise ProtocolError("unsupported", str(error)) from None
        except (TypeError, ValueError) as error:
            raise ProtocolError("out_of_range", f"{name}: {error}") from None
        return self._result(state if isinstance(state, ToolState) else self.robot.read_state())

    def _token_ok(self, message: dict[str, Any]) -> bool:
        if self.token is None:
            return True
        token = message.get("token")
        # surrogatepass: a lone surrogate (valid JSON, not UTF-8) must compare as a wrong token, not raise; its bytes
        # are not UTF-8, so they never equal the server's token
        return isinstance(token, str) and hmac.compare_digest(
            token.encode("utf-8", "surrogatepass"), self.token.encode("utf-8")
        )

    def handle(self, message: dict[str, Any]) -> dict[str, Any]:
        """Answer one decoded request (public so that tests and in-process callers need no socket)."""
        request_id = message.get("id")
        request_id = request_id if type(request_id) is int else None
        try:
            self._check_envelope(message)
            if not self._token_ok(message):
                raise ProtocolError("unauthorized", "missing or wrong token")
            result = self._dispatch(message)
            return {"v": PROTOCOL_VERSION, "id": request_id, "ok": True, "result": result}
        except ProtocolError as error:
            return error_reply(request_id, error.code, error.message)
        except RobotFault as error:
            self._moving_since = None
            return error_reply(request_id, "fault", str(error))
        except Exception as error:  # a driver bug must not take the server (and the watchdog) down
            logger.exception("robot raised while handling %r", str(message.get("op"))[:40])
            return error_reply(request_id, "internal", f"{type(error).__name__}: {error}")

    @staticmethod
    def _check_envelope(message: dict[str, Any]) -> None:
        # type() rather than isinstance(): True and 1.0 compare equal to 1 but are not the version
        if type(message.get("v")) is not int or message["v"] != PROTOCOL_VERSION:
            raise ProtocolError("bad_version", f"this server speaks protocol version {PROTOCOL_VERSION} (the integer)")
        if type(message.get("id")) is not int:
            raise ProtocolError("bad_message", "'id' must be an integer")

    def _dispatch(self, message: dict[str, Any]) -> dict[str, Any]:
        op, args = message.get("op"), message.get("args", {})
        if not isinstance(args, dict):
            raise ProtocolError("bad_message", "'args' must be an object")
        handler = self._handlers.get(op) if isinstance(op, str) else None
        if handler is None:
            raise ProtocolError("unknown_op", f"unknown op {str(op)[:40]!r}; known: {', '.join(self._handlers)}")
        return handler(args)

    # --- event loop -------------------------------------------------------------------------------------

    def serve_forever(self) -> None:
        """Serve until :meth:`shutdown`; the robot is stopped whenever its client leaves or goes silent."""
        try:
            while not self._stopping.is_set():
                timeout = self.poll_interval
                if self._moving_since is not None:
                    timeout = min(timeout, max(0.0, self._moving_since + self.watchdog - time.monotonic()))
                for key, mask in self._selector.select(timeout):
                    if key.data is None:
                        self._accept()
                    else:
                        self._service(key.data, mask)
                    self._check_watchdog()
                self._check_watchdog()
                self._check_timeouts(time.monotonic())
        finally:
            for connection in list(self._connections):
                self._close(connection, "server shutting down")

    def _service(self, connection: _Connection, mask: int) -> None:
        # Nothing a peer sends may end the loop: an unexpected error drops that peer, never the server.
        try:
            if mask & selectors.EVENT_WRITE:
                self._flush(connection)
            if mask & selectors.EVENT_READ and not connection.closed:
                self._receive(connection)
            if not connection.closed and not connection.outbox:
                self._process(connection)
        except Exception:
            logger.exception("dropping %s after an unexpected error", connection.peer)
            self._close(connection, "server error")

    def _check_watchdog(self) -> None:
        if self._moving_since is not None and time.monotonic() - self._moving_since > self.watchdog:
            self._moving_since = None
            self.watchdog_stops += 1
            logger.warning("no command for %.3f s while moving: stopping the robot (watchdog)", self.watchdog)
            self._safe_stop()

    def _check_timeouts(self, now: float) -> None:
        for connection in list(self._connections):
            if connection.blocked_since is not None and now - connection.blocked_since > self.send_timeout:
                self._close(connection, f"did not read its replies for {self.send_timeout:g} s")
            elif not connection.authenticated and now - connection.opened > self.login_timeout:
                self._close(connection, "no valid login", ("timeout", f"no valid login within {self.login_timeout:g} s"))
            elif connection.authenticated and now - connection.last_request > self.idle_timeout:
                self._close(connection, "idle", ("timeout", f"no request for {self.idle_timeout:g} s"))

    def _safe_stop(self) -> None:
        try:
            self.robot.stop()
        except Exception:
            logger.exception("robot.stop() raised")

    def _accept(self) -> None:
        try:
            sock, peer = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as error:  # e.g. out of file descriptors: keep serving the client we have
            logger.warning("accept failed: %s", error)
            return
        now = time.monotonic()
        sock.setblocking(False)
        host = str(peer[0])
        connection = _Connection(sock, f"{host}:{peer[1]}", host, now)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass
        record = self._hosts.get(host)
        if record is not None and record.locked_until > now:
            self._refuse(connection, "unauthorized", "too many wrong tokens from this host; try again later")
            return
        pending = sum(1 for other in self._connections if not other.authenticated)
        if pending >= self.max_pending:
            self._refuse(connection, "busy", "too many connections waiting to log in")
            return
        logger.info("connection from %s", connection.peer)
        self._connections.append(connection)
        self._selector.register(sock, selectors.EVENT_READ, connection)

    def _receive(self, connection: _Connection) -> None:
        try:
            data = connection.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as error:
            self._close(connection, f"receive failed: {error}")
            return
        if not data:
            self._close(connection, "peer closed the connection")
            return
        connection.inbox.extend(data)

    def _process(self, connection: _Connection) -> None:
        """Answer the whole requests in the connection's inbox, until one reply cannot be sent at once."""
        while not connection.closed and not connection.outbox and len(connection.inbox) >= HEADER.size:
            limit = self.max_message_bytes if connection.authenticated else min(PRE_AUTH_MAX_BYTES, self.max_message_bytes)
            try:
                length = frame_length(bytes(connection.inbox[: HEADER.size]), limit)
            except ProtocolError as error:
                if not connection.authenticated:  # a failed login too
                    self._auth_failed(connection, None, error.code, f"{error.message} before a valid login", closing=True)
                else:
                    self._close(connection, error.message, (error.code, error.message))
                return
            if len(connection.inbox) < HEADER.size + length:
                return
            payload = bytes(connection.inbox[HEADER.size : HEADER.size + length])
            del connection.inbox[: HEADER.size + length]
            self._answer(connection, payload)
            self._check_watchdog()

    def _answer(self, connection: _Connection, payload: bytes) -> None:
        connection.last_request = time.monotonic()
        try:
            message = decode_payload(payload)
        except ProtocolError as error:
            if not connection.authenticated:
                # a stranger's malformed frame is a failed login: it must not be a free way to load the server
                self._auth_failed(connection, None, error.code, error.message)
            else:
                self._queue(connection, error_reply(None, error.code, error.message))
            return
        if not self._token_ok(message):
            request_id = message.get("id") if type(message.get("id")) is int else None
            self._auth_failed(connection, request_id, "unauthorized", "missing or wrong token")
            return
        if not connection.authenticated:
            if self._client is not None:
                self._close(connection, "robot held by another client", ("busy", "another client holds the robot"))
                return
            try:
                self._check_envelope(message)
            except ProtocolError as error:
                self._queue(connection, error_reply(None, error.code, error.message))
                return
            connection.authenticated = True
            self._client = connection
            self._hosts.pop(connection.host, None)  # whoever knows the token is no guesser
            logger.info("client %s logged in: it holds the robot", connection.peer)
        reply = self.handle(message)
        if not reply["ok"]:
            logger.info("%s: refused (%s) %s", connection.peer, reply["error"]["code"], reply["error"]["message"])
        self._queue(connection, reply)

    def _auth_failed(self, connection: _Connection, request_id: int | None, code: str, message: str,
                     closing: bool = False) -> None:
        """Count a wrong token (or a malformed frame before login) against the connection's host, over all its
        connections; at ``max_auth_failures`` close its connections waiting to log in and lock it out. With
        ``closing`` the connection is closed with that error in any case (a frame too large to be read)."""
        now = time.monotonic()
        self.auth_failures += 1
        connection.auth_failures += 1
        record = self._host_record(connection.host, now)
        record.failures += 1
        record.last_failure = now
        logger.info("%s: %s (%d from this host)", connection.peer, message, record.failures)
        if record.failures < self.max_auth_failures:
            if closing:
                self._close(connection, message, (code, message))
            else:
                self._queue(connection, error_reply(request_id, code, message))
            return
        record.failures = 0
        lockout = 0.0
        if self.auth_lockout > 0.0:
            record.strikes += 1
            lockout = self.auth_lockout * min(2.0 ** (record.strikes - 1), _MAX_LOCKOUT_FACTOR)
            record.locked_until = now + lockout
        logger.warning("%s: %d failed logins from this host: closing its pending connections, locked out for %g s",
                       connection.peer, self.max_auth_failures, lockout)
        self._close(connection, "too many failed logins", (code, f"{message}; closing"))
        for other in list(self._connections):
            if other.host == connection.host and not other.authenticated:
                reply = ("unauthorized", "too many failed logins from this host; closing")
                self._close(other, "its host is locked out", reply)

    def _host_record(self, host: str, now: float) -> _Host:
        record = self._hosts.get(host)
        if record is not None:
            # a host quiet for longer than its longest lockout starts over
            horizon = max(self.auth_lockout, self.login_timeout) * _MAX_LOCKOUT_FACTOR
            if now - record.last_failure > horizon and record.locked_until <= now:
                record.failures = record.strikes = 0
            return record
        if len(self._hosts) >= _MAX_LOCKOUTS:  # forget the host whose last failure is oldest, not a locked one
            unlocked = [key for key, value in self._hosts.items() if value.locked_until <= now]
            del self._hosts[min(unlocked or self._hosts, key=lambda key: self._hosts[key].last_failure)]
        record = self._hosts[host] = _Host()
        return record

    def _queue(self, connection: _Connection, reply: dict[str, Any]) -> None:
        try:
            frame = encode_message(reply)
        except ProtocolError as error:  # e.g. a driver's extras JSON cannot carry: an error reply, not a crash
            request_id = reply.get("id") if type(reply.get("id")) is int else None
            frame = encode_message(error_reply(request_id, "internal", f"reply could not be encoded: {error.message}"))
        connection.outbox.extend(frame)
        self._flush(connection)

    def _flush(self, connection: _Connection) -> None:
        """Send what the socket takes now; while anything is left, wait for it to be writable and read nothing."""
        if connection.outbox:
            try:
                sent = connection.sock.send(connection.outbox)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError as error:
                self._close(connection, f"send failed: {error}")
                return
            del connection.outbox[:sent]
        if connection.outbox:
            if connection.blocked_since is None:
                connection.blocked_since = time.monotonic()
                self._selector.modify(connection.sock, selectors.EVENT_WRITE, connection)
        elif connection.blocked_since is not None:
            connection.blocked_since = None
            self._selector.modify(connection.sock, selectors.EVENT_READ, connection)

    def _refuse(self, connection: _Connection, code: str, message: str) -> None:
        logger.info("refusing %s: %s", connection.peer, message)
        self._send_final(connection.sock, code, message)

    def _send_final(self, sock: socket.socket, code: str, message: str) -> None:
        """Best effort, never blocking: one error reply, then close (after draining what the peer had sent)."""
        try:
            sock.send(encode_message(error_reply(None, code, message)))
            sock.shutdown(socket.SHUT_WR)
            drained = 0
            while drained < _DRAIN_BYTES:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                drained += len(chunk)
        except OSError:
            pass
        sock.close()

    def _close(self, connection: _Connection, reason: str, error: tuple[str, str] | None = None) -> None:
        if connection.closed:
            return
        connection.closed = True
        holder = connection is self._client
        logger.info("closing %s (%s)%s", connection.peer, reason, ": stopping the robot" if holder else "")
        try:
            self._selector.unregister(connection.sock)
        except (KeyError, ValueError):
            pass
        if connection in self._connections:
            self._connections.remove(connection)
        if error is not None and not connection.outbox:
            self._send_final(connection.sock, *error)
        else:
            connection.sock.close()
        if holder:
            self._client = None
            self._moving_since = None
            self._safe_stop()

    def shutdown(self) -> None:
        """Ask :meth:`serve_forever` to return (from any thread); returns at once."""
        self._stopping.set()

    def start(self) -> RobotServer:
        """Run :meth:`serve_forever` in a daemon thread (in-process use: tests, benchmarks)."""
        self._thread = threading.Thread(target=self.serve_forever, name="peg-robot-server", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving, stop and close the robot, release the port."""
        self.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for connection in list(self._connections):
            self._close(connection, "server closed")
        self._selector.close()
        self._listener.close()
        self._safe_stop()
        self.robot.close()

    def __enter__(self) -> RobotServer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

