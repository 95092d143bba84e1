"""What every stage's __main__ shares: the only place where errors become exit codes.

`stage_main(run)` is every stage's ``__main__``: Hydra composes conf/ with the command line's overrides and
`run_stage(run, cfg)` calls the stage, turning its typed errors (pipeline.errors.EXIT_CODES: ConfigError 2,
NaNError 3) into one line on stderr and that exit status. `hydra_main` does the same for a config that cannot be
composed (an unknown group choice, a YAML syntax error in conf/), which Hydra would report in many lines with
exit status 1.
"""

from __future__ import annotations

import io
import json
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from envs.config import to_dict
from pipeline.errors import EXIT_CODES, ConfigError
from pipeline.uri import (
    STAND_INS_ENV,
    is_uri,
    redacted,
    redacted_config,
    remember,
    remembering,
    reveal,
    scrub,
    stand_in,
    uri_leaves,
)


def fail(err: BaseException, code: int) -> None:
    """Print `err` as one line `error: ...` on stderr (known URIs redacted) and exit with `code`."""
    print(f"error: {scrub(' '.join(str(err).split()))}", file=sys.stderr)
    sys.exit(code)


def run_stage(run: Callable[[DictConfig], dict[str, Any]], cfg: DictConfig) -> dict[str, Any]:
    """Call `run(cfg)`; print its result as JSON (URIs redacted), or a typed error as one line on stderr and exit."""
    with remembering(*config_uris(cfg)):  # a library's message that quotes one back is scrubbed
        try:
            result = run(cfg)
        except tuple(EXIT_CODES) as err:
            fail(err, next(code for kind, code in EXIT_CODES.items() if isinstance(err, kind)))
    print(json.dumps(redacted_config(result)))
    return result


def config_uris(cfg: DictConfig) -> list[str]:
    """The config's URI-valued leaves (none where an interpolation does not resolve: the stage itself says so)."""
    from omegaconf.errors import OmegaConfBaseException

    if cfg is None:  # a command that composes its configs itself (pipeline.report.recount)
        return []
    try:
        return uri_leaves(to_dict(cfg))
    except OmegaConfBaseException:
        return []


def composition_error(err: BaseException) -> ConfigError:
    """One sentence for an error Hydra raised while composing conf/ with the command line's overrides."""
    from hydra.errors import MissingConfigException

    text = " ".join(str(err).split())
    if isinstance(err, MissingConfigException) and err.missing_cfg_file:
        group, _, name = err.missing_cfg_file.rpartition("/")
        if group and err.options:
            return ConfigError(f"{group} = {name!r} is invalid: must be one of {', '.join(sorted(err.options))}.")
        return ConfigError(f"config {err.missing_cfg_file!r} is invalid: conf/ has no such file.")
    from yaml import YAMLError

    cause = err if isinstance(err, YAMLError) else err.__cause__ or err.__context__
    if isinstance(cause, YAMLError):
        mark = getattr(cause, "problem_mark", None)
        where = f" ({mark.name}, line {mark.line + 1})" if mark is not None else ""
        problem = getattr(cause, "problem", None) or type(cause).__name__
        return ConfigError(f"conf/ is invalid: a YAML file has a syntax error{where}: {problem}.")
    unknown = re.search(r"Could not override '([^']+)'", text)
    if unknown:
        return ConfigError(f"{unknown.group(1)} is invalid: the config has no such key (check its spelling, or "
                           f"add a new key with +{unknown.group(1)}=<value>).")
    first = re.split(r"(?<=\.)\s", text, maxsplit=1)[0].rstrip(".")
    return ConfigError(f"the command line is invalid: conf/ cannot be composed with it ({first[:300]}).")


class ScrubbedStream(io.TextIOBase):
    """A text stream that writes through `scrub`: a library's line quoting a URI this process knows shows its
    redaction (Hydra's own lines hold the redaction already: see `hide_uris`)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        self.stream.write(scrub(text))
        return len(text)

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return self.stream.isatty()

    def fileno(self) -> int:
        return self.stream.fileno()


def hide_uris(args: list[str]) -> list[str]:
    """The command line's overrides with each URI value that holds a secret replaced by its stand-in (its
    redaction, pipeline.uri.stand_in): Hydra never holds the real URI, so what it prints and writes (a job's
    overrides and override_dirname, .hydra/, a sweep's multirun.yaml, its launcher's lines) cannot show it.
    Each job's config gets the real URIs back from `reveal` before its stage runs.

    Overrides are parsed by Hydra's own grammar; one it cannot parse is left for Hydra to refuse (its value, if a
    URI, is remembered, so that the error shows its redaction).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep, Override, Quote, QuotedString
    from hydra.errors import HydraException

    def swap(value: Any) -> Any:
        text = value.text if isinstance(value, QuotedString) else value
        if isinstance(text, str) and is_uri(text) and redacted(text) != text:
            return QuotedString(text=stand_in(text), quote=Quote.single)
        if isinstance(value, list):
            return [swap(v) for v in value]
        if isinstance(value, dict):
            return {k: swap(v) for k, v in value.items()}
        return value

    parser, out = OverridesParser.create(), []
    for arg in args:
        if arg.startswith("-") or "=" not in arg:
            out.append(arg)
            continue
        try:
            override = parser.parse_override(arg)
        except HydraException:
            remember(arg.partition("=")[2].strip("'\""))
            out.append(arg)
            continue
        value, text = override._value, Override._get_value_element_as_str
        if isinstance(value, ChoiceSweep):
            items = [swap(v) for v in value.list]
            new = ",".join(text(v) for v in items) if value.simple_form else f"choice({','.join(map(text, items))})"
            changed = items != value.list
        elif override.is_sweep_override():
            new, changed = "", False  # a range, an interval or a glob: numbers and group names
        else:
            new = text(swap(value))
            changed = new != text(value)
        out.append(f"{override.get_key_element()}={new}" if changed else arg)
    return out


def expand_aliases(args: list[str], aliases: dict[str, str]) -> list[str]:
    """A stage's command line with its short keys written out: ``replay=<bag>`` -> ``drive.replay=<bag>`` for
    aliases {"replay": "drive.replay"} (Hydra's prefixes ~, + and ++ kept); every other argument as it was."""
    out = []
    for arg in args:
        m = re.fullmatch(r"(\+\+|\+|~)?([\w.]+)(=.*)?", arg, flags=re.S)
        # key=value, +key=, ++key= or ~key[=value] is an override; a bare word is a flag's value (--config-name x)
        if m and m[2] in aliases and (m[3] or m[1] == "~"):
            arg = f"{m[1] or ''}{aliases[m[2]]}{m[3] or ''}"
        out.append(arg)
    return out


def checked(cfg: DictConfig) -> DictConfig:
    """`cfg` once every leaf is declared and within its declaration (envs/schema.yaml): what every stage's command
    line does before the stage reads a key, so it writes nothing on a bad one."""
    from envs import schema

    schema.check(cfg)
    return cfg


def stage_main(run: Callable[[DictConfig], dict[str, Any]], aliases: dict[str, str] | None = None) -> None:
    """A stage's command line, ``python -m pipeline.<stage> [overrides]``: conf/config.yaml composed by Hydra with
    the overrides (a short key of `aliases` standing for its full key), then `run_stage(run, cfg)`, under
    `hydra_main`."""
    import hydra

    from envs.config import CONF_DIR

    if aliases:
        sys.argv[1:] = expand_aliases(sys.argv[1:], aliases)

    def main(cfg: DictConfig) -> None:
        reveal(cfg)  # the real URIs in place of the stand-ins Hydra held
        run_stage(lambda c: run(checked(c)), cfg)

    # Hydra names the job after the task function's module: the stage's, as a @hydra.main written there would
    main.__module__ = run.__module__
    hydra_main(hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(main))


def _hydras_own(err: BaseException) -> bool:
    """Whether Hydra itself raised `err` (its innermost frame is in the hydra package), not the stage it ran."""
    import hydra

    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and Path(tb.tb_frame.f_code.co_filename).is_relative_to(Path(hydra.__file__).parent)


def hydra_main(main: Callable[[], None]) -> None:
    """Run a stage's @hydra.main function; a config that cannot be composed is one sentence and exit 2.

    Hydra gets the command line with its URIs' stand-ins (`hide_uris`); stdout and stderr pass through `scrub`.
    """
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException
    from yaml import YAMLError

    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing its many-line report
    streams, argv = (sys.stdout, sys.stderr), sys.argv
    inherited = os.environ.get(STAND_INS_ENV)  # one command line's stand-ins: none left for the next in-process
    sys.stdout, sys.stderr = ScrubbedStream(streams[0]), ScrubbedStream(streams[1])
    with remembering():  # the command line's URIs, for the errors below too
        try:
            sys.argv = [argv[0], *hide_uris(argv[1:])]
            main()
        except ConfigError as err:
            fail(err, EXIT_CODES[ConfigError])
        except (HydraException, OmegaConfBaseException, YAMLError) as err:
            fail(composition_error(err), EXIT_CODES[ConfigError])
        except ValueError as err:
            if not _hydras_own(err):  # a stage's ValueError is its own bug: its traceback stays
                raise
            # Hydra refuses its own flags this way (-m with --cfg job: "Only one of --run, --multirun, ...")
            fail(ConfigError(f"the command line's flags {' '.join(a for a in argv[1:] if a.startswith('-'))!r} are "
                             f"invalid: {' '.join(str(err).split()).rstrip('.')}."), EXIT_CODES[ConfigError])
        finally:
            sys.stdout, sys.stderr = streams
            sys.argv = argv
            if inherited is None:
                os.environ.pop(STAND_INS_ENV, None)
            else:
                os.environ[STAND_INS_ENV] = inherited
