"""Collision, goal, timeout and respawn semantics; the goal sampling rule; actions; determinism."""

from __future__ import annotations

import math

import pytest
import torch

import envs
from tests.conftest import NUM_ENVS, make_env

FORWARD = torch.tensor([[1.0, 0.0]])  # full speed (0.22 m/s), no turn
STOP = torch.tensor([[-1.0, 0.0]])  # v_min = 0


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
def test_collision_ends_episode_and_resets(env_cfg, backend):
    env = make_env(env_cfg, 1, backend)
    # 0.16 m from the cylinder (0.6, 0.6) surface, facing it; one step of 0.044 m brings it to 0.116 < 0.13
    env.reset_to(torch.tensor([[0.6 - 0.15 - 0.16, 0.6, 0.0]]), torch.tensor([[-1.0, -1.0]]))
    obs, rew, done, extras = env.step(FORWARD)
    assert bool(done[0]) and bool(extras["collision"][0]) and not bool(extras["time_outs"][0])
    assert float(extras["terminal_obs"][0, 0]) < 0.13
    # progress away from the goal (-1, -1) is negative, and the collision term adds -150
    assert float(rew[0]) < -150
    assert float(extras["episode"]["collision"][0]) == 1.0 and float(extras["episode"]["length"][0]) == 1.0
    # auto-reset: back at the spawn (origin, yaw 0), step counter 0
    assert torch.allclose(env.pose[0], torch.zeros(3))
    assert int(env.episode_length_buf[0]) == 0
    assert float(obs["policy"][0, 0]) == pytest.approx(1.85, abs=2e-3)


def test_episode_totals_only_for_the_episodes_that_end(env_cfg):
    env = make_env(env_cfg, 2)
    # env 0 collides this step (as above); env 1 stands free at the origin
    env.reset_to(torch.tensor([[0.6 - 0.15 - 0.16, 0.6, 0.0], [0.0, 0.0, 0.0]]), torch.tensor([[-1.0, -1.0]] * 2))
    _, rew, done, extras = env.step(FORWARD.repeat(2, 1))
    assert done.tolist() == [True, False]
    ep = extras["episode"]
    assert {k: len(v) for k, v in ep.items()} == {"return": 1, "length": 1, "goals": 1, "collision": 1}
    assert float(ep["return"][0]) == pytest.approx(float(rew[0])) and float(ep["collision"][0]) == 1.0
    _, _, done, extras = env.step(STOP.repeat(2, 1))
    assert not bool(done.any()) and "episode" not in extras  # nothing zero-filled on steps where none ends
    assert set(extras["log"]) == {"reward/progress", "reward/goal", "reward/collision"}


def test_goal_reached_respawns_and_episode_goes_on(env_cfg):
    env = make_env(env_cfg, 1)
    env.reset_to(torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[0.22, 0.0]]))
    obs, rew, done, extras = env.step(FORWARD)
    # 0.044 m closer: progress 5 * 0.044 / (0.22 * 0.2) = 5, plus the goal's 200
    assert float(rew[0]) == pytest.approx(205.0, abs=1e-3)
    assert bool(extras["goal_reached"][0]) and not bool(done[0])
    new_goal = env.goal[0]
    # ROBOTIS rule: on the grid, and not within 1 m on both axes of the previous goal (0.22, 0)
    assert not (abs(float(new_goal[0]) - 0.22) < 1 and abs(float(new_goal[1])) < 1)
    assert float(obs["policy"][0, 25]) == pytest.approx(float(torch.hypot(*(new_goal - env.pose[0, :2]))), abs=1e-5)
    assert float(env.ep_goals[0]) == 1.0 and int(env.episode_length_buf[0]) == 1


def test_single_goal_episodes_end_on_reaching(env_cfg):
    env = make_env(env_cfg, 1, **{"goal.on_reach": "end"})
    env.reset_to(torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[0.22, 0.0]]))
    _, _, done, extras = env.step(FORWARD)
    assert bool(done[0]) and not bool(extras["time_outs"][0])
    assert float(extras["episode"]["goals"][0]) == 1.0


NEAR_CYLINDER = [[0.6 - 0.15 - 0.16, 0.6, 0.0]]  # one FORWARD step from a collision with the cylinder (0.6, 0.6)


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
@pytest.mark.parametrize("on_failure", ["keep", "new"])
def test_a_collision_keeps_or_redraws_the_goal(env_cfg, backend, on_failure):
    env = make_env(env_cfg, 1, backend, **{"goal.on_failure": on_failure})
    env.reset_to(torch.tensor(NEAR_CYLINDER), torch.tensor([[-1.0, -1.0]]))
    _, _, done, extras = env.step(FORWARD)
    assert bool(done[0]) and bool(extras["collision"][0])
    # keep (ROBOTIS noetic's reset: the goal only changes when reached); new: a draw the respawn rule keeps
    # |dx| >= 1 or |dy| >= 1 from (-1, -1), so never (-1, -1) itself
    assert torch.equal(env.goal[0], torch.tensor([-1.0, -1.0])) == (on_failure == "keep")
    # the next episode starts at the spawn and chases that goal: its distance is in the observation
    assert float(env.obs[0, 25]) == pytest.approx(float(torch.hypot(*env.goal[0])), abs=1e-6)
    assert float(env.d0[0]) == pytest.approx(float(torch.hypot(*env.goal[0])), abs=1e-6)


@pytest.mark.parametrize("on_failure", ["keep", "new"])
def test_a_timeout_keeps_or_redraws_the_goal(env_cfg, on_failure):
    env = make_env(env_cfg, NUM_ENVS, **{"max_episode_steps": 3, "goal.on_failure": on_failure})
    goals = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [1.2, -0.2], [-0.2, 1.2]])
    env.reset_to(torch.zeros(NUM_ENVS, 3), goals)
    for _ in range(3):
        _, _, done, extras = env.step(STOP.repeat(NUM_ENVS, 1))
    assert bool(extras["time_outs"].all())
    assert torch.equal(env.goal, goals) == (on_failure == "keep")


@pytest.mark.parametrize("on_failure", ["keep", "new"])
def test_reaching_a_goal_that_ends_the_episode_always_draws_the_next(env_cfg, on_failure):
    env = make_env(env_cfg, 1, **{"goal.on_reach": "end", "goal.on_failure": on_failure})
    env.reset_to(torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[0.22, 0.0]]))
    _, _, done, extras = env.step(FORWARD)
    assert bool(done[0]) and bool(extras["goal_reached"][0])
    assert not torch.equal(env.goal[0], torch.tensor([0.22, 0.0]))  # a grid goal (0.22 is not on the grid)
    assert torch.allclose(env.pose[0], torch.zeros(3))  # back at the spawn (ROS 2's reset)


def test_respawn_on_reach_goes_on_with_a_new_goal(env_cfg):
    env = make_env(env_cfg, 1, **{"goal.on_reach": "respawn"})
    env.reset_to(torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[0.22, 0.0]]))
    _, _, done, extras = env.step(FORWARD)
    assert bool(extras["goal_reached"][0]) and not bool(done[0])
    assert not torch.equal(env.goal[0], torch.tensor([0.22, 0.0]))
    assert float(env.pose[0, 0]) == pytest.approx(0.044, abs=1e-6)  # the robot stays where it got to


@pytest.mark.parametrize("stage, rules", [(1, ("respawn", "keep")), (2, ("respawn", "keep")),
                                          (3, ("end", "new")), (4, ("end", "new"))])
def test_each_stage_ends_episodes_as_its_source_does(stage, rules):
    # noetic (stages 1-2, the paper's): a reached goal respawns, a failure keeps the goal; humble / jazzy
    # dqn_environment.py and dqn_gazebo.py (stages 3-4): done at the goal, task_failed_callback draws a new one
    g = envs.load_env_cfg(f"turtlebot3_stage{stage}").goal
    assert (g.on_reach, g.on_failure) == rules


@pytest.mark.parametrize("yaw, beam", [(0.0, 3), (math.pi / 2, 21)])
def test_obstacle_info_is_robotis_min_range_and_its_beam_index(env_cfg, yaw, beam):
    # from (0.3, 0.3) the cylinder (0.6, 0.6) is nearest, at 45 deg world: beam 3 facing +x, beam 21 (-45 deg)
    # facing +y; ROBOTIS's obstacle_angle is np.argmin(scan_range), that index, not a bearing
    env = make_env(env_cfg, 1, **{"observation.obstacle_info": True})
    obs = env.reset_to(torch.tensor([[0.3, 0.3, yaw]]), torch.tensor([[1.0, -1.0]]))["policy"][0]
    assert obs.shape == (28,)
    assert float(obs[26]) == pytest.approx(0.3 * math.sqrt(2) - 0.15, abs=2e-3)
    assert float(obs[26]) == float(obs[:24].min())
    assert float(obs[27]) == beam


def test_timeout_is_a_time_out_not_a_termination(env_cfg):
    env = make_env(env_cfg, NUM_ENVS, **{"max_episode_steps": 5})
    env.reset()
    for t in range(5):
        _, _, done, extras = env.step(STOP.repeat(NUM_ENVS, 1))
        assert bool(done.all()) == (t == 4)
    assert bool(extras["time_outs"].all())
    assert torch.equal(extras["episode"]["length"], torch.full((NUM_ENVS,), 5.0))
    assert bool((env.episode_length_buf == 0).all())


def test_goal_sampling_rule(env_cfg):
    world = envs.World.from_cfg(env_cfg)
    obstacles = [(0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6), (0.0, 0.0)]
    grid = [round(-1.2 + 0.1 * k, 1) for k in range(25)]
    # the rule written out: grid points not within 0.4 m on both axes of an obstacle centre or the origin
    expected = {
        (x, y) for x in grid for y in grid
        if not any(abs(x - cx) <= 0.4 + 1e-9 and abs(y - cy) <= 0.4 + 1e-9 for cx, cy in obstacles)
    }
    assert set(world.goal_grid) == expected
    env = make_env(env_cfg, 256, seed=1)
    prev = env.goal_grid[torch.randint(len(env.goal_grid), (256,), generator=torch.Generator().manual_seed(0))]
    new = env.sample_goals(prev)
    assert not bool(((new - prev).abs() < 1).all(1).any())
    grid_t = torch.tensor(sorted(expected))
    assert bool(((new[:, None] - grid_t[None]).abs() < 1e-6).all(-1).any(1).all())


def test_first_goal_and_spawn(env_cfg):
    env = make_env(env_cfg, NUM_ENVS)
    obs = env.get_observations()["policy"]
    assert obs.shape == (NUM_ENVS, 26)
    assert torch.allclose(env.goal, torch.tensor([[0.6, 0.0]]).repeat(NUM_ENVS, 1))
    assert torch.allclose(obs[:, 24:], torch.tensor([[0.0, 0.6]]).repeat(NUM_ENVS, 1), atol=1e-6)


def test_actions_clipped_and_nan_rejected(env_cfg):
    a, b = make_env(env_cfg, 1), make_env(env_cfg, 1)
    oa = a.step(torch.tensor([[5.0, -9.0]]))[0]["policy"]
    ob = b.step(torch.tensor([[1.0, -1.0]]))[0]["policy"]
    assert torch.equal(oa, ob)
    # one step at v = 0.22, w = -2.84 along the exact arc
    yaw = -2.84 * 0.2
    assert float(a.pose[0, 2]) == pytest.approx(yaw, abs=1e-6)
    assert float(a.pose[0, 0]) == pytest.approx(0.22 / 2.84 * math.sin(-yaw), abs=1e-6)
    with pytest.raises(ValueError, match="NaN"):
        a.step(torch.tensor([[float("nan"), 0.0]]))


@pytest.mark.parametrize("backend", ["batched", "pybullet"])
def test_determinism_under_seed(env_cfg, backend):
    def rollout(seed):
        env = make_env(env_cfg, NUM_ENVS, backend, seed=seed, **{"robot.randomize_spawn": True})
        gen = torch.Generator().manual_seed(0)
        out = [env.get_observations()["policy"]]
        for _ in range(60):
            obs, rew, _, _ = env.step(torch.rand(NUM_ENVS, 2, generator=gen) * 2 - 1)
            out += [obs["policy"], rew[:, None]]
        return torch.cat(out, 1)

    assert torch.equal(rollout(0), rollout(0))
    assert not torch.equal(rollout(0), rollout(1))


def test_robotis_reward_is_farmed_by_stopping_progress_is_not(env_cfg):
    # facing the goal and standing still: ROBOTIS pays round(5 * 1, 2) * 2^(d/d0) = 10 every step
    pose, goal = torch.tensor([[0.0, 0.0, 0.0]]), torch.tensor([[1.0, 0.0]])
    robotis = envs.make(envs.load_env_cfg(reward="robotis"), 1)
    robotis.reset_to(pose, goal)
    progress = make_env(env_cfg, 1)
    progress.reset_to(pose, goal)
    r_rob = sum(float(robotis.step(STOP)[1][0]) for _ in range(10))
    r_pro = sum(float(progress.step(STOP)[1][0]) for _ in range(10))
    assert r_rob == pytest.approx(100.0, abs=1e-4)
    assert r_pro == 0.0


def test_robotis_heading_matches_discrete_rates():
    # ROBOTIS scores action i (w = 1.5, 0.75, 0, -0.75, -1.5) by 1 - 4|0.5 - frac(0.25 + 0.5 (angle mod 2pi)/pi)|,
    # angle = -pi/4 + h + i pi/8 + pi/2; our y(wrap(h - w pi/6)) must give the same at those rates
    from envs.rewards import StepData, robotis_heading

    hs = torch.linspace(-3.0, 3.0, 61)
    for i, w in enumerate((1.5, 0.75, 0.0, -0.75, -1.5)):
        angle = -math.pi / 4 + hs + i * math.pi / 8 + math.pi / 2
        frac = torch.frac(0.25 + 0.5 * torch.remainder(angle, 2 * math.pi) / math.pi)
        ros = 1 - 4 * (0.5 - frac).abs()
        one = torch.ones_like(hs)
        s = StepData(hs, one, one, one, torch.full_like(hs, w), one.bool(), one.bool(), 0.22, 0.2)
        ours = robotis_heading(s, scale=1.0, decimals=6, turn_gain=math.pi / 6) / 2.0  # 2^(d/d0) = 2
        assert torch.allclose(ours, ros, atol=1e-5)


def test_per_env_names_every_per_env_tensor(env_cfg):
    # the adapters (envs/sb3.py) read and write exactly these attributes env by env
    env = make_env(env_cfg, 5, **{"robot.randomize_spawn": True})
    env.reset()
    rows = {k for k, v in vars(env).items() if isinstance(v, torch.Tensor) and v.dim() and len(v) == 5}
    assert rows == set(env.PER_ENV)
