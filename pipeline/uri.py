"""One rendering of a URI, for humans and for disk: `redacted(uri)`.

A URI is parsed by its structure, never searched for known secret shapes: it keeps its scheme, host, port and
path; all of its userinfo becomes ``***`` (the user too: ``http://<token>@host`` carries a token there), every
query value whose key (percent-decoded, case-folded) is not on `ALLOWED_QUERY_KEYS` becomes ``***``, and so does
a fragment. Everything before the URI's last "@" is its userinfo: where URI parsers disagree (a password
holding "/", "?", "#", "@" or "://"), the longest any of them reads is hidden: more hidden, never less.

The real URI lives only in memory. Whatever is printed, logged, saved or raised holds its redaction:
`redacted_config` applies it to every URI-valued leaf of a config object before it is dumped (config.yaml,
run.json, MLflow params and tags, a stage's JSON result), and pipeline.cli gives Hydra the redaction in place
of a URI on the command line, so Hydra's own files and lines (overrides, override_dirname, multirun.yaml) hold
it too. Text this process did not write (a driver's exception) passes through `scrub`, which replaces the URIs
this process knows, and their secret parts, by what hides them.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import unquote, unquote_plus

from envs.config import ConfigError

MASK = "***"
ALLOWED_QUERY_KEYS = frozenset({"sslmode", "connect_timeout", "application_name", "options"})
"""Query keys whose values are shown: settings, never credentials. Every other value is hidden."""
MIN_SCRUBBED = 4
"""`scrub` replaces a secret part this long or longer wherever it appears; a shorter one cannot be told apart
from ordinary words in a message (the whole URI is replaced whatever its length)."""

_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.\-]*://")
_known: dict[str, None] = {}  # the real URIs this process was given, in order (a dict: no duplicates)


def is_uri(value: Any) -> bool:
    """Whether `value` is a string holding one URI with an authority (``scheme://...``)."""
    return isinstance(value, str) and _SCHEME.match(value.strip()) is not None


def _split(uri: str) -> tuple[str, str | None, str, str, str, str | None]:
    """(scheme, userinfo or None, host and port, path, query (after "?"), fragment or None) of `uri`."""
    uri = uri.strip()
    scheme, rest = uri.split("://", 1)
    # parsers disagree on where a userinfo ends (SQLAlchemy: the first "@" after the user; urllib: the last "@"
    # before the first "/", "?" or "#"; libpq: the first "@" before a "/"): it ends at the URI's last "@", the
    # longest any of them reads, so that a secret holding "/", "?", "#", ":" or "@" is hidden whole
    end = rest.rfind("@")
    userinfo = rest[:end] if end >= 0 else None
    rest = rest[end + 1:]
    cut = _first(rest, "/?#", 0)
    authority, rest = rest[:cut], rest[cut:]
    rest, hash_, fragment = rest.partition("#")
    path, _, query = rest.partition("?")
    return scheme, userinfo, authority, path, query if "?" in rest else None, fragment if hash_ else None


def _first(text: str, chars: str, start: int) -> int:
    """The index of the first of `chars` in `text` from `start`, or len(text)."""
    return min((i for c in chars if (i := text.find(c, start)) >= 0), default=len(text))


def _query_pieces(query: str) -> list[tuple[str, str | None]]:
    """(key, value or None) of each "&"- or ";"-separated piece (a consumer may split on either)."""
    return [(k, v if eq else None) for k, eq, v in (p.partition("=") for p in re.split(r"[&;]", query))]


def _allowed(key: str) -> bool:
    return unquote_plus(key).strip().casefold() in ALLOWED_QUERY_KEYS


def _query_piece(key: str, value: str | None) -> str:
    if value is None:  # a piece without "=": a bare value (a token), or nothing between two separators
        return MASK if key else ""
    return f"{key}={value if _allowed(key) else MASK}"


def redacted(uri: str) -> str:
    """The rendering of `uri` that any output or file holds (a string that is not a URI is returned as is).

    >>> redacted("postgresql+psycopg://alice:pw@pg_db:5432/mlflow?sslmode=require&apikey=k")
    'postgresql+psycopg://***@pg_db:5432/mlflow?sslmode=require&apikey=***'
    """
    if not is_uri(uri):
        return uri
    scheme, userinfo, authority, path, query, fragment = _split(uri)
    out = f"{scheme}://{'' if userinfo is None else MASK + '@'}{authority}{path}"
    if query is not None:
        out += "?" + "&".join(_query_piece(k, v) for k, v in _query_pieces(query))
    return out + ("" if fragment is None else f"#{MASK}")


def secret_parts(uri: str) -> list[str]:
    """What `redacted` hides in `uri`, as given and percent-decoded, longest first."""
    if not is_uri(uri):
        return []
    _, userinfo, _, _, query, fragment = _split(uri)
    parts = [userinfo or "", *userinfo.split(":", 1)[1:]] if userinfo else []
    if userinfo and ":" not in userinfo:
        parts.append(userinfo)
    for k, v in _query_pieces(query or ""):
        parts.extend([k] if v is None else [] if _allowed(k) else [v])
    parts.append(fragment or "")
    decoded = [unquote(p) for p in parts] + [unquote_plus(p) for p in parts]
    return sorted({p for p in parts + decoded if p}, key=len, reverse=True)


def redacted_config(obj: Any) -> Any:
    """A copy of a nested dict/list (a plain config) with every URI-valued string leaf redacted."""
    if isinstance(obj, dict):
        return {k: redacted_config(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(redacted_config(v) for v in obj)
    return redacted(obj) if is_uri(obj) else obj


def uri_leaves(obj: Any) -> list[str]:
    """Every URI-valued string leaf of a nested dict/list."""
    if isinstance(obj, dict):
        return [u for v in obj.values() for u in uri_leaves(v)]
    if isinstance(obj, list | tuple):
        return [u for v in obj for u in uri_leaves(v)]
    return [obj] if is_uri(obj) else []


def remember(*uris: str) -> None:
    """Note real URIs this process was given, so that `scrub` hides them in text from elsewhere."""
    _known.update(dict.fromkeys(u for u in uris if is_uri(u) and redacted(u) != u))


@contextmanager
def remembering(*uris: str) -> Iterator[None]:
    """`remember` `uris`, and whatever is remembered inside, for the block only (one stage's run, one command
    line): a later stage in the same process scrubs only its own."""
    before = dict(_known)
    remember(*uris)
    try:
        yield
    finally:
        _known.clear()
        _known.update(before)


def scrub(text: Any, *uris: str) -> str:
    """`text` (an exception's message, a library's output) with each known URI, and `uris`, replaced by its
    redaction and each of their secret parts (`MIN_SCRUBBED` characters or more) by ``***``.

    The URIs are known, not guessed: the text is never searched for what looks like one.
    """
    text = str(text)
    known = [u for u in (*uris, *_known) if is_uri(u) and redacted(u) != u]
    for uri in sorted(set(known), key=len, reverse=True):
        text = text.replace(uri, redacted(uri)).replace(uri.strip(), redacted(uri))
    parts = {p for u in known for p in secret_parts(u) if len(p) >= MIN_SCRUBBED}
    for part in sorted(parts, key=len, reverse=True):
        text = text.replace(part, MASK)
    return text


# --- the stand-ins Hydra gets: a URI given on the command line reaches Hydra as its redaction --------------------

STAND_INS_ENV = "LYAPNAV_URIS"
"""The environment variable holding {redaction: real URI} for the URIs this command line gave: process memory,
inherited by the workers a Hydra launcher starts (joblib; Ray on this machine), never written anywhere."""


def _stand_ins() -> dict[str, str]:
    try:
        table = json.loads(os.environ.get(STAND_INS_ENV, "{}"))
    except ValueError:
        return {}
    return table if isinstance(table, dict) else {}


def stand_in(uri: str) -> str:
    """The redaction of `uri`, to give Hydra in its place; `reveal` turns it back into `uri` in a job's config.

    Raises:
        ConfigError: Another URI of this command line has the same redaction (they differ only in a secret).
    """
    shown, table = redacted(uri), _stand_ins()
    if table.get(shown, uri) != uri:
        raise ConfigError(f"the command line is invalid: two of its URIs differ only in their secrets ({shown}); "
                          "give one of them through the environment instead, e.g. 'tracking.uri=${oc.env:MY_URI}'.")
    os.environ[STAND_INS_ENV] = json.dumps({**table, shown: uri})
    remember(uri)
    return shown


def reveal(cfg: Any) -> None:
    """Put the real URI back in place of each stand-in in the DictConfig `cfg` (in place, interpolations kept)."""
    from omegaconf import DictConfig, ListConfig, OmegaConf, read_write

    table = _stand_ins()
    remember(*table.values())
    if not table:
        return

    def walk(node: DictConfig | ListConfig) -> None:
        for key in node.keys() if isinstance(node, DictConfig) else range(len(node)):
            child = node._get_node(key)
            if child is None or child._is_none() or child._is_missing() or OmegaConf.is_interpolation(node, key):
                continue
            if isinstance(child, DictConfig | ListConfig):
                walk(child)
            elif isinstance(child._value(), str) and child._value() in table:
                node[key] = table[child._value()]

    with read_write(cfg):
        walk(cfg)
