"""Opening an MLflow tracking store: faults as one line, a new SQLite store made safely, orphans ended.

Every mcq command reaches MLflow through :func:`open_store`, which adds what MLflow leaves to
its caller:

- **Bounded waits.** MLflow retries an HTTP request 7 times with backoff (about 4 minutes
  against ``http://127.0.0.1:1``) and a database connection 10 times (about 100 s). The HTTP
  client takes MLflow's documented ``MLFLOW_HTTP_REQUEST_*`` variables and libpq its
  ``PGCONNECT_TIMEOUT``, set here unless the user set them. The engine-creation retries have no
  setting, so a database is tried once here first, and a SQLite file is checked before MLflow
  opens it (a file that is not a database would be retried for 100 s).
- **One line per fault.** :class:`StoreError` reads ``tracking.uri=<uri>: <what is wrong>;
  <what to do>``, exit code 2 for a URI that is malformed or unsupported, 1 for a store that
  is down, unwritable or damaged. :func:`faults` turns a failure of a store call into one.
- **A new SQLite store.** MLflow creates its schema in place, in about a hundred steps: two
  first runs at once collide (``duplicate column name``), and an interrupted creation leaves
  a file no later run can open. Here creation holds a lock file beside the database (MLflow's
  own ``ExclusiveFileLock``), builds the schema in a file aside and moves it into place, so a
  store is either absent or whole. While mcq writes to it, the file is in SQLite's WAL mode,
  for a sweep's workers that write to it at once, and back in the rollback journal when the
  last process using it ends (:func:`release`): at rest the ``.db`` file alone is the store.
- **One client per URI and process**, safe to inherit through a fork (:func:`mlflow_client`).
- **Orphans.** A run records its host and process (:func:`process_tags`). A process killed
  by SIGKILL cannot end its run; the next command that opens the store marks as KILLED every
  RUNNING run of this host whose process no longer exists, with a tag saying why.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import importlib.util
import logging
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import urlparse

from mcq.config.masking import masked

__all__ = [
    "StoreError",
    "open_store",
    "faults",
    "describe",
    "end_orphans",
    "release",
    "orphans_ended",
    "process_tags",
    "killed_reason",
    "sqlite_path",
    "artifact_root",
    "mlflow_uri",
    "HOST_TAG",
    "PID_TAG",
    "KILLED_REASON_TAG",
]

EXIT_BAD_URI = 2
EXIT_STORE_DOWN = 1

HOST_TAG = "mcq.host"
PID_TAG = "mcq.pid"
PID_START_TAG = "mcq.pid_start"
KILLED_REASON_TAG = "mcq.killed_reason"

BOUNDS = {
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2",
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
    "MLFLOW_HTTP_REQUEST_TIMEOUT": "5",
    "PGCONNECT_TIMEOUT": "5",
}
"""Defaults that keep a store fault within about 10 s (each is left alone when already set)."""

CONNECT_TIMEOUT_SECONDS = 5
"""Connect timeout of the one-shot database probe (MySQL, SQL Server; PostgreSQL reads PGCONNECT_TIMEOUT)."""

SQLITE_HEADER = b"SQLite format 3\x00"
DATABASES = ("postgresql", "mysql", "mssql")
SCHEMES = "sqlite:///<file>, postgresql://..., mysql://..., mssql://..., http(s)://<server>, file:<folder>"
DRIVER_PACKAGE = {"psycopg2": "psycopg2-binary", "psycopg": "psycopg[binary]", "pymysql": "pymysql"}


class StoreError(Exception):
    """A tracking store that cannot be used, said in one line; ``exit_code`` is 2 or 1."""

    def __init__(self, uri: str, problem: str, remedy: str, exit_code: int = EXIT_STORE_DOWN):
        super().__init__(masked(f"tracking.uri={uri}: {problem}; {remedy}"))
        self.uri, self.problem, self.remedy, self.exit_code = uri, problem, remedy, exit_code


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


WAL_SWITCH_SECONDS = 0.2
"""How long the switch of a SQLite store's journal waits for another process using it."""

_opened: set[str] = set()
_written: set[Path] = set()
"""The SQLite stores this process has put in WAL mode, which :func:`release` puts back."""
_orphans: dict[str, list[str]] = {}
"""The runs :func:`end_orphans` ended when this process first opened each store."""


def open_store(uri: str, echo: Callable[[str], None] = _stderr, create: bool = True):
    """An ``MlflowClient`` on ``uri`` that has answered, or :class:`StoreError`.

    The first time a process opens ``uri`` the store is checked (and created when it is a new
    SQLite file, unless ``create`` is false: a reader would only make an empty one) and this
    host's orphaned runs are ended.
    """
    for key, value in BOUNDS.items():
        os.environ.setdefault(key, value)
    # MLflow's "Creating initial MLflow database tables..." lines, and its tracebacks of a failed
    # database call (a full disk: 45 lines): mcq says each in its own one line (StoreError)
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.CRITICAL)
    target = mlflow_uri(uri)
    first = target not in _opened
    with faults(uri):
        if first:
            _check(uri, target, echo, create)
        client = mlflow_client(target)  # one per URI and process: building one costs ~25 ms
        if first:
            client.search_experiments(max_results=1)  # a remote store answers only when asked
            _orphans[target] = end_orphans(client)
    _opened.add(target)
    return client


def orphans_ended(uri: str) -> list[str]:
    """The ids of the runs this process marked KILLED as it first opened ``uri`` (their process was gone)."""
    return _orphans.get(mlflow_uri(uri), [])


def mlflow_uri(uri: str) -> str:
    """The URI handed to MLflow: a bare ``postgresql://`` names the driver that is installed.

    SQLAlchemy 2.1 maps ``postgresql://`` to psycopg 3; mcq depends on psycopg2.
    """
    scheme = urlparse(uri).scheme
    if scheme == "postgresql" and not _installed("psycopg") and _installed("psycopg2"):
        return "postgresql+psycopg2" + uri[len(scheme) :]
    return uri


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI (None for any other URI)."""
    if urlparse(uri).scheme != "sqlite":
        return None
    path = uri[len("sqlite:///") :].split("?", 1)[0] if uri.startswith("sqlite:///") else ""
    if not path or path == ":memory:":
        return None
    return Path(path)


def artifact_root(uri: str) -> str | None:
    """Artifacts beside a SQLite store (``<db dir>/mlruns``), so a store in a folder is whole."""
    path = sqlite_path(uri)
    return None if path is None else (path.resolve().parent / "mlruns").as_uri()


def _check(uri: str, target: str, echo, create: bool) -> None:
    parsed = urlparse(target)
    scheme = parsed.scheme.split("+", 1)[0].lower()
    if scheme == "sqlite":
        path = sqlite_path(target)
        if path is None:
            raise StoreError(uri, "no database file named", "allowed: sqlite:///<file> (e.g. sqlite:///mlflow.db)", 2)
        _check_sqlite(uri, path, echo, create)
    elif scheme in DATABASES:
        _probe_database(uri, target)
    elif scheme in ("http", "https"):
        if not parsed.hostname:
            raise StoreError(uri, "no server named", "allowed: http(s)://<host>:<port>", EXIT_BAD_URI)
    elif scheme in ("", "file", "databricks"):
        pass  # a folder or Databricks: MLflow's own checks, with the HTTP bounds above
    else:
        raise StoreError(uri, f"unsupported scheme '{parsed.scheme}'", f"allowed: {SCHEMES}", EXIT_BAD_URI)


def _check_sqlite(uri: str, path: Path, echo, create: bool) -> None:
    from mlflow.utils.file_utils import ExclusiveFileLock

    folder = path.resolve().parent
    shown = str(path)
    if not create:  # a reader: needs neither the lock nor a writable file
        if not (path.exists() and path.stat().st_size > 0):
            raise StoreError(
                uri, f"there is no MLflow store at {path.resolve()}", "run python -m mcq first, or name the store", 2
            )
        _check_sqlite_file(uri, path, writable=False)
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = ExclusiveFileLock(str(folder / f"{path.name}.store.lock"))
        lock.__enter__()
    except OSError as exc:
        raise StoreError(
            uri,
            f"cannot write in the folder {folder} ({exc.strerror})",
            "make it writable or choose another tracking.uri",
        ) from None
    try:
        if path.exists() and path.stat().st_size > 0:
            _check_sqlite_file(uri, path)
            _write_ahead(path)
            return
        echo(f"mcq: creating the MLflow store {shown} (its first run; this takes a few seconds)")
        _create_sqlite(path.resolve())
        _write_ahead(path)
    finally:
        lock.__exit__(None, None, None)


def _check_sqlite_file(uri: str, path: Path, writable: bool = True) -> None:
    try:
        with open(path, "rb") as f:
            header = f.read(len(SQLITE_HEADER))
        if writable:
            os.close(os.open(path, os.O_RDWR))
    except PermissionError:
        raise StoreError(
            uri, f"{path} is read-only", f"make it writable (chmod u+w {path}) or choose another tracking.uri"
        ) from None
    except OSError as exc:
        raise StoreError(uri, f"{path} cannot be opened ({exc.strerror})", "choose another tracking.uri") from None
    if header != SQLITE_HEADER:
        raise StoreError(
            uri, f"{path} is not an SQLite database", "move it away or choose another file for tracking.uri"
        )


def _create_sqlite(path: Path) -> None:
    """Build the schema in a file aside, then move it into place: a store is absent or whole.

    Called under the store's lock; files left aside by a creation that was killed are removed.
    MLflow builds the schema in about a hundred migrations, each committed with SQLite's
    fsyncs: 7-12 s of a first run on this machine's disk, for about 1 CPU s. A file aside is
    worth nothing until it is whole, so its connections run without syncs or an on-disk
    journal (SQLAlchemy's ``connect`` event sets the pragmas, on that file's connections
    only), and one fsync before the move makes the whole file durable: about 1 s in all.
    """
    import sqlalchemy
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    for stale in path.parent.glob(f".{path.name}.creating-*"):
        stale.unlink(missing_ok=True)
    aside = path.parent / f".{path.name}.creating-{os.getpid()}"
    aside_uri = f"sqlite:///{aside}"

    def unsynced(dbapi_conn, _record) -> None:
        if dbapi_conn.execute("PRAGMA database_list").fetchone()[2] == str(aside):
            dbapi_conn.execute("PRAGMA synchronous=OFF")
            dbapi_conn.execute("PRAGMA journal_mode=MEMORY")

    sqlalchemy.event.listen(sqlalchemy.engine.Engine, "connect", unsynced)
    try:
        store = SqlAlchemyStore(aside_uri, artifact_root(f"sqlite:///{path}"))
        store.engine.dispose()
        _fsync(aside)
        os.replace(aside, path)
        _fsync(path.parent)
    finally:
        sqlalchemy.event.remove(sqlalchemy.engine.Engine, "connect", unsynced)
        aside.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def release() -> None:
    """Close this process's connections to its stores, and put its SQLite stores back at rest.

    Every process that opened a store calls it as it ends (an exit handler; a sweep's forked
    workers, which end by ``os._exit``, explicitly). A store goes back to SQLite's rollback
    journal unless another process still uses it (then the last one does): at rest the ``.db``
    file alone is the whole store, which a copy or a reader in a read-only folder needs (a WAL
    database is read through a ``-shm`` file beside it).
    """
    for engine in _engines():
        try:
            engine.dispose()
        except Exception:  # a store that failed: its connections go with the process
            pass
    while _written:
        path = _written.pop()
        if path.exists():
            _journal(path, "DELETE")


def _write_ahead(path: Path) -> None:
    """Put the SQLite file in WAL mode while mcq writes to it (a property of the file).

    A sweep's workers write to one store at once. In the rollback journal every commit
    creates, syncs and deletes a journal, and a writer blocks the others' reads; MLflow commits
    about 15 times a run, so the 320 short jobs of ``exp1`` took 40 s in rollback mode and 28 s
    in WAL mode on two workers. Commits stay fully synced. WAL needs the processes on one
    machine (shared memory beside the file), which a SQLite store already does; many machines
    share a tracking server instead. A store that another process holds in a transaction at
    that moment stays as it is and works the same, only slower.
    """
    _release_at_exit()
    _written.add(path.resolve())
    _journal(path, "WAL")


@functools.cache
def _release_at_exit() -> None:
    atexit.register(release)


def _journal(path: Path, mode: str) -> None:
    import sqlite3

    try:
        conn = sqlite3.connect(path, timeout=WAL_SWITCH_SECONDS)
        try:
            conn.execute(f"PRAGMA journal_mode={mode}")
        finally:
            conn.close()
    except sqlite3.Error:
        pass  # in use by another process, or a file MLflow will refuse in its own words next


def _probe_database(uri: str, target: str) -> None:
    """Connect once, with a timeout, before MLflow's ten tries with backoff."""
    import sqlalchemy
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        url = sqlalchemy.engine.make_url(target)
    except ArgumentError as exc:
        raise StoreError(uri, f"not a database URL ({exc})", f"allowed: {SCHEMES}", EXIT_BAD_URI) from None
    try:
        dialect = url.get_dialect()
        driver = dialect.driver
        dialect.import_dbapi()
    except NoSuchModuleError:
        raise StoreError(uri, f"unknown database driver '{url.drivername}'", f"allowed: {SCHEMES}", 2) from None
    except ImportError:
        package = DRIVER_PACKAGE.get(driver, driver)
        raise StoreError(
            uri,
            f"the database driver '{driver}' is not installed",
            f"install it (pip install {package}) or name an installed one (postgresql+psycopg2://...)",
            EXIT_BAD_URI,
        ) from None
    args = {} if url.get_backend_name() == "postgresql" else {"connect_timeout": CONNECT_TIMEOUT_SECONDS}
    engine = sqlalchemy.create_engine(url, connect_args=args, poolclass=sqlalchemy.pool.NullPool)
    try:
        with engine.connect():
            pass
    except Exception as exc:
        raise StoreError(
            uri,
            f"the database does not answer ({_first_line(exc)})",
            "start it, or check the host, port, database and credentials in tracking.uri",
        ) from None
    finally:
        engine.dispose()


@contextlib.contextmanager
def faults(uri: str, run_id: str | None = None) -> Iterator[None]:
    """Turn the failure of a store call inside the block into a one-line :class:`StoreError`.

    ``run_id``: the run the call was logging to, which the line then says what becomes of.
    """
    try:
        yield
    except StoreError:
        raise
    except Exception as exc:
        if not _is_store_fault(exc):
            raise
        error = describe(uri, exc)
        if run_id is not None:
            error = StoreError(
                uri,
                error.problem,
                f"{error.remedy}; run {run_id} is ended FAILED, or if the store cannot be reached "
                "marked KILLED by the next mcq command on this store",
                error.exit_code,
            )
        raise error from exc


def _is_store_fault(exc: Exception) -> bool:
    from mlflow.exceptions import MlflowException

    if isinstance(exc, (MlflowException, OSError)):
        return True
    module = type(exc).__module__
    return module.startswith(("sqlalchemy", "requests", "urllib3", "sqlite3", "psycopg", "alembic"))


def describe(uri: str, exc: BaseException) -> StoreError:
    """The one line for a store call that failed."""
    text = _first_line(exc)
    if urlparse(uri).scheme in ("http", "https"):
        raw = str(exc)
        if any(s in raw for s in ("Max retries exceeded", "Connection", "timed out", "Timeout")):
            return StoreError(
                uri,
                f"the tracking server does not answer ({text})",
                "start it (mlflow server ...) or choose another tracking.uri",
            )
        return StoreError(
            uri, f"the tracking server refused the request ({text})", "check the server's log and its access rules"
        )
    if "readonly" in text or "read-only" in text:
        return StoreError(uri, f"the store is read-only ({text})", "make it writable or choose another tracking.uri")
    if "already exists" in text or "no such table" in text or "schema" in text:
        return StoreError(
            uri,
            f"the store's tables are damaged ({text})",
            "move the database away and let mcq create a new one, or run 'mlflow db upgrade' on it",
        )
    return StoreError(uri, f"the store failed ({text})", "check that it is up and writable, or choose another one")


_ERRNO = re.compile(r"\[Errno -?\d+\] ([^'\")\]]+)")


def _first_line(exc: BaseException) -> str:
    """The gist of a driver's or MLflow's message: its errno text, or its first line."""
    text = str(getattr(exc, "orig", None) or exc)
    found = _ERRNO.search(text)
    if found:
        return found.group(1).strip()
    if "Max retries exceeded" in text or "timed out" in text.lower():
        return "no answer within the timeout"
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    line = lines[0] if lines else type(exc).__name__
    line = re.sub(r"^\([\w.]+\)\s*", "", line)  # SQLAlchemy's "(sqlite3.OperationalError) "
    return line[:300]


def _process_start(pid: int) -> str | None:
    """The process's start time since boot (Linux), which tells a reused pid from the original."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def process_tags() -> dict[str, str]:
    """Tags that let a later command tell whether the process of a RUNNING run still exists."""
    tags = {HOST_TAG: socket.gethostname(), PID_TAG: str(os.getpid())}
    start = _process_start(os.getpid())
    if start is not None:
        tags[PID_START_TAG] = start
    return tags


def _alive(pid: int, start: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # someone else's process: it exists
    return start is None or _process_start(pid) in (None, start)


def killed_reason(pid: int) -> str:
    """The ``mcq.killed_reason`` of a run whose process ``pid`` (on this host) ended without ending it."""
    when = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    return (
        f"process {pid} on {socket.gethostname()} ended without ending this run (SIGKILL, out of memory or a "
        f"crash); marked KILLED by process {os.getpid()} at {when}"
    )


def end_orphans(client) -> list[str]:
    """Mark KILLED every RUNNING run of this host whose process is gone; returns their ids."""
    host = socket.gethostname()
    ids = [e.experiment_id for e in client.search_experiments()]
    if not ids:
        return []
    query = f"attributes.status = 'RUNNING' and tags.`{HOST_TAG}` = '{host}'"
    ended, token = [], None
    while True:
        page = client.search_runs(ids, filter_string=query, max_results=1000, page_token=token)
        for run in page:
            tags = run.data.tags
            try:
                pid = int(tags.get(PID_TAG, ""))
            except ValueError:
                continue
            if _alive(pid, tags.get(PID_START_TAG)):
                continue
            client.set_tag(run.info.run_id, KILLED_REASON_TAG, killed_reason(pid))
            client.set_terminated(run.info.run_id, status="KILLED")
            ended.append(run.info.run_id)
        token = page.token
        if not token:
            return ended


_SQL_STORES = (
    ("mlflow.store.tracking.sqlalchemy_store", "SqlAlchemyStore"),
    ("mlflow.store.model_registry.sqlalchemy_store", "SqlAlchemyStore"),
    ("mlflow.store.jobs.sqlalchemy_store", "SqlAlchemyJobStore"),
)


@functools.cache
def mlflow_client(uri: str):
    """The process's one ``MlflowClient`` for ``uri`` (imports MLflow on the first call).

    Building one resolves its URI and its tracking, tracing and registry clients anew (about
    25 ms), and a process's runs (a sweep worker's jobs, a study's trials) all log to one store.
    The client keeps no per-run state (mcq never uses MLflow's active run), so one is shared.
    """
    from mlflow.tracking import MlflowClient

    _register_fork_hook()
    return MlflowClient(tracking_uri=uri)


@functools.cache
def _register_fork_hook() -> None:
    if hasattr(os, "register_at_fork"):
        os.register_at_fork(after_in_child=_drop_inherited_connections)


def _drop_inherited_connections() -> None:
    """In a forked child, SQLAlchemy's rule for a fork: every inherited engine gets a new pool,
    the parent's connections left open to the parent (``Engine.dispose(close=False)``).

    A process that has logged already (a test, a notebook) may fork a sweep's workers. MLflow
    keeps one engine per database URI in ``SqlAlchemyStore._engine_map``, a private name: the
    ``mlflow`` bound in pyproject.toml pins the major version this was checked on.
    """
    for engine in _engines():
        engine.dispose(close=False)
    _written.clear()  # the parent's to put back


def _engines() -> list:
    engines = []
    for module, name in _SQL_STORES:
        store = getattr(sys.modules.get(module), name, None)
        engines += list(getattr(store, "_engine_map", {}).values())
    return engines
