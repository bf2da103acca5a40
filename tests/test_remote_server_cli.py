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
from peg_envs.robots.server_cli import build_parser, load_robot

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
    assert re.search(r"--host HOST\s+interface to bind.*\(default:\s+127\.0\.0\.1\)", text, re.S)


def test_help_never_shows_the_token(monkeypatch):
    monkeypatch.setenv("PEG_ROBOT_TOKEN", "very-secret")
    assert "very-secret" not in build_parser().format_help()


def test_load_robot_rejects_bad_specs():
    with pytest.raises(ValueError):
        load_robot("no_colon_here")
    with pytest.raises(TypeError):
        load_robot("builtins:dict")


def test_token_from_environment_and_robot_args():
    env = {"PEG_ROBOT_TOKEN": "cli-test-token-env"}
    with server_process(*KINEMATIC, "--robot-arg", "position=[0.01,0.0,0.02]", env=env) as (_, address):
        with pytest.raises(RemoteRobotError, match="unauthorized"):
            RemoteRobot(address)
        with RemoteRobot(address, token="cli-test-token-env") as remote:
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


# --- validated limits, token and binding rules ---------------------------------------------------------


def refused(argv, capsys, env=None, monkeypatch=None):
    """Parse ``argv`` as peg-robot-server would and return the error printed for it."""
    from peg_envs.robots.server_cli import parse_args

    if monkeypatch is not None:
        monkeypatch.delenv("PEG_ROBOT_TOKEN", raising=False)
        for key, value in (env or {}).items():
            monkeypatch.setenv(key, value)
    with pytest.raises(SystemExit) as error:
        parse_args(argv)
    assert error.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "option", ["--max-force", "--max-torque", "--max-linear-speed", "--max-angular-speed", "--watchdog",
               "--login-timeout", "--idle-timeout", "--max-tare-force"]
)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "0", "-1"])
def test_non_finite_or_non_positive_limits_are_refused(option, value, capsys):
    assert option in refused([option, value], capsys)


def test_empty_token_is_refused_not_silently_disabled(capsys, monkeypatch, tmp_path):
    assert "--token" in refused(["--token", ""], capsys, monkeypatch=monkeypatch)
    assert "PEG_ROBOT_TOKEN" in refused([], capsys, env={"PEG_ROBOT_TOKEN": ""}, monkeypatch=monkeypatch)
    empty = tmp_path / "token"
    empty.write_text("\n")
    assert "--token-file" in refused(["--token-file", str(empty)], capsys, monkeypatch=monkeypatch)


def test_token_from_a_file(monkeypatch, tmp_path):
    from peg_envs.robots.server_cli import parse_args

    monkeypatch.delenv("PEG_ROBOT_TOKEN", raising=False)
    path = tmp_path / "token"
    path.write_text("cli-test-token-from-file\n")
    assert parse_args(["--token-file", str(path)]).token == "cli-test-token-from-file"
    monkeypatch.setenv("PEG_ROBOT_TOKEN", "cli-test-token-from-env")
    assert parse_args([]).token == "cli-test-token-from-env"
    assert parse_args(["--token", "cli-test-token-given"]).token == "cli-test-token-given"


def test_binding_beyond_loopback_needs_a_token_or_an_explicit_waiver(capsys, monkeypatch):
    from peg_envs.robots.server_cli import parse_args

    error = refused(["--host", "0.0.0.0"], capsys, monkeypatch=monkeypatch)
    assert "--host" in error and "token" in error and "--insecure-no-token" in error
    assert parse_args(["--host", "0.0.0.0", "--token", "cli-test-token-given"]).host == "0.0.0.0"
    assert parse_args(["--host", "0.0.0.0", "--insecure-no-token"]).token is None
    assert parse_args(["--host", "127.0.0.1"]).token is None
    assert parse_args(["--host", "::1"]).token is None


def test_negative_workspace_parses():
    from peg_envs.robots.server_cli import parse_args

    args = parse_args(["--workspace", "-0.05,-0.2,0.0,0.55,0.0,0.15", "--max-force", "15"])
    assert args.workspace == [-0.05, -0.2, 0.0, 0.55, 0.0, 0.15] and args.max_force == 15.0
    args = parse_args(["--workspace=-0.05,-0.2,-0.1,0.55,0.0,0.15"])
    assert args.workspace[2] == -0.1


@pytest.mark.parametrize("text", ["0,0,0,1,1", "nan,0,0,1,1,1", "0,0,0,1,1,inf", "1,0,0,0,1,1", "a,b,c,d,e,f"])
def test_bad_workspace_is_refused(text, capsys):
    assert "--workspace" in refused(["--workspace", text], capsys)


def test_server_process_refuses_nan_limits():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "peg_envs.robots.server", "--robot", "kinematic_robot:make_kinematic_robot",
         "--port", "0", "--max-force", "nan"],
        capture_output=True, text=True, timeout=60,
        env={**__import__("os").environ, "PYTHONPATH": str(__import__("pathlib").Path(__file__).parent)},
    )
    assert result.returncode == 2 and "--max-force" in result.stderr and "Traceback" not in result.stderr
