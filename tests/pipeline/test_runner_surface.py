"""Both runners by structure: only the StageRunner contract, no rollout that skips the shaping, no pickle loaded.

rsl_rl's OnPolicyRunner has a ``learn()`` whose rollout hands the algorithm raw rewards and a ``load(path)`` that
calls ``torch.load(weights_only=False)``; a runner that inherits it keeps both in reach. These tests hold every
public method of either runner to the contract, check that the one method that steps the env hands the algorithm
shaped rewards only, and that a real pickled checkpoint that would run code is refused unread.
"""

from __future__ import annotations

import inspect
import pathlib

import pytest
import torch
from dummy_env import DummyVecEnv, Taped
from omegaconf import OmegaConf

from envs.config import ConfigError
from pipeline import checkpoint, train
from pipeline.runners.train_cfg import bind, build_train_cfg
from pipeline.runners import StageRunner
from pipeline.runners.off_policy_runner import OffPolicyRunner
from pipeline.runners.on_policy import OnPolicyRunner
from pipeline.shaping import lyapunov

NUM_ENVS = 3
GAMMA = 0.5
ETA = 0.4
CONF = pathlib.Path(__file__).parents[2] / "conf"
RUNNERS = [OnPolicyRunner, OffPolicyRunner]
CONTRACT = {name for name in vars(StageRunner) if not name.startswith("_")} - {"logger"}
"""The StageRunner methods (and the losses property); `logger` is an attribute."""


def make(runner_class: type, shaping: dict) -> StageRunner:
    """A small runner of `runner_class` on a taped dummy env: PPO for the on-policy one, DDPG for the other."""
    torch.manual_seed(0)
    algo = "ppo" if runner_class is OnPolicyRunner else "ddpg"
    cfg = build_train_cfg(OmegaConf.load(CONF / "algo" / f"{algo}.yaml"), algo)
    cfg["algorithm"]["gamma"] = GAMMA
    env = Taped(DummyVecEnv(num_envs=NUM_ENVS))
    if runner_class is OnPolicyRunner:
        cfg["num_steps_per_env"] = 5
        cfg["algorithm"].update(num_mini_batches=1, num_learning_epochs=1)
        return OnPolicyRunner(env, bind(cfg, shaping))
    cfg.update(num_warmup_steps=4)
    cfg["algorithm"].update(buffer_size=64, batch_size=4)
    return OffPolicyRunner(env, bind(cfg, shaping), chunk_steps=5)


def public_members(cls: type) -> set[str]:
    """Every public name the class answers to, inherited ones included."""
    return {name for name in dir(cls) if not name.startswith("_")}


@pytest.mark.parametrize("runner_class", RUNNERS)
def test_a_runner_is_its_own_class_with_only_the_stage_runner_methods(runner_class):
    # no library runner above it: nothing inherited can be called on it
    assert runner_class.__mro__ == (runner_class, object)
    callables = {name for name in public_members(runner_class)
                 if callable(getattr(runner_class, name)) or isinstance(getattr(runner_class, name), property)}
    assert callables == CONTRACT, callables ^ CONTRACT
    assert not {"learn", "load", "save", "get_inference_policy"} & public_members(runner_class)


@pytest.mark.parametrize("runner_class", RUNNERS)
def test_only_advance_steps_the_env_and_it_hands_over_shaped_rewards_only(runner_class):
    runner = make(runner_class, {"name": "lyapunov", "eta": ETA})
    handed: list[torch.Tensor] = []
    if runner_class is OnPolicyRunner:
        process = runner.alg.process_env_step
        runner.alg.process_env_step = lambda obs, rewards, *rest: (handed.append(rewards.clone()),
                                                                    process(obs, rewards, *rest))[1]
    else:
        store = runner.alg.store
        runner.alg.store = lambda transition: (handed.append(transition["rewards"].clone()), store(transition))[1]
    # every other method of the contract, called: none of them steps the env
    for name in sorted(CONTRACT - {"advance", "for_stage", "train_cfg"}):
        member = getattr(runner, name)
        if name == "restore":
            member(runner.state())
        elif callable(member):
            member()
    assert runner.env.steps == []
    runner.advance()
    record = runner.env.record()
    # r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t), for every step but the one still held back
    expected = lyapunov(record["rewards"], record["dones"], GAMMA, ETA)
    assert len(handed) == len(record["rewards"]) - 1 > 0
    torch.testing.assert_close(torch.stack(handed).reshape(expected.shape), expected)
    assert not torch.allclose(expected, record["rewards"][:-1])  # the shaping changed the rewards


class Marker:
    """Pickled, it is an instruction to create `path` when unpickled (what torch.load(weights_only=False) obeys)."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path

    def __reduce__(self):
        return (pathlib.Path.touch, (self.path,))


def armed_checkpoint(path: pathlib.Path, marker: pathlib.Path) -> pathlib.Path:
    """A real torch checkpoint whose unpickling would create `marker` (its trainer state's __reduce__)."""
    torch.save({"trainer": Marker(marker), "rows": []}, path)
    return path


def test_the_armed_checkpoint_would_run_code_if_unpickled(tmp_path):
    # the positive control: an unsafe load of this file (rsl_rl's OnPolicyRunner.load) does write the marker
    torch.load(armed_checkpoint(tmp_path / "checkpoint.pt", tmp_path / "control"), weights_only=False)
    assert (tmp_path / "control").exists()


@pytest.mark.parametrize("runner_class", RUNNERS)
def test_no_runner_method_unpickles_a_checkpoint(runner_class, tmp_path):
    marker = tmp_path / "pwned"
    ckpt = armed_checkpoint(tmp_path / "checkpoint.pt", marker)
    runner = make(runner_class, {"name": "none"})
    # the stage's one way to read a checkpoint refuses it unread
    with pytest.raises(Exception):
        checkpoint.read(ckpt)
    with pytest.raises(ConfigError, match="cannot be loaded safely"):
        train.load_checkpoint(ckpt)
    # a runner takes a state, never a path: each method that takes an argument, given the file, loads nothing
    for name in sorted(CONTRACT):
        member = getattr(runner, name)
        if callable(member) and len(inspect.signature(member).parameters) == 1:
            with pytest.raises(Exception):
                member(str(ckpt))
    assert not marker.exists()


# --- the shaping and the train cfg: made once per run, checked alike by both runners ----------------------------


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_a_run_makes_its_shaping_once_and_runner_and_algorithm_share_it(algo, tmp_path, monkeypatch):
    from hydra import compose, initialize_config_dir

    from pipeline import shaping as shaping_module

    made = []
    init = shaping_module.Shaping.__init__
    monkeypatch.setattr(shaping_module.Shaping, "__init__", lambda self, *a: (made.append(self), init(self, *a))[1])
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[
            "experiment=smoke", "train.progress=false", f"artifacts_dir={tmp_path}", "tracking.model=none",
            f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}", f"algo={algo}", "shaping=lyapunov_value",
            "train.episodes=1"])
    sessions = []
    monkeypatch.setattr(train.Session, "train", lambda self, *a: sessions.append(self) or {})
    train.run(cfg)
    # validation made it, under the lock the run dir was planned again with it, and the runner was built from it
    assert len(made) == 1
    trainer = sessions[0].trainer
    assert trainer.holdback.shaping is made[0] and trainer.alg.shaping is made[0]
    assert made[0].name == "lyapunov_value" and made[0].gamma == cfg.algo.algorithm.gamma


@pytest.mark.parametrize("runner_class", RUNNERS)
def test_both_for_stage_methods_run_the_runners_train_cfg_checks(runner_class, tmp_path):
    from hydra import compose, initialize_config_dir

    algo, key, value = (("ppo", "algo.num_steps_per_env", 1) if runner_class is OnPolicyRunner
                        else ("ddpg", "algo.updates_per_step", 0))
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=smoke", f"algo={algo}", f"{key}={value}",
                                           f"train.run_dir={tmp_path}"])
    with pytest.raises(ConfigError, match=f"{key} = {value} is invalid"):
        runner_class.for_stage(DummyVecEnv(num_envs=NUM_ENVS), cfg, "cpu")
