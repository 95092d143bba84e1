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
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pipeline.errors import EXIT_CODES, ConfigError
from pipeline.tracking import mask_uri, masked


def fail(err: BaseException, code: int) -> None:
    """Print `err` as one line `error: ...` on stderr (credentials masked) and exit with `code`."""
    print(f"error: {mask_uri(' '.join(str(err).split()))}", file=sys.stderr)
    sys.exit(code)


def run_stage(run: Callable[[DictConfig], dict[str, Any]], cfg: DictConfig) -> dict[str, Any]:
    """Call `run(cfg)`; print its result as JSON, or a typed error as one line on stderr and exit."""
    try:
        result = run(cfg)
    except tuple(EXIT_CODES) as err:
        fail(err, next(code for kind, code in EXIT_CODES.items() if isinstance(err, kind)))
    print(json.dumps(masked(result)))
    return result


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


class MaskedStream(io.TextIOBase):
    """A text stream that writes through `mask_uri`: what Hydra prints (a sweep's overrides, `--cfg job`, "Error
    executing job with overrides: [...]") shows no credential, whatever the command line held."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        self.stream.write(mask_uri(text))
        return len(text)

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return self.stream.isatty()

    def fileno(self) -> int:
        return self.stream.fileno()


class MaskSweepConfig(Callback):
    """Hydra callback (conf/config.yaml, hydra.callbacks): a sweep's multirun.yaml, which Hydra writes with the
    command line's overrides before its first job, is rewritten through `mask_uri` as that job starts."""

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra.core.hydra_config import HydraConfig

        hydra_cfg = HydraConfig.get()
        if str(hydra_cfg.mode) != "RunMode.MULTIRUN":
            return
        path = os.path.join(str(hydra_cfg.sweep.dir), "multirun.yaml")
        try:
            text = open(path).read()
        except OSError:
            return
        masked_text = mask_uri(text)
        if masked_text != text:
            with open(path, "w") as fh:
                fh.write(masked_text)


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


def stage_main(run: Callable[[DictConfig], dict[str, Any]], aliases: dict[str, str] | None = None) -> None:
    """A stage's command line, ``python -m pipeline.<stage> [overrides]``: conf/config.yaml composed by Hydra with
    the overrides (a short key of `aliases` standing for its full key), then `run_stage(run, cfg)`, under
    `hydra_main`."""
    import hydra

    from envs.config import CONF_DIR

    if aliases:
        sys.argv[1:] = expand_aliases(sys.argv[1:], aliases)

    def main(cfg: DictConfig) -> None:
        run_stage(run, cfg)

    # Hydra names the job after the task function's module: the stage's, as a @hydra.main written there would
    main.__module__ = run.__module__
    hydra_main(hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(main))


def hydra_main(main: Callable[[], None]) -> None:
    """Run a stage's @hydra.main function; a config that cannot be composed is one sentence and exit 2.

    stdout and stderr pass through `mask_uri` meanwhile: Hydra's own output included, no credential is printed.
    """
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException
    from yaml import YAMLError

    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing its many-line report
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = MaskedStream(streams[0]), MaskedStream(streams[1])
    try:
        main()
    except (HydraException, OmegaConfBaseException, YAMLError) as err:
        fail(composition_error(err), EXIT_CODES[ConfigError])
    finally:
        sys.stdout, sys.stderr = streams
