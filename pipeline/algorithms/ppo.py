"""PPO from rsl-rl-lib 5.5 with the configured shaping applied to the rewards and values that feed GAE.

``ShapedPPO`` subclasses ``rsl_rl.algorithms.PPO``; rsl_rl's ``OnPolicyRunner`` builds it from the
``class_name`` string ``"pipeline.algorithms.ppo:ShapedPPO"`` (rsl_rl resolves ``"module:Attr"``
strings with importlib, see ``rsl_rl.utils.resolve_callable``).

Building and running it for our env::

    from rsl_rl.runners import OnPolicyRunner
    import envs
    from pipeline.algorithms.ppo import build_ppo_train_cfg

    env = envs.make(env_cfg, num_envs=1, seed=0)
    train_cfg = build_ppo_train_cfg(algo_cfg, shaping_cfg)  # conf/algo/ppo.yaml + conf/shaping/*.yaml
    runner = OnPolicyRunner(env, train_cfg, log_dir=None, device="cpu")  # log_dir=None: no writer, no saves
    runner.learn(num_learning_iterations=100)
    runner.save("model.pt")  # actor/critic/optimizer state dicts, "iter", "infos"

The train cfg is rsl_rl's nested dict:

- ``num_steps_per_env``: env steps per rollout. The last one is look-ahead only (see below), so each
  update trains on ``(num_steps_per_env - 1) * num_envs`` transitions, in ``num_mini_batches``
  mini-batches (paper: 32 per mini-batch, e.g. 257 steps x 1 env / 8).
- ``save_interval``: iterations between ``model_<it>.pt`` files; the runner only saves with a log_dir.
- ``obs_groups``: ``{"actor": ["policy"], "critic": ["policy"]}``; our env has the single group "policy".
- ``algorithm``: ``class_name`` plus the keyword arguments of ``ShapedPPO`` (rsl_rl's PPO names:
  clip_param, gamma, lam, num_learning_epochs, num_mini_batches, learning_rate, ... and ours:
  ``betas``, ``shaping``).
- ``actor`` / ``critic``: ``class_name`` plus the keyword arguments of the model (``PaperMLPModel``).
- optional: ``logger`` (a ``{"class_name": ...}`` LogWriter dict, default tensorboard), ``check_for_nan``,
  ``torch_compile_mode``, ``run_name``. ``multi_gpu`` is written by the runner itself.

Rollout boundary: the shaping of step t needs step t + 1 (Lyapunov: r_{t+1}; lyapunov_value: V_{t+1}
and V_{t+2}). ``ShapedPPO`` keeps the last env step of each rollout out of the storage and uses it as
look-ahead only: its reward, done and value complete the shaping of step T - 1, and its value
V(s_T) is the GAE bootstrap. Every shaped reward is exact and every stored transition is on-policy;
the price is one env step in ``num_steps_per_env`` that is not trained on. All shapings, ``none``
included, go through this same path, so the variants differ only in their rewards.

Time-outs: where ``extras["terminal_obs"]`` is given, the truncated step is bootstrapped with
gamma * V(s'_t) of the pre-reset observation (rsl_rl uses V(s_t)); the shaping itself treats a
time-out as the episode's end, as the formula's (1 - d_t) says.
"""

from __future__ import annotations

from itertools import chain

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules import GaussianDistribution
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import resolve_nn_activation
from tensordict import TensorDict

from pipeline.algorithms import build_train_cfg
from pipeline.shaping import Shaping, Steps


class PaperMLPModel(MLPModel):
    """rsl_rl's ``MLPModel`` with an optional activation on its output (the poster's tanh actor head).

    With a ``GaussianDistribution`` the activation bounds the mean: mean = tanh(MLP(s)).
    """

    def __init__(self, *args, last_activation: str | None = None, **kwargs) -> None:
        """Build the MLPModel, then append ``last_activation`` (e.g. "tanh") to its MLP.

        Raises:
            ValueError: If ``last_activation`` is set with a distribution other than GaussianDistribution.
        """
        super().__init__(*args, **kwargs)
        if last_activation is None:
            return
        if self.distribution is not None and type(self.distribution) is not GaussianDistribution:
            raise ValueError(
                f"actor.last_activation is {last_activation!r} with {type(self.distribution).__name__};"
                " allowed: null, or any activation with GaussianDistribution (it would squash the"
                " distribution's parameters)."
            )
        self.mlp.append(resolve_nn_activation(last_activation))


def gae(
    rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, gamma: float, lam: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout.

    Args:
        rewards: r_t for t = 0..T-1. Shape [T, N].
        values: V_t for t = 0..T (V_T bootstraps the last step). Shape [T + 1, N].
        dones: d_t for t = 0..T-1. Shape [T, N].
        gamma: Discount factor.
        lam: GAE lambda.

    Returns:
        Advantages A_t and returns R_t = A_t + V_t, each [T, N].
    """
    not_done = 1.0 - dones.float()
    advantages = torch.zeros_like(rewards)
    advantage = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        # TD error: delta_t = r_t + gamma * (1 - d_t) * V_{t+1} - V_t
        delta = rewards[t] + gamma * not_done[t] * values[t + 1] - values[t]
        # A_t = delta_t + gamma * lam * (1 - d_t) * A_{t+1}
        advantage = delta + gamma * lam * not_done[t] * advantage
        advantages[t] = advantage
    # R_t = A_t + V_t
    return advantages, advantages + values[:-1]


class ShapedPPO(PPO):
    """rsl_rl PPO whose GAE sees shaped rewards and (for ``lyapunov_value``) shaped critic estimates."""

    def __init__(
        self,
        actor: MLPModel,
        critic: MLPModel,
        storage: RolloutStorage,
        shaping: dict | None = None,
        betas: tuple[float, float] | list[float] = (0.9, 0.999),
        obs_group: str = "policy",
        **kwargs,
    ) -> None:
        """Build rsl_rl's PPO over a storage one step shorter than the rollout, then bind the shaping.

        Args:
            actor: Actor model.
            critic: Critic model.
            storage: Storage sized by the runner to ``num_steps_per_env``; replaced by one of
                ``num_steps_per_env - 1`` steps (the last env step is look-ahead).
            shaping: Shaping config, ``{"name": ..., <params>}`` (see ``pipeline.shaping``).
            betas: Adam's (beta1, beta2); rsl_rl's PPO builds Adam with torch's defaults, no way to pass them.
            obs_group: Observation group that ``extras["terminal_obs"]`` and the shaping's obs refer to.
            **kwargs: rsl_rl ``PPO`` arguments (clip_param, gamma, lam, learning_rate, ...).

        Raises:
            ValueError: For num_steps_per_env < 2, an RND config, or a bad shaping config.
        """
        if kwargs.get("rnd_cfg"):
            raise ValueError(
                "algorithm.rnd_cfg is set; allowed: null (ShapedPPO does not shape intrinsic rewards)."
            )
        num_steps = storage.num_transitions_per_env
        if num_steps < 2:
            raise ValueError(
                f"num_steps_per_env is {num_steps};"
                " allowed: 2 or more (the last env step of a rollout is look-ahead)."
            )
        storage = RolloutStorage(
            "rl",
            storage.num_envs,
            num_steps - 1,
            storage.observations[0],
            storage.actions_shape,
            storage.device,
        )
        super().__init__(actor, critic, storage, **kwargs)
        betas = tuple(float(b) for b in betas)
        if type(self.optimizer) is torch.optim.Adam:
            # rsl_rl builds Adam by name, with torch's default betas and its per-tensor loop; the same Adam
            # as one fused kernel over all parameters is ~4% of PPO's training time faster on a CPU
            self.optimizer = torch.optim.Adam(
                chain(self.actor.parameters(), self.critic.parameters()), lr=self.learning_rate, betas=betas,
                fused=True,
            )
        # Adam's betas on any optimizer rsl_rl built (Adam reads them from its param groups every step)
        for group in self.optimizer.param_groups:
            group["betas"] = betas
        self.shaping = Shaping(shaping, self.gamma)
        self.obs_group = obs_group

        # Per-rollout record of all num_steps env steps (the stored T = num_steps - 1 plus the look-ahead)
        num_envs, obs_dim = storage.num_envs, storage.observations[obs_group].shape[-1]
        self.num_env_steps_per_rollout = num_steps
        self._step = 0
        self._rewards = torch.zeros(num_steps, num_envs, device=self.device)
        self._dones = torch.zeros(num_steps, num_envs, device=self.device)
        self._absorbing = torch.zeros(num_steps, num_envs, device=self.device)
        self._obs = torch.zeros(num_steps, num_envs, obs_dim, device=self.device)
        self._next_obs = torch.zeros(num_steps, num_envs, obs_dim, device=self.device)
        self._timeout_bootstrap = torch.zeros(num_steps, num_envs, device=self.device)
        # V(s_0) .. V(s_num_steps): one more than the steps, the last from compute_returns(obs)
        self._values = torch.zeros(num_steps + 1, num_envs, device=self.device)

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        """Record one env step; store its transition unless it is the rollout's look-ahead step."""
        t = self._step
        if t >= self.num_env_steps_per_rollout:
            raise RuntimeError(
                f"ShapedPPO got env step {t + 1} of a rollout of"
                f" num_steps_per_env = {self.num_env_steps_per_rollout};"
                " call compute_returns() after each rollout."
            )
        no_flags = torch.zeros_like(dones, dtype=torch.bool)
        time_outs = extras.get("time_outs", no_flags).to(self.device).bool()
        goal_reached = extras.get("goal_reached", no_flags).to(self.device).bool()
        # s'_t: the pre-reset observation where the episode ended, the returned one elsewhere
        returned_obs = obs[self.obs_group].to(self.device)
        terminal_obs = extras.get("terminal_obs", returned_obs).to(self.device)
        next_obs = torch.where(dones.to(self.device).bool().unsqueeze(-1), terminal_obs, returned_obs)

        # Raw step record: r_t, d_t, b_t = terminated or goal reached, s_t, s'_t, V(s_t)
        self._rewards[t] = rewards
        self._dones[t] = dones.float()
        self._absorbing[t] = ((dones.bool() & ~time_outs) | goal_reached).float()
        self._obs[t] = self.transition.observations[self.obs_group]
        self._next_obs[t] = next_obs
        self._values[t] = self.transition.values.squeeze(-1)

        # Time-out bootstrap: gamma * V(s'_t) on truncated steps (V(s_t), as rsl_rl, without terminal_obs)
        self._timeout_bootstrap[t] = 0.0
        if time_outs.any():
            next_values = self._values[t]
            if "terminal_obs" in extras:
                next_values = self.critic(
                    TensorDict({self.obs_group: next_obs}, batch_size=[next_obs.shape[0]])
                )
                next_values = next_values.detach().squeeze(-1)
            self._timeout_bootstrap[t] = self.gamma * time_outs.float() * next_values

        # Store the transition (its reward is replaced by the shaped one in compute_returns)
        if t < self.num_env_steps_per_rollout - 1:
            self.transition.rewards = rewards.clone()
            self.transition.dones = dones
            self.storage.add_transition(self.transition)
        self.transition.clear()
        self.actor.reset(dones)
        self.critic.reset(dones)
        self._step += 1

    def compute_returns(self, obs: TensorDict) -> None:
        """Shape the rollout's rewards and values, then fill the storage's returns and advantages by GAE."""
        if self._step != self.num_env_steps_per_rollout:
            raise RuntimeError(
                f"ShapedPPO saw {self._step} env steps in this rollout; compute_returns() needs"
                f" num_steps_per_env = {self.num_env_steps_per_rollout}."
            )
        st = self.storage
        num_stored = st.num_transitions_per_env
        # V(s_{T+1}) after the look-ahead step; keep a recurrent critic's hidden state as rsl_rl does
        hidden_state = self.critic.get_hidden_state()
        self._values[-1] = self.critic(obs).detach().squeeze(-1)
        self.critic.reset(hidden_state=hidden_state)

        # Shaped rewards r~_t for t < T, plus gamma * V(s'_t) on time-outs
        steps = Steps(self._rewards, self._dones, self._absorbing, self._obs, self._next_obs)
        rewards = self.shaping.rewards(steps) + self._timeout_bootstrap[:num_stored]
        # Critic estimates L_0..L_T (baselines and bootstrap): V_t, or Lyapunov-shaped V_t
        values = self.shaping.values(self._values, self._dones)
        advantages, returns = gae(rewards, values, self._dones[:num_stored], self.gamma, self.lam)

        # Write the storage as rsl_rl's compute_returns would
        st.rewards.copy_(rewards.unsqueeze(-1))
        st.returns.copy_(returns.unsqueeze(-1))
        st.advantages = advantages.unsqueeze(-1)
        # Normalised advantages: (A - mean(A)) / (std(A) + 1e-8), unless done per mini-batch
        if not self.normalize_advantage_per_mini_batch:
            st.advantages = (st.advantages - st.advantages.mean()) / (st.advantages.std() + 1e-8)
        self._step = 0


def build_ppo_train_cfg(algo_cfg: dict, shaping_cfg: dict | None) -> dict:
    """OnPolicyRunner train cfg from ``conf/algo/ppo.yaml`` and ``conf/shaping/*.yaml`` (see build_train_cfg)."""
    return build_train_cfg(algo_cfg, shaping_cfg, "ppo")
