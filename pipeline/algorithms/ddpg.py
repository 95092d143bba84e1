"""DDPG (Lillicrap et al. 2016) in rsl_rl's style: act / store / update / save / load.

Run it through ``pipeline.runners.OffPolicyRunner``, which builds it from the ``class_name`` string
``"pipeline.algorithms.ddpg:DDPG"`` like rsl_rl's OnPolicyRunner builds PPO.

Shaping: the runner holds each env step back until the next one is known and stores it shaped
(``pipeline.runners.holdback``), so every shaping sees its one step of look-ahead and is exact. DDPG
declares a critic hook (``value_shaping = True``): for a shaping of the critic's estimates it gets the
shaping as its ``shaping`` argument, and its buffer keeps s'_{t+1}. The TD target is

    y = r~_t + gamma * (1 - terminated_t) * L_{t+1},   critic loss (L_t - y)^2,

with r~ the shaped reward, L_t = Q(s_t, a_t), L_{t+1} = Q'(s'_t, mu'(s'_t)) (Lyapunov-shaped for
``lyapunov_value``, which also stores s'_{t+1} for the look-ahead), and terminated = collision only:
time-outs bootstrap from the pre-reset observation ``extras["terminal_obs"]``.

Speed (small-batch CPU updates are bound by per-call overhead, not arithmetic): fused Adam (one
kernel per optimizer, falls back to foreach), ``zero_grad(set_to_none=True)``, Polyak update as one
``torch._foreach_lerp_`` over pre-collected parameter lists, sampling into preallocated batch tensors
(``randint(out=)``, ``index_select(out=)``), the critic's weights frozen during the actor's backward
(no unused dW matmuls), losses returned as tensors (no ``.item()`` sync per update).
"""

from __future__ import annotations

import copy
import inspect
import math

import torch
import torch.nn as nn
from rsl_rl.modules import MLP
from rsl_rl.utils import resolve_callable, resolve_class
from tensordict import TensorDict

from pipeline.shaping import Shaping


class MLPNetwork(nn.Module):
    """An MLP trunk ``self.mlp`` from ``num_in`` to ``num_out`` features: the base of every actor and critic
    here, so their config keys ``hidden_dims`` and ``activation`` (and their defaults) are declared once."""

    def __init__(
        self,
        num_in: int,
        num_out: int,
        hidden_dims: tuple[int, ...] | list[int] = (512, 256),
        activation: str = "tanh",
    ) -> None:
        """Build the MLP num_in -> hidden_dims -> num_out with ``activation`` between layers."""
        super().__init__()
        self.mlp = MLP(num_in, num_out, hidden_dims, activation)


class Actor(MLPNetwork):
    """Deterministic policy mu(s) = tanh(MLP(s)) * action_scale + action_bias."""

    outputs_per_action = 1
    """MLP outputs per action dimension (SAC's actor: 2, a mean and a log-std)."""

    def __init__(
        self, num_obs: int, num_actions: int, action_low: float = -1.0, action_high: float = 1.0, **network
    ) -> None:
        """Build the MLP (``network``: MLPNetwork's hidden_dims, activation) and the action scale/bias
        buffers for actions in [action_low, action_high]."""
        super().__init__(num_obs, self.outputs_per_action * num_actions, **network)
        self.register_buffer("action_scale", torch.full((num_actions,), (action_high - action_low) / 2.0))
        self.register_buffer("action_bias", torch.full((num_actions,), (action_high + action_low) / 2.0))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions for a batch of observations [B, num_obs] -> [B, num_actions]."""
        # mu(s) = tanh(MLP(s)) * scale + bias
        return torch.tanh(self.mlp(obs)) * self.action_scale + self.action_bias


class Critic(MLPNetwork):
    """Action value Q(s, a) = MLP(cat(s, a))."""

    def __init__(self, num_obs: int, num_actions: int, **network) -> None:
        """Build the MLP over the concatenated observation and action (``network``: MLPNetwork's hidden_dims,
        activation)."""
        super().__init__(num_obs + num_actions, 1, **network)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q values [B] for observations [B, num_obs] and actions [B, num_actions]."""
        return self.mlp(torch.cat((obs, actions), dim=-1)).squeeze(-1)


class ReplayBuffer:
    """Ring buffer of transitions in preallocated tensors, sampled into preallocated batch tensors.

    Fields: ``obs`` s_t, ``actions`` a_t, ``rewards`` r~_t (shaped), ``next_obs`` s'_t, ``terminated``,
    ``dones`` [d_t, d_t or d_{t+1}] (the masks of L_t and L_{t+1}) and, with look-ahead, ``next_next_obs``
    s'_{t+1}.
    """

    def __init__(
        self,
        capacity: int,
        batch_size: int,
        num_obs: int,
        num_actions: int,
        lookahead: bool,
        device: str = "cpu",
    ) -> None:
        """Allocate ``capacity`` transitions and one batch of ``batch_size``."""
        if capacity < batch_size or batch_size < 1:
            raise ValueError(
                f"algorithm.buffer_size is {capacity} with batch_size {batch_size};"
                " allowed: 1 <= batch_size <= buffer_size."
            )
        shapes = {
            "obs": (num_obs,),
            "actions": (num_actions,),
            "rewards": (),
            "next_obs": (num_obs,),
            "terminated": (),
            "dones": (2,),
        }
        if lookahead:
            shapes["next_next_obs"] = (num_obs,)
        self.capacity, self.batch_size, self.device = capacity, batch_size, device
        self.data = {k: torch.zeros(capacity, *s, device=device) for k, s in shapes.items()}
        self.batch = {k: torch.zeros(batch_size, *s, device=device) for k, s in shapes.items()}
        self._index = torch.zeros(batch_size, dtype=torch.long, device=device)
        self.size = 0
        self.pos = 0

    def add(self, **transitions: torch.Tensor) -> None:
        """Append N transitions (each field [N, ...]), overwriting the oldest when full."""
        n = next(iter(transitions.values())).shape[0]
        index = (self.pos + torch.arange(n, device=self.device)) % self.capacity
        for key, value in transitions.items():
            self.data[key].index_copy_(0, index, value.to(self.data[key].dtype))
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def state_dict(self) -> dict:
        """The stored transitions (the filled part only) and the ring position: a resumed run samples the same
        batches as one never stopped. Its size is the price of exact resume (up to buffer_size transitions)."""
        return {"size": self.size, "pos": self.pos, "data": {k: v[: self.size].clone() for k, v in self.data.items()}}

    def load_state_dict(self, state: dict) -> None:
        size = int(state["size"])
        if size > self.capacity or set(state["data"]) != set(self.data):
            raise ValueError(f"a replay buffer of {size} transitions with fields {sorted(state['data'])} does not "
                             f"fit this one ({self.capacity}, {sorted(self.data)}).")
        for k, v in state["data"].items():
            self.data[k][:size].copy_(v)
        self.size, self.pos = size, int(state["pos"])

    def sample(self) -> dict[str, torch.Tensor]:
        """A uniform batch with replacement, written into the preallocated batch tensors (reused per call)."""
        torch.randint(self.size, (self.batch_size,), out=self._index, device=self.device)
        for key, value in self.data.items():
            torch.index_select(value, 0, self._index, out=self.batch[key])
        return self.batch


class GaussianNoise:
    """Exploration noise eps ~ N(0, std^2), independent per step."""

    def __init__(self, num_envs: int, num_actions: int, std: float = 0.1, device: str = "cpu") -> None:
        """Noise for [num_envs, num_actions] actions."""
        self.std, self.shape, self.device = std, (num_envs, num_actions), device

    def sample(self) -> torch.Tensor:
        """One noise draw [num_envs, num_actions]."""
        # eps = std * N(0, 1)
        return self.std * torch.randn(self.shape, device=self.device)

    def reset(self, dones: torch.Tensor) -> None:
        """Stateless: nothing to reset."""

    def state_dict(self) -> dict:
        """Stateless: empty."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Stateless: nothing to load."""


class OrnsteinUhlenbeckNoise:
    """Temporally correlated exploration noise (Uhlenbeck & Ornstein 1930), reset per episode."""

    def __init__(
        self,
        num_envs: int,
        num_actions: int,
        theta: float = 0.15,
        sigma: float = 0.2,
        dt: float = 1.0,
        mu: float = 0.0,
        device: str = "cpu",
    ) -> None:
        """Noise state x = mu for [num_envs, num_actions] actions."""
        self.theta, self.sigma, self.dt, self.mu = theta, sigma, dt, mu
        self.x = torch.full((num_envs, num_actions), mu, device=device)

    def sample(self) -> torch.Tensor:
        """Advance and return the noise state [num_envs, num_actions]."""
        # x <- x + theta * (mu - x) * dt + sigma * sqrt(dt) * N(0, 1)
        self.x += self.theta * (self.mu - self.x) * self.dt + self.sigma * math.sqrt(
            self.dt
        ) * torch.randn_like(self.x)
        return self.x.clone()

    def reset(self, dones: torch.Tensor) -> None:
        """Set the state of envs whose episode ended back to mu."""
        self.x[dones.bool()] = self.mu

    def state_dict(self) -> dict:
        """The noise state."""
        return {"x": self.x.clone()}

    def load_state_dict(self, state: dict) -> None:
        """Restore the noise state."""
        self.x.copy_(state["x"])


NOISES: dict[str, type] = {"gaussian": GaussianNoise, "ou": OrnsteinUhlenbeckNoise}
"""Exploration noises by ``noise.type``."""


def make_noise(
    cfg: dict | None, num_envs: int, num_actions: int, device: str
) -> GaussianNoise | OrnsteinUhlenbeckNoise:
    """Exploration noise from ``{"type": ..., <params>}`` (default Gaussian, std 0.1).

    Raises:
        ValueError: For an unknown type or parameter.
    """
    params = dict(cfg or {"type": "gaussian"})
    kind = params.pop("type", "gaussian")
    if kind not in NOISES:
        raise ValueError(f"algorithm.noise.type is {kind!r}; allowed: {', '.join(NOISES)}.")
    allowed = [
        p
        for p in inspect.signature(NOISES[kind]).parameters
        if p not in ("num_envs", "num_actions", "device")
    ]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(f"algorithm.noise has {unknown} for type {kind!r}; allowed: {allowed}.")
    return NOISES[kind](num_envs, num_actions, device=device, **params)


class DDPG:
    """Deep Deterministic Policy Gradient with target networks, replay buffer and shaped TD targets.

    Reference:
        - Lillicrap et al. "Continuous control with deep reinforcement learning." ICLR (2016).
    """

    actor: Actor
    """The policy mu(s)."""

    critic: Critic
    """The action value Q(s, a)."""

    value_shaping = True
    """The critic hook: the runner passes a shaping of the critic's estimates (``lyapunov_value``) as ``shaping``."""

    actor_class: type[nn.Module] = Actor
    critic_class: type[nn.Module] = Critic
    """The networks ``construct_algorithm`` builds unless the cfg's actor/critic ``class_name`` says otherwise
    (subclasses name their own: TD3 a twin critic, SAC a squashed Gaussian actor)."""

    def __init__(
        self,
        actor: Actor,
        critic: Critic,
        buffer: ReplayBuffer,
        num_envs: int,
        obs_groups: list[str] | tuple[str, ...] = ("policy",),
        gamma: float = 0.99,
        tau: float = 0.005,
        learning_rate: float = 3e-4,
        betas: tuple[float, float] | list[float] = (0.9, 0.999),
        noise: dict | None = None,
        shaping: Shaping | None = None,
        device: str = "cpu",
    ) -> None:
        """Set up targets, optimizers, noise and shaping.

        Args:
            actor: Policy network.
            critic: Q network.
            buffer: Replay buffer; its batch size is the update's batch size (paper: 32).
            num_envs: Number of envs stepping together.
            obs_groups: Observation groups concatenated into the network input.
            gamma: Discount factor.
            tau: Polyak factor of the target networks.
            learning_rate: Adam learning rate of actor and critic.
            betas: Adam's (beta1, beta2).
            noise: Exploration noise config ``{"type": "gaussian" | "ou", <params>}``.
            shaping: The run's Shaping (``pipeline.shaping``; None: ``none``): read only for its value term
                (the critic hook); the runner applies its reward term before ``store``.
            device: Torch device.
        """
        self.device = device
        self.actor, self.critic = actor.to(device), critic.to(device)
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.buffer = buffer
        self.num_envs = num_envs
        self.obs_groups = list(obs_groups)
        self.gamma, self.tau, self.learning_rate = gamma, tau, learning_rate
        self.batch_size = buffer.batch_size
        self.shaping = shaping if shaping is not None else Shaping(None, gamma)
        if self.shaping.shapes_values and "next_next_obs" not in buffer.data:
            raise ValueError(
                f"shaping {self.shaping.name!r} needs a replay buffer built with lookahead=True."
            )
        self.noise = make_noise(noise, num_envs, actor.action_scale.numel(), device)
        self._action_low = self.actor.action_bias - self.actor.action_scale
        self._action_high = self.actor.action_bias + self.actor.action_scale
        self.actor_optimizer = self._adam(self.actor, learning_rate, betas)
        self.critic_optimizer = self._adam(self.critic, learning_rate, betas)
        # Parameter lists for the one-call Polyak update
        self._online_params = [*self.actor.parameters(), *self.critic.parameters()]
        self._target_params = [*self.target_actor.parameters(), *self.target_critic.parameters()]

    @staticmethod
    def _adam(module: nn.Module, lr: float, betas: tuple[float, float] | list[float]) -> torch.optim.Adam:
        """Adam, fused where torch supports it on the device, else multi-tensor (foreach)."""
        betas = (float(betas[0]), float(betas[1]))
        try:
            return torch.optim.Adam(module.parameters(), lr=lr, betas=betas, fused=True)
        except (RuntimeError, TypeError):
            return torch.optim.Adam(module.parameters(), lr=lr, betas=betas, foreach=True)

    def _flat_obs(self, obs: TensorDict) -> torch.Tensor:
        """Network input: the configured observation groups concatenated."""
        return torch.cat([obs[group] for group in self.obs_groups], dim=-1).to(self.device)

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Exploration actions clip(mu(s) + scale * eps, low, high)."""
        with torch.no_grad():
            # a = clip(mu(s) + action_scale * eps, bias - scale, bias + scale)
            actions = self.actor(self._flat_obs(obs)) + self.actor.action_scale * self.noise.sample()
            return actions.clamp(self._action_low, self._action_high)

    def act_random(self, obs: TensorDict) -> torch.Tensor:
        """Uniform random actions in the action bounds (warm-up)."""
        # a ~ U(bias - scale, bias + scale)
        num_envs = obs.batch_size[0]
        uniform = 2.0 * torch.rand(num_envs, self.actor.action_scale.numel(), device=self.device) - 1.0
        return uniform * self.actor.action_scale + self.actor.action_bias

    def act_inference(self, obs: TensorDict) -> torch.Tensor:
        """Deterministic actions mu(s)."""
        with torch.no_grad():
            return self.actor(self._flat_obs(obs))

    def store(self, transition: dict[str, torch.Tensor]) -> None:
        """Add one shaped transition per env (the runner's, ``pipeline.runners.holdback``) to the replay buffer."""
        self.buffer.add(
            obs=transition["obs"],
            actions=transition["actions"],
            rewards=transition["rewards"],
            next_obs=transition["next_obs"],
            terminated=transition["terminated"],
            # Masks of L_t and L_{t+1}: d_t, and d_t or d_{t+1} (s'_{t+1} is in a new episode after d_t)
            dones=torch.stack((transition["dones"], torch.maximum(transition["dones"], transition["next_dones"])),
                              dim=-1),
            **({"next_next_obs": transition["next_next_obs"]} if "next_next_obs" in self.buffer.data else {}),
        )

    def reset(self, dones: torch.Tensor) -> None:
        """Restart the exploration noise of the envs whose episode ended."""
        self.noise.reset(dones.bool())

    @property
    def can_update(self) -> bool:
        """Whether the replay buffer holds at least one batch."""
        return self.buffer.size >= self.batch_size

    def update(self) -> dict[str, torch.Tensor]:
        """One critic step, one actor step and a Polyak update on a sampled batch; losses as 0-d tensors."""
        b = self.buffer.sample()
        # Critic estimates: V_t = Q(s_t, a_t), V_{t+1} = Q'(s'_t, mu'(s'_t)), V_{t+2} = Q'(s'_{t+1}, ...)
        with torch.no_grad():
            if self.shaping.shapes_values:
                next_obs = torch.cat((b["next_obs"], b["next_next_obs"]))
                next_q, next_next_q = self.target_critic(next_obs, self.target_actor(next_obs)).chunk(2)
            else:
                # V_{t+2} is not read by shapings that leave the critic's estimates alone
                next_q = next_next_q = self.target_critic(b["next_obs"], self.target_actor(b["next_obs"]))
        q = self.critic(b["obs"], b["actions"])
        # L_t, L_{t+1}: V_t, V_{t+1} or Lyapunov-shaped, L_t = V_t + eta * (gamma * (1 - d_t) * V_{t+1} - V_t)
        shaped_q, shaped_next_q = self.shaping.values(torch.stack((q, next_q, next_next_q)), b["dones"].T)
        # TD target: y = r~_t + gamma * (1 - terminated_t) * L_{t+1}; critic loss: mean (L_t - y)^2
        target = b["rewards"] + self.gamma * (1.0 - b["terminated"]) * shaped_next_q
        critic_loss = (shaped_q - target).pow(2).mean()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        # Actor loss: -mean Q(s, mu(s)), with the critic's weights frozen
        self.critic.requires_grad_(False)
        actor_loss = -self.critic(b["obs"], self.actor(b["obs"])).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.critic.requires_grad_(True)

        # Polyak: theta' <- theta' + tau * (theta - theta')
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return {"critic": critic_loss.detach(), "actor": actor_loss.detach()}

    def train_mode(self) -> None:
        """Set train mode for learnable models."""
        self.actor.train()
        self.critic.train()

    def eval_mode(self) -> None:
        """Set evaluation mode for learnable models."""
        self.actor.eval()
        self.critic.eval()

    def get_policy(self) -> Actor:
        """The deterministic policy network (tensor in, actions out)."""
        return self.actor

    def modules(self) -> list[nn.Module]:
        """The learned networks (the train stage checks their parameters for NaN)."""
        return [self.actor, self.critic]

    def optimizers(self) -> list[torch.optim.Optimizer]:
        """Every optimizer (a changed learning rate is set in each of their param groups)."""
        return [self.actor_optimizer, self.critic_optimizer]

    CHECKPOINT_PARTS: dict[str, tuple[str, ...]] = {
        "actor": ("actor",),
        "critic": ("critic",),
        "target": ("target_actor", "target_critic"),
        "optimizer": ("actor_optimizer", "critic_optimizer"),
        "noise": ("noise",),
        "buffer": ("buffer",),
    }
    """What `save` writes and `load` reads: ``load_cfg`` key -> the attributes it covers, each saved as
    ``<attribute>_state_dict``. A subclass with other parts (SAC: a temperature, no target actor) lists its own."""

    def save(self) -> dict:
        """Return a dict of every part of CHECKPOINT_PARTS: models, optimizers, noise and the replay buffer."""
        return {f"{attr}_state_dict": getattr(self, attr).state_dict()
                for attrs in self.CHECKPOINT_PARTS.values() for attr in attrs}

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        """Load the parts selected by ``load_cfg`` (keys of CHECKPOINT_PARTS, all by default); return whether to
        load counters too (``load_cfg["iteration"]``)."""
        if load_cfg is None:
            load_cfg = {**dict.fromkeys(self.CHECKPOINT_PARTS, True), "iteration": True}
        for key, attrs in self.CHECKPOINT_PARTS.items():
            if not load_cfg.get(key):
                continue
            for attr in attrs:
                part, state = getattr(self, attr), loaded_dict[f"{attr}_state_dict"]
                if isinstance(part, nn.Module):
                    part.load_state_dict(state, strict=strict)
                else:  # optimizers and the noise take no `strict`
                    part.load_state_dict(state)
        return bool(load_cfg.get("iteration", False))

    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> DDPG:
        """Build the algorithm ``algorithm.class_name`` names (DDPG or a subclass), its networks (``actor_class``,
        ``critic_class`` by default) and replay buffer from a train cfg (``pipeline.runners.train_cfg``)."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        # the runner resolved cfg["obs_groups"] (rsl_rl's resolve_obs_groups) before building the algorithm
        groups = cfg["obs_groups"]["actor"]
        if cfg["obs_groups"]["critic"] != groups:
            raise ValueError(
                f"obs_groups.critic is {cfg['obs_groups']['critic']} and obs_groups.actor {groups};"
                " allowed: the same groups (the replay buffer stores one observation)."
            )
        num_obs = sum(obs[group].shape[-1] for group in groups)
        actor_cfg, critic_cfg = dict(cfg.get("actor", {})), dict(cfg.get("critic", {}))
        actor_class = resolve_callable(actor_cfg.pop("class_name", alg_class.actor_class))
        critic_class = resolve_callable(critic_cfg.pop("class_name", alg_class.critic_class))
        actor = actor_class(num_obs, env.num_actions, **actor_cfg)
        critic = critic_class(num_obs, env.num_actions, **critic_cfg)
        shaping = alg_cfg.get("shaping")
        buffer = ReplayBuffer(
            int(alg_cfg.pop("buffer_size", 500_000)),
            int(alg_cfg.pop("batch_size", 32)),
            num_obs,
            env.num_actions,
            lookahead=shaping is not None and shaping.shapes_values,
            device=device,
        )
        return alg_class(actor, critic, buffer, env.num_envs, obs_groups=groups, device=device, **alg_cfg)
