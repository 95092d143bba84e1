"""The one schema of every config leaf (envs/schema.yaml): each leaf's type and range, checked before a stage writes
anything, and a leaf no line declares refused, so a new key cannot skip validation.

    check(cfg)                 every leaf of a composed config against its declaration, then the memory estimate
    python -m envs.schema --table   the README's table of declared ranges (markdown), from the same file

Why one file of data and not a check per key in each stage: the stages' own validators were a list of the keys
someone remembered; a leaf missing from this file fails tests/pipeline/test_schema.py for every composed config (all
experiments x algos, every world, shaping and reward). Cross-key rules (v_min <= v_max, a budget that only grows
on resume) stay with the stage that knows them; this file holds what one key alone may be.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig

from envs.config import ConfigError, is_int, require, to_dict

SCHEMA = Path(__file__).with_name("schema.yaml")
SPEC = re.compile(
    r"^(?P<type>int|float|bool|str|name|path|uri|any|list(?:\[(?P<item>int|float|str|point)\])?|one of (?P<names>[^|\[(]+?))"
    r"\s*(?:(?P<lo_b>[\[(])\s*(?P<lo>[^,]+?)\s*,\s*(?P<hi>[^\])]+?)\s*(?P<hi_b>[\])]))?\s*(?P<null>\|\s*null)?$")
WORDS = {"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string",
         "name": "a non-empty name", "path": "a path", "uri": "a URI", "any": "any value"}
ITEMS = {"int": "integers", "float": "numbers", "str": "strings", "point": "[x, y] points (two numbers each)"}


@dataclass(frozen=True)
class Decl:
    """One line of schema.yaml: a key (its `*` segments match any one name) and what its value may be."""

    key: str
    type: str
    item: str | None = None
    names: tuple[str, ...] = ()
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    nullable: bool = False

    @property
    def allowed(self) -> str:
        """What the error says is allowed: "must be an integer in [1, 4096]", "... or null"."""
        if self.names:
            text = "one of " + ", ".join(self.names)
        elif self.type.startswith("list"):
            text = f"a list of {ITEMS[self.item]}" if self.item else "a list"
        else:
            text = WORDS[self.type]
        if self.type in ("int", "float") and (math.isfinite(self.lo) or math.isfinite(self.hi)):
            text += f" in {'(' if self.lo_open else '['}{_num(self.lo)}, {_num(self.hi)}{')' if self.hi_open else ']'}"
        return "must be " + text + (" or null" if self.nullable else "")

    def ok(self, value: Any) -> bool:
        if self.type == "any":  # read whole by its own validator, null included
            return True
        if value is None:
            return self.nullable
        if self.names:
            return isinstance(value, str) and value in self.names
        if self.type.startswith("list"):
            return isinstance(value, list) and (self.item is None or all(_is(self.item, v) for v in value))
        if not _is(self.type, value):
            return False
        if self.type in ("int", "float"):
            above = value > self.lo if self.lo_open else value >= self.lo
            below = value < self.hi if self.hi_open else value <= self.hi
            return above and below
        return True

    def matches(self, key: str | tuple[str, ...], below: bool = False) -> bool:
        """Whether this line declares `key` (below: a key under it). A config key is dotted text; a file's field
        is a tuple of names, since an eval.json start mode is named <start>.<world>."""
        mine, parts = self.key.split("."), tuple(key.split(".")) if isinstance(key, str) else key
        if below:
            mine = mine[: len(parts)] if len(mine) > len(parts) else []
        return len(mine) == len(parts) and all(m in ("*", t) for m, t in zip(mine, parts))


def _num(x: float) -> str:
    if isinstance(x, int) or (math.isfinite(x) and x.is_integer()):
        return str(int(x))
    return f"{x:g}"


def _is(kind: str, v: Any) -> bool:
    if kind == "int":
        return is_int(v)
    if kind == "float":  # finite: NaN passes no comparison and inf is no length, rate or weight
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "point":  # [x, y] in the world's metres (a goal, an obstacle's centre)
        return isinstance(v, list | tuple) and len(v) == 2 and all(_is("float", c) for c in v)
    return isinstance(v, str) and (kind == "str" or bool(v))  # a name, path or URI is never empty


def parse(key: str, spec: str) -> Decl:
    m = SPEC.match(str(spec).strip())
    if m is None:
        raise ValueError(f"{SCHEMA}: {key}: {spec!r} is no spec (see the file's header)")
    names = tuple(n.strip() for n in m["names"].split(",")) if m["names"] else ()
    kind = "str" if names else m["type"].split("[")[0]
    bounds = {}
    if m["lo_b"]:  # an int's bounds as ints: 2^64 - 1 is no float
        lo, hi = (float(m[k]) if kind == "float" or "inf" in m[k] else int(m[k]) for k in ("lo", "hi"))
        bounds = {"lo": lo, "hi": hi, "lo_open": m["lo_b"] == "(", "hi_open": m["hi_b"] == ")"}
    return Decl(key, kind, m["item"], names, nullable=bool(m["null"]), **bounds)


@cache
def declarations() -> tuple[Decl, ...]:
    doc = yaml.safe_load(SCHEMA.read_text())
    return tuple(parse(k, v) for k, v in doc.items())


def declaration(key: str, decls: tuple[Decl, ...] | None = None) -> Decl | None:
    """The line declaring `key` (among `decls`, default schema.yaml's): its own, else the first pattern matching it."""
    decls = declarations() if decls is None else decls
    return next((d for d in decls if d.key == key), None) or next((d for d in decls if d.matches(key)), None)


def _has_children(key: str | tuple[str, ...], decls: tuple[Decl, ...]) -> bool:
    return any(d.matches(key, below=True) for d in decls)


def leaves(node: Any, prefix: str = "", decls: tuple[Decl, ...] | None = None) -> list[tuple[str, Any]]:
    """Every leaf of a resolved config as (dotted key, value): a mapping is descended where the schema declares
    keys below it (else it is one leaf, for an `any`), a list is one leaf."""
    decls = declarations() if decls is None else decls
    if isinstance(node, dict) and (not prefix or _has_children(prefix, decls)):
        return [leaf for k, v in node.items() for leaf in leaves(v, f"{prefix}.{k}" if prefix else str(k), decls)]
    return [(prefix, node)]


PLUGIN = "algo.declare"
"""Where an algorithm's own config (conf/algo/<name>.yaml) declares the keys only it reads, in this grammar: a plugin
algorithm is its module and its yaml, and no line of schema.yaml names it."""


def plugin_declarations(doc: dict[str, Any]) -> tuple[Decl, ...]:
    """The algorithm's own declarations (algo.declare: a mapping mirroring algo's keys, each leaf a spec), as keys
    under algo.; one that would redeclare a key schema.yaml declares is refused: a plugin adds keys, it does not
    widen a shared one's range."""
    own = (doc.get("algo") or {}).get("declare") if isinstance(doc.get("algo"), dict) else None
    if own is None:
        return ()
    require(isinstance(own, dict), PLUGIN, own, "must be a mapping of the algorithm's own keys to their specs "
            f"({SCHEMA.name}'s grammar)")
    out = []
    for key, spec in _flat(own):
        full = f"algo.{key}"
        shared = declaration(full)
        require(shared is None, f"{PLUGIN}.{key}", spec, f"may declare only keys {SCHEMA.name} does not "
                f"({full} is declared there: {shared.allowed if shared else ''})")
        try:
            out.append(parse(full, spec))
        except ValueError:
            require(False, f"{PLUGIN}.{key}", spec, f"must be a spec of {SCHEMA.name}'s grammar (its header), such "
                    "as 'float [0, 1]'")
    return tuple(out)


def _flat(node: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(node, dict):
        return [leaf for k, v in node.items() for leaf in _flat(v, f"{prefix}.{k}" if prefix else str(k))]
    return [(prefix, node)]


def check(cfg: DictConfig | dict[str, Any]) -> None:
    """Every leaf declared (by schema.yaml or the algorithm's algo.declare) and within its declaration, then the
    run's memory estimate within this machine's."""
    doc = to_dict(cfg) if isinstance(cfg, DictConfig) else cfg
    decls = declarations() + plugin_declarations(doc)
    for key, value in leaves(doc, "", decls):
        below = sorted({d.key.split(".")[key.count(".") + 1] for d in decls if d.key.startswith(key + ".")})
        require(declaration(key, decls) is not None or not below, key, value, "must be a mapping of its keys ("
                + ", ".join(below) + ")")
        d = declaration(key, decls)
        require(d is not None, key, value, f"no lyapnav stage reads this key ({SCHEMA.name} declares every one "
                "that a stage reads)")
        require(d.ok(value), key, value, d.allowed)
    check_memory(doc)


# --- files: what a stage reads back (files.yaml) -------------------------------------------------------------------

FILES = Path(__file__).with_name("files.yaml")


@cache
def file_declarations(name: str) -> tuple[Decl, ...]:
    """files.yaml's fields of the file `name` (eval.json, run.json, episodes.csv, seeds.csv)."""
    return tuple(parse(k, v) for k, v in yaml.safe_load(FILES.read_text())[name].items())


def _required(doc: dict[str, Any], parts: list[str], decl: Decl, found: str = "") -> list[str]:
    """The concrete fields `decl` asks of `doc` that it lacks (`*` over the names there; a mapping on the way may
    be missing only where the declaration may be null, as every field below run.json's `finished` may)."""
    if not parts:
        return []
    head, rest = parts[0], parts[1:]
    names = list(doc) if head == "*" else [head]
    missing = []
    for n in names:
        at = f"{found}.{n}" if found else n
        if n not in doc or (rest and not isinstance(doc[n], dict)):
            missing += [] if decl.nullable or (rest and n in doc) else [at]  # a non-mapping: its leaf check refuses it
        elif rest:
            missing += _required(doc[n], rest, decl, at)
    return missing


def _file_leaves(node: Any, parts: tuple[str, ...], decls: tuple[Decl, ...]) -> list[tuple[tuple[str, ...], Any]]:
    if isinstance(node, dict) and (not parts or _has_children(parts, decls)):
        return [leaf for k, v in node.items() for leaf in _file_leaves(v, (*parts, str(k)), decls)]
    return [(parts, node)]


def check_file(name: str, doc: Any, key: str, value: Any, where: Path | str, remedy: str) -> dict[str, Any]:
    """`doc` (the file `name` read back from `where`, through the config key `key` = `value`) against files.yaml:
    a mapping, every field declared and within its declaration, none missing. Returns doc; raises ConfigError
    "<key> = <value> is invalid: <where> ...; <remedy>." at the first field that is not."""
    decls = file_declarations(name)
    require(isinstance(doc, dict), key, str(value), f"{where} is not the JSON object lyapnav writes as {name} "
            f"(a {type(doc).__name__}); {remedy}")
    for parts, v in _file_leaves(doc, (), decls):
        field = ".".join(parts)
        d = next((c for c in decls if c.matches(parts)), None)
        require(d is not None or not _has_children(parts, decls), key, str(value),
                f"{where} has {field} = {v!r}, which must be a mapping of its fields; {remedy}")
        require(d is not None, key, str(value), f"{where} has a field {field!r} that no {name} lyapnav writes "
                f"has ({FILES.name} declares them); {remedy}")
        require(d.ok(v), key, str(value), f"{where} has {field} = {v!r}, which {d.allowed}; {remedy}")
    for d in decls:
        missing = _required(doc, d.key.split("."), d)
        require(not missing, key, str(value), f"{where} lacks the field {missing[:1][0] if missing else ''} "
                f"({d.allowed.removeprefix('must be ')}); {remedy}")
    return doc


def _cell(kind: str, text: str) -> Any:
    """A CSV cell as its declared type (int or float by Python's own parse, else the text): an int column's "1.5"
    stays text, so its check refuses it."""
    try:
        return {"int": int, "float": float}.get(kind, str)(text)
    except ValueError:
        return text


def check_row(name: str, row: dict[str | None, Any], key: str, value: Any, where: str, remedy: str) -> dict[str, Any]:
    """One csv.DictReader row of the file `name` (read from `where`, e.g. "<path>:<line>") as its declared types,
    after checking it: every column declared, none missing or extra (a row cut short or too long), every cell
    within its declaration; an empty cell, or a column the file lacks, is null where the column may be. Raises
    ConfigError as check_file."""
    decls = {d.key: d for d in file_declarations(name)}
    require(None not in row and None not in row.values(), key, str(value), f"{where} has a row with "
            f"{'more' if None in row else 'fewer'} fields than its header (a damaged or cut file); {remedy}")
    out: dict[str, Any] = {}
    for column, text in row.items():
        d = decls.get(column)
        require(d is not None, key, str(value), f"{where} has a column {column!r} that no {name} lyapnav writes has "
                f"({FILES.name} declares them); {remedy}")
        out[column] = None if text == "" and d.nullable else _cell(d.type, text)
        require(d.ok(out[column]), key, str(value), f"{where} has {column} = {text!r}, which {d.allowed}; {remedy}")
    missing = [c for c, d in decls.items() if c not in out and not d.nullable]
    require(not missing, key, str(value), f"{where} lacks the column {missing[:1][0] if missing else ''}; {remedy}")
    return {**{c: None for c in decls}, **out}  # a column the file may lack reads as null


# --- memory: the resource keys' product, not only each key's bound -----------------------------------------------

FLOAT = 4
"""Bytes of one float32: the unit of every buffer below."""


def estimate(doc: dict[str, Any]) -> dict[str, int]:
    """Bytes the largest buffers of a run take, per the key that sizes each: the rollout storage (num_envs x
    num_steps_per_env transitions), the replay buffer (buffer_size transitions) and the batched ray caster's
    scratch (a few float32 arrays of num_envs x beams x obstacles). A transition holds the observation twice (obs and
    the critic's) and about 8 floats more (action, reward, done, value, log-prob). An estimate within a small factor
    of what torch allocates: its use is refusing a run that cannot fit before it starts, not sizing one."""
    env, algo, train = doc.get("env", {}), doc.get("algo", {}), doc.get("train", {})
    beams = int(env.get("lidar", {}).get("beams", 24))
    obs = beams + 2 + (2 if env.get("observation", {}).get("obstacle_info") else 0)
    transition = (2 * obs + 8) * FLOAT
    n_envs = int(train.get("num_envs", 1))
    out = {"train.num_envs": n_envs * int(algo.get("num_steps_per_env") or 1) * transition}
    buffer = algo.get("algorithm", {}).get("buffer_size")
    if buffer:
        out["algo.algorithm.buffer_size"] = int(buffer) * transition
    out["env.lidar.beams"] = 8 * n_envs * beams * _obstacles(env) * FLOAT
    return out


def _obstacles(env: dict[str, Any]) -> int:
    """The most obstacles a world of this config holds, its four walls included."""
    obstacles = env.get("obstacles", {})
    count = len(obstacles.get("positions") or []) + len(obstacles.get("shapes") or [])
    layout = env.get("layout", {})
    drawn = sum(int(max((layout.get(kind, {}) or {}).get("count") or [0])) for kind in ("circles", "boxes")) \
        if layout.get("randomize") else 0  # a random layout draws up to its counts' upper ends
    return count + drawn + 4


def machine_memory() -> int:
    """This machine's physical memory in bytes (what no run may estimate above)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(doc: dict[str, Any], limit: int | None = None) -> None:
    """Refuse a run whose estimate exceeds `limit` (this machine's memory), naming the key that sizes most of it."""
    parts = estimate(doc)
    limit = machine_memory() if limit is None else limit
    total = sum(parts.values())
    if total > limit:
        key = max(parts, key=parts.get)
        value = _get(doc, key)
        raise ConfigError(f"{key} = {value!r} is invalid: the run would need about {total / 2**30:.1f} GiB "
                          f"({key} alone {parts[key] / 2**30:.1f} GiB), more than this machine's "
                          f"{limit / 2**30:.1f} GiB; make it smaller.")


def _get(doc: dict[str, Any], key: str) -> Any:
    for part in key.split("."):
        doc = doc.get(part, {}) if isinstance(doc, dict) else {}
    return doc


def table() -> str:
    """The declared keys as the README's markdown table: key, what it may be."""
    rows = [f"| `{d.key}` | {d.allowed.removeprefix('must be ')} |" for d in declarations()]
    return "\n".join(["| key | may be |", "|---|---|", *rows])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", action="store_true", help="print the README's table of declared keys")
    args = ap.parse_args(argv)
    if args.table:
        print(table())


if __name__ == "__main__":
    main(sys.argv[1:])
