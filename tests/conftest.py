"""Shared test settings."""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
# Small linear-algebra problems are much faster single-threaded, and two test
# workers share two cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The tests' own data (``tests/data``, each folder with its license and provenance)."""
    return DATA


# --------------------------------------------------------------------------- PostgreSQL
# A throwaway PostgreSQL server for the tests that need one (marker ``postgres``):
# initdb in a temporary folder, a free port on 127.0.0.1, run as a non-root user
# (``postgres`` when the tests run as root), password authentication over TCP,
# stopped at the end of the session. Without the PostgreSQL binaries or psycopg the
# tests that need it are skipped with the reason.

import contextlib  # noqa: E402
import glob  # noqa: E402
import shutil  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402

PG_USER = "gpdmp"
PG_PASSWORD = "s3cret-pw"  # the tests check it never appears in a message


def _pg_bindir() -> str | None:
    forced = os.environ.get("GPDMP_PG_BINDIR")  # a folder with initdb and pg_ctl
    if forced is not None:
        ok = os.path.isfile(os.path.join(forced, "initdb"))
        return forced if ok and os.path.isfile(os.path.join(forced, "pg_ctl")) else None
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl"):
        return os.path.dirname(os.path.realpath(found))
    candidates = sorted(
        glob.glob("/usr/lib/postgresql/*/bin/initdb"),
        key=lambda p: int(p.split("/")[4]) if p.split("/")[4].isdigit() else 0,
    )
    return os.path.dirname(candidates[-1]) if candidates else None


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PostgresServer:
    """A PostgreSQL server in a temporary folder; ``url(dbname)`` gives a DSN with password."""

    def __init__(self, bindir: str):
        self.bindir = bindir
        self.root = tempfile.mkdtemp(prefix="gpdmp-pg-")
        self.data = os.path.join(self.root, "data")
        self.port = _free_port()
        self.run_as: list[str] = []
        if os.getuid() == 0:  # initdb and postgres refuse to run as root
            try:
                import pwd

                pwd.getpwnam("postgres")
            except KeyError:
                subprocess.run(
                    ["useradd", "--system", "--no-create-home", "postgres"],
                    check=True,
                    capture_output=True,
                )
            runuser = shutil.which("runuser")
            self.run_as = [runuser, "-u", "postgres", "--"] if runuser else ["su", "postgres", "-c"]
            shutil.chown(self.root, "postgres")
        pwfile = os.path.join(self.root, "pw")
        with open(pwfile, "w") as f:
            f.write(PG_PASSWORD + "\n")
        if os.getuid() == 0:
            shutil.chown(pwfile, "postgres")
        self._run(
            "initdb",
            "-D",
            self.data,
            "-U",
            PG_USER,
            "--pwfile",
            pwfile,
            "--auth-host=scram-sha-256",
            "--auth-local=scram-sha-256",
            "-E",
            "UTF8",
            "--no-sync",
        )
        with open(os.path.join(self.data, "postgresql.conf"), "a") as f:
            f.write(
                f"\nport = {self.port}\nlisten_addresses = '127.0.0.1'\n"
                f"unix_socket_directories = '{self.root}'\n"
                "fsync = off\nfull_page_writes = off\nmax_connections = 100\n"
            )
        self.start()
        self.admin("CREATE DATABASE gpdmp_test")

    def _run(self, tool: str, *args: str) -> subprocess.CompletedProcess:
        cmd = [os.path.join(self.bindir, tool), *args]
        if self.run_as and self.run_as[0] == "su":
            import shlex

            cmd = [*self.run_as, shlex.join(cmd)]
        else:
            cmd = [*self.run_as, *cmd]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if out.returncode != 0:
            raise RuntimeError(f"{tool} failed: {out.stderr.strip() or out.stdout.strip()}")
        return out

    def start(self) -> None:
        log = os.path.join(self.root, "log")
        self._run("pg_ctl", "-D", self.data, "-l", log, "-w", "-t", "60", "start")

    def stop(self, mode: str = "fast") -> None:
        self._run("pg_ctl", "-D", self.data, "-m", mode, "-w", "stop")

    def url(self, dbname: str = "gpdmp_test", password: str | None = PG_PASSWORD) -> str:
        auth = PG_USER if password is None else f"{PG_USER}:{password}"
        return f"postgresql://{auth}@127.0.0.1:{self.port}/{dbname}"

    def admin(self, sql: str, dbname: str = "postgres") -> None:
        import psycopg

        with psycopg.connect(self.url(dbname), autocommit=True) as conn:
            conn.execute(sql)

    def reset(self, dbname: str = "gpdmp_test") -> None:
        """Drop the movement tables so a test starts from an empty database."""
        self.admin("DROP TABLE IF EXISTS demonstrations, meta", dbname)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.stop("immediate")
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="session")
def pg_server():
    """A running throwaway PostgreSQL server (skipped when PostgreSQL or psycopg is missing)."""
    try:
        import psycopg  # noqa: F401
        import psycopg_pool  # noqa: F401
    except ImportError:
        pytest.skip(
            "PostgreSQL tests need psycopg 3 and psycopg-pool: pip install 'gpdmp[postgres]'"
        )
    bindir = _pg_bindir()
    if bindir is None:
        pytest.skip(
            "PostgreSQL tests need the PostgreSQL server binaries (initdb, pg_ctl on PATH, in "
            "/usr/lib/postgresql/NN/bin or $GPDMP_PG_BINDIR): apt-get install postgresql"
        )
    server = PostgresServer(bindir)
    try:
        yield server
    finally:
        server.close()


@pytest.fixture
def pg_url(pg_server) -> str:
    """The DSN (with password) of an empty database on the throwaway server."""
    pg_server.reset()
    return pg_server.url()
