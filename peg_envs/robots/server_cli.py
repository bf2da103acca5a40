"""The ``peg-robot-server`` command: parse and check its command line, build the robot, serve it with
:class:`~peg_envs.robots.server.RobotServer` (``python -m peg_envs.robots.server_cli``, or the server module)."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from peg_envs.robots.base import Robot
from peg_envs.robots.protocol import DEFAULT_PORT, DEFAULT_WATCHDOG, MAX_MESSAGE_BYTES, PRE_AUTH_MAX_BYTES, PROTOCOL_VERSION
from peg_envs.robots.server import RobotServer, is_loopback

#: robots ``--robot`` knows by name; anything else is a ``module:factory`` spec
BUILTIN_ROBOTS = {"mujoco": "peg_envs.robots.twin:make_twin"}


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


def _number(text: str, least: float, inclusive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < least or (value == least and not inclusive):
        bound = f"at least {least:g}" if inclusive else f"above {least:g}"
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _number(text, 0.0, inclusive=False)


def _non_negative_float(text: str) -> float:
    return _number(text, 0.0, inclusive=True)


def _int_at_least(least: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer of at least {least}, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"expected an integer of at least {least}, got {text!r}")
        return value

    return parse


def _workspace(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(value) for value in values):
        raise argparse.ArgumentTypeError(f"expected 6 comma-separated finite numbers, got {text!r}")
    if any(low > high for low, high in zip(values[:3], values[3:])):
        raise argparse.ArgumentTypeError(f"each minimum must be at most its maximum (XMIN,YMIN,ZMIN,XMAX,...), got {text!r}")
    return values


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that takes values starting with '-' (``--workspace -0.05,...``) for the options in
    :attr:`dash_values`: argparse alone reads such a value as an unknown option unless it is one plain number."""

    dash_values = ("--workspace",)

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[no-untyped-def, override]
        argv = list(sys.argv[1:] if args is None else args)
        joined: list[str] = []
        index = 0
        while index < len(argv):
            if argv[index] in self.dash_values and index + 1 < len(argv) and argv[index + 1].startswith("-"):
                joined.append(f"{argv[index]}={argv[index + 1]}")
                index += 2
            else:
                joined.append(argv[index])
                index += 1
        return super().parse_known_args(joined, namespace)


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
    parser = _Parser(
        prog="peg-robot-server",
        description="Serve a local Robot (a physical arm's driver, or the MuJoCo digital twin) to a remote "
        f"PegRealEnv / RemoteRobot over TCP, protocol version {PROTOCOL_VERSION} (see peg_envs.robots.remote). "
        "Security: see the 'Security' section of docs/real_robot.md.",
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
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to bind; anything but a loopback address (e.g. 0.0.0.0) exposes the robot to the network "
        "and needs a token (or --insecure-no-token)",
    )
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port; 0 picks a free port (printed at start)")
    auth = parser.add_argument_group(
        "authentication",
        "the token is taken from --token, else --token-file, else the PEG_ROBOT_TOKEN environment variable; "
        "without any of them no token is asked, which is allowed on a loopback --host only",
    )
    auth.add_argument(
        "--token",
        default=argparse.SUPPRESS,
        help="shared token every request must carry (visible in the process list: prefer --token-file or "
        "PEG_ROBOT_TOKEN)",
    )
    auth.add_argument("--token-file", default=None, metavar="PATH", help="file whose first line is the token")
    auth.add_argument(
        "--insecure-no-token",
        action="store_true",
        help="allow a --host beyond loopback without a token: anyone who can reach the port can move the robot",
    )
    auth.add_argument(
        "--max-auth-failures",
        type=_int_at_least(1),
        default=3,
        help="wrong tokens on one connection before it is closed and its host locked out",
    )
    auth.add_argument(
        "--auth-lockout",
        type=_non_negative_float,
        default=10.0,
        help="seconds a host is refused after --max-auth-failures wrong tokens (0: no lockout)",
    )
    timing = parser.add_argument_group("timeouts")
    timing.add_argument(
        "--watchdog",
        type=_positive_float,
        default=DEFAULT_WATCHDOG,
        help="seconds without a command_twist while the robot moves after which the server stops it",
    )
    timing.add_argument(
        "--login-timeout",
        type=_positive_float,
        default=5.0,
        help="seconds a new connection has to send a request with a valid token",
    )
    timing.add_argument(
        "--idle-timeout",
        type=_positive_float,
        default=60.0,
        help="seconds without a request after which the client is dropped and the robot stopped",
    )
    timing.add_argument(
        "--send-timeout",
        type=_positive_float,
        default=2.0,
        help="seconds a reply may wait for the client to read it before the client is dropped and the robot stopped",
    )
    parser.add_argument(
        "--max-message-bytes",
        type=_int_at_least(PRE_AUTH_MAX_BYTES),
        default=MAX_MESSAGE_BYTES,
        help="largest request accepted (bytes)",
    )
    parser.add_argument(
        "--max-linear-speed",
        type=_positive_float,
        default=0.1,
        help="twists faster than this are refused as out of range (m/s)",
    )
    parser.add_argument(
        "--max-angular-speed",
        type=_positive_float,
        default=1.0,
        help="twists turning faster than this are refused as out of range (rad/s)",
    )
    safety = parser.add_argument_group(
        "safety layer",
        "any of these wraps the robot in peg_envs.robots.safety.SafetyRobot, which stops on a fault and refuses "
        "commands until a client sends reset_fault; a limit not given takes SafetyRobot's default (20 N, 2 N m, "
        "no workspace bound, 0.05 m/s, 0.5 rad/s, tare below 5 N)",
    )
    safety.add_argument("--max-force", type=_positive_float, default=None, help="largest tool force before a fault stop (N)")
    safety.add_argument(
        "--max-torque", type=_positive_float, default=None, help="largest tool torque before a fault stop (N m)"
    )
    safety.add_argument(
        "--max-tare-force",
        type=_positive_float,
        default=None,
        help="tare is refused while the force reading is above this (N): re-taring under load would hide the load",
    )
    safety.add_argument(
        "--workspace",
        type=_workspace,
        default=None,
        metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
        help="box the tool point must stay in, base frame (m); negative values need no '='",
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="log every connection and refused request")
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and check the command line of ``peg-robot-server``; ``args.token`` is the resolved token or None.

    Exits with status 2 and a message naming the option on any bad value, an empty token, or a ``--host``
    beyond loopback without a token or ``--insecure-no-token``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if hasattr(args, "token"):
        if not args.token:
            parser.error("--token must not be empty (omit it to use --token-file or PEG_ROBOT_TOKEN)")
        token: str | None = args.token
    elif args.token_file is not None:
        try:
            with open(args.token_file, encoding="utf-8") as handle:
                token = handle.readline().strip()
        except OSError as error:
            parser.error(f"--token-file: cannot read {args.token_file}: {error.strerror}")
        if not token:
            parser.error(f"--token-file: {args.token_file} holds no token on its first line")
    elif "PEG_ROBOT_TOKEN" in os.environ:
        token = os.environ["PEG_ROBOT_TOKEN"]
        if not token:
            parser.error("PEG_ROBOT_TOKEN is set but empty; unset it to run without a token on loopback")
    else:
        token = None
    if token is None and not args.insecure_no_token and not is_loopback(args.host):
        parser.error(
            f"--host {args.host} exposes the robot beyond this machine without a token: give one (--token-file, "
            "PEG_ROBOT_TOKEN), or pass --insecure-no-token to let anyone who reaches the port move the robot"
        )
    args.token = token
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``peg-robot-server``."""
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    robot = load_robot(args.robot, dict(args.robot_arg))
    limits: dict[str, Any] = {}
    if args.max_force is not None:
        limits["max_force"] = args.max_force
    if args.max_torque is not None:
        limits["max_torque"] = args.max_torque
    if args.max_tare_force is not None:
        limits["max_tare_force"] = args.max_tare_force
    if args.workspace is not None:
        limits["workspace_low"], limits["workspace_high"] = args.workspace[:3], args.workspace[3:]
    if limits:
        from peg_envs.robots.safety import SafetyRobot

        robot = SafetyRobot(robot, **limits)
    server = RobotServer(
        robot,
        host=args.host,
        port=args.port,
        token=args.token,
        watchdog=args.watchdog,
        max_message_bytes=args.max_message_bytes,
        max_linear_speed=args.max_linear_speed,
        max_angular_speed=args.max_angular_speed,
        login_timeout=args.login_timeout,
        idle_timeout=args.idle_timeout,
        send_timeout=args.send_timeout,
        max_auth_failures=args.max_auth_failures,
        auth_lockout=args.auth_lockout,
        allow_remote_without_token=args.insecure_no_token,
    )
    # SIGTERM (what test harnesses and service managers send) must stop the robot like Ctrl-C does.
    signal.signal(signal.SIGTERM, lambda signum, frame: server.shutdown())
    host, port = server.address
    if not is_loopback(args.host):
        print(f"peg-robot-server: {args.host} is reachable from the network; the token authenticates but does not "
              "encrypt (see the Security section of docs/real_robot.md)", file=sys.stderr, flush=True)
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
