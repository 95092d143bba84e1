"""MLflow tracking: one run per training, metrics in batches, safe with several processes on one SQLite file.

`MlflowLogWriter` is rsl_rl's LogWriter for the same store: both runners' StageLogger writes a train run's
iteration metrics (losses, throughput, reward terms) through it, named by
`{"class_name": "pipeline.tracking:MlflowLogWriter", "tracking_uri": ..., "run_id": ...}` (rsl_rl's cfg["logger"]).
"""

from __future__ import annotations

import fcntl
import getpass
import os
import random
import subprocess
import time
import urllib.request
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from mlflow.entities import Metric, Param, RunTag
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from rsl_rl.utils.log_writer import LogWriter

from envs.config import ConfigError, require
from envs.atomic import staged
from pipeline.uri import redacted, redacted_config, scrub

T = TypeVar("T")
BATCH = 1000  # MLflow's limit of metrics per log_batch call
# MLflow 3's UI opens an experiment without this tag in its GenAI view ("Send your first trace", no runs):
# every experiment the project creates says it holds model-training runs, so the runs table opens
EXPERIMENT_KIND = {"mlflow.experimentKind": "custom_model_development"}


def metric_name(tag: str) -> str:
    """MLflow refuses names starting with "/": rsl_rl's "/reward/goal" becomes "reward/goal"."""
    return tag.lstrip("/")


SQLITE_MAGIC = b"SQLite format 3\x00"
POSTGRES_HINT = "install the driver with pip install -e '.[postgres]' (psycopg 3)"


UI_QUERY = "workflowType=machine_learning"
"""MLflow 3.18's UI takes its workflow (GenAI or model training) from this URL parameter or the browser's
storage, default GenAI, whatever the experiment's tag says: links carry it, so they open on the runs table."""


def experiment_url(base: str, experiment_id: str) -> str:
    """The runs table of an experiment in the MLflow UI served at `base`."""
    return f"{base.rstrip('/')}/#/experiments/{experiment_id}/runs?{UI_QUERY}"


def ui_hint(uri: str, experiment_id: str) -> str:
    """Where to see an experiment's runs: its URL on an MLflow server, or the command to serve a store and the URL."""
    if uri.startswith(("http://", "https://")):
        return experiment_url(redacted(uri), experiment_id)
    return (f"mlflow ui --backend-store-uri {redacted(uri)}, then open "
            f"{experiment_url('http://127.0.0.1:5000', experiment_id)}")


def sqlite_path(uri: str) -> Path:
    """The file of an SQLite URL: its path up to the query, as SQLAlchemy reads it (a query never names a file)."""
    return Path(uri.removeprefix("sqlite:///").partition("?")[0])


STORE_TABLES = {"MLflow": frozenset({"experiments", "runs"}), "Optuna": frozenset({"studies", "trials"})}
"""The tables that mark an SQLite file as each kind of store (tracking.uri holds MLflow's, tune.storage Optuna's)."""
LOCK_WAIT_S = 5.0
"""How long the check waits for a store that another process holds locked, before it says so."""


def check_sqlite_file(db: Path, key: str, value: str, store: str = "MLflow") -> None:
    """Raise ConfigError unless `db` can become or already is an SQLite database of `store` this process can write."""
    folder = db.resolve().parent
    require(folder.is_dir() and os.access(folder, os.W_OK | os.X_OK), key, value,
            f"the folder {folder} does not exist or is not writable")
    if db.exists():
        require(db.is_file() and os.access(db, os.R_OK | os.W_OK), key, value,
                f"{db} is not a file this process can read and write")
        with open(db, "rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
        require(head in (b"", SQLITE_MAGIC), key, value, f"{db} is not an SQLite database")
        if head:
            check_sqlite_schema(db, key, value, store)


def check_sqlite_schema(db: Path, key: str, value: str, store: str = "MLflow") -> None:
    """Open `db` and read its tables and its schema version (alembic_version): a file with a valid header and a
    damaged body is refused here, before any stage writes, not by MLflow after it; so is a database that holds
    tables but not `store`'s (another program's file, which the store would write its own tables into), and a
    store another process holds locked is told apart from a damaged one.

    Opened for writing (mode=rw: never created) though only read: a writer killed mid-transaction leaves a hot
    journal, which SQLite rolls back on opening and a read-only connection cannot ("attempt to write a readonly
    database"): the store is whole, and the next MLflow connection would roll it back the same way."""
    import sqlite3

    try:
        con = sqlite3.connect(f"file:{db}?mode=rw", uri=True, timeout=LOCK_WAIT_S)
        try:
            tables = {row[0] for row in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "alembic_version" in tables:
                con.execute("SELECT version_num FROM alembic_version").fetchall()
        finally:
            con.close()
    except sqlite3.DatabaseError as err:
        if getattr(err, "sqlite_errorname", "") in ("SQLITE_BUSY", "SQLITE_LOCKED"):
            raise ConfigError(f"{key} = {value!r} is invalid: {db} is locked by another process (still after "
                              f"{LOCK_WAIT_S:g} s); wait for it to finish, or retry.") from None
        raise ConfigError(f"{key} = {value!r} is invalid: {db} is a damaged SQLite database ({err}); restore it "
                          "from a backup, or name another store.") from None
    # a store another process is creating holds some of its tables, or only alembic_version, which both stores
    # keep: refused is a file with the other store's tables, or with none of this store's
    other = next((name for name, marks in STORE_TABLES.items() if name != store and marks <= tables), None)
    if tables and (other is not None or not tables & (STORE_TABLES[store] | {"alembic_version"})):
        listed = ", ".join(sorted(tables)[:4]) + (", ..." if len(tables) > 4 else "")
        what = f"{other}'s store" if other else f"another program's SQLite database (tables {listed})"
        raise ConfigError(f"{key} = {value!r} is invalid: {db} is {what}, not an {store} store, which would write "
                          "its tables into it; name a new file or an existing " + store + " store.")


def check_database(url: str, key: str) -> None:
    """Raise ConfigError unless the SQLAlchemy URL `url` opens (one sentence, the URL redacted)."""
    import sqlalchemy

    try:
        sqlalchemy.create_engine(url).connect().close()
    except Exception as err:  # any driver error means the store cannot be opened
        missing_driver = isinstance(err, ImportError | sqlalchemy.exc.NoSuchModuleError)
        first = scrub(" ".join(str(err).split()), url)[:300].rstrip(".")
        why = f"its database driver is missing ({first}); {POSTGRES_HINT}" if missing_driver and \
            url.startswith("postgres") else f"the database cannot be opened ({first})"
        raise ConfigError(f"{key} = {redacted(url)!r} is invalid: {why}.") from None


def check_uri(uri: str, key: str = "tracking.uri") -> None:
    """Raise ConfigError unless `uri` is an MLflow store this process can reach (checked before any run)."""
    shown = redacted(uri)
    require(isinstance(uri, str) and uri != "", key, shown, "must be a store URI such as sqlite:///mlflow.db")
    if uri.startswith("sqlite:///"):
        check_sqlite_file(sqlite_path(uri), key, shown)
    elif uri.startswith(("http://", "https://")):
        try:
            with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=5) as resp:
                ok = resp.status == 200
        except (OSError, ValueError) as err:
            ok, why = False, scrub(" ".join(str(err).split()), uri)
        else:
            why = "it did not answer /health with 200"
        require(ok, key, shown, f"no MLflow server answers there ({why})")
    elif "://" in uri and not uri.startswith("file:"):
        check_database(uri, key)
    else:
        raise ConfigError(
            f"{key} = {shown!r} is invalid: use sqlite:///<file>.db, an http(s) MLflow server or a database URL "
            "(MLflow 3 refuses the plain file store)."
        )


@contextmanager
def store_lock(uri: str):
    """Serialise store creation across processes: two runs creating one fresh SQLite file race in its migration."""
    if not uri.startswith("sqlite:///"):
        yield
        return
    lock = sqlite_path(uri).with_suffix(".lock")
    with open(lock, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _create_sqlite_store(uri: str) -> None:
    """Create a new SQLite store whole or not at all: its tables are made in a file beside, then renamed.

    MLflow creates its tables one migration at a time; a kill in between would leave a store that no later
    process can open. Called under `store_lock`.
    """
    if not uri.startswith("sqlite:///") or sqlite_path(uri).exists():
        return
    db = sqlite_path(uri)
    with staged(db.parent, only=(db.name,)) as tmp:
        MlflowClient(tracking_uri=f"sqlite:///{tmp / db.name}").search_experiments(max_results=1)


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no passwd entry (some containers)
        return "unknown"


def source_tags(entry_point: str) -> dict[str, str]:
    """MLflow's own provenance tags, shown as "Source" and "Created by": entry point, git commit, user.

    The git remote is left out: its URL can hold a token.
    """
    return {"mlflow.source.name": entry_point, "mlflow.source.type": "LOCAL",
            "mlflow.source.git.commit": git_commit(), "mlflow.user": _user()}


def git_commit() -> str:
    """The project's git commit (a tag on every run), or "unknown" outside a checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dict -> {"a.b.c": value}, the form MLflow params take."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def retry(call: Callable[[], T], attempts: int = 8) -> T:
    """SQLite allows one writer at a time; a parallel run's write can raise "database is locked": retry it."""
    for i in range(attempts):
        try:
            return call()
        except MlflowException as err:
            if "locked" not in str(err).lower() or i == attempts - 1:
                raise
            time.sleep(0.05 * 2**i * (1 + random.random()))
    raise AssertionError("unreachable")


def log_metrics(client: MlflowClient, run_id: str, metrics: list[Metric]) -> list[Metric]:
    """Write `metrics` to the run in batches of MLflow's limit; returns the empty buffer to keep."""
    for i in range(0, len(metrics), BATCH):
        retry(lambda i=i: client.log_batch(run_id, metrics=metrics[i : i + BATCH]))
    return []


class Tracker:
    """One MLflow run, created or resumed; metrics are buffered and written in batches by `flush()`."""

    def __init__(self, uri: str, experiment: str):
        self.uri = uri
        with store_lock(uri):
            _create_sqlite_store(uri)
            self.client = MlflowClient(tracking_uri=uri)
            found = self.client.get_experiment_by_name(experiment)
            if found is None:
                self.experiment_id = self.client.create_experiment(experiment, tags=EXPERIMENT_KIND)
            else:  # made by an older version, or by hand: tag it too (a user's own kind is left alone)
                self.experiment_id = found.experiment_id
                for k, v in EXPERIMENT_KIND.items():
                    if k not in found.tags:
                        self.client.set_experiment_tag(self.experiment_id, k, v)
        self.run_id: str | None = None
        self._pending: list[Metric] = []

    def start(self, run_name: str, tags: dict[str, str], params: dict[str, Any], entry_point: str) -> str:
        """Create the run with its tags, MLflow's source tags for `entry_point` and params.

        MLflow caps a param value at 6000 characters. Every URI among them is redacted (pipeline.uri).
        """
        tags = redacted_config({**source_tags(entry_point), **tags})
        run = retry(lambda: self.client.create_run(self.experiment_id, run_name=run_name, tags=tags))
        self.run_id = run.info.run_id
        items = [Param(k, str(v)[:6000]) for k, v in sorted(redacted_config(params).items())]
        for i in range(0, len(items), 100):
            retry(lambda i=i: self.client.log_batch(self.run_id, params=items[i : i + 100]))
        return self.run_id

    def resume(self, run_id: str) -> None:
        """Continue an existing run (after a kill): mark it RUNNING again."""
        self.run_id = run_id
        retry(lambda: self.client.update_run(run_id, status="RUNNING"))

    def exists(self, run_id: str | None) -> bool:
        """Whether this store holds the run `run_id` (in any state)."""
        return bool(run_id) and Tracker.has_run(self.uri, run_id)

    @staticmethod
    def has_run(uri: str, run_id: str) -> bool:
        """Whether the existing store at `uri` holds run `run_id`, creating nothing (no experiment, no store)."""
        try:
            retry(lambda: MlflowClient(tracking_uri=uri).get_run(run_id))
        except MlflowException:
            return False
        return True

    def status(self, run_id: str) -> str:
        """RUNNING, FINISHED, FAILED or KILLED."""
        return retry(lambda: self.client.get_run(run_id)).info.status

    def running_runs(self, tag: str, value: str) -> list[str]:
        """Ids of this experiment's RUNNING runs tagged `tag` = `value`, newest first."""
        if "'" in value:
            return []
        found = retry(lambda: self.client.search_runs(
            [self.experiment_id], filter_string=f"tags.`{tag}` = '{value}' and attributes.status = 'RUNNING'",
            order_by=["attributes.start_time DESC"]))
        return [r.info.run_id for r in found]

    def last_steps(self, keys: Iterable[str]) -> dict[str, int]:
        """The highest step each metric of `keys` has in the run (-1: none), from the store's history."""
        return {k: max((m.step for m in retry(lambda k=k: self.client.get_metric_history(self.run_id, k))),
                       default=-1) for k in keys}

    def attach(self, run_id: str) -> None:
        """Log into an existing run and leave its status alone (e.g. tag a finished trial as a child run)."""
        self.run_id = run_id

    def metric(self, key: str, value: float, step: int) -> None:
        self._pending.append(Metric(metric_name(key), float(value), int(time.time() * 1000), int(step)))

    def metrics(self, values: dict[str, float], step: int) -> None:
        for k, v in values.items():
            self.metric(k, v, step)

    def flush(self) -> None:
        """Write the buffered metrics (called right after each checkpoint, so the store matches it)."""
        self._pending = log_metrics(self.client, self.run_id, self._pending)

    def tag(self, tags: dict[str, str]) -> None:
        retry(lambda: self.client.log_batch(self.run_id, tags=[RunTag(k, v) for k, v in tags.items()]))

    def artifacts(self, paths: Iterable[Path]) -> None:
        for p in paths:
            retry(lambda p=p: self.client.log_artifact(self.run_id, str(p)))

    def finish(self, status: str = "FINISHED") -> None:
        """Flush and close the run with `status` (FINISHED, FAILED or KILLED)."""
        self.flush()
        retry(lambda: self.client.set_terminated(self.run_id, status=status))


class MlflowLogWriter(LogWriter):
    """rsl_rl LogWriter into an existing MLflow run (`tracking_uri`, `run_id` come from cfg["logger"]).

    Scalars are buffered and written in batches: at `flush()` (the train stage's checkpoints), at `stop()`, and
    whenever a batch is full. One SQLite write per scalar would cost more than a PPO iteration's logging is worth.
    """

    def __init__(self, log_dir: str | None = None, tracking_uri: str = "sqlite:///mlflow.db", run_id: str = ""):
        self.client, self.run_id = MlflowClient(tracking_uri=tracking_uri), run_id
        self._pending: list[Metric] = []

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        self._pending.append(Metric(metric_name(tag), float(scalar_value), int(time.time() * 1000), int(global_step)))
        if len(self._pending) >= BATCH:
            self.flush()

    def flush(self) -> None:
        """Write the buffered scalars."""
        self._pending = log_metrics(self.client, self.run_id, self._pending)

    def stop(self) -> None:
        self.flush()

    def save_file(self, path: str) -> None:
        retry(lambda: self.client.log_artifact(self.run_id, path))

    def save_model(self, model_path: str, it: int) -> None:
        self.save_file(model_path)
