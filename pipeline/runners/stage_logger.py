"""One logging path for both runners: rsl_rl's Logger seam, writing through the LogWriter ``cfg["logger"]`` names.

Both runners call ``logger.process_env_step(...)`` after every env step and ``logger.log(...)`` after every
update (the on-policy one) or chunk (the off-policy one), as rsl_rl's own runner does. What reaches the writer, per
iteration:

- ``Loss/<name>`` (the update's losses; the off-policy runner's mean over the updates since the last log),
  ``Loss/learning_rate``, ``Perf/total_fps``, ``Perf/collection_time``, ``Perf/learning_time`` and, where the
  policy has one, ``Policy/mean_std``: rsl_rl's names;
- every key of the env's ``extras["log"]`` (``reward/<term>``: each reward term's mean per env step), averaged
  over the steps since the last log.

A resumed run's history is the unkilled run's: every scalar of an iteration is also kept in ``window`` until the
stage's next checkpoint holds it (the stage then clears it), so a kill before the writer flushed loses nothing (the
stage re-logs the checkpoint's window on resume); and a scalar at a step the MLflow run already has
(``logged_through``, set on resume) is not written again when the resumed runner redoes that iteration.

Episode totals are not counted here: the env counts them (``extras["episode"]``, the finished episodes only)
and the stage's EpisodeRecorder records them, once, into episodes.csv and the per-episode MLflow metrics.
"""

from __future__ import annotations

from typing import Any

import torch
from rsl_rl.utils.logger import Logger
from rsl_rl.utils.utils import resolve_class

from pipeline.tracking import metric_name


class StageLogger(Logger):
    """rsl_rl's Logger as the train stage drives it: one writer per training, quiet, no episode counting."""

    def __init__(self, cfg: dict, num_envs: int, device: str | torch.device, log_dir: str | None = None) -> None:
        super().__init__(log_dir=log_dir, cfg=cfg, env_cfg={}, num_envs=num_envs, is_distributed=False,
                         gpu_world_size=1, gpu_global_rank=0, device=str(device))
        self.losses: dict[str, float] = {}
        """The last update's losses (empty before the first): what the stage checks for NaN."""
        self.sink: Any = None
        """The LogWriter, made from cfg["logger"] once the stage names one (`log_into`); it lives for the whole
        training. rsl_rl's ``writer`` stays None: the Logger's own writer setup (a run-dir layout and a git diff
        file) is never used, and the stage checkpoints itself (checkpoint.pt, atomic, weights only)."""
        self._sums: dict[str, torch.Tensor] = {}
        self._steps = 0
        self.window: list[tuple[str, float, int]] = []
        """(name, value, step) of every scalar logged since the stage's last checkpoint (which then holds them)."""
        self.logged_through: dict[str, int] = {}
        """The last step of each metric (by its MLflow name) the run already holds: not written again."""

    def _scalar(self, tag: str, value: float, it: int) -> None:
        self.window.append((tag, value, it))
        if it > self.logged_through.get(metric_name(tag), -1):
            self.sink.add_scalar(tag, value, it)

    def log_into(self, logger_cfg: dict[str, Any]) -> None:
        """Log through ``resolve_class(logger_cfg)`` (``{"class_name": "module:Writer", **kwargs}``) from now on."""
        self.close()
        self.cfg["logger"] = logger_cfg
        writer_class, kwargs = resolve_class(logger_cfg)
        self.sink = writer_class(log_dir=self.log_dir, **kwargs)

    def process_env_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict,
                         intrinsic_rewards: torch.Tensor | None = None) -> None:
        """Add the step's ``extras["log"]`` (tensors stay on the device: no sync per step)."""
        if self.sink is None or "log" not in extras:
            return
        for key, value in extras["log"].items():
            value = torch.as_tensor(value, dtype=torch.float32).mean()
            self._sums[key] = self._sums[key] + value if key in self._sums else value
        self._steps += 1

    def log(self, it: int, loss_dict: dict[str, Any], learning_rate: float, collect_time: float,
            learn_time: float, action_std: torch.Tensor | None = None, steps: int | None = None,
            **_: Any) -> None:
        """Write one iteration: losses, learning rate, throughput, action std and the averaged ``extras["log"]``.

        Args:
            steps: Env steps collected in this iteration (default: rsl_rl's num_steps_per_env x num_envs).
            _: rsl_rl's other arguments (start_it, total_it, rnd_weight), not logged.
        """
        self.losses = {k: float(v) for k, v in loss_dict.items()}
        if self.sink is None:
            return
        for key, value in self.losses.items():
            self._scalar(f"Loss/{key}", value, it)
        self._scalar("Loss/learning_rate", float(learning_rate), it)
        if action_std is not None:
            self._scalar("Policy/mean_std", float(action_std.detach().mean()), it)
        steps = steps if steps is not None else int(self.cfg["num_steps_per_env"]) * self.num_envs
        self._scalar("Perf/total_fps", steps / max(collect_time + learn_time, 1e-9), it)
        self._scalar("Perf/collection_time", collect_time, it)
        self._scalar("Perf/learning_time", learn_time, it)
        for key, total in self._sums.items():
            self._scalar(key, float(total) / self._steps, it)
        self._sums, self._steps = {}, 0

    def flush(self) -> None:
        """Write what the writer buffers (the stage calls it with each checkpoint)."""
        flush = getattr(self.sink, "flush", None)
        if flush is not None:
            flush()

    def close(self) -> None:
        """Flush and end the writer (the stage calls it when training ends, in any state)."""
        if self.sink is not None:
            self.flush()
            # rsl_rl's LogWriters stop(); tensorboard's SummaryWriter (cfg["logger"] = "tensorboard") close()s
            end = getattr(self.sink, "stop", None) or getattr(self.sink, "close", None)
            if end is not None:
                end()
            self.sink = None
