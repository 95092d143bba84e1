"""The navigation task behind rsl_rl's VecEnv, shared by both engines.

Robot motion, goals, rewards, terminations and observations live here, in torch, for N envs at
once. An engine only supplies the LiDAR: `_cast(ids)` returns ranges for the envs `ids` at their
current poses, and `_place(ids)` moves its bodies there (pybullet) or does nothing (batched);
`_lidar_at(pose, ...)` reads every env at given poses (the batched engine's reads nothing else).

A step is `advance`, a pure function of the state (motion, LiDAR, reward, ends, observation), then its results
written as the new state, then the resets of the envs that ended. With the batched engine `advance` can be
compiled ahead of time (envs/step_kernel.py); the resets, rare and drawing from the generator, stay eager.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any, NamedTuple

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from envs.config import is_int, require
from envs.geometry import free
from envs.layout import LayoutSampler
from envs.observation import beam_angles, clip_ranges, goal_geometry, observation_size, observe, velocity
from envs.rewards import Reward, StepData, wrap_angle
from envs.world import World


class NaNActionError(ValueError):
    """An action was NaN or infinite: the policy that produced it has diverged."""


NAN_ACTIONS = "actions contain NaN or infinity: every action must be a number in [-1, 1]."


class StepIn(NamedTuple):
    """What one step reads of the env's state ([N, ...] tensors; layout: envs.layout's per-env obstacles or None)."""

    pose: torch.Tensor
    goal: torch.Tensor
    d_prev: torch.Tensor
    d0: torch.Tensor
    length: torch.Tensor  # episode_length_buf
    sim_steps: torch.Tensor
    world_steps: torch.Tensor
    ep_return: torch.Tensor
    ep_goals: torch.Tensor
    layout: dict[str, torch.Tensor] | None


class StepOut(NamedTuple):
    """What one step computes (NavVecEnv.advance), before any env is reset."""

    pose: torch.Tensor
    sim_steps: torch.Tensor
    world_steps: torch.Tensor
    ranges: torch.Tensor
    d: torch.Tensor
    obs: torch.Tensor
    length: torch.Tensor
    ep_return: torch.Tensor
    ep_goals: torch.Tensor
    rewards: torch.Tensor
    collision: torch.Tensor
    reached: torch.Tensor
    time_outs: torch.Tensor
    dones: torch.Tensor
    respawn: torch.Tensor
    flags: torch.Tensor  # [2] bool: every action finite; some env ended or reached its goal (the resets to do)
    log: tuple[torch.Tensor, ...]  # each reward term's mean over the envs, in Reward.names' order


class NavVecEnv(VecEnv):
    """N TurtleBot3 envs: per-env auto-reset, ROBOTIS goal respawn, collision, goal and timeout."""

    num_actions = 2
    #: whether the engine's LiDAR (`_lidar_at`) reads only its arguments and writes nothing: then `advance` is pure
    pure_lidar = False
    #: the attributes holding one row per env ([N, ...] tensors): the state adapters may read or set env by env
    PER_ENV = ("pose", "goal", "ranges", "d0", "d_prev", "episode_length_buf", "sim_steps", "world_steps",
               "ep_return", "ep_goals", "obs")

    def __init__(self, world: World, num_envs: int, seed: int = 0, device: str = "cpu"):
        require(is_int(num_envs) and num_envs > 0, "num_envs", num_envs, "must be an integer > 0")
        c = world.cfg
        self.world, self.cfg, self.num_envs, self.device = world, c, num_envs, torch.device(device)
        self.max_episode_length = int(c["max_episode_steps"])
        self.dt = float(c["control_dt"])
        r, lid, g = c["robot"], c["lidar"], c["goal"]
        self.v_min, self.v_max, self.w_max = float(r["v_min"]), float(r["v_max"]), float(r["w_max"])
        self.beams = int(lid["beams"])
        self.range_min, self.range_max = float(lid["range_min"]), float(lid["range_max"])
        self.noise_std, self.mount = float(lid["noise_std"]), float(lid["mount_offset"])
        self.collision_range, self.reach = float(c["collision_range"]), float(g["reach_distance"])
        # env.goal.on_reach: respawn (a new goal, the episode goes on: ROBOTIS noetic) | end (ROS 2's stages);
        # env.goal.on_failure: keep the goal after a collision or a timeout (noetic) | new (ROS 2's
        # task_failed_callback). Reaching a goal that ends the episode always draws a new one.
        self.respawn_goal = g["on_reach"] == "respawn"
        self.keep_goal_on_failure = g["on_failure"] == "keep"
        self.obstacle_info = bool(c["observation"]["obstacle_info"])
        self.num_obs = observation_size(c)
        self.reward = Reward(c["reward"])
        self._advance = self.advance  # the step's pure part; envs/step_kernel.py swaps in its compiled form
        self.gen = torch.Generator(device=self.device).manual_seed(int(seed))

        kw = {"device": self.device, "dtype": torch.float32}
        self.beam_angles = beam_angles(self.beams, lid["layout"]).to(self.device)
        self.spawn = torch.tensor(r["spawn"], **kw)
        self.first_goal = torch.tensor(g["first"], **kw)
        self.goal_grid = torch.tensor(world.goal_grid, **kw)  # [M, 2]
        self.min_sep = float(g["min_separation"])
        self.random_spawn = bool(r["randomize_spawn"])
        self.spawn_clearance = float(r["spawn_clearance"])
        self.spawn_grid = self._free_positions(self.spawn_clearance) if self.random_spawn else None
        # env.layout.randomize: every env draws its own obstacles at each episode reset (envs/layout.py)
        lay = c.get("layout") or {}
        self.layout = None
        if lay.get("randomize"):
            keep = [list(map(float, r["spawn"][:2])), list(map(float, g["first"]))]
            self.layout = LayoutSampler(lay, world.half, keep, world.shapes, num_envs, seed, self.device)
            self.goal_clearance = float(lay.get("goal_clearance", 0.35))
            self.goal_ok = torch.ones(num_envs, len(self.goal_grid), dtype=torch.bool, device=self.device)
            self._update_goal_ok(torch.arange(num_envs))

        n = num_envs
        self.pose = self.spawn.repeat(n, 1)  # [N, 3] x, y, yaw
        self.goal = self.first_goal.repeat(n, 1)  # [N, 2]
        self.ranges = torch.zeros(n, self.beams, **kw)
        self.d0 = torch.zeros(n, **kw)  # distance when the current goal was spawned
        self.d_prev = torch.zeros(n, **kw)  # distance at the previous step
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        # control steps since each env's last reset: its simulated time (moving obstacles) is sim_steps * dt
        self.sim_steps = torch.zeros(n, dtype=torch.long, device=self.device)
        # control steps since the env was created, never reset: the "world" clock of a motion (envs/geometry.py)
        self.world_steps = torch.zeros(n, dtype=torch.long, device=self.device)
        self.ep_return = torch.zeros(n, **kw)
        self.ep_goals = torch.zeros(n, **kw)
        self.obs = torch.zeros(n, self.num_obs, **kw)
        self._initialised = False

    # ---- engine hooks -------------------------------------------------------------------------
    @abstractmethod
    def _cast(self, ids: torch.Tensor | None) -> torch.Tensor:
        """Ranges [len(ids), beams] (raw hit distances, range_max where none) at the current poses."""

    def _place(self, ids: torch.Tensor | None) -> None:
        """Move the engine's bodies (robot, goal marker) to the current poses and goals."""

    def _relayout(self, ids: torch.Tensor) -> None:
        """Rebuild the engine's bodies of the envs `ids` after their layouts were drawn anew (env.layout)."""

    def _update_goal_ok(self, ids: torch.Tensor) -> None:
        """Which grid goals each env of `ids` may get: clear of its layout's obstacles by goal_clearance."""
        grid = self.goal_grid.cpu()[None].expand(len(ids), -1, -1)
        self.goal_ok[ids] = self.layout.free(ids.cpu(), grid, self.goal_clearance).to(self.device)

    # ---- rsl_rl VecEnv --------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        if not self._initialised:
            self.reset()
        return TensorDict({"policy": self.obs}, batch_size=[self.num_envs], device=self.device)

    def reset(self) -> TensorDict:
        """Reset every env to an episode's start: the spawn pose (env.robot.spawn, or a random free pose and yaw
        with randomize_spawn) and the world's first goal (env.goal.first, e.g. stage 2's (0.6, 0); the episodes
        after it, auto-reset in step, get sampled goals). Random layouts (env.layout) stay as last drawn."""
        poses = self._spawn_poses(self.num_envs) if self.random_spawn else self.spawn.repeat(self.num_envs, 1)
        return self.reset_to(poses, self.first_goal.repeat(self.num_envs, 1))

    def sim_time(self, ids: torch.Tensor | None = None) -> torch.Tensor:
        """Simulated seconds since each env's last reset (where its moving obstacles are). [N] or [len(ids)]"""
        return self._seconds(self.sim_steps if ids is None else self.sim_steps[ids])

    def _seconds(self, steps: torch.Tensor) -> torch.Tensor:
        # control steps as simulated seconds, in float32 as a clock has always been read (then widened for motions)
        return steps.to(torch.float32) * self.dt

    def motion_times(self, ids: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Each motion clock's time (s, float64) for the envs `ids`: "episode" (sim_time) and "world" (since the env
        was created). [N] or [len(ids)] each"""
        sel = slice(None) if ids is None else ids
        return self.clock_times(self.sim_steps[sel], self.world_steps[sel])

    def clock_times(self, sim_steps: torch.Tensor, world_steps: torch.Tensor) -> dict[str, torch.Tensor]:
        """motion_times of the envs at those step counts [K] (each clock's seconds, float64)."""
        return {"episode": self._seconds(sim_steps).double(), "world": self._seconds(world_steps).double()}

    def reset_to(self, poses: torch.Tensor, goals: torch.Tensor, steps: torch.Tensor | None = None,
                 world_steps: torch.Tensor | None = None) -> TensorDict:
        """Put env i at pose poses[i] = (x, y, yaw) with goal goals[i], at simulated step steps[i] of its episode
        (default 0: the moving obstacles where a reset puts them) and world_steps[i] of its world clock (default:
        where it is; motions with clock=world read it); returns the observations there."""
        poses = torch.as_tensor(poses, dtype=torch.float32, device=self.device)
        goals = torch.as_tensor(goals, dtype=torch.float32, device=self.device)
        n = self.num_envs
        require(tuple(poses.shape) == (n, 3), "poses", tuple(poses.shape), f"must have shape ({n}, 3)")
        require(tuple(goals.shape) == (n, 2), "goals", tuple(goals.shape), f"must have shape ({n}, 2)")
        self.pose.copy_(poses)
        self.goal.copy_(goals)
        self.episode_length_buf.zero_()
        self.sim_steps.copy_(torch.zeros(n, dtype=torch.long) if steps is None else torch.as_tensor(steps))
        if world_steps is not None:
            self.world_steps.copy_(torch.as_tensor(world_steps))
        self.ep_return.zero_()
        self.ep_goals.zero_()
        self._place(None)
        self.ranges = self._read_lidar(None)
        self._start_goal(None)
        self._initialised = True
        return TensorDict({"policy": self.obs}, batch_size=[n], device=self.device)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """One 0.2 s control step for every env. actions [N, 2] in [-1, 1] (clipped); another shape, NaN or
        infinity is an error."""
        obs, rewards, dones, extras = self.step_tensors(actions)
        return TensorDict({"policy": obs}, batch_size=[self.num_envs], device=self.device), rewards, dones, extras

    def step_tensors(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """`step` with the observations as the bare [N, D] tensor (the numpy adapters need no TensorDict)."""
        if not self._initialised:
            self.reset()
        actions = torch.as_tensor(actions, dtype=torch.float32, device=self.device)
        if tuple(actions.shape) != (self.num_envs, 2):  # never broadcast or drop a column: one (v, w) per env
            raise ValueError(f"actions of shape {tuple(actions.shape)} are invalid: must be ({self.num_envs}, 2), one "
                             "action in [-1, 1]^2 per env.")
        # +-inf too: a diverged policy's, not a command to clip. advance says so in its flags; where something would
        # change before they are read (a LiDAR noise draw, an engine that moves its bodies), it is checked first
        if (self.noise_std > 0 or not self.pure_lidar) and not bool(torch.isfinite(actions).all()):
            raise NaNActionError(NAN_ACTIONS)
        # the pure part of the step (envs/step_kernel.py may run it compiled), then its results made the state
        out = self._advance(self._step_in(), actions, self._noise())
        finite, any_end = out.flags.tolist()  # one read of two values: each read of a tensor costs ~5 us here
        if not finite:
            raise NaNActionError(NAN_ACTIONS)
        self._commit(out)
        terminal_obs, terminal_pose, episode = self.obs, self.pose, None
        collision, reached, dones = out.collision, out.reached, out.dones
        if any_end:
            terminal_obs, terminal_pose = self.obs.clone(), self.pose.clone()
            ended = dones.nonzero().squeeze(1)
            # the one count of episode totals: the episodes that end here, in the order of dones.nonzero()
            episode = {
                "return": self.ep_return[ended].clone(),
                "length": self.episode_length_buf[ended].float(),
                "goals": self.ep_goals[ended].clone(),
                "collision": collision[ended].float(),
            }
            self._respawn_goals(out.respawn.nonzero().squeeze(1))
            self._reset_envs(ended, reached[ended])
        extras = {
            "time_outs": out.time_outs,
            "goal_reached": reached,
            "collision": collision,
            "terminal_obs": terminal_obs,
            "terminal_pose": terminal_pose,
            # each reward term's mean over the envs this step (rsl_rl's Logger averages them per iteration)
            "log": {f"reward/{k}": v for k, v in zip(self.reward.names, out.log, strict=True)},
        }
        if episode is not None and len(episode["return"]):
            extras["episode"] = episode  # only on steps where episodes end: nothing zero-filled to average in
        return self.obs, out.rewards, dones, extras

    def advance(self, s: StepIn, actions: torch.Tensor, noise: torch.Tensor | None) -> StepOut:
        """The step as a pure function of the state `s`: motion, LiDAR, reward, ends and observation, no reset and
        no write to the env (the batched engine's LiDAR reads nothing else either, so envs/step_kernel.py can
        compile it). `noise`: the LiDAR noise [N, beams] drawn for this step, None without any."""
        v, w = velocity(actions, self.v_min, self.v_max, self.w_max)  # clipped to [-1, 1] (envs/observation.py)
        pose, sim_steps, world_steps, ranges = self._motion(s, v, w, noise)
        d, heading = self._goal_geometry(pose, s.goal)
        collision = ranges.amin(1) < self.collision_range
        reached = d < self.reach
        rewards, parts = self.reward(StepData(heading, d, s.d_prev, s.d0, w, reached, collision, self.v_max, self.dt))
        length = s.length + 1
        terminated = collision | (reached & (not self.respawn_goal))
        time_outs = (length >= self.max_episode_length) & ~terminated
        dones = terminated | time_outs
        respawn = reached & ~dones
        return StepOut(
            pose, sim_steps, world_steps, ranges, d, self._observe(pose, s.goal, ranges, d, heading), length,
            s.ep_return + rewards, s.ep_goals + reached.float(), rewards, collision, reached, time_outs, dones,
            respawn, torch.stack((torch.isfinite(actions).all(), (dones | respawn).any())),
            tuple(v.mean() for v in parts.values()))

    def _motion(self, s: StepIn, v: torch.Tensor, w: torch.Tensor, noise: torch.Tensor | None):
        """Every robot driven at v (m/s) and omega (rad/s) [N] for one control step from `s`: its new pose, clocks
        and (clipped) LiDAR ranges there."""
        pose = self._integrate(s.pose, v, w)
        sim_steps, world_steps = s.sim_steps + 1, s.world_steps + 1
        return pose, sim_steps, world_steps, self._sensed(self._lidar_at(pose, sim_steps, world_steps, s.layout), noise)

    def _sensed(self, ranges: torch.Tensor, noise: torch.Tensor | None) -> torch.Tensor:
        """What the LiDAR reads from raw hit distances: plus its noise (env.lidar.noise_std), clipped to its range."""
        if noise is not None:
            ranges = ranges + self.noise_std * noise
        return clip_ranges(ranges, self.range_min, self.range_max)

    def _step_in(self) -> StepIn:
        layout = self.layout.tensors(None) if self.layout is not None else None
        return StepIn(self.pose, self.goal, self.d_prev, self.d0, self.episode_length_buf, self.sim_steps,
                      self.world_steps, self.ep_return, self.ep_goals, layout)

    def _noise(self, k: int | None = None) -> torch.Tensor | None:
        """The LiDAR noise of k envs' next reading (default: every env), None without any. Drawn before the step's
        pure part, where a reading is made: the generator's stream is the same whichever way the step runs."""
        if self.noise_std > 0:
            return torch.randn((self.num_envs if k is None else k, self.beams), generator=self.gen, device=self.device)
        return None

    def _commit(self, out: StepOut) -> None:
        # the step's new tensors become the state, as the observations always did: a tensor handed out (extras'
        # terminal_pose, an observation) is never written by a later step; resets then write into these new ones
        self.pose, self.sim_steps, self.world_steps = out.pose, out.sim_steps, out.world_steps
        self.episode_length_buf, self.ep_return, self.ep_goals = out.length, out.ep_return, out.ep_goals
        self.ranges, self.d_prev, self.obs = out.ranges, out.d, out.obs

    def move(self, v: torch.Tensor, w: torch.Tensor) -> None:
        """The motion half of `step`: every robot driven at v (m/s) and omega (rad/s) [N] for one control step, the
        clocks advanced, its LiDAR read at the new pose; no reward, end or observation. pipeline.ros_world moves its
        robot with it at the commanded velocities themselves, which an action recovered from them would round."""
        self.pose, self.sim_steps, self.world_steps, self.ranges = self._motion(self._step_in(), v, w, self._noise())

    def _lidar_at(self, pose: torch.Tensor, sim_steps: torch.Tensor, world_steps: torch.Tensor,
                  layout: dict[str, torch.Tensor] | None) -> torch.Tensor:
        """Raw ranges [N, beams] of every env at `pose` and those clocks. An engine whose LiDAR reads its own bodies
        (pybullet) puts the env there first; the batched engine casts them without writing anything."""
        self.pose.copy_(pose)
        self.sim_steps.copy_(sim_steps)
        self.world_steps.copy_(world_steps)
        self._place(None)
        return self._cast(None)

    def close(self) -> None:
        """Free the engine's resources (pybullet: its client); the batched engine holds none."""

    # ---- checkpoints ----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Everything the next step depends on (tensors only): a run resumed from it steps as if never stopped."""
        if not self._initialised:
            self.reset()
        out: dict[str, Any] = {k: getattr(self, k).clone() for k in self.PER_ENV}
        out["gen"] = self.gen.get_state()
        if self.layout is not None:
            out["layout"], out["goal_ok"] = self.layout.state(), self.goal_ok.clone()
        return out

    def set_state(self, state: dict[str, Any]) -> None:
        """Put every env where `state` (from `state()`) says, engine bodies included."""
        with torch.inference_mode():  # an env stepped in inference mode (rsl_rl's rollout, the adapters) holds
            self._set_state(state)   # inference tensors, which only accept in-place copies there

    def _set_state(self, state: dict[str, Any]) -> None:
        for k in self.PER_ENV:
            require(k in state, "checkpoint env state", sorted(state), f"lacks {k} (written by an older lyapnav)")
            have, want = tuple(state[k].shape), tuple(getattr(self, k).shape)
            require(have == want, "checkpoint env state", f"{k} {have}", f"must have shape {want} (this config)")
            getattr(self, k).copy_(state[k])
        self.gen.set_state(state["gen"])
        if self.layout is not None:
            self.layout.set_state(state["layout"])
            self.goal_ok.copy_(state["goal_ok"])
            self._relayout(torch.arange(self.num_envs))
        self._place(None)
        self._initialised = True

    # ---- task internals -------------------------------------------------------------------------
    def _integrate(self, pose: torch.Tensor, v: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """The poses [N, 3] after driving at v, omega [N] for one control step from `pose`."""
        # exact unicycle arc over dt: chord = v dt sinc(w dt / 2) along yaw + w dt / 2
        # (torch.sinc(x) = sin(pi x) / (pi x), hence the 2*pi)
        half_turn = w * (0.5 * self.dt)
        chord = v * self.dt * torch.sinc(half_turn / math.pi)
        mid = pose[:, 2] + half_turn
        return torch.stack((pose[:, 0] + chord * torch.cos(mid), pose[:, 1] + chord * torch.sin(mid),
                            wrap_angle(pose[:, 2] + 2 * half_turn)), 1)

    def _read_lidar(self, ids: torch.Tensor | None) -> torch.Tensor:
        ranges = self._cast(ids)
        return self._sensed(ranges, self._noise(len(ranges)))

    def lidar_origins(self, pose: torch.Tensor) -> torch.Tensor:
        """Where the beams start: the robot centre moved `mount_offset` along its heading. [N, 2]"""
        yaw = pose[:, 2]
        return pose[:, :2] + self.mount * torch.stack((torch.cos(yaw), torch.sin(yaw)), 1)

    def beam_world_angles(self, pose: torch.Tensor) -> torch.Tensor:
        """World-frame angle of every beam. [N, beams]"""
        return pose[:, 2:3] + self.beam_angles

    _goal_geometry = staticmethod(goal_geometry)

    def _observe(self, pose, goal, ranges, d=None, heading=None) -> torch.Tensor:
        if d is None:
            d, heading = goal_geometry(pose, goal)
        return observe(ranges, d, heading, self.obstacle_info)

    def sample_goals(self, previous: torch.Tensor, ids: torch.Tensor | None = None) -> torch.Tensor:
        """ROBOTIS respawnGoal: uniform over the static grid, rejecting |dx| < 1 and |dy| < 1 from the previous goal
        (and, with random layouts, goals near env `ids`' obstacles; default ids: every env).

        Sampling uniformly among the candidates that pass is rejection sampling without the loop.
        """
        near = ((self.goal_grid[None] - previous[:, None]).abs() < self.min_sep - 1e-9).all(-1)  # [K, M]
        weights = (~near).float()
        if self.layout is not None:
            ok = (self.goal_ok if ids is None else self.goal_ok[ids]).float()
            weights *= ok
            # nothing left: any goal clear of the layout (then the static grid, below)
            weights = torch.where(weights.sum(1, keepdim=True) == 0, ok, weights)
        # a previous goal that rules out every candidate (tiny arenas) falls back to the static grid
        weights[weights.sum(1) == 0] = 1.0
        return self.goal_grid[torch.multinomial(weights, 1, generator=self.gen).squeeze(1)]

    def _respawn_goals(self, ids: torch.Tensor) -> None:
        if ids.numel() == 0:
            return
        self.goal[ids] = self.sample_goals(self.goal[ids], ids)
        self._place(ids)
        self._start_goal(ids)

    def _start_goal(self, ids: torch.Tensor | None) -> None:
        """The envs `ids` (None: every env) start on their current goal, pose and ranges already set: d0 and
        d_prev (the progress reward's reference) are the distance to it, and the observation is made anew."""
        sel = slice(None) if ids is None else ids
        d, heading = self._goal_geometry(self.pose[sel], self.goal[sel])
        self.d0[sel] = d
        self.d_prev[sel] = d
        obs = self._observe(self.pose[sel], self.goal[sel], self.ranges[sel], d, heading)
        if ids is None:  # a new tensor: observations handed out before a reset stay as they were
            self.obs = obs
        else:
            self.obs[ids] = obs

    def _keeps_goal(self, ids: torch.Tensor, reached: torch.Tensor) -> torch.Tensor:
        """Which of the envs `ids`, whose episodes just ended (`reached`: at the goal), keep their goal into the next
        one: failures under on_failure=keep whose goal is still clear of their (new) layout. [len(ids)] bool"""
        keep = ~reached if self.keep_goal_on_failure else torch.zeros_like(reached)
        if self.layout is not None and bool(keep.any()):
            clear = self.layout.free(ids.cpu(), self.goal[ids].cpu()[:, None], self.goal_clearance)[:, 0]
            keep &= clear.to(self.device)
        return keep

    def _reset_envs(self, ids: torch.Tensor, reached: torch.Tensor) -> None:
        """A new episode for the envs `ids`: a new goal (or, where `reached` [len(ids)] is False and
        env.goal.on_failure = keep, the same one), the spawn pose, the counters at 0."""
        if ids.numel() == 0:
            return
        if self.layout is not None:  # a new episode, a new layout (its own generator: the task's draws stay put)
            self.layout.draw(ids.cpu())
            self._update_goal_ok(ids)
            self._relayout(ids)
        new = ids[~self._keeps_goal(ids, reached)]
        if new.numel():
            self.goal[new] = self.sample_goals(self.goal[new], new)
        self.pose[ids] = self._spawn_poses(len(ids), ids) if self.random_spawn else self.spawn
        self.episode_length_buf[ids] = 0
        self.sim_steps[ids] = 0
        self.ep_return[ids] = 0.0
        self.ep_goals[ids] = 0.0
        self._place(ids)
        self.ranges[ids] = self._read_lidar(ids)
        self._start_goal(ids)

    def _free_positions(self, margin: float) -> torch.Tensor:
        """Grid points (5 cm) at least `margin` from every wall face and obstacle surface at reset time. [K, 2]"""
        half = self.world.half
        axis = torch.arange(-half + margin, half - margin + 1e-9, 0.05, device=self.device)
        pts = torch.cartesian_prod(axis, axis).float()
        ok = free(self.world.shapes, half, pts.cpu(), margin).to(self.device)
        require(bool(ok.any()), "env.robot.spawn_clearance", margin, "leaves no free spawn position")
        return pts[ok]

    def _spawn_poses(self, k: int, ids: torch.Tensor | None = None) -> torch.Tensor:
        if self.layout is None:
            idx = torch.randint(len(self.spawn_grid), (k,), generator=self.gen, device=self.device)
        else:  # candidates from the static free grid; the first clear of the env's layout (else the first)
            ids = torch.arange(self.num_envs) if ids is None else ids
            cand = torch.randint(len(self.spawn_grid), (k, 32), generator=self.gen, device=self.device)
            ok = self.layout.free(ids.cpu(), self.spawn_grid.cpu()[cand.cpu()], self.spawn_clearance).to(self.device)
            idx = cand.gather(1, ok.float().argmax(1, keepdim=True)).squeeze(1)
        yaw = (torch.rand(k, generator=self.gen, device=self.device) * 2 - 1) * math.pi
        return torch.cat([self.spawn_grid[idx], yaw.unsqueeze(1)], 1)
