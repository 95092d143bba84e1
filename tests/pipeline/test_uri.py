"""One rendering of a URI (pipeline.uri, issue 35 item 1): a property test over generated URI shapes, the trial's
shapes, and a real train and a `-m` sweep whose streams and files hold no secret."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Quote, QuotedString
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mlflow.tracking import MlflowClient

from pipeline import train
from pipeline.cli import hide_uris, run_stage
from pipeline.uri import ALLOWED_QUERY_KEYS, STAND_INS_ENV, redacted, reveal, scrub
from tests.pipeline.test_bad_input import composed

ROOT = Path(__file__).resolve().parents[2]

# --- the property test: secrets in every position of generated URIs ------------------------------------------

# a secret always holds an upper-case letter, which no generated host, path or key holds: found only if it leaks
SPECIALS = "'\" #@/?:%&=;+!$,[]()~^"
secret_chars = st.sampled_from("ABCDEFGHKMNPQRSTUVWXYZabcdefghk0123456789" + SPECIALS)
SECRET_KEYS = ["apikey", "access_key", "private_token", "client_secret", "auth_token", "db_password", "password",
               "passwor%64", "PassWord", "token", "sslpassword", "user", "pwd", "key", "sig", "X-Amz-Signature"]


@st.composite
def secret(draw, exclude: str = "") -> str:
    body = draw(st.text(st.sampled_from([c for c in "ABCDEFGHKMNPQRSTUVWXYZabcdefghk0123456789" + SPECIALS
                                         if c not in exclude]), min_size=6, max_size=24))
    return draw(st.sampled_from("QWZ")) + body + draw(st.sampled_from("JXY"))


names = st.text(st.sampled_from("abcdefghijklmnopqrstuvwxyz0123456789_-"), min_size=1, max_size=12)
hosts = st.one_of(
    st.builds(lambda a, b: f"{a}.{b}", names, names), names,  # docker-compose service names hold "_"
    st.builds(lambda *n: ".".join(map(str, n)), *[st.integers(0, 255)] * 4),
    st.sampled_from(["[::1]", "[fe80::1%25lo]", "[2001:db8::7]", "[fe80::a:b%25eth0]"]),
)
paths = st.one_of(st.just(""), st.lists(names, min_size=1, max_size=3).map(lambda p: "/" + "/".join(p)))


@st.composite
def uris(draw) -> tuple[str, list[str], str, list[str]]:
    """(uri, its secrets, the prefix its rendering must start with, allowlisted pieces it must keep)."""
    http = draw(st.booleans())
    scheme = draw(st.sampled_from(["http", "https"] if http else [
        "postgresql", "postgresql+psycopg", "mysql+pymysql", "mssql+pyodbc", "redis", "oracle+oracledb", "db2"]))
    host = draw(hosts if http else st.one_of(hosts, st.just("")))  # libpq's socket form has no host
    port = draw(st.one_of(st.just(""), st.integers(1, 65535).map(lambda p: f":{p}")))
    path = draw(paths) or ("/db" if not host else "")
    secrets, userinfo = [], ""
    form = draw(st.sampled_from(["none", "token", "user:password", ":password"]))
    if form != "none":
        password = draw(secret(""))
        if form == "token":
            secrets.append(draw(secret(":/?#")))
            userinfo = secrets[-1]
        else:
            secrets.append(password)
            userinfo = ("" if form == ":password" else draw(names)) + ":" + password
    pieces, kept = [], []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["secret", "unknown", "allowed", "bare"]))
        value = draw(secret("@#&;"))  # a value with "&" or "#" would only split into more hidden pieces
        if kind == "secret":
            pieces.append(f"{draw(st.sampled_from(SECRET_KEYS))}={value}")
        elif kind == "unknown":
            pieces.append(f"{draw(names)}={value}")
        elif kind == "bare":  # a token with no key (no "=" either: then it would be one)
            value = draw(secret("@#&;="))
            pieces.append(value)
        else:
            key = draw(st.sampled_from(sorted(ALLOWED_QUERY_KEYS)))
            pieces.append(f"{key}={draw(names)}")
            kept.append(pieces[-1])
            continue
        secrets.append(value)
    fragment = draw(st.one_of(st.just(""), secret("@").map(lambda s: "#" + s)))
    secrets += [fragment[1:]] if fragment else []
    query = "?" + "&".join(pieces) if pieces else ""
    uri = f"{scheme}://{userinfo + '@' if form != 'none' else ''}{host}{port}{path}{query}{fragment}"
    return uri, secrets, f"{scheme}://{'***@' if form != 'none' else ''}{host}{port}{path}", kept


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(uris())
def test_the_rendering_keeps_scheme_host_port_path_and_hides_every_secret(case):
    uri, secrets, prefix, kept = case
    shown = redacted(uri)
    assert not [s for s in secrets if s in shown], (uri, shown)
    assert shown.startswith(prefix), (uri, shown)
    assert all(piece in shown for piece in kept), (uri, shown)
    assert redacted(shown) == shown  # a rendering renders as itself: nothing is hidden twice or lost
    message = f"error: tracking.uri = {uri!r} is invalid ({', '.join(secrets)})"
    assert not [s for s in secrets if s in scrub(message, uri)], scrub(message, uri)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(secret(""), st.text(st.sampled_from("abc:/@?#&=%[]_.0123456789 '"), max_size=30), st.sampled_from(
    ["postgresql", "http", "mysql+pymysql"]))
def test_a_secret_anywhere_in_an_odd_uri_is_never_shown(pw, tail, scheme):
    """Forms nobody listed: a secret as the userinfo, then anything; the rendering never holds the secret."""
    for uri in (f"{scheme}://u:{pw}@{tail}", f"{scheme}://{pw}@{tail}", f"{scheme}://{tail}?k={pw}",
                f"{scheme}://u:{pw}@h{tail}@x/db"):
        assert pw not in redacted(uri), (uri, redacted(uri))


# --- the trial's shapes (issue 35, High 1) --------------------------------------------------------------------

SECRET = "Al'ice PW1x"
TRIAL = {  # uri -> its rendering
    "http://ghp_T0kenValue42@127.0.0.1:9": "http://***@127.0.0.1:9",
    "http://127.0.0.1:9/?apikey=T0kenValue42": "http://127.0.0.1:9/?apikey=***",
    "postgresql://127.0.0.1:1/db?user=erin&passwor%64=T0kenValue42&sslmode=disable":
        "postgresql://127.0.0.1:1/db?user=***&passwor%64=***&sslmode=disable",
    "postgresql://dave:T0kenValue42@/db?host=/nonexistent/dir&port=5": "postgresql://***@/db?host=***&port=***",
    "postgresql://alice:T0kenValue42@pg_db:5432/mlflow": "postgresql://***@pg_db:5432/mlflow",
    "postgresql://alice:T0ken://Value42@127.0.0.1:1/db": "postgresql://***@127.0.0.1:1/db",
    "postgresql://alice:T0kenValue42@[fe80::1%25lo]:5432/db": "postgresql://***@[fe80::1%25lo]:5432/db",
    f"postgresql://alice:{SECRET}@127.0.0.1:1/mlflow": "postgresql://***@127.0.0.1:1/mlflow",
}
TRIAL_SECRETS = ("T0kenValue42", "T0ken://Value42", SECRET)


@pytest.mark.parametrize("uri", TRIAL)
def test_the_trials_uri_shapes_render_as_one_structure(uri):
    assert redacted(uri) == TRIAL[uri]
    extra = ("access_key", "private_token", "client_secret", "auth_token", "db_password")
    query = "&".join(f"{k}=T0kenValue42" for k in extra)
    assert redacted(f"https://h:1/x?{query}") == "https://h:1/x?" + "&".join(f"{k}=***" for k in extra)


def _quoted(value: str) -> str:
    return QuotedString(text=value, quote=Quote.single).with_quotes()


@pytest.mark.parametrize("uri", [u for u in TRIAL if "fe80" not in u])  # fe80: nothing to connect to, no answer
def test_a_store_that_cannot_be_opened_is_named_by_its_rendering(tmp_path, uri, capsys):
    """`T tracking.uri=<uri>`: the stage refuses the store in one sentence that shows the rendering only."""
    with pytest.raises(SystemExit) as exit_:
        run_stage(train.run, composed(tmp_path, f"tracking.uri={_quoted(uri)}"))
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and f"tracking.uri = {TRIAL[uri]!r} is invalid" in err, err
    assert not [s for s in TRIAL_SECRETS if s in err], err


def test_the_command_lines_uris_reach_hydra_as_their_renderings_and_the_job_as_themselves(monkeypatch):
    monkeypatch.delenv(STAND_INS_ENV, raising=False)
    uri = f"postgresql://alice:{SECRET}@127.0.0.1:1/mlflow"
    token = "http://ghp_T0kenValue42@127.0.0.1:9"
    args = ["-m", "experiment=smoke", "seed=53,54", f'tracking.uri="{uri}"', f"tune.storage={_quoted(uri)}",
            f"+notes=[{_quoted(token)},plain]", f"+pick={_quoted(token)},{_quoted('sqlite:///a.db')}"]
    hidden = hide_uris(args)
    assert not [a for a in hidden if SECRET in a or "T0kenValue42" in a], hidden
    assert hidden[:3] == args[:3]
    parsed = {o.key_or_group: [getattr(v, "text", v) for v in o.value().list] if o.is_sweep_override() else o.value()
              for o in OverridesParser.create().parse_overrides(hidden[1:])}
    assert parsed["tracking.uri"] == parsed["tune.storage"] == TRIAL[uri]
    assert parsed["notes"] == [TRIAL[token], "plain"] and parsed["pick"] == [TRIAL[token], "sqlite:///a.db"]
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"tracking": {"uri": TRIAL[uri], "x": "${tracking.uri}"}, "notes": [TRIAL[token]]})
    reveal(cfg)
    assert cfg.tracking.uri == uri and cfg.tracking.x == uri and cfg.notes[0] == token


# --- end to end: a real train, and a sweep through Hydra ------------------------------------------------------

def _files_with(root: Path, secrets: tuple[str, ...]) -> list[str]:
    """Files under `root` whose name or bytes hold a secret."""
    return [str(p) for p in root.rglob("*") if any(s in str(p.relative_to(root)) for s in secrets)
            or p.is_file() and any(s.encode() in p.read_bytes() for s in secrets)]


def test_a_train_with_secrets_in_every_uri_shape_writes_and_prints_none(tmp_path):
    """A PPO smoke train whose config holds every trial shape (URI-valued keys and keys nobody declared), its
    tracking.uri a real SQLite store with a secret in its query: no stream, file, MLflow param, tag or artifact
    holds a secret."""
    db = tmp_path / "mlflow.db"
    overrides = [f"tracking.uri={_quoted(f'sqlite:///{db}?apikey=T0kenValue42')}",
                 f"tune.storage={_quoted(next(iter(TRIAL)))}", "train.episodes=4", "algo=ppo", "shaping=none",
                 *(f"+leak{i}={_quoted(u)}" for i, u in enumerate(TRIAL))]
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        result = run_stage(train.run, composed(tmp_path, *overrides))
    printed = out.getvalue() + err.getvalue()
    assert not [s for s in TRIAL_SECRETS if s in printed], printed
    run_dir = Path(result["run_dir"])
    config = (run_dir / "config.yaml").read_text()
    assert f"uri: sqlite:///{db}?apikey=***" in config and "pg_db:5432/mlflow" in config
    assert json.loads((run_dir / "run.json").read_text())["tracking_uri"] == f"sqlite:///{db}?apikey=***"
    assert not _files_with(tmp_path, TRIAL_SECRETS)
    client = MlflowClient(tracking_uri=f"sqlite:///{db}")
    run = client.get_run(result["run_id"])
    assert not [v for v in [*run.data.params.values(), *run.data.tags.values()] if "T0kenValue42" in v]
    local = Path(client.download_artifacts(run.info.run_id, "config.yaml", str(tmp_path / "dl")))
    assert local.read_text() == config


def test_a_sweep_through_hydra_prints_and_writes_no_secret(tmp_path):
    """The trial's sweep, `-m seed=53,54` with a password holding a space and a quote, and Hydra writing its
    .hydra/ files as well: no stream, multirun.yaml, override_dirname or .hydra/ file holds the secret."""
    uri = f'tracking.uri="postgresql://alice:{SECRET}@127.0.0.1:1/mlflow"'
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.train", "-m", "experiment=smoke", "seed=53,54", uri,
         "hydra.output_subdir=.hydra", f"hydra.sweep.dir={tmp_path / 'multirun'}"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=180)
    printed = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "tracking.uri = 'postgresql://***@127.0.0.1:1/mlflow' is invalid" in printed
    assert "Connection refused" in printed  # the job tried the real URI, not its rendering
    assert SECRET not in printed and "PW1x" not in printed, printed
    written = {p.name for p in tmp_path.rglob("*")}
    assert {"multirun.yaml", "overrides.yaml", "hydra.yaml", "config.yaml"} <= written, written
    assert not _files_with(tmp_path, (SECRET, "PW1x"))
    assert "tracking.uri='postgresql://***@127.0.0.1:1/mlflow'" in (tmp_path / "multirun" / "multirun.yaml").read_text()
