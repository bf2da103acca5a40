"""A throwaway PostgreSQL server on 127.0.0.1, for the distributed-tuning test (helper, and a command for .ci/run).

``python tests/postgres_server.py start DIR`` creates a cluster in the new, empty folder ``DIR`` (``initdb``),
starts it on a free port of 127.0.0.1 (``pg_ctl``) and prints a superuser URL
``postgresql://postgres:PASSWORD@127.0.0.1:PORT/postgres``; ``stop DIR`` stops it (the caller removes
``DIR``); ``bindir`` prints the folder of ``initdb`` and ``pg_ctl``, or fails when PostgreSQL is not installed.
Run as root, the server runs as the user ``postgres`` (``nobody`` where that does not exist): PostgreSQL
refuses to run as root. Host connections need the password (scram-sha-256), as a real server would.

The binaries are looked up on ``PATH``, then in ``/usr/lib/postgresql/<version>/bin`` (Debian and Ubuntu
keep them there), or in ``$SB3_HYBRID_PG_BIN``.
"""

from __future__ import annotations

import glob
import os
import pwd
import secrets
import shlex
import shutil
import socket
import subprocess
import sys
from pathlib import Path

INSTALL_HINT = (
    "PostgreSQL's server programs (initdb, pg_ctl) were not found on PATH, in /usr/lib/postgresql/*/bin or in "
    "$SB3_HYBRID_PG_BIN. Install them (Debian/Ubuntu: apt-get install postgresql; .ci/run does this), or set "
    "SB3_HYBRID_TEST_POSTGRES_URL to the superuser URL of a throwaway server."
)


class PostgresNotFound(RuntimeError):
    """initdb / pg_ctl are not installed."""


def bindir() -> Path:
    """The folder that holds ``initdb`` and ``pg_ctl``."""
    candidates = []
    if os.environ.get("SB3_HYBRID_PG_BIN"):
        candidates.append(Path(os.environ["SB3_HYBRID_PG_BIN"]))
    on_path = shutil.which("pg_ctl")
    if on_path:
        candidates.append(Path(os.path.realpath(on_path)).parent)

    def version(folder: str) -> tuple[int, ...]:
        name = Path(folder).parent.name
        return tuple(int(p) for p in name.split(".") if p.isdigit())

    candidates += [Path(d) for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=version, reverse=True)]
    for folder in candidates:
        if (folder / "initdb").is_file() and (folder / "pg_ctl").is_file():
            return folder
    raise PostgresNotFound(INSTALL_HINT)


def _server_user() -> str | None:
    """The user the server runs as when we are root (None: run as ourselves)."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            pwd.getpwnam(name)
            return name
        except KeyError:
            continue
    raise RuntimeError("running as root, and there is neither a 'postgres' nor a 'nobody' user to run PostgreSQL as")


def _run(command: list[str], user: str | None) -> None:
    if user is not None:
        runuser = shutil.which("runuser")
        if runuser:
            command = [runuser, "-u", user, "--", *command]
        else:
            command = ["su", "-s", "/bin/sh", user, "-c", shlex.join(command)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed (exit {result.returncode}):\n{result.stdout}\n{result.stderr}")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start(folder: Path) -> str:
    """Create and start a cluster in the empty folder ``folder``; return its superuser URL.

    Run as root, the server's user must be able to reach ``folder`` (a folder of its own under /tmp does).
    """
    programs = bindir()
    user = _server_user()
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise RuntimeError(f"{folder} is not empty")
    password = secrets.token_hex(16)
    (folder / "password").write_text(password + "\n")
    if user is not None:
        entry = pwd.getpwnam(user)
        folder.chmod(0o700)
        for path in (folder, folder / "password"):
            os.chown(path, entry.pw_uid, entry.pw_gid)
    initdb = [str(programs / "initdb"), "-D", str(folder / "data"), "-U", "postgres", f"--pwfile={folder / 'password'}"]
    initdb += ["--auth-local=trust", "--auth-host=scram-sha-256", "-E", "UTF8", "--no-locale", "--no-sync"]
    _run(initdb, user)
    (folder / "password").unlink()
    port = _free_port()
    # fsync off: a throwaway cluster; the socket in the cluster's own folder (/run/postgresql may not be writable)
    options = f"-c listen_addresses=127.0.0.1 -p {port} -k {folder} -c fsync=off"
    log = folder / "server.log"
    _run([str(programs / "pg_ctl"), "-D", str(folder / "data"), "-l", str(log), "-w", "-o", options, "start"], user)
    return f"postgresql://postgres:{password}@127.0.0.1:{port}/postgres"


def stop(folder: Path) -> None:
    """Stop the server of the cluster in ``folder`` (fast shutdown: running sessions are ended)."""
    if (folder / "data" / "postmaster.pid").is_file():
        _run([str(bindir() / "pg_ctl"), "-D", str(folder / "data"), "-m", "fast", "-w", "stop"], _server_user())


def main(argv: list[str]) -> int:
    if len(argv) == 1 and argv[0] == "bindir":
        try:
            print(bindir())
        except PostgresNotFound as error:
            print(error, file=sys.stderr)
            return 1
        return 0
    if len(argv) == 2 and argv[0] in ("start", "stop"):
        folder = Path(argv[1])
        if argv[0] == "start":
            print(start(folder))
        else:
            stop(folder)
        return 0
    print("usage: postgres_server.py {bindir | start DIR | stop DIR}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
