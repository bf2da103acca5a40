"""The robot-side server of the protocol in :mod:`peg_envs.robots.remote`, and the ``peg-robot-server`` command.

The server wraps any local :class:`~peg_envs.robots.base.Robot` (a driver for a physical arm, the MuJoCo
robot as a digital twin, either behind a :class:`~peg_envs.robots.safety.SafetyRobot`). It serves one client
at a time from a single thread, so the robot is only ever touched from that thread.
"""

from __future__ import annotations

import argparse
import functools
import hmac
import importlib
import json
import logging
import math
import os
import selectors
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from peg_envs.robots.base import Robot, RobotFault, ToolState
from peg_envs.robots.remote import (
    DEFAULT_PORT,
    DEFAULT_WATCHDOG,
    MAX_MESSAGE_BYTES,
    PROTOCOL_VERSION,
    ProtocolError,
    decode_payload,
    encode_message,
    frame_length,
    state_to_dict,
)

logger = logging.getLogger("peg_envs.robots.server")

#: robots ``--robot`` knows by name; anything else is a ``module:factory`` spec
BUILTIN_ROBOTS = {"mujoco": "peg_envs.robots.twin:make_twin"}
_HEADER_SIZE = 4
#: optional Robot methods the protocol forwards when the served robot has them
_EXTENSIONS = ("tare", "reset_fault", "configure")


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


class _Client:
    def __init__(self, sock: socket.socket, peer: str) -> None:
        self.sock = sock
        self.peer = peer
        self.buffer = bytearray()


class RobotServer:
    """Serve a local Robot over TCP with the protocol of :mod:`peg_envs.robots.remote`.

    The socket is bound in the constructor, so :attr:`address` is known (also with ``port=0``) before
    :meth:`serve_forever` runs.

    :param robot: the robot to serve; the server closes it on :meth:`close`
    :param host: interface to bind; the default accepts connections from this machine only
    :param port: TCP port; 0 picks a free one
    :param token: shared token every request must carry, or None for none
    :param watchdog: seconds without a request, while the robot moves, after which it is stopped (s)
    :param max_message_bytes: largest request payload accepted (bytes)
    :param max_linear_speed: requests commanding a faster linear twist are refused as out of range (m/s)
    :param max_angular_speed: requests commanding a faster angular twist are refused as out of range (rad/s)
    :param quaternion_tolerance: largest accepted deviation of a ``move_to`` quaternion's norm from 1
    :param poll_interval: longest sleep of the event loop, which bounds how late :meth:`shutdown` is seen (s)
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
    ) -> None:
        if watchdog <= 0:
            raise ValueError("watchdog must be positive")
        self.robot = robot
        self.token = token
        self.watchdog = watchdog
        self.max_message_bytes = max_message_bytes
        self.max_linear_speed = max_linear_speed
        self.max_angular_speed = max_angular_speed
        self.quaternion_tolerance = quaternion_tolerance
        self.poll_interval = poll_interval
        #: how often the watchdog has stopped the robot
        self.watchdog_stops = 0
        self._listener = socket.create_server((host, port))
        self._listener.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ)
        self._client: _Client | None = None
        self._moving_since: float | None = None
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
            "hello": self._hello,
            "read_state": lambda args: self._result(self.robot.read_state()),
            "command_twist": self._command_twist,
            "stop": lambda args: self._result(self.robot.stop()),
            "move_to": self._move_to,
            **{name: functools.partial(self._forward, name) for name in _EXTENSIONS},
        }

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)`` the server listens on."""
        host, port = self._listener.getsockname()[:2]
        return host, port

    # --- operations -------------------------------------------------------------------------------------

    @staticmethod
    def _result(state: ToolState) -> dict[str, Any]:
        return {"state": state_to_dict(state)}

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

    def handle(self, message: dict[str, Any]) -> dict[str, Any]:
        """Answer one decoded request (public so that tests and in-process callers need no socket)."""
        request_id = message.get("id")
        reply: dict[str, Any] = {"v": PROTOCOL_VERSION, "id": request_id if isinstance(request_id, int) else None}
        try:
            result = self._dispatch(message)
        except ProtocolError as error:
            return {**reply, "ok": False, "error": {"code": error.code, "message": error.message}}
        except RobotFault as error:
            self._moving_since = None
            return {**reply, "ok": False, "error": {"code": "fault", "message": str(error)}}
        except Exception as error:  # a driver bug must not take the server (and the watchdog) down
            logger.exception("robot raised while handling %r", message.get("op"))
            return {**reply, "ok": False, "error": {"code": "internal", "message": f"{type(error).__name__}: {error}"}}
        return {**reply, "ok": True, "result": result}

    def _dispatch(self, message: dict[str, Any]) -> dict[str, Any]:
        if message.get("v") != PROTOCOL_VERSION:
            raise ProtocolError("bad_version", f"this server speaks protocol version {PROTOCOL_VERSION}")
        if not isinstance(message.get("id"), int) or isinstance(message.get("id"), bool):
            raise ProtocolError("bad_message", "'id' must be an integer")
        if self.token is not None:
            token = message.get("token")
            if not isinstance(token, str) or not hmac.compare_digest(token.encode(), self.token.encode()):
                raise ProtocolError("unauthorized", "missing or wrong token")
        op, args = message.get("op"), message.get("args", {})
        if not isinstance(args, dict):
            raise ProtocolError("bad_message", "'args' must be an object")
        handler = self._handlers.get(op) if isinstance(op, str) else None
        if handler is None:
            raise ProtocolError("unknown_op", f"unknown op {op!r}; known: {', '.join(self._handlers)}")
        return handler(args)

    # --- event loop -------------------------------------------------------------------------------------

    def serve_forever(self) -> None:
        """Serve until :meth:`shutdown`; the robot is stopped whenever its client leaves or goes silent."""
        try:
            while not self._stopping.is_set():
                timeout = self.poll_interval
                if self._moving_since is not None:
                    timeout = min(timeout, max(0.0, self._moving_since + self.watchdog - time.monotonic()))
                for key, _ in self._selector.select(timeout):
                    if key.fileobj is self._listener:
                        self._accept()
                    elif self._client is not None:
                        self._read(self._client)
                self._check_watchdog()
        finally:
            self._disconnect("server shutting down")

    def _check_watchdog(self) -> None:
        if self._moving_since is not None and time.monotonic() - self._moving_since > self.watchdog:
            self._moving_since = None
            self.watchdog_stops += 1
            logger.warning("no command for %.3f s while moving: stopping the robot (watchdog)", self.watchdog)
            self._safe_stop()

    def _safe_stop(self) -> None:
        try:
            self.robot.stop()
        except Exception:
            logger.exception("robot.stop() raised")

    def _accept(self) -> None:
        try:
            sock, peer = self._listener.accept()
        except BlockingIOError:
            return
        peer_name = f"{peer[0]}:{peer[1]}"
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if self._client is not None:
            logger.warning("refusing %s: %s holds the robot", peer_name, self._client.peer)
            self._send_and_close(sock, {"code": "busy", "message": f"another client ({self._client.peer}) holds the robot"})
            return
        logger.info("client %s connected", peer_name)
        sock.setblocking(False)
        self._client = _Client(sock, peer_name)
        self._selector.register(sock, selectors.EVENT_READ)

    def _send_and_close(self, sock: socket.socket, error: dict[str, str]) -> None:
        try:
            sock.settimeout(1.0)
            sock.sendall(encode_message({"v": PROTOCOL_VERSION, "id": None, "ok": False, "error": error}))
        except OSError:
            pass
        sock.close()

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as error:
            self._disconnect(f"receive failed: {error}")
            return
        if not data:
            self._disconnect("client closed the connection")
            return
        client.buffer.extend(data)
        while len(client.buffer) >= _HEADER_SIZE:
            try:
                length = frame_length(bytes(client.buffer[:_HEADER_SIZE]), self.max_message_bytes)
            except ProtocolError as error:
                logger.warning("%s: %s", client.peer, error)
                self._drop_client(error.code, error.message)
                return
            if len(client.buffer) < _HEADER_SIZE + length:
                return
            payload = bytes(client.buffer[_HEADER_SIZE : _HEADER_SIZE + length])
            del client.buffer[: _HEADER_SIZE + length]
            try:
                reply = self.handle(decode_payload(payload))
            except ProtocolError as error:
                reply = {"v": PROTOCOL_VERSION, "id": None, "ok": False}
                reply["error"] = {"code": error.code, "message": error.message}
            if not reply["ok"]:
                logger.info("%s: refused (%s) %s", client.peer, reply["error"]["code"], reply["error"]["message"])
            if not self._send(client, reply):
                return

    def _send(self, client: _Client, reply: dict[str, Any]) -> bool:
        try:
            frame = encode_message(reply)
        except ValueError as error:  # e.g. a NaN in the robot's state
            frame = encode_message({**reply, "ok": False, "error": {"code": "internal", "message": str(error)}})
        try:
            client.sock.settimeout(5.0)
            client.sock.sendall(frame)
            client.sock.setblocking(False)
        except OSError as error:
            self._disconnect(f"send failed: {error}")
            return False
        return True

    def _drop_client(self, code: str, message: str) -> None:
        client = self._client
        if client is None:
            return
        self._selector.unregister(client.sock)
        self._client = None
        self._send_and_close(client.sock, {"code": code, "message": message})
        self._moving_since = None
        self._safe_stop()

    def _disconnect(self, reason: str) -> None:
        client = self._client
        if client is None:
            return
        logger.info("client %s left (%s): stopping the robot", client.peer, reason)
        self._selector.unregister(client.sock)
        client.sock.close()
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
        self._disconnect("server closed")
        self._selector.close()
        self._listener.close()
        self._safe_stop()
        self.robot.close()

    def __enter__(self) -> RobotServer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# --- command line -----------------------------------------------------------------------------------------


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text


def _robot_arg(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.replace("-", "_"), _parse_value(value)


def _floats(count: int) -> Callable[[str], list[float]]:
    def parse(text: str) -> list[float]:
        values = [float(item) for item in text.split(",")]
        if len(values) != count or not all(math.isfinite(value) for value in values):
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated finite numbers, got {text!r}")
        return values

    return parse


def load_robot(spec: str, kwargs: dict[str, Any] | None = None) -> Robot:
    """Build a robot from a ``--robot`` spec: a name in :data:`BUILTIN_ROBOTS` or ``package.module:factory``."""
    target = BUILTIN_ROBOTS.get(spec, spec)
    module_name, sep, attribute = target.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"robot spec {spec!r} is neither one of {sorted(BUILTIN_ROBOTS)} nor 'module:factory'")
    factory = getattr(importlib.import_module(module_name), attribute)
    robot = factory(**(kwargs or {}))
    if not isinstance(robot, Robot):
        raise TypeError(f"{target} returned {type(robot).__name__}, not a peg_envs.robots.base.Robot")
    return robot


def build_parser() -> argparse.ArgumentParser:
    """The ``peg-robot-server`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="peg-robot-server",
        description="Serve a local Robot (a physical arm's driver, or the MuJoCo digital twin) to a remote "
        f"PegRealEnv / RemoteRobot over TCP, protocol version {PROTOCOL_VERSION} (see peg_envs.robots.remote).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--robot",
        default="mujoco",
        help="robot to serve: 'mujoco' (the MuJoCo digital twin, peg_envs.robots.twin:make_twin) or "
        "'package.module:factory', a callable returning a peg_envs.robots.base.Robot",
    )
    parser.add_argument(
        "--robot-arg",
        action="append",
        type=_robot_arg,
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the robot factory, repeatable; VALUE is parsed as JSON when it can be "
        "(e.g. --robot-arg shape=square --robot-arg seed=3 --robot-arg 'hole_position=[0,0,0]')",
    )
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind; 0.0.0.0 exposes the robot to the network")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port; 0 picks a free port (printed at start)")
    parser.add_argument(
        "--token",
        default=argparse.SUPPRESS,
        help="shared token every request must carry; without this option the PEG_ROBOT_TOKEN environment "
        "variable is used (it keeps the token out of the process list), and without that no token is asked",
    )
    parser.add_argument(
        "--watchdog",
        type=float,
        default=DEFAULT_WATCHDOG,
        help="seconds without a request while the robot moves after which the server stops it",
    )
    parser.add_argument("--max-message-bytes", type=int, default=MAX_MESSAGE_BYTES, help="largest request accepted (bytes)")
    parser.add_argument(
        "--max-linear-speed",
        type=float,
        default=0.1,
        help="twists faster than this are refused as out of range (m/s)",
    )
    parser.add_argument(
        "--max-angular-speed",
        type=float,
        default=1.0,
        help="twists turning faster than this are refused as out of range (rad/s)",
    )
    safety = parser.add_argument_group(
        "safety layer",
        "any of these wraps the robot in peg_envs.robots.safety.SafetyRobot, which stops on a fault and refuses "
        "commands until a client sends reset_fault; a limit not given takes SafetyRobot's default (20 N, 2 N m, "
        "no workspace bound, 0.05 m/s, 0.5 rad/s)",
    )
    safety.add_argument("--max-force", type=float, default=None, help="largest tool force before a fault stop (N)")
    safety.add_argument("--max-torque", type=float, default=None, help="largest tool torque before a fault stop (N m)")
    safety.add_argument(
        "--workspace",
        type=_floats(6),
        default=None,
        metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
        help="box the tool point must stay in, base frame (m)",
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="log every connection and refused request")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``peg-robot-server``."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    robot = load_robot(args.robot, dict(args.robot_arg))
    if args.max_force is not None or args.max_torque is not None or args.workspace is not None:
        from peg_envs.robots.safety import SafetyRobot

        limits: dict[str, Any] = {}
        if args.max_force is not None:
            limits["max_force"] = args.max_force
        if args.max_torque is not None:
            limits["max_torque"] = args.max_torque
        if args.workspace is not None:
            limits["workspace_low"], limits["workspace_high"] = args.workspace[:3], args.workspace[3:]
        robot = SafetyRobot(robot, **limits)
    server = RobotServer(
        robot,
        host=args.host,
        port=args.port,
        token=getattr(args, "token", None) or os.environ.get("PEG_ROBOT_TOKEN") or None,
        watchdog=args.watchdog,
        max_message_bytes=args.max_message_bytes,
        max_linear_speed=args.max_linear_speed,
        max_angular_speed=args.max_angular_speed,
    )
    # SIGTERM (what test harnesses and service managers send) must stop the robot like Ctrl-C does.
    signal.signal(signal.SIGTERM, lambda signum, frame: server.shutdown())
    host, port = server.address
    print(f"peg-robot-server: serving {type(robot).__name__} on {host}:{port} (protocol {PROTOCOL_VERSION})", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
