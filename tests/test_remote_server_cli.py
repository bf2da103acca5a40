"""``peg-robot-server`` as a separate process."""

import re
import signal
import socket
import struct

import numpy as np
import pytest
from robot_server_process import server_process

from peg_envs.robots.base import RobotFault
from peg_envs.robots.remote import RemoteRobot, RemoteRobotError, RobotConnectionError
from peg_envs.robots.server import build_parser, load_robot

KINEMATIC = ("--robot", "kinematic_robot:make_kinematic_robot")
DOWN = np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])


def test_help_documents_every_option():
    parser = build_parser()
    text = parser.format_help()
    for action in parser._actions:
        assert action.help, f"{action.option_strings} has no help"
        for option in action.option_strings:
            assert option in text
    for option in ("--robot", "--robot-arg", "--host", "--port", "--token", "--watchdog", "--max-force", "--workspace"):
        assert option in text
    assert re.search(r"--host HOST\s+interface to bind.*\(default: 127\.0\.0\.1\)", text, re.S)


def test_help_never_shows_the_token(monkeypatch):
    monkeypatch.setenv("PEG_ROBOT_TOKEN", "very-secret")
    assert "very-secret" not in build_parser().format_help()


def test_load_robot_rejects_bad_specs():
    with pytest.raises(ValueError):
        load_robot("no_colon_here")
    with pytest.raises(TypeError):
        load_robot("builtins:dict")


def test_token_from_environment_and_robot_args():
    with server_process(*KINEMATIC, "--robot-arg", "position=[0.01,0.0,0.02]", env={"PEG_ROBOT_TOKEN": "tok"}) as (_, address):
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(address)
        with RemoteRobot(address, token="tok") as remote:
            np.testing.assert_array_equal(remote.read_state().position, [0.01, 0.0, 0.02])


def test_garbage_then_service_continues():
    with server_process(*KINEMATIC) as (process, address):
        host, port = address.rsplit(":", 1)
        for garbage in (b"\x00\x00\x00\x05hello", struct.pack("!I", 2**31) + b"{", b"\x00\x00\x00\x02{}"):
            with socket.create_connection((host, int(port)), timeout=5) as sock:
                sock.sendall(garbage)
                assert sock.recv(4096)  # an error reply, not silence
        assert process.poll() is None
        with RemoteRobot(address) as remote:
            assert remote.command_twist(DOWN).position[2] == pytest.approx(0.03 - 0.01 * 0.005)


def test_safety_options_stop_on_force():
    with server_process(*KINEMATIC, "--robot-arg", "position=[0,0,0.001]", "--max-force", "4") as (_, address):
        with RemoteRobot(address) as remote:
            with pytest.raises(RobotFault, match="force"):
                for _ in range(200):
                    remote.command_twist(DOWN)
            assert remote.read_state().force[2] < 4.0 + 2000 * 0.01 * 0.005 + 1e-9
            with pytest.raises(RobotFault, match="latched"):
                remote.command_twist(np.zeros(6))


def test_killed_server_gives_a_clear_error():
    with server_process(*KINEMATIC) as (process, address):
        remote = RemoteRobot(address, timeout=5.0)
        remote.command_twist(DOWN)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
        with pytest.raises(RobotConnectionError, match=r"lost the robot server at 127\.0\.0\.1:\d+ during 'command_twist'"):
            for _ in range(10):
                remote.command_twist(DOWN)


def test_sigterm_shuts_down_cleanly():
    with server_process(*KINEMATIC) as (process, address):
        RemoteRobot(address).close()
        process.terminate()
        assert process.wait(timeout=10) == 0
