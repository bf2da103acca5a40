"""The ``peg-robot-server`` command: parse and check its command line, build the robot, serve it with
:class:`~peg_envs.robots.server.RobotServer` (``python -m peg_envs.robots.server_cli``, or ``python -m
peg_envs.robots.server``)."""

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
from peg_envs.robots.protocol import (
    DEFAULT_PORT,
    DEFAULT_WATCHDOG,
    MAX_MESSAGE_BYTES,
    MIN_TOKEN_LENGTH,
    PRE_AUTH_MAX_BYTES,
    PROTOCOL_VERSION,
    token_problem,
)
from peg_envs.robots.server import RobotServer, is_loopback

#: robots ``--robot`` knows by name; anything else is a ``module:factory`` spec
BUILTIN_ROBOTS = {"mujoco": "peg_envs.robots.twin:make_twin"}
#: largest accepted request (bytes): decoding is linear in the frame size, and this bound keeps the worst frame's
#: decoding well inside the watchdog's margin (benchmarks/watchdog_latency.py, the loaded case)
MAX_MESSAGE_BYTES_LIMIT = 256 * 1024
#: largest absolute coordinate of a --workspace corner (m)
MAX_WORKSPACE = 10.0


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


def _number(text: str, least: float, inclusive: bool, most: float = math.inf) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < least or (value == least and not inclusive) or value > most:
        bound = f"at least {least:g}" if inclusive else f"above {least:g}"
        if most < math.inf:
            bound += f" and at most {most:g}"
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
    return value


def _float_in(least: float, most: float, inclusive: bool = False) -> Callable[[str], float]:
    """A parser of floats in ``(least, most]`` (``[least, most]`` if ``inclusive``): an absurd but finite value, such
    as a watchdog of 1e300 s, would silently disable what the option guards."""

    def parse(text: str) -> float:
        return _number(text, least, inclusive, most)

    return parse


def _int_at_least(least: int, most: int | None = None) -> Callable[[str], int]:
    bound = f"at least {least}" if most is None else f"from {least} to {most}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer {bound}, got {text!r}") from None
        if value < least or (most is not None and value > most):
            raise argparse.ArgumentTypeError(f"expected an integer {bound}, got {text!r}")
        return value

    return parse


def _workspace(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(value) and abs(value) <= MAX_WORKSPACE for value in values):
        raise argparse.ArgumentTypeError(f"expected 6 comma-separated numbers within +-{MAX_WORKSPACE:g} m, got {text!r}")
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
        "(e.g. --robot-arg shape=square --robot-arg seed=3 --robot-arg 'hole_position=[0,0,0]'); the twin's shapes: "
        "square, triangle, pentagon, round, round_tight, waterproof, ethernet",
    )
    gap = parser.add_argument_group(
        "reality gap (--robot mujoco only)",
        "perturb the digital twin the way a real cell differs from the training simulator "
        "(peg_envs.robots.reality_gap; docs/guide/real_robot.md)")
    gap.add_argument("--reality-gap", default=None, choices=["none", "default", "hard"],
                     help="preset of the twin's reality gap; omitted: none, the training simulator itself")
    gap.add_argument("--gap-severity", type=_float_in(0.0, 10.0, inclusive=True), default=1.0,
                     help="scale every perturbation of the preset from none (0) through the preset (1); 0 to 10")
    gap.add_argument("--gap", action="append", type=_robot_arg, default=[], metavar="KEY=VALUE",
                     help="a RealityGapConfig keyword replacing the preset's, repeatable (e.g. --gap latency=2); each VALUE "
                     "within that keyword's range, which RealityGapConfig checks")
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to bind; anything but a loopback address (e.g. 0.0.0.0) exposes the robot to the network "
        "and needs a token (or --insecure-no-token)",
    )
    parser.add_argument("--port", type=_int_at_least(0, 65535), default=DEFAULT_PORT,
                        help="TCP port, 0 to 65535; 0 picks a free port (printed at start)")
    auth = parser.add_argument_group(
        "authentication",
        "the token is taken from --token, else --token-file, else the PEG_ROBOT_TOKEN environment variable; "
        f"it must have at least {MIN_TOKEN_LENGTH} characters and be valid UTF-8; "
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
        type=_int_at_least(1, 1000),
        default=3,
        help="wrong tokens and malformed frames before login from one host (over all its connections) before its "
        "pending connections are closed and it is locked out; 1 to 1000",
    )
    auth.add_argument(
        "--auth-lockout",
        type=_float_in(0.0, 86400.0, inclusive=True),
        default=10.0,
        help="seconds a host is refused after --max-auth-failures failed logins, doubling with each further lockout "
        "up to 64 times this; a valid login forgives the host; 0 to 86400 (0: no lockout)",
    )
    timing = parser.add_argument_group("timeouts")
    timing.add_argument(
        "--watchdog",
        type=_float_in(0.0, 10.0),
        default=DEFAULT_WATCHDOG,
        help="seconds without a command_twist while the robot moves after which the server stops it; above 0, at most 10",
    )
    timing.add_argument(
        "--login-timeout",
        type=_float_in(0.0, 3600.0),
        default=5.0,
        help="seconds a new connection has to send a request with a valid token; above 0, at most 3600",
    )
    timing.add_argument(
        "--idle-timeout",
        type=_float_in(0.0, 86400.0),
        default=60.0,
        help="seconds without a request after which the client is dropped and the robot stopped; above 0, at most 86400",
    )
    timing.add_argument(
        "--send-timeout",
        type=_float_in(0.0, 3600.0),
        default=2.0,
        help="seconds a reply may wait for the client to read it before the client is dropped and the robot stopped; "
        "above 0, at most 3600",
    )
    parser.add_argument(
        "--max-message-bytes",
        type=_int_at_least(PRE_AUTH_MAX_BYTES, MAX_MESSAGE_BYTES_LIMIT),
        default=MAX_MESSAGE_BYTES,
        help=f"largest request accepted (bytes), {PRE_AUTH_MAX_BYTES} to {MAX_MESSAGE_BYTES_LIMIT}",
    )
    parser.add_argument(
        "--max-linear-speed",
        type=_float_in(0.0, 1.0),
        default=0.1,
        help="twists faster than this are refused as out of range (m/s); above 0, at most 1",
    )
    parser.add_argument(
        "--max-angular-speed",
        type=_float_in(0.0, 3.2),
        default=1.0,
        help="twists turning faster than this are refused as out of range (rad/s); above 0, at most 3.2",
    )
    safety = parser.add_argument_group(
        "safety layer",
        "any of these wraps the robot in peg_envs.robots.safety.SafetyRobot, which stops on a fault and refuses "
        "commands until a client sends reset_fault; a limit not given takes SafetyRobot's default (20 N, 2 N m, "
        "no workspace bound, 0.05 m/s, 0.5 rad/s, tare below 5 N)",
    )
    safety.add_argument("--max-force", type=_float_in(0.0, 1000.0), default=None,
                        help="largest tool force before a fault stop (N); above 0, at most 1000")
    safety.add_argument("--max-torque", type=_float_in(0.0, 100.0), default=None,
                        help="largest tool torque before a fault stop (N m); above 0, at most 100")
    safety.add_argument(
        "--max-tare-force",
        type=_float_in(0.0, 1000.0),
        default=None,
        help="tare is refused while the force reading is above this (N): re-taring under load would hide the load; "
        "above 0, at most 1000",
    )
    safety.add_argument(
        "--workspace",
        type=_workspace,
        default=None,
        metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
        help=f"box the tool point must stay in, base frame (m), each coordinate within +-{MAX_WORKSPACE:g}; negative "
        "values need no '='",
    )
    safety.add_argument(
        "--stop-latency",
        type=_float_in(0.0, 1.0, inclusive=True),
        default=0.05,
        help="seconds the server may take beyond --watchdog to stop the arm (its loop, a request in flight); with "
        "--watchdog and --stop-deceleration it sets how far ahead --workspace is checked for an arm that keeps its "
        "last twist; 0 to 1",
    )
    safety.add_argument(
        "--stop-deceleration",
        type=_float_in(0.0, 100.0),
        default=0.5,
        help="smallest deceleration the arm brakes with, when stopped and when a twist is lowered (m/s^2; on a UR "
        "the smaller of its speedL and speedStop accelerations); above 0, at most 100",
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
        except UnicodeDecodeError:
            parser.error(f"--token-file: {args.token_file} is not valid UTF-8")
        if not token:
            parser.error(f"--token-file: {args.token_file} holds no token on its first line")
    elif "PEG_ROBOT_TOKEN" in os.environ:
        token = os.environ["PEG_ROBOT_TOKEN"]
        if not token:
            parser.error("PEG_ROBOT_TOKEN is set but empty; unset it to run without a token on loopback")
    else:
        token = None
    if token is not None and (problem := token_problem(token)) is not None:
        source = "--token" if hasattr(args, "token") else "--token-file" if args.token_file is not None else "PEG_ROBOT_TOKEN"
        parser.error(f"{source}: {problem}")
    if token is None and not args.insecure_no_token and not is_loopback(args.host):
        parser.error(
            f"--host {args.host} exposes the robot beyond this machine without a token: give one (--token-file, "
            "PEG_ROBOT_TOKEN), or pass --insecure-no-token to let anyone who reaches the port move the robot"
        )
    args.token = token
    return args


#: signals whose default action ends the process and that can be caught: each one must stop the robot first (a closed
#: terminal sends SIGHUP, Ctrl-\\ SIGQUIT, service managers SIGTERM). SIGPIPE stays ignored, as Python sets it: a
#: peer that vanished is an error on its own socket, not the end of the server. Faults such as SIGSEGV cannot be
#: handled in Python; SIGKILL cannot be caught at all (a controller-side watchdog covers those, see ur_rtde.py).
STOP_SIGNALS = ("SIGHUP", "SIGINT", "SIGQUIT", "SIGTERM", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGVTALRM", "SIGPROF",
                "SIGXCPU", "SIGIO", "SIGPWR", "SIGSTKFLT")


def _stop_on_signals(server: RobotServer) -> None:
    """Make every catchable terminating signal end :meth:`RobotServer.serve_forever`, whose exit stops the robot.

    The handler only sets a flag: the event loop sees it within its poll interval and then stops and closes the
    robot from its own thread, never in the middle of a driver call. A signal ignored when the server started
    (``nohup`` ignores SIGHUP) stays ignored: it cannot end the process."""

    def handler(signum: int, frame: Any) -> None:
        logging.getLogger("peg_envs.robots.server").warning("signal %d: stopping the robot and exiting", signum)
        server.shutdown()

    numbers = [getattr(signal, name) for name in STOP_SIGNALS if hasattr(signal, name)]
    numbers += list(range(signal.SIGRTMIN, signal.SIGRTMAX + 1)) if hasattr(signal, "SIGRTMIN") else []
    for number in numbers:
        try:
            if signal.getsignal(number) is not signal.SIG_IGN:
                signal.signal(number, handler)
        except (OSError, ValueError):  # reserved by the C library (some real-time signals)
            pass


def _make_server(robot: Robot, args: argparse.Namespace) -> RobotServer:
    return RobotServer(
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``peg-robot-server``."""
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    robot_kwargs = dict(args.robot_arg)
    if args.reality_gap is not None or args.gap or args.gap_severity != 1.0:
        if args.robot != "mujoco":
            print("peg-robot-server: error: --reality-gap, --gap and --gap-severity need --robot mujoco", file=sys.stderr)
            return 2
        robot_kwargs.update(reality_gap=args.reality_gap, gap_severity=args.gap_severity,
                            gap_overrides=dict(args.gap))
    try:
        robot = load_robot(args.robot, robot_kwargs)
    except (ImportError, AttributeError, TypeError, ValueError) as error:  # a bad --robot or --robot-arg: one line
        print(f"peg-robot-server: error: --robot {args.robot}: {type(error).__name__}: {error}", file=sys.stderr)
        return 2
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

        # the arm may keep the last twist until the watchdog stops it: check where that leads, not one period ahead
        robot = SafetyRobot(robot, **limits, stop_horizon=args.watchdog + args.stop_latency,
                            stop_deceleration=args.stop_deceleration)
    try:
        server = _make_server(robot, args)
    except (OSError, OverflowError, ValueError) as error:
        robot.close()
        print(f"peg-robot-server: error: cannot serve on {args.host}:{args.port}: {error}", file=sys.stderr)
        return 2
    _stop_on_signals(server)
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
