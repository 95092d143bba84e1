"""Stage evaluate: a trained policy, deterministic, on the pybullet engine, in single-goal episodes.

    python -m pipeline.evaluate algo=ppo shaping=lyapunov seed=0 [evaluate.run_dir=<a train run dir>]
    python -m pipeline.evaluate evaluate.model_uri=models:/lyapnav-ppo-lyapunov/latest

Each start mode of evaluate.starts (origin: the ROBOTIS spawn; random: random free poses) runs
evaluate.episodes episodes drawn from its seed_offset + seed, a range training never uses (training seeds
are small integers). Writes eval.json ({"starts": {<mode>: {successes, collisions, timeouts, episodes, success_rate,
collision_rate, timeout_rate, spl, ...}}}: the outcome counts and their rates k / n, pipeline.outcomes) and
trajectories_<mode>.png into evaluate.out_dir (default <artifacts_dir>/eval/<experiment>/<algo>-<shaping>/s<seed>:
beside the train run, never inside it, because the run dir is the train stage's DVC output) and logs
eval/<mode>/* and the files into the run's MLflow run. Where a mode has failed episodes (collision or
timeout), failures_<mode>.png draws the first evaluate.trajectories of them; every drawn failure is marked
where it ended.

evaluate.worlds adds worlds the policy was not trained in: conf/env names (turtlebot3_stage3, ...) or `heldout`
(the train world's random layouts, drawn from the held-out seed stream). Each is evaluated from every start mode,
as the start mode `<start>.<world>` in eval.json, trajectories_<start>.<world>.png and eval/<start>.<world>/* in
MLflow; the report reads them as more groups and writes its generalisation table from them.

With evaluate.model_uri, the policy is that MLflow model (pipeline.models) instead, the default out dir is
<artifacts_dir>/eval/<experiment>/models/<uri as a name>, and the figures go into a new MLflow run
eval-<uri as a name>, a child of the run that logged the model.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.lines as mlines  # noqa: E402
import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from omegaconf import DictConfig, ListConfig, OmegaConf  # noqa: E402

import envs  # noqa: E402
from envs.config import CONF_DIR, load_group_file, choose, is_int, is_real, require  # noqa: E402
from envs.geometry import draw as draw_shapes  # noqa: E402
from pipeline.cli import stage_main  # noqa: E402
from pipeline.errors import NaNError  # noqa: E402
from pipeline.lock import one_writer  # noqa: E402
from pipeline.paths import check_writable, confine, eval_dir, model_slug  # noqa: E402
from pipeline.models import load_policy_model  # noqa: E402
from pipeline.outcomes import EPISODES, OUTCOMES, rates  # noqa: E402
from pipeline.policy_io import load_policy  # noqa: E402
from pipeline.resume import read_run  # noqa: E402
from pipeline.tracking import Tracker, check_uri, sqlite_path  # noqa: E402
from pipeline.uri import redacted  # noqa: E402


def draw_episodes(env_cfg: DictConfig, episodes: int, seed: int, backend: str = "pybullet",
                  random_start: bool = False) -> tuple[envs.NavVecEnv, torch.Tensor, torch.Tensor]:
    """The env of `episodes` single-goal episodes and their start poses [episodes, 3] and goals [episodes, 2], drawn
    from `seed` as `rollout` runs them (the ROS 2 engine, pipeline/ros/engine.py, runs the same ones)."""
    overrides = {"goal": {"on_reach": "end"}, "robot": {"randomize_spawn": bool(random_start)}}
    env = envs.make(OmegaConf.merge(env_cfg, overrides), episodes, backend=backend, seed=seed)
    env.reset()  # the start poses: the spawn, or random free poses drawn from this evaluation's seed
    # origin: no previous goal to keep away from (uniform over the grid); random: keep away from the start
    previous = env.pose[:, :2].clone() if random_start else torch.full_like(env.goal, math.inf)
    return env, env.pose.clone(), env.sample_goals(previous)


def rollout(
    policy: torch.nn.Module,
    env_cfg: DictConfig,
    episodes: int,
    seed: int,
    backend: str = "pybullet",
    random_start: bool = False,
):
    """Run `episodes` single-goal episodes at once (one per env) with the deterministic `policy`.

    `random_start=False` starts every episode at the ROBOTIS spawn (the origin) with a goal uniform over
    ROBOTIS's goal grid; `random_start=True` starts at a uniform free pose (position at least
    env.robot.spawn_clearance from every obstacle and wall, uniform yaw) with a goal from the grid that
    ROBOTIS's respawn rule keeps away from the start (not within |dx| < 1 and |dy| < 1 m).

    Returns per-episode tensors: success, collision, timeout, steps, path length, straight-line
    distance start -> goal, return; and the [T, episodes, 2] paths.
    """
    env, starts, goals = draw_episodes(env_cfg, episodes, seed, backend, random_start)
    obs = env.reset_to(starts, goals)["policy"]
    start = env.pose[:, :2].clone()
    # random layouts (env.layout): each episode's own obstacles, for its trajectory plot
    layouts = [env.layout.shapes(i) for i in range(episodes)] if env.layout is not None else None
    d_start = torch.hypot(*(goals - start).T)
    alive = torch.ones(episodes, dtype=torch.bool)
    result = {k: torch.zeros(episodes) for k in (*OUTCOMES, "steps", "path", "return")}
    paths, pos = [start.clone()], start.clone()
    with torch.inference_mode():
        while bool(alive.any()):
            obs_td, rewards, dones, extras = env.step(policy(obs))
            obs = obs_td["policy"]
            # where each robot got to this step (before an auto-reset moved it back to the spawn)
            reached_pos = extras["terminal_pose"][:, :2]
            result["path"] += torch.where(alive, torch.hypot(*(reached_pos - pos).T), 0.0)
            ended = alive & dones
            if bool(ended.any()):
                _record(result, extras["episode"], ended, dones)
            pos = torch.where(alive[:, None], reached_pos, pos)
            alive &= ~dones
            paths.append(pos.clone())
    if hasattr(env, "close"):
        env.close()
    result["d_start"] = d_start
    result["goals"] = goals
    result["layouts"] = layouts
    return result, torch.stack(paths)


def _record(result: dict[str, torch.Tensor], episode: dict[str, torch.Tensor], ended: torch.Tensor,
            dones: torch.Tensor) -> None:
    """The episodes that end for the first time (`ended`, of all `dones`) from the env's one count of episode
    totals, extras["episode"] (its rows follow dones.nonzero()): outcome, steps and return.

    A single-goal episode ends at its goal, in a collision (a collision on the goal step counts as the goal, as
    the env's reward does) or at the timeout (neither: the env ends an episode for nothing else)."""
    first = ended[dones]  # which of the rows are first ends (an env that ended before has auto-reset since)
    idx = ended.nonzero().squeeze(1)
    goal = episode["goals"][first] > 0
    collided = (episode["collision"][first] > 0) & ~goal
    for k, hit in (("success", goal), ("collision", collided), ("timeout", ~goal & ~collided)):
        result[k][idx] = hit.float()
    result["steps"][idx] = episode["length"][first]
    result["return"][idx] = episode["return"][first]


def metrics(r: dict[str, torch.Tensor], dt: float, reach: float) -> dict[str, float | int]:
    """Outcome counts and their exact rates (pipeline.outcomes), SPL, time to goal and return statistics over the
    episodes, each a float64 mean (never a float32 one)."""
    counts = {count: int(r[k].sum()) for k, (count, _) in OUTCOMES.items()}
    counts[EPISODES] = len(r["success"])
    s = r["success"].double()
    # SPL (Anderson et al. 2018): mean of S_i * l_i / max(p_i, l_i); l_i is the straight line from the start
    # to the goal's reach circle, a lower bound of the shortest path, so this SPL is if anything strict
    shortest = (r["d_start"].double() - reach).clamp_min(1e-6)
    spl = s * shortest / torch.maximum(r["path"].double(), shortest)
    steps_to_goal = r["steps"][s > 0].long()
    returns = r["return"].double()
    return {
        **{f"eval/{k}": v for k, v in rates(counts).items()},
        "eval/spl": float(spl.mean()),
        # whole steps times the control step: sum(steps) * dt / successes
        "eval/time_to_goal_s": int(steps_to_goal.sum()) * dt / len(steps_to_goal) if len(steps_to_goal) else math.nan,
        "eval/return_mean": float(returns.mean()),
        "eval/return_min": float(returns.min()),
        "eval/return_max": float(returns.max()),
        **{f"eval/{k}": v for k, v in counts.items()},
    }


BACKENDS = ("pybullet", "batched")


@dataclass
class Target:
    """What an evaluation runs and where its figures go in MLflow."""

    policy: Callable[[torch.Tensor], torch.Tensor]
    """obs [N, num_obs] -> actions [N, 2], deterministic."""
    source: str
    """The train run dir, or the model URI (redacted)."""
    run_id: str | None
    """The train run that gets eval/<mode>/* (run_dir), or the run that logged the model (model_uri)."""
    is_model: bool


def start_modes(cfg: DictConfig) -> dict[str, dict[str, Any]]:
    """evaluate.starts checked: {name: {random_start: bool, seed_offset: int}}, at least one."""
    starts = cfg.evaluate.starts
    require(isinstance(starts, DictConfig) and len(starts) > 0, "evaluate.starts",
            OmegaConf.to_container(starts) if isinstance(starts, DictConfig) else starts,
            "must map start-mode names to {random_start: true|false, seed_offset: <integer>}")
    out = {}
    for name, s in starts.items():
        key = f"evaluate.starts.{name}"
        require(isinstance(s, DictConfig) and set(s) == {"random_start", "seed_offset"}, key,
                OmegaConf.to_container(s) if isinstance(s, DictConfig) else s,
                "must be {random_start: true|false, seed_offset: <integer>}")
        require(isinstance(s.random_start, bool), f"{key}.random_start", s.random_start, "must be true or false")
        require(is_int(s.seed_offset) and s.seed_offset >= 1000,
                f"{key}.seed_offset", s.seed_offset, "must be an integer >= 1000 (clear of training seeds)")
        out[str(name)] = {"random_start": bool(s.random_start), "seed_offset": int(s.seed_offset)}
    return out


HELDOUT = "heldout"
"""The train world's random layouts from the held-out seed stream (env.layout.stream), never trained on."""


def world_cfg(cfg: DictConfig, name: str) -> DictConfig:
    """The env config of an evaluation world: conf/env/<name>.yaml with the train config's reward, or `heldout`."""
    if name == HELDOUT:
        require(bool(OmegaConf.select(cfg, "env.layout.randomize")), "evaluate.worlds", name,
                "heldout needs a train world with random layouts (env.layout.randomize=true): its held-out stream "
                "is what it evaluates")
        return OmegaConf.merge(cfg.env, {"name": f"{cfg.env.name}-heldout", "layout": {"stream": HELDOUT}})
    names = sorted(p.stem for p in (CONF_DIR / "env").glob("*.yaml"))
    require(name in names, "evaluate.worlds", name, f"must be {HELDOUT} or one of " + ", ".join(names))
    env = load_group_file("env", name)
    env.reward = cfg.env.reward
    return env


def _worlds(cfg: DictConfig) -> dict[str, DictConfig]:
    """evaluate.worlds checked: {name: env config}; each gives the policy observations of the size it takes."""
    listed = cfg.evaluate.get("worlds") or []
    require(isinstance(listed, list | ListConfig) and all(isinstance(w, str) for w in listed), "evaluate.worlds",
            OmegaConf.to_container(listed) if isinstance(listed, ListConfig) else listed,
            f"must be a list of world names (conf/env/ names or {HELDOUT})")
    out = {}
    for name in listed:
        env = world_cfg(cfg, str(name))
        envs.World.from_cfg(env)  # its own checks, one sentence each
        size, own = envs.observation_size(env), envs.observation_size(cfg.env)
        require(size == own, "evaluate.worlds", name, f"its observations have {size} values, the policy takes {own}")
        out[str(name)] = env
    return out


def _target(cfg: DictConfig, run_dir: Path) -> Target:
    """The policy: evaluate.model_uri's MLflow model, or run_dir's policy.pt (both loaded here, to check them)."""
    e = cfg.evaluate
    if e.get("model_uri"):
        model = load_policy_model(cfg.tracking.uri, e.model_uri, envs.observation_size(cfg.env))
        return Target(model, redacted(e.model_uri), model.run_id, True)
    require(
        (run_dir / "policy.pt").is_file(),
        "evaluate.run_dir",
        str(run_dir),
        "it holds no trained policy (policy.pt); train it first with python -m pipeline.train "
        f"algo={cfg.algo.name} shaping={cfg.shaping.name} seed={cfg.seed}, or name a finished train run dir",
    )
    return Target(load_policy(run_dir / "policy.pt"), str(run_dir), _run_id(run_dir), False)


def _run_id(run_dir: Path) -> str | None:
    """The MLflow run a train run dir's run.json names (None: no run.json, a run trained before it had one); a
    run.json that is no JSON object of a string run_id is refused, never read past."""
    again = "train it again with train.overwrite=true"
    doc = read_run(run_dir, "evaluate.run_dir", again)
    if doc is None:
        return None
    run_id = doc["run_id"]
    require(run_id is not None and run_id != "", "evaluate.run_dir", str(run_dir), f"its run.json names no MLflow "
            f"run (a run killed before it had one); {again}")
    return run_id


def _check_run_id(cfg: DictConfig, target: Target) -> None:
    """The train run whose MLflow record evaluate appends to must be in tracking.uri's store, before anything is
    written (not after the figures and eval.json, as an unknown run id was)."""
    if target.is_model or not target.run_id:
        return
    store = sqlite_path(cfg.tracking.uri) if str(cfg.tracking.uri).startswith("sqlite:") else None
    found = (store is None or store.is_file()) and Tracker.has_run(cfg.tracking.uri, target.run_id)
    require(found, "evaluate.run_dir", target.source, f"its run.json names MLflow run {target.run_id}, which "
            f"tracking.uri = {redacted(cfg.tracking.uri)!r} does not hold; evaluate with the tracking.uri it was "
            "trained with")


def validate(cfg: DictConfig) -> tuple[Target, Path, dict[str, dict[str, Any]]]:
    """Every check a user can fail, before anything is run or written: (policy, out dir, start modes)."""
    e = cfg.evaluate
    run_dir = Path(e.run_dir or cfg.train.run_dir)
    target = _target(cfg, run_dir)
    require(
        is_int(e.episodes) and e.episodes > 0,
        "evaluate.episodes",
        e.episodes,
        "must be an integer > 0",
    )
    require(
        is_int(e.trajectories) and 0 <= e.trajectories <= e.episodes,
        "evaluate.trajectories",
        e.trajectories,
        "must be an integer in [0, evaluate.episodes]",
    )
    choose(dict.fromkeys(BACKENDS), "evaluate.backend", e.backend)
    starts = start_modes(cfg)
    _worlds(cfg)
    choose(dict.fromkeys(ENGINES), "evaluate.engine", e.engine)
    if e.engine == "ros2":
        _check_ros2(cfg)
    out = confine(cfg, "evaluate.out_dir", eval_dir(cfg, run_dir))
    check_writable(out, "evaluate.out_dir")
    check_uri(cfg.tracking.uri)
    _check_run_id(cfg, target)
    return target, out, starts


ENGINES = ("env", "ros2")
"""evaluate.engine: env (the episodes on evaluate.backend, all at once) | ros2 (one after another through ROS 2 topics,
against the robot on the graph: pipeline/ros/engine.py)."""


def _check_ros2(cfg: DictConfig) -> None:
    """evaluate.engine=ros2's own checks: ROS 2 installed, one world (the robot's), its policy.onnx."""
    from pipeline.drive import load_onnx
    from pipeline.ros import require_ros

    require_ros("evaluate.engine = 'ros2'")
    e = cfg.evaluate
    require(not e.get("worlds"), "evaluate.worlds", OmegaConf.to_container(e.worlds) if e.get("worlds") else None,
            "must be empty with evaluate.engine=ros2: the robot on the graph is in one world, cfg.env")
    require(not OmegaConf.select(cfg, "env.layout.randomize"), "evaluate.engine", e.engine,
            "ros2 runs the episodes in the robot's one world; env.layout.randomize=true draws a layout per episode")
    t = e.ros2_timeout_s
    require(is_real(t) and t > 0,
            "evaluate.ros2_timeout_s", t, "must be a number of seconds > 0")
    load_onnx(OmegaConf.merge(cfg, {"drive": {"run_dir": str(e.run_dir or cfg.train.run_dir),
                                              "model_uri": e.model_uri}}), "evaluate")


# where a failed episode ended, marked on its path's last point (a success ends on its goal square anyway)
END_MARKERS = {
    "collision": {"marker": "X", "color": "red", "ms": 11, "mec": "black", "mew": 0.8},
    "timeout": {"marker": "D", "color": "gold", "ms": 8, "mec": "black", "mew": 0.8},
}
TITLE_WIDTH = 80  # characters per title line, at fontsize 10: half of one stays right of the left edge


def outcome(r: dict[str, torch.Tensor], i: int) -> str:
    """How episode `i` ended: success, collision or timeout (each single-goal episode ends in exactly one)."""
    return next(k for k in OUTCOMES if r[k][i] > 0)


def failures(r: dict[str, torch.Tensor]) -> list[int]:
    """The failed episodes (collision or timeout), in episode order."""
    return [i for i in range(len(r["success"])) if outcome(r, i) != "success"]


def draw_trajectories(
    world: envs.World, r: dict[str, torch.Tensor], paths: torch.Tensor, episodes: list[int], path: Path,
    title: str,
) -> None:
    """Paths of `episodes` (episode indices) over the arena map (walls, obstacles, goal squares), each failed
    one marked where it ended."""
    fig, ax = plt.subplots(figsize=(9.0, 6.2), dpi=110)
    h = world.half
    ax.add_patch(mpatches.Rectangle((-h, -h), 2 * h, 2 * h, fill=False, lw=3, color="0.4"))
    draw_shapes(ax, world.shapes)  # moving obstacles at their reset positions, their paths dashed
    if r.get("layouts"):  # random layouts (one per episode): one episode per picture, over its own obstacles
        draw_shapes(ax, r["layouts"][episodes[0] if episodes else 0])
        episodes = episodes[:1]
    size = world.cfg["goal"]["marker_size"]
    colours = plt.cm.tab10.colors
    ended = set()
    for j, i in enumerate(episodes):
        g = r["goals"][i]
        ax.add_patch(
            mpatches.Rectangle((g[0] - size / 2, g[1] - size / 2), size, size, color="red", alpha=0.18)
        )
        xy = paths[:, i]
        steps = int(r["steps"][i]) + 1
        how = outcome(r, i)
        ax.plot(
            xy[:steps, 0],
            xy[:steps, 1],
            color=colours[j % 10],
            lw=1.6,
            label=f"episode {i}: {how} after {steps - 1} steps",
        )
        ax.plot(*xy[0], "o", color=colours[j % 10], ms=4)
        ax.plot(*g, "x", color=colours[j % 10], ms=7, mew=2)
        if how in END_MARKERS:
            ax.plot(*xy[steps - 1], ls="", zorder=4, **END_MARKERS[how])
            ended.add(how)
    ax.set_xlim(-h - 0.1, h + 0.1)
    ax.set_ylim(-h - 0.1, h + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    # wrapped: one long line, centred on the axes, ran off the figure's left edge
    ax.set_title("\n".join(textwrap.fill(line, TITLE_WIDTH) for line in title.splitlines()), fontsize=10)
    # what the markers mean, after one entry per episode (an end marker only where one is drawn)
    keys = [
        mlines.Line2D([], [], color="0.3", marker="o", ls="", ms=4, label="start"),
        mlines.Line2D([], [], color="0.3", marker="x", ls="", ms=7, mew=2, label="goal"),
        *(mlines.Line2D([], [], ls="", label=how, **m) for how, m in END_MARKERS.items() if how in ended),
        mpatches.Patch(color="red", alpha=0.18, label=f"goal marker ({size:g} m)"),
        mpatches.Patch(facecolor="white", edgecolor="black", label="obstacle"),
    ]
    handles = ax.get_legend_handles_labels()[0] + keys
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def failures_file(trajectories: Path) -> Path:
    """failures_<group>.png beside trajectories_<group>.png."""
    return trajectories.with_name("failures_" + trajectories.name.removeprefix("trajectories_"))


def evaluate_start(
    policy: torch.nn.Module, cfg: DictConfig, name: str, start: dict[str, Any], png: Path,
    env_cfg: DictConfig | None = None,
) -> dict[str, Any]:
    """One start mode's episodes in `env_cfg` (default: the train world, cfg.env): its eval.json entry (strict
    JSON: NaN becomes null), its trajectory plot `png` (the first evaluate.trajectories episodes) and, when
    an episode failed, failures_file(png) (the first evaluate.trajectories failed episodes)."""
    e = cfg.evaluate
    env_cfg = cfg.env if env_cfg is None else env_cfg
    seed = start["seed_offset"] + int(cfg.seed)
    if e.engine == "ros2":  # the same episodes through ROS 2 topics (pipeline/ros/engine.py)
        from pipeline.ros.engine import rollout as ros2_rollout

        r, paths = ros2_rollout(cfg, env_cfg, int(e.episodes), seed, random_start=start["random_start"])
    else:
        r, paths = rollout(policy, env_cfg, int(e.episodes), seed, backend=e.backend, random_start=start["random_start"])
    m = metrics(r, float(cfg.env.control_dt), float(cfg.env.goal.reach_distance))
    title = (
        f"{cfg.algo.name} / {cfg.shaping.name} / seed {cfg.seed}, {env_cfg.name}, "
        f"{name.partition('.')[0]} starts:\n"
        f"success {m['eval/success_rate']:.0%}, collision {m['eval/collision_rate']:.0%}, "
        f"SPL {m['eval/spl']:.2f} ({e.episodes} episodes)"
    )
    world, count = envs.World.from_cfg(env_cfg), int(e.trajectories)
    draw_trajectories(world, r, paths, list(range(min(count, int(e.episodes)))), png, title)
    failed = failures(r)
    if failed:
        shown = min(len(failed), count, 1 if r.get("layouts") else count)  # random layouts: one per picture
        kinds = ", ".join(f"{k} {sum(outcome(r, i) == k for i in failed)}" for k in END_MARKERS)
        title += f"\nfailed episodes only: {shown} of the run's {len(failed)} failures ({kinds})"
        draw_trajectories(world, r, paths, failed[:count], failures_file(png), title)
    values = {k.removeprefix("eval/"): (None if math.isnan(v) else v) for k, v in m.items()}
    # how pybullet's obstacles collided (env.pybullet.collision): its numbers depend on it, so a pooled report
    # compares it between sources (None on the batched engine, which has one form)
    form = world.pybullet_collision if e.backend == "pybullet" else None
    return {"episode_seed": seed, "random_start": start["random_start"], "world": str(env_cfg.name),
            "pybullet_collision": form, **values}


def run(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate the run in evaluate.run_dir (default: this config's train.run_dir) from every start mode."""
    target, out, starts = validate(cfg)
    with one_writer(out, "evaluate.out_dir"):  # one evaluation writes a folder at a time
        try:
            return _evaluate(cfg, target, out, starts)
        except envs.NaNActionError:  # a diverged policy (or a model from the registry) that outputs NaN
            raise NaNError(f"evaluation of {target.source} stopped: the policy's actions are NaN (it has diverged); "
                           f"nothing was written to {out}.") from None


def _evaluate(cfg: DictConfig, target: Target, out: Path, starts: dict[str, dict[str, Any]]) -> dict[str, Any]:
    torch.set_num_threads(int(cfg.train.torch_threads))
    # (group, start, env config): the train world's start modes, then each start mode in every other world
    jobs = [(name, s, cfg.env) for name, s in starts.items()]
    jobs += [(f"{name}.{world}", s, env) for world, env in _worlds(cfg).items() for name, s in starts.items()]
    pngs = [f"trajectories_{group}.png" for group, _, _ in jobs]
    # stage outputs into a temporary folder, then move: nothing half-written on failure
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        results = {group: evaluate_start(target.policy, cfg, group, s, t / f"trajectories_{group}.png", env)
                   for group, s, env in jobs}
        doc = {"model_uri" if target.is_model else "run_dir": target.source, "algo": cfg.algo.name, "shaping": cfg.shaping.name,
               "seed": int(cfg.seed), "backend": cfg.evaluate.backend, "engine": cfg.evaluate.engine, "world": str(cfg.env.name), "starts": results}
        (t / "eval.json").write_text(json.dumps(doc, indent=2) + "\n")
        # a group's failures figure exists only where one of its episodes failed
        failure_pngs = [failures_file(Path(f)).name for f in pngs]
        files = ["eval.json", *pngs, *(f for f in failure_pngs if (t / f).exists())]
        out.mkdir(parents=True, exist_ok=True)
        for f in failure_pngs:  # an earlier evaluation's, which this one's figures would contradict
            if f not in files:
                (out / f).unlink(missing_ok=True)
        for f in files:
            shutil.move(str(t / f), out / f)
    # MLflow: eval/<start>/<measure> (null values are not metrics)
    flat = {f"eval/{name}/{k}": v for name, res in results.items() for k, v in res.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "episode_seed"}
    if target.is_model:
        _log_model_evaluation(cfg, target, flat, [out / f for f in files])
    elif target.run_id:
        tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
        tracker.run_id = target.run_id
        tracker.metrics(flat, step=0)
        tracker.flush()
        tracker.artifacts([out / f for f in files])
    return {"out_dir": str(out), **flat}


def _log_model_evaluation(cfg: DictConfig, target: Target, flat: dict[str, float], files: list[Path]) -> None:
    """A model's evaluation as its own MLflow run, a child of the run that logged the model.

    Not into that run: its eval/<mode>/* are the pipeline's own evaluation, which this one must not replace.
    """
    e = cfg.evaluate
    tracker = Tracker(cfg.tracking.uri, cfg.tracking.experiment)
    tags = {"stage": "evaluate", "lyapnav.model_uri": target.source, "experiment": str(cfg.experiment_name),
            **({"mlflow.parentRunId": target.run_id} if target.run_id else {})}
    params = {"evaluate.model_uri": target.source, "evaluate.episodes": e.episodes,
              "evaluate.backend": e.backend, "seed": cfg.seed, "env.name": cfg.env.name}
    tracker.start(f"eval-{model_slug(target.source)}", tags, params, entry_point="python -m pipeline.evaluate")
    try:
        tracker.metrics(flat, step=0)
        tracker.artifacts(files)
    except BaseException:
        tracker.finish("FAILED")
        raise
    tracker.finish("FINISHED")


if __name__ == "__main__":
    stage_main(run)
