"""An algorithm is one module and one conf/algo/<name>.yaml: a throwaway one trains, exports and evaluates, and
trains on shaped rewards without a line about shaping.

The module and the yaml are written into a copy of the repository (as a user adds them to theirs); no other file
is edited. The stages run as a user runs them, from the command line. The shaping checks run the same module
in-process, on the dummy env.
"""

from __future__ import annotations

import csv
import json
import sys
import textwrap
import types

import pytest
import torch
import yaml
from dummy_env import DummyVecEnv, Taped
from test_dvc import copy_repo, sh

from envs.config import ConfigError
from pipeline.runners.train_cfg import bind, build_train_cfg
from pipeline.runners.off_policy_runner import OffPolicyRunner
from pipeline.shaping import lyapunov

# A deterministic-policy learner that is not DDPG: a linear actor that ascends a one-step reward model. It
# implements the runner's OffPolicyAlgorithm interface from scratch, importing nothing from pipeline.algorithms,
# and never reads a shaping key: it learns from whatever rewards the runner stores (kept in `seen`).
MODULE = '''
import torch
import torch.nn as nn


class Linear(nn.Module):
    def __init__(self, num_obs: int, num_actions: int):
        super().__init__()
        self.layer = nn.Linear(num_obs, num_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.layer(obs))


class Throwaway:
    def __init__(self, num_obs, num_actions, num_envs, learning_rate, std, device):
        self.actor, self.model = Linear(num_obs, num_actions), nn.Linear(num_obs + num_actions, 1)
        self.learning_rate, self.std, self.num_actions = learning_rate, std, num_actions
        self.actor_optimizer = torch.optim.SGD(self.actor.parameters(), lr=learning_rate)
        self.model_optimizer = torch.optim.SGD(self.model.parameters(), lr=learning_rate)
        self.batch, self.seen = None, []

    @staticmethod
    def construct_algorithm(obs, env, cfg, device):
        a = dict(cfg["algorithm"])
        num_obs = obs["policy"].shape[-1]
        cfg["obs_groups"] = {"actor": ["policy"], "critic": ["policy"]}
        return Throwaway(num_obs, env.num_actions, env.num_envs, a["learning_rate"], a["std"], device)

    def act(self, obs):
        s = obs["policy"]
        return (self.actor(s) + self.std * torch.randn(s.shape[0], self.num_actions)).clamp(-1, 1)

    def act_random(self, obs):
        return 2 * torch.rand(obs["policy"].shape[0], self.num_actions) - 1

    def act_inference(self, obs):
        return self.actor(obs["policy"])

    def store(self, transition):
        self.batch = (transition["obs"], transition["actions"], transition["rewards"])
        self.seen.append(transition["rewards"])

    def reset(self, dones):
        pass

    @property
    def can_update(self):
        return self.batch is not None

    def update(self):
        obs, act, rew = self.batch
        model_loss = (self.model(torch.cat((obs, act), -1)).squeeze(-1) - rew).pow(2).mean()
        self.model_optimizer.zero_grad()
        model_loss.backward()
        self.model_optimizer.step()
        actor_loss = -self.model(torch.cat((obs, self.actor(obs)), -1)).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()
        return {"model": model_loss.detach(), "actor": actor_loss.detach()}

    def train_mode(self):
        self.actor.train()

    def eval_mode(self):
        self.actor.eval()

    def get_policy(self):
        return self.actor

    def modules(self):
        return [self.actor, self.model]

    def optimizers(self):
        return [self.actor_optimizer, self.model_optimizer]

    def save(self):
        return {"actor": self.actor.state_dict(), "model": self.model.state_dict()}

    def load(self, loaded, load_cfg=None, strict=True):
        self.actor.load_state_dict(loaded["actor"], strict=strict)
        self.model.load_state_dict(loaded["model"], strict=strict)
        return True
'''

CONFIG = """
name: throwaway
runner:
  class_name: pipeline.runners.off_policy_runner:OffPolicyRunner
num_warmup_steps: 32
updates_per_step: 1
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]
algorithm:
  class_name: pipeline.algorithms.throwaway:Throwaway
  gamma: 0.99
  learning_rate: 0.01
  std: 0.2
declare:  # the keys only this algorithm reads, in envs/schema.yaml's grammar: checked like every other
  algorithm:
    std: float [0, 10]
"""


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    repo = copy_repo(tmp_path_factory.mktemp("plugin"))
    (repo / "pipeline/algorithms/throwaway.py").write_text(MODULE)
    (repo / "conf/algo/throwaway.yaml").write_text(textwrap.dedent(CONFIG))
    return repo


def stage(repo, module: str, *overrides: str):
    proc = sh(repo, sys.executable, "-m", module, "experiment=smoke", "algo=throwaway", "shaping=lyapunov",
              "train.progress=false", *overrides)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_new_algorithm_trains_exports_resumes_and_evaluates_by_config_alone(repo):
    result = stage(repo, "pipeline.train")
    run_dir = repo / "artifacts/runs/smoke/throwaway-lyapunov/s0"
    assert result["run_dir"] == str(run_dir) and result["episodes"] == 12
    with open(run_dir / "episodes.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 12
    assert (run_dir / "policy.pt").stat().st_size > 0 and (run_dir / "policy.onnx").stat().st_size > 0
    # a longer budget continues the checkpoint
    resumed = stage(repo, "pipeline.train", "resume=true", "train.episodes=16")
    assert resumed["episodes"] == 16 and resumed["run_id"] == result["run_id"]
    evaluated = stage(repo, "pipeline.evaluate", "evaluate.episodes=4", "evaluate.trajectories=2")
    assert evaluated["eval/origin/episodes"] == 4.0


@pytest.fixture
def throwaway(monkeypatch):
    """The throwaway module, importable as throwaway_plugin:Throwaway."""
    module = types.ModuleType("throwaway_plugin")
    exec(MODULE, module.__dict__)
    monkeypatch.setitem(sys.modules, "throwaway_plugin", module)
    algo = yaml.safe_load(CONFIG)
    algo["algorithm"]["class_name"] = "throwaway_plugin:Throwaway"
    return algo


def stored_rewards(algo: dict, shaping: dict) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Six vector steps of warm-up through the runner: the rewards the plug-in stored, and what the env gave."""
    torch.manual_seed(0)
    env = Taped(DummyVecEnv(num_envs=4))
    runner = OffPolicyRunner(env, bind(build_train_cfg(algo), shaping), chunk_steps=6)
    runner.advance()
    return torch.stack(runner.alg.seen), env.record()


def test_a_plugin_that_never_reads_a_shaping_key_trains_on_shaped_rewards(throwaway):
    plain, record = stored_rewards(throwaway, {"name": "none"})
    shaped, shaped_record = stored_rewards(throwaway, {"name": "lyapunov", "eta": 0.4})
    # the same warm-up actions, so the same env steps; the last is still held back (its successor unknown)
    assert torch.equal(record["rewards"], shaped_record["rewards"]) and len(plain) == len(shaped) == 5
    raw, dones = record["rewards"], record["dones"]
    assert dones.any()  # an episode ends inside the window (a collision at step 3)
    torch.testing.assert_close(plain, raw[:-1])
    # Eq. 3: r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t)
    by_hand = raw[:-1] + 0.4 * (0.99 * raw[1:] * (1 - dones[:-1]) - raw[:-1])
    torch.testing.assert_close(shaped, by_hand)
    torch.testing.assert_close(shaped, lyapunov(raw, dones, 0.99, 0.4))
    assert not torch.allclose(shaped, plain)


def test_a_value_shaping_is_refused_for_a_plugin_without_a_critic_hook(throwaway):
    with pytest.raises(ConfigError, match=r"^shaping.name = 'lyapunov_value' is invalid: it shapes the critic's "
                       r"estimates, and throwaway_plugin:Throwaway declares no critic hook"):
        OffPolicyRunner.train_cfg(throwaway, {"name": "lyapunov_value", "eta": 0.4}, 4)


def test_a_new_shaping_is_one_entry_and_reaches_every_algorithm(throwaway, monkeypatch):
    # a reward-level shaping added as one SHAPINGS entry (its yaml would be conf/shaping/doubled.yaml)
    from pipeline import shaping

    doubled = (lambda steps, gamma, params: params["k"] * steps.rewards[:-1], shaping.SHAPINGS["none"][1], ("k",))
    monkeypatch.setitem(shaping.SHAPINGS, "doubled", doubled)
    stored, record = stored_rewards(throwaway, {"name": "doubled", "k": 2.0})
    torch.testing.assert_close(stored, 2.0 * record["rewards"][:-1])
    assert "doubled" in shaping.reward_level()
