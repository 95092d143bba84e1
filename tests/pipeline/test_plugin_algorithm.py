"""An algorithm is one module and one conf/algo/<name>.yaml: a throwaway one trains, exports and evaluates.

The module and the yaml are written into a copy of the repository (as a user adds them to theirs); no other file
is edited. The stages run as a user runs them, from the command line.
"""

from __future__ import annotations

import csv
import json
import sys
import textwrap

import pytest
from test_dvc import copy_repo, sh

# A deterministic-policy learner that is not DDPG: a linear actor that ascends a one-step reward model. It
# implements the runner's OffPolicyAlgorithm interface from scratch, importing nothing from pipeline.algorithms.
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
        self.batch = None

    @staticmethod
    def construct_algorithm(obs, env, cfg, device):
        a = dict(cfg["algorithm"])
        num_obs = obs["policy"].shape[-1]
        cfg["obs_groups"] = {"actor": ["policy"], "critic": ["policy"]}
        return Throwaway(num_obs, env.num_actions, env.num_envs, a["learning_rate"], a["std"], device)

    def act(self, obs):
        self._obs = obs["policy"]
        self._act = (self.actor(self._obs) + self.std * torch.randn(self._obs.shape[0], self.num_actions)).clamp(-1, 1)
        return self._act

    def act_random(self, obs):
        self._obs = obs["policy"]
        self._act = 2 * torch.rand(self._obs.shape[0], self.num_actions) - 1
        return self._act

    def act_inference(self, obs):
        return self.actor(obs["policy"])

    def process_env_step(self, obs, rewards, dones, extras):
        self.batch = (self._obs, self._act, rewards.float())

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
save_interval: 50
check_for_nan: true
obs_groups:
  actor: [policy]
  critic: [policy]
algorithm:
  class_name: pipeline.algorithms.throwaway:Throwaway
  gamma: 0.99
  learning_rate: 0.01
  std: 0.2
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
