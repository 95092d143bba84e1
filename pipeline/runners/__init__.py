"""Runners: rsl_rl's OnPolicyRunner drives PPO; OffPolicyRunner drives DDPG."""

from __future__ import annotations

from pipeline.runners.off_policy_runner import OffPolicyRunner

__all__ = ["OffPolicyRunner"]
