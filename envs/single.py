"""One env stepped one at a time: NavVecEnv's task for N = 1 in float32 scalars and small numpy arrays.

Gymnasium users (SB3, CleanRL) step a single env per call, where the vectorised core's ~150 small torch ops
cost more than the task itself. `SingleNavEnv` runs the same task without torch in the step:

    env = envs.single.make(cfg, backend="batched", seed=0)     # or backend="pybullet"
    obs = env.reset()                                          # float32 [num_obs]
    step = env.step(np.array([0.5, 0.0]))                       # step.obs, step.reward, step.done, ...

It reproduces `envs.make(cfg, 1, backend, seed)` number for number (tests/envs/test_single_env.py):

* arithmetic in np.float32 in the order torch does it (a Python constant becomes float32 first, as a
  wrapped scalar does in torch), with the transcendentals torch's CPU kernels call: torch.sin / torch.cos go
  through MKL's VML (vmsSin / vmsCos, exported by torch's own libtorch_cpu), atan2 / hypot / pow / sinc's sine
  through the C library's float functions (torch's scalar loop for tensors this small), and torch.sqrt is
  MKL's too (not correctly rounded, unlike numpy's). Where either library is missing (no MKL build, another
  libc), correctly rounded double math stands in: then values agree to float32 rounding;
* random numbers from one torch.Generator in NavVecEnv's order and shapes (multinomial for goals, randint and
  rand for spawns, randn for LiDAR noise); they are drawn only at resets and respawns, except the LiDAR noise
  (noise_std > 0 costs one torch.randn per step);
* moving obstacles where `Shape.motion.pose_at` puts them at sim_steps * dt, computed once per step index
  (sim_steps restarts at every reset) by the same torch code the engines run, then reused.

Configs it does not cover (a reward term without a scalar version here, per-episode layouts) raise
`Unsupported`; the gym wrapper then runs the vectorised env.
"""

from __future__ import annotations

import ctypes
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from omegaconf import DictConfig

from envs.config import choose, require
from envs.geometry import free, positions_at
from envs.nav_env import NaNActionError, observation_size
from envs.raycast import FORMS, AnalyticCaster
from envs.rewards import Reward, wrap_angle
from envs.world import World

F = np.float32
_PI = F(math.pi)  # torch casts a Python scalar to the tensor's float32 before the op
_TWO_PI = F(2 * math.pi)
_INF = F(np.inf)
_ZERO, _ONE, _TWO = F(0), F(1), F(2)


class Unsupported(ValueError):
    """This config needs the vectorised env (`envs.make(cfg, 1, backend)`); the message says why."""


# ---- float32 transcendentals as torch computes them on CPU ----------------------------------------------

def _mkl(name: str) -> Callable | None:
    """MKL VML's float32 routine vms<name>(n, in, out, mode) from torch's own library, or None."""
    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        fn = getattr(lib, f"vms{name}")
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint64]
    fn.restype = None
    return fn


def _libm(name: str, fallback: Callable[..., float], arity: int) -> Callable[..., float]:
    """The C library's float function `name` (what torch's scalar loop calls), else `fallback` in double."""
    try:
        fn = getattr(ctypes.CDLL(None), name)
    except (OSError, AttributeError):
        return fallback
    fn.argtypes, fn.restype = [ctypes.c_float] * arity, ctypes.c_float
    return fn


# torch.sin / cos / sqrt on CPU are MKL VML's (not correctly rounded: ~5% of sines and ~1% of square roots
# differ from numpy's by an ulp); correctly rounded numpy stands in where torch has no MKL
_VML = {name: (_mkl(name), fallback)
        for name, fallback in (("Sin", np.sin), ("Cos", np.cos), ("Sqrt", np.sqrt))}
_VML_MODE = 0x2 | 0x140000 | 0x100  # VML_HA | VML_FTZDAZ_OFF | VML_ERRMODE_IGNORE, as ATen's vml.h calls them
_sinf = _libm("sinf", math.sin, 1)
_atan2f = _libm("atan2f", math.atan2, 2)
_hypotf = _libm("hypotf", math.hypot, 2)
_powf = _libm("powf", math.pow, 2)
#: whether every routine above is the one torch calls (then results equal the vectorised env's bit for bit)
MATCHES_TORCH = all(mkl is not None for mkl, _ in _VML.values()) and _sinf is not math.sin and \
    _atan2f is not math.atan2 and _hypotf is not math.hypot and _powf is not math.pow


class _Vml:
    """Elementwise float32 functions (VML names: "Sin", "Cos", "Sqrt") of arrays of one shape, as torch
    computes them on CPU. Input `x` and outputs `out[i]` are buffers of their own: a ctypes call on cached
    pointers costs < 1 us, a numpy wrapper's pointer lookup as much again."""

    def __init__(self, shape: tuple[int, ...], *names: str):
        self.x = np.zeros(shape, np.float32)
        self.out = np.zeros((len(names), *shape), np.float32)  # one row per function
        # the arguments as ctypes objects, built once: ctypes converts nothing per call
        args = lambda i: (ctypes.c_int(self.x.size), ctypes.c_void_p(self.x.ctypes.data),  # noqa: E731
                          ctypes.c_void_p(self.out[i].ctypes.data), ctypes.c_uint64(_VML_MODE))
        self._mkl = [(_VML[n][0], args(i)) for i, n in enumerate(names)]
        self._fallbacks = [_VML[n][1] for n in names]
        if any(fn is None for fn, _ in self._mkl):
            self._mkl = None

    def __call__(self) -> np.ndarray:
        """Each function of `self.x` into its row of `self.out` (returned; overwritten by the next call)."""
        if self._mkl is not None:
            for fn, args in self._mkl:
                fn(*args)
        else:
            for i, fn in enumerate(self._fallbacks):
                self.out[i] = fn(self.x.astype(np.float64))
        return self.out


def _wrap(a: np.float32) -> np.float32:
    """envs.rewards.wrap_angle for one float32: remainder(a + pi, 2 pi) - pi (fmod is exact in double; the
    Python float it returns is a float32 value, and float32 arithmetic takes it as one)."""
    m = math.fmod(a + _PI, _TWO_PI)
    if m < 0:  # torch.remainder takes the divisor's sign
        m = m + _TWO_PI
    return m - _PI


# ---- reward terms, one float32 step at a time ------------------------------------------------------------

@dataclass
class ScalarStep:
    """envs.rewards.StepData for one env: float32 scalars and bools."""

    heading: np.float32
    distance: np.float32
    prev_distance: np.float32
    spawn_distance: np.float32
    omega: np.float32
    goal_reached: bool
    collision: bool
    v_max: float
    dt: float


def _progress(s: ScalarStep) -> np.float32:
    return (s.prev_distance - s.distance) / F(s.v_max * s.dt)


def _robotis_heading(s: ScalarStep, scale: float, decimals: int, turn_gain: float) -> np.float32:
    h = _wrap(s.heading - s.omega * F(turn_gain))
    y = F(1.0) - F(2.0) * abs(h) / _PI
    q = F(10.0**decimals)
    scaled = F(scale) * y * q
    return F(np.round(scaled)) / q * F(_powf(2.0, s.distance / max(s.spawn_distance, F(1e-6))))


SCALAR_TERMS: dict[str, Callable[..., np.float32]] = {
    "progress": _progress,
    "robotis_heading": _robotis_heading,
    "goal_reached": lambda s: _ONE if s.goal_reached else _ZERO,
    "collision": lambda s: _ONE if s.collision else _ZERO,
}
"""Scalar versions of envs.rewards.TERMS by the same names; a term missing here makes a config Unsupported."""


# ---- LiDAR engines: raw ranges for one origin and the beams' world angles ---------------------------------

class _Analytic:
    """envs.raycast.AnalyticCaster for one origin, in numpy float32: the same ops in the same order.

    Static and moving primitives go into one set of circles and one of segments (a minimum does not care
    which group a hit came from); the moving ones' forms are computed once per step index and kept.
    Forms are stacked: circles (centres [2, C], r2 [C]), segments (starts [2, S], directions [2, S]).
    """

    def __init__(self, world: World):
        caster = AnalyticCaster(world, "cpu")
        self.half, self.range_max = F(caster.half), F(caster.range_max)
        self.moving = caster.moving
        self.dt = float(world.cfg["control_dt"])
        self.static = self._stack({k: [[t.numpy()] for t in v] for k, v in caster.static.items()})
        self._forms: dict[int, dict[str, tuple[np.ndarray, ...]]] = {}
        beams = int(world.cfg["lidar"]["beams"])
        self._trig = _Vml((beams,), "Cos", "Sin")
        self._p = np.zeros((2, 1), np.float32)  # the origin, as a column against [2, K] forms
        self._sqrt: _Vml | None = None

    @staticmethod
    def _stack(parts: dict[str, list[list[np.ndarray]]]) -> dict[str, tuple[np.ndarray, ...]]:
        cols = {k: [np.concatenate(col) for col in v] for k, v in parts.items()}
        out = {}
        if "circles" in cols:
            cx, cy, r2 = cols["circles"]
            out["circles"] = (np.stack([cx, cy]), r2)
        if "segments" in cols:
            ax, ay, ex, ey = cols["segments"]
            out["segments"] = (np.stack([ax, ay]), np.stack([ex, ey]))
        return out

    def place(self, x, y, yaw, goal, step: int) -> None:
        """Nothing to move: the caster reads the primitives' positions from the step index."""

    def forms(self, step: int) -> dict[str, tuple[np.ndarray, ...]]:
        """The primitives' forms at step `step` (static ones first)."""
        if not self.moving:
            return self.static
        if step not in self._forms:
            # NavVecEnv.sim_time and AnalyticCaster.cast for one env, in torch, once per step index
            t = (torch.tensor([step]).to(torch.float32) * self.dt).to(torch.float64)
            x, y, yaw = positions_at(self.moving, t)
            parts: dict[str, list[list[np.ndarray]]] = {}
            for j, s in enumerate(self.moving):
                name, tensors = FORMS[s.kind](s, x[..., j], y[..., j], yaw[..., j])
                cols = parts.setdefault(name, [[] for _ in tensors])
                for col, v in zip(cols, tensors, strict=True):
                    col.append(v.to(torch.float32).numpy().reshape(-1))
            moving = self._stack(parts)
            merged = dict(self.static)
            for k, v in moving.items():
                if k in self.static:
                    v = tuple(np.concatenate([a, b], -1) for a, b in zip(self.static[k], v, strict=True))
                merged[k] = v
            self._forms[step] = merged
        return self._forms[step]

    def cast(self, px: np.float32, py: np.float32, angles: np.ndarray, step: int) -> np.ndarray:
        """Raw ranges [B] from (px, py) along the world angles `angles` [B] (float32)."""
        trig = self._trig
        trig.x[...] = angles
        u = trig()  # [2, B]: cos and sin of the beams
        p = self._p
        p[0, 0], p[1, 0] = px, py
        g = self.forms(step)
        # primitives along the first axis, beams along the last ([K, B]): numpy's minimum over K is then
        # an elementwise minimum of rows, several times faster than a reduction along rows
        with np.errstate(divide="ignore", invalid="ignore"):
            # the arena's faces (AnalyticCaster._arena), x and y stacked: (copysign(half, u) - p) / u.
            # torch's nan_to_num(inf) then minimum is fmin here: a NaN (0 / 0) never binds, and its +-inf ->
            # +-float32 max changes nothing below range_max or after clamp_min(0)
            t = (np.copysign(self.half, u) - p) / u
            d = np.minimum(np.maximum(np.fmin(t[0], t[1]), _ZERO), self.range_max)
            if "circles" in g:  # raycast._circles
                c, r2 = g["circles"]
                f = p - c  # fx, fy [2, C]
                fu = f[:, :, None] * u[:, None, :]  # fx ux, fy uy [2, C, B]
                b = fu[0] + fu[1]
                ff = f * f
                k = (ff[0] + ff[1] - r2)[:, None]
                disc = b * b - k
                if self._sqrt is None or self._sqrt.x.shape != disc.shape:
                    self._sqrt = _Vml(disc.shape, "Sqrt")  # [C, B]: the same shape at every step
                np.maximum(disc, _ZERO, out=self._sqrt.x)
                t = np.maximum(-b - self._sqrt()[0], _ZERO)
                hit = (disc >= _ZERO) & ((b <= _ZERO) | (k <= _ZERO))
                d = np.minimum(d, np.minimum.reduce(np.where(hit, t, _INF)))
            if "segments" in g:  # raycast._segments
                a, e = g["segments"]
                w = a - p  # wx, wy [2, S]
                q = e[::-1, :, None] * u[:, None, :]  # ux ey, uy ex [2, S, B]
                denom = q[0] - q[1]
                we = w * e[::-1]  # wx ey, wy ex
                t = (we[0] - we[1])[:, None] / denom
                wu = w[:, :, None] * u[::-1, None, :]  # wx uy, wy ux
                s = (wu[0] - wu[1]) / denom
                # raycast's (denom != 0) is implied: a zero denom makes s infinite or NaN
                hit = (t >= _ZERO) & (s >= _ZERO) & (s <= _ONE)
                d = np.minimum(d, np.minimum.reduce(np.where(hit, t, _INF)))
        return d

    def close(self) -> None:
        pass


class _Pybullet:
    """The pybullet engine's bodies for one env (its arena at the origin) and its rayTestBatch LiDAR."""

    def __init__(self, world: World):
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        from envs.urdf import write_urdfs

        self.world, self.dt = world, float(world.cfg["control_dt"])
        self.range_max = float(world.cfg["lidar"]["range_max"])
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        with tempfile.TemporaryDirectory() as tmp:  # the layout of envs/pybullet_engine.py, one env
            urdf = write_urdfs(world, tmp)
            load = lambda f: self.client.loadURDF(str(urdf[f]), [0, 0, 0], useFixedBase=True)  # noqa: E731
            self.arena = [load(f) for f in ("walls.urdf", "obstacles.urdf")]
            self.robot, self.goal = load("robot.urdf"), load("goal.urdf")
            self.movers = [load(f"moving_{k}.urdf") for k in range(len(world.moving))]
        self.client.setCollisionFilterGroupMask(self.robot, -1, 0, 0)  # rays never hit the robot
        self._reset = self.client.resetBasePositionAndOrientation
        self._rays = self.client.rayTestBatch
        self._placed_goal: tuple[float, float] | None = None
        self._mover_poses: dict[int, list[tuple[list[float], list[float]]]] = {}
        self._start = np.empty((int(world.cfg["lidar"]["beams"]), 3))
        self._start[:, 2] = float(world.cfg["lidar"]["height"])

    def place(self, x: np.float32, y: np.float32, yaw: np.float32, goal: tuple, step: int) -> None:
        reset = self._reset
        reset(self.robot, [float(x), float(y), 0.0], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        if self.movers:
            for body, (pos, quat) in zip(self.movers, self._movers_at(step), strict=True):
                reset(body, pos, quat)
        if self._placed_goal != goal:  # the goal marker only moves when the goal does
            reset(self.goal, [float(goal[0]), float(goal[1]), 0.0], [0.0, 0.0, 0.0, 1.0])
            self._placed_goal = goal

    def _movers_at(self, step: int) -> list[tuple[list[float], list[float]]]:
        if step not in self._mover_poses:
            # PybulletNavEnv._place for one env: positions_at at sim_time, in torch, once per step index
            t = (torch.tensor([step]).to(torch.float32) * self.dt).double()
            mx, my, myaw = (v.numpy()[0] for v in positions_at(self.world.moving, t))
            self._mover_poses[step] = [
                ([float(mx[k]), float(my[k]), 0.0], [0.0, 0.0, math.sin(float(myaw[k]) / 2),
                                                     math.cos(float(myaw[k]) / 2)])
                for k in range(len(self.movers))]
        return self._mover_poses[step]

    def cast(self, px: np.float32, py: np.float32, angles: np.ndarray, step: int) -> np.ndarray:
        # PybulletNavEnv._cast: rays in float64 from the LiDAR origin to range_max along each beam
        ang = angles.astype(np.float64)
        start = self._start
        start[:, 0], start[:, 1] = float(px), float(py)
        end = start.copy()
        end[:, 0] += self.range_max * np.cos(ang)
        end[:, 1] += self.range_max * np.sin(ang)
        hits = self._rays(start, end)
        if len(hits) != len(start):
            raise RuntimeError(f"pybullet returned {len(hits)} ray results for {len(start)} rays.")
        return np.array([h[2] if h[0] >= 0 else 1.0 for h in hits], dtype=np.float32) * self.range_max

    def close(self) -> None:
        self.client.disconnect()


ENGINES: dict[str, type] = {"batched": _Analytic, "pybullet": _Pybullet}


# ---- the task ----------------------------------------------------------------------------------------------

class Step(NamedTuple):
    """One control step's outcome, as NavVecEnv.step gives it for env 0."""

    obs: np.ndarray  # float32 [num_obs]: after the auto-reset or goal respawn, if any
    reward: np.float32
    done: bool  # terminated or timed out
    time_out: bool
    goal_reached: bool
    collision: bool
    terminal_obs: np.ndarray  # before the auto-reset / respawn (obs itself when neither happened)
    terminal_pose: tuple[np.float32, np.float32, np.float32]
    episode: dict[str, float] | None  # return, length, goals, collision of the episode that ended here


def unsupported(world: World) -> str | None:
    """Why the scalar core cannot run `world` (then the vectorised env does), or None."""
    c = world.cfg
    layout = c.get("layout") or {}
    if isinstance(layout, dict) and layout.get("randomize"):
        return "env.layout.randomize = true (per-episode layouts) needs the vectorised env"
    for name, term in c["reward"]["terms"].items():
        if term["fn"] not in SCALAR_TERMS:
            return (f"env.reward.terms.{name}.fn = {term['fn']!r} has no scalar version in "
                    "envs.single.SCALAR_TERMS")
    return None


class SingleNavEnv:
    """One TurtleBot3 env: NavVecEnv's step / reset / reset_to for N = 1, without torch in the step."""

    num_actions = 2

    def __init__(self, world: World, backend: str = "batched", seed: int = 0):
        engine = choose(ENGINES, "backend", backend)
        Reward(world.cfg["reward"])  # the vectorised env's checks of the terms, with its error messages
        reason = unsupported(world)
        if reason is not None:
            raise Unsupported(reason)
        c = world.cfg
        self.world, self.cfg, self.backend = world, c, backend
        self.max_episode_length = int(c["max_episode_steps"])
        self.dt = float(c["control_dt"])
        r, lid, g = c["robot"], c["lidar"], c["goal"]
        self.v_max = float(r["v_max"])
        self._v_min, self._v_scale = F(r["v_min"]), F(0.5 * (float(r["v_max"]) - float(r["v_min"])))
        self._w_max, self._half_dt, self._dt = F(r["w_max"]), F(0.5 * self.dt), F(self.dt)
        self.beams = int(lid["beams"])
        self.range_min, self.range_max = float(lid["range_min"]), float(lid["range_max"])
        self._range_min, self._range_max = F(self.range_min), F(self.range_max)
        self.noise_std, self._mount = float(lid["noise_std"]), F(lid["mount_offset"])
        self._noise_std = F(self.noise_std)
        self._collision_range, self._reach = F(c["collision_range"]), F(g["reach_distance"])
        self.respawn_goal = bool(g["respawn_on_reach"])
        self.obstacle_info = bool(c["observation"]["obstacle_info"])
        self.num_obs = observation_size(c)
        self._terms = [(SCALAR_TERMS[t["fn"]], F(t["weight"]), t.get("params") or {})
                       for t in c["reward"]["terms"].values()]
        self.gen = torch.Generator().manual_seed(int(seed))

        # constants as NavVecEnv builds them (in torch, once), kept as float32 numpy
        beam_angles = torch.arange(self.beams, dtype=torch.float32) * (2 * math.pi / self.beams)
        self.beam_angles = beam_angles.numpy()
        self._beam_bearing = wrap_angle(beam_angles).numpy()  # obstacle_info's bearing of beam k
        self.spawn = tuple(F(v) for v in r["spawn"])
        self.first_goal = tuple(F(v) for v in g["first"])
        self.goal_grid = torch.tensor(world.goal_grid, dtype=torch.float32)  # [M, 2]
        self._grid = self.goal_grid.numpy()
        self.min_sep = float(g["min_separation"])
        self._goal_weights: dict[tuple[float, float], torch.Tensor] = {}
        self.random_spawn = bool(r["randomize_spawn"])
        self.spawn_grid = self._free_positions(float(r["spawn_clearance"])) if self.random_spawn else None
        self._trig1 = _Vml((1,), "Cos", "Sin")

        self.engine = engine(world)
        self.x, self.y, self.yaw = self.spawn
        self.goal = self.first_goal
        self.ranges = np.zeros(self.beams, np.float32)
        self.d0 = self.d_prev = F(0)
        self.episode_length = self.sim_steps = 0
        self.ep_return, self.ep_goals = F(0), 0.0
        self.obs = np.zeros(self.num_obs, np.float32)
        self._initialised = False

    @property
    def pose(self) -> np.ndarray:
        """(x, y, yaw), float32 [3]."""
        return np.array([self.x, self.y, self.yaw], np.float32)

    def close(self) -> None:
        """Release the engine (the pybullet client)."""
        self.engine.close()

    # ---- resets -------------------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Spawn pose (random if configured) and the first goal; returns the observation."""
        pose = self._spawn_pose() if self.random_spawn else self.spawn
        return self.reset_to(pose, self.first_goal)

    def reset_to(self, pose, goal, steps: int = 0) -> np.ndarray:
        """The env at pose (x, y, yaw) with goal (x, y) at simulated step `steps`; returns the observation."""
        pose, goal = np.asarray(pose, np.float32).reshape(-1), np.asarray(goal, np.float32).reshape(-1)
        require(pose.shape == (3,), "pose", pose.shape, "must have 3 values (x, y, yaw)")
        require(goal.shape == (2,), "goal", goal.shape, "must have 2 values (x, y)")
        self.x, self.y, self.yaw = (F(v) for v in pose)
        self.goal = (F(goal[0]), F(goal[1]))
        self._start_episode(int(steps))
        self._initialised = True
        return self.obs

    # ---- one control step ---------------------------------------------------------------------------------
    def step(self, action) -> Step:
        """One control step. action (a0, a1) in [-1, 1] (clipped); NaN is an error."""
        if not self._initialised:
            self.reset()
        # float32 values as Python floats: comparisons are exact, and arithmetic with a float32 stays float32
        a0, a1 = np.asarray(action, np.float32).reshape(-1).tolist()
        if a0 != a0 or a1 != a1:
            raise NaNActionError("actions contain NaN: every action must be a number in [-1, 1].")
        a0, a1 = min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)
        v = (a0 + _ONE) * self._v_scale + self._v_min
        w = a1 * self._w_max
        self._integrate(v, w)
        self.sim_steps += 1
        self._place()
        self.ranges = ranges = self._read_lidar()

        d, heading = self._goal_geometry()
        collision = bool(np.minimum.reduce(ranges) < self._collision_range)
        reached = bool(d < self._reach)
        s = ScalarStep(heading, d, self.d_prev, self.d0, w, reached, collision, self.v_max, self.dt)
        reward = None
        for fn, weight, params in self._terms:  # the terms summed in order, in float32, as torch's sum(0)
            part = weight * fn(s, **params)
            reward = part if reward is None else reward + part

        self.episode_length += 1
        self.ep_return = self.ep_return + reward
        self.ep_goals += reached
        terminated = collision or (reached and not self.respawn_goal)
        time_out = self.episode_length >= self.max_episode_length and not terminated
        done = terminated or time_out
        self.d_prev = d
        self.obs = obs = self._observe(d, heading)
        terminal_pose, episode = (self.x, self.y, self.yaw), None
        if done:
            episode = {"return": float(self.ep_return), "length": float(self.episode_length),
                       "goals": self.ep_goals, "collision": float(collision)}
            self._reset_env()
        elif reached:  # the goal respawns and the episode goes on
            self._respawn_goal()
        return Step(self.obs, reward, done, time_out, reached, collision, obs, terminal_pose, episode)

    # ---- task internals (NavVecEnv's, for one env) ---------------------------------------------------------
    def _integrate(self, v: np.float32, w: np.float32) -> None:
        # exact unicycle arc: chord = v dt sinc(w dt / 2) along yaw + w dt / 2 (torch.sinc: sin(pi x) / pi x)
        half_turn = w * self._half_dt
        x = half_turn / _PI
        if x == 0:
            sinc = _ONE
        else:
            product = _PI * x
            sinc = _sinf(product) / product
        chord = v * self._dt * sinc
        trig = self._trig1
        trig.x[0] = self.yaw + half_turn
        cs = trig()
        self.x = self.x + chord * cs[0, 0]
        self.y = self.y + chord * cs[1, 0]
        self.yaw = _wrap(self.yaw + _TWO * half_turn)

    def _place(self) -> None:
        self.engine.place(self.x, self.y, self.yaw, self.goal, self.sim_steps)

    def _read_lidar(self) -> np.ndarray:
        px, py = self.x, self.y
        if self._mount != 0:  # NavVecEnv.lidar_origins; a zero mount adds zeros
            trig = self._trig1
            trig.x[0] = self.yaw
            cs = trig()
            px, py = px + self._mount * cs[0, 0], py + self._mount * cs[1, 0]
        ranges = self.engine.cast(px, py, self.yaw + self.beam_angles, self.sim_steps)
        if self.noise_std > 0:
            noise = torch.randn((1, self.beams), generator=self.gen).numpy()[0]
            ranges = ranges + self._noise_std * noise
        # readings below range_min clamp to range_min (so a very close obstacle still reads as collision)
        return np.minimum(np.maximum(ranges, self._range_min), self._range_max)

    def _goal_geometry(self) -> tuple[np.float32, np.float32]:
        dx, dy = self.goal[0] - self.x, self.goal[1] - self.y
        # the libm results are Python floats holding float32 values: F() keeps the arithmetic in float32
        return F(_hypotf(dx, dy)), _wrap(_atan2f(dy, dx) - self.yaw)

    def _observe(self, d: np.float32, heading: np.float32) -> np.ndarray:
        obs = np.empty(self.num_obs, np.float32)
        b = self.beams
        obs[:b] = self.ranges
        obs[b], obs[b + 1] = heading, d
        if self.obstacle_info:
            # ROBOTIS's extra state: the minimum range and the bearing of its beam (radians, robot frame)
            k = int(self.ranges.argmin())
            obs[b + 2], obs[b + 3] = self.ranges[k], self._beam_bearing[k]
        return obs

    def _sample_goal(self) -> tuple[np.float32, np.float32]:
        """NavVecEnv.sample_goals for one previous goal: the same weights, one multinomial draw."""
        key = (float(self.goal[0]), float(self.goal[1]))
        weights = self._goal_weights.get(key)
        if weights is None:
            previous = torch.tensor([key], dtype=torch.float32)
            near = ((self.goal_grid[None] - previous[:, None]).abs() < self.min_sep - 1e-9).all(-1)
            weights = (~near).float()
            weights[weights.sum(1) == 0] = 1.0  # no candidate left: the whole grid
            self._goal_weights[key] = weights
        k = int(torch.multinomial(weights, 1, generator=self.gen)[0, 0])
        return F(self._grid[k, 0]), F(self._grid[k, 1])

    def _respawn_goal(self) -> None:
        self.goal = self._sample_goal()
        self._place()
        d, heading = self._goal_geometry()
        self.d0 = self.d_prev = d
        self.obs = self._observe(d, heading)

    def _reset_env(self) -> None:
        # NavVecEnv._reset_envs: the next goal from the last one, then the spawn (the order of the draws)
        self.goal = self._sample_goal()
        self.x, self.y, self.yaw = self._spawn_pose() if self.random_spawn else self.spawn
        self._start_episode(0)

    def _start_episode(self, steps: int) -> None:
        """A new episode at the current pose and goal, at simulated step `steps`: counters, bodies, LiDAR, obs."""
        self.episode_length, self.sim_steps = 0, steps
        self.ep_return, self.ep_goals = F(0), 0.0
        self._place()
        self.ranges = self._read_lidar()
        d, heading = self._goal_geometry()
        self.d0 = self.d_prev = d
        self.obs = self._observe(d, heading)

    def _free_positions(self, margin: float) -> np.ndarray:
        """NavVecEnv._free_positions: 5 cm grid points `margin` clear of walls, obstacles at t = 0 [K, 2]"""
        half = self.world.half
        axis = torch.arange(-half + margin, half - margin + 1e-9, 0.05)
        pts = torch.cartesian_prod(axis, axis).float()
        ok = free(self.world.shapes, half, pts, margin)
        require(bool(ok.any()), "env.robot.spawn_clearance", margin, "leaves no free spawn position")
        return pts[ok].numpy()

    def _spawn_pose(self) -> tuple[np.float32, np.float32, np.float32]:
        """NavVecEnv._spawn_poses(1): a free grid point and a uniform yaw, drawn as it draws them."""
        idx = torch.randint(len(self.spawn_grid), (1,), generator=self.gen)
        yaw = (torch.rand(1, generator=self.gen) * 2 - 1) * math.pi
        x, y = self.spawn_grid[int(idx[0])]
        return F(x), F(y), F(yaw[0])


def make(cfg: DictConfig | dict[str, Any], backend: str = "batched", seed: int = 0) -> SingleNavEnv:
    """One scalar env of the composed env config `cfg` on `backend`; raises Unsupported where the vectorised
    env is needed (`envs.make(cfg, 1, backend)` then gives the same env)."""
    return SingleNavEnv(World.from_cfg(cfg), backend, seed)
