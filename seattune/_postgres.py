"""A throw-away PostgreSQL server on loopback, for the tests and the storage benchmark.

:class:`TemporaryPostgres` runs Debian's PostgreSQL binaries (``initdb``, ``pg_ctl``, ``psql``)
in a fresh temporary folder: a cluster listening on 127.0.0.1 on a free port (and a unix socket
in that folder), one database and one password-protected user, the URL for Optuna's RDB storage,
and a clean stop. PostgreSQL refuses to run as root, so under root the binaries run as the
``postgres`` system user (``runuser``) in a folder that user owns. Nothing here is used by the
tuning itself: a user's server is set up once by hand (docs/distributed.md, "Running one study on several
processes or machines").
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

DB = "seattune"
USER = "seattune"
PASSWORD = "seattune-test"


class PostgresUnavailable(RuntimeError):
    """The server could not be started here; the message says why."""


def find_bindir() -> Path | None:
    """The folder with ``initdb``, ``pg_ctl`` and ``psql``: that of the ``initdb`` on the PATH (links
    resolved), else Debian's newest version."""
    initdb = shutil.which("initdb")
    if initdb and (Path(initdb).resolve().parent / "psql").exists():
        return Path(initdb).resolve().parent
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    return Path(found[-1]).parent if found else None


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class TemporaryPostgres:
    """``with TemporaryPostgres() as pg: pg.url`` -- a running server, stopped and deleted after."""

    def __init__(self, startup_timeout_s: int = 60, fsync: bool = False):
        self.startup_timeout_s = startup_timeout_s
        self.fsync = fsync  # off for tests (speed); on for the benchmark, as on a real server
        self.dir: Path | None = None
        self.port: int | None = None
        self._as: list[str] = []
        self._bindir: Path | None = None

    @property
    def url(self) -> str:
        return f"postgresql+psycopg://{USER}:{PASSWORD}@127.0.0.1:{self.port}/{DB}"

    def _run(self, *args: str, timeout: float = 60) -> subprocess.CompletedProcess:
        cmd = [*self._as, str(self._bindir / args[0]), *args[1:]]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=self.dir)

    def start(self) -> "TemporaryPostgres":
        self._bindir = find_bindir()
        if self._bindir is None:
            raise PostgresUnavailable("no initdb found (install Debian's postgresql package)")
        try:
            import psycopg  # noqa: F401  (psycopg 3: the driver of postgresql:// URLs in SQLAlchemy >= 2.1)
        except ImportError:
            raise PostgresUnavailable("psycopg is not installed (pip install 'seattune[distributed]')") from None
        self.dir = Path(tempfile.mkdtemp(prefix="seattune-pg-"))
        if os.geteuid() == 0:
            try:
                owner = pwd.getpwnam("postgres")
            except KeyError:
                self.stop()
                raise PostgresUnavailable("running as root and there is no 'postgres' user to run the server as") from None
            os.chown(self.dir, owner.pw_uid, owner.pw_gid)
            self._as = ["runuser", "-u", "postgres", "--"]
        pwfile = self.dir / "pw"
        pwfile.write_text("postgres-" + os.urandom(8).hex() + "\n")
        if self._as:
            os.chown(pwfile, pwd.getpwnam("postgres").pw_uid, -1)
        pwfile.chmod(0o600)
        try:
            r = self._run("initdb", "-D", "data", "-U", "postgres", "--auth-local=trust", "--auth-host=scram-sha-256",
                          f"--pwfile={pwfile}", "-E", "UTF8", "--no-sync", timeout=120)
            if r.returncode:
                raise PostgresUnavailable(f"initdb failed: {(r.stderr or r.stdout).strip()[-400:]}")
            for _ in range(3):  # the free port may be taken between choosing it and binding it
                self.port = _free_port()
                opts = (f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 "
                        f"-c fsync={'on' if self.fsync else 'off'} "
                        f"-c max_connections=100")
                r = self._run("pg_ctl", "-D", "data", "-l", "server.log", "-w", "-t", str(self.startup_timeout_s),
                              "-o", opts, "start", timeout=self.startup_timeout_s + 10)
                if r.returncode == 0:
                    break
            else:
                log = (self.dir / "server.log").read_text(errors="replace")[-400:] if (self.dir / "server.log").exists() else ""
                raise PostgresUnavailable(f"pg_ctl start failed: {(r.stderr or r.stdout).strip()[-300:]} {log}")
            for sql in (f"CREATE USER {USER} PASSWORD '{PASSWORD}'", f"CREATE DATABASE {DB} OWNER {USER}"):
                r = self._run("psql", "-h", str(self.dir), "-p", str(self.port), "-U", "postgres", "-d", "postgres",
                              "-v", "ON_ERROR_STOP=1", "-c", sql)
                if r.returncode:
                    raise PostgresUnavailable(f"psql {sql.split()[0:2]} failed: {r.stderr.strip()[-300:]}")
        except (OSError, subprocess.TimeoutExpired) as exc:
            self.stop()
            raise PostgresUnavailable(f"{type(exc).__name__}: {exc}") from exc
        except PostgresUnavailable:
            self.stop()
            raise
        return self

    def create_database(self, name: str) -> str:
        """A new, empty database owned by the server's user; returns its URL."""
        if not name.isidentifier():
            raise ValueError(f"{name!r}: expected a plain identifier")
        r = self._run("psql", "-h", str(self.dir), "-p", str(self.port), "-U", "postgres", "-d", "postgres",
                      "-v", "ON_ERROR_STOP=1", "-c", f"CREATE DATABASE {name} OWNER {USER}")
        if r.returncode:
            raise PostgresUnavailable(f"CREATE DATABASE {name} failed: {r.stderr.strip()[-300:]}")
        return self.url.rsplit("/", 1)[0] + "/" + name

    def version(self) -> str:
        """The server's version line (``SELECT version()``)."""
        r = self._run("psql", "-h", str(self.dir), "-p", str(self.port), "-U", "postgres", "-d", "postgres",
                      "-At", "-c", "SELECT version()")
        return r.stdout.strip()

    def stop(self) -> None:
        """Stop the server (fast shutdown) and delete its folder."""
        if self.dir is None:
            return
        if (self.dir / "data" / "postmaster.pid").exists():
            try:
                self._run("pg_ctl", "-D", "data", "-m", "fast", "-w", "stop", timeout=60)
            except (OSError, subprocess.TimeoutExpired):
                pass
        shutil.rmtree(self.dir, ignore_errors=True)
        self.dir = None

    def __enter__(self) -> "TemporaryPostgres":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
