"""Cells on a Ray cluster: pipeline.variant's variant.launcher=ray and Hydra's Ray launcher, against a real Ray.

A module fixture starts a local `ray start --head` (token authentication on, as Ray 2.61 requires, with a token
file of our own, in a temp dir of our own) and ends only that head's processes after.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from test_sweep import check_one_run_per_job, sweep
from test_train import read_returns, runs, smoke_cfg

from envs.config import ConfigError
from pipeline import train, variant

ROOT = Path(__file__).resolve().parents[2]
RAY = Path(sys.executable).parent / "ray"
pytestmark = pytest.mark.skipif(not RAY.exists(), reason='needs Ray: pip install -e ".[cluster]"')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head():
    """A local Ray head with 2 CPUs; yields the environment a client needs (address, token file)."""
    # Ray's socket paths must stay under 108 characters: a short folder of our own, removed after
    scratch = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))
    token = scratch / "token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_TOKEN_PATH": str(token)}
    env.pop("RAY_ADDRESS", None)
    start = subprocess.run([str(RAY), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                            f"--temp-dir={scratch}", "--disable-usage-stats"], env=env, capture_output=True,
                           text=True, timeout=180)
    assert start.returncode == 0, start.stderr[-2000:]
    try:
        yield {**env, "RAY_ADDRESS": f"127.0.0.1:{port}"}
    finally:
        _stop_head(scratch)
        shutil.rmtree(scratch, ignore_errors=True)


def _stop_head(scratch: Path) -> None:
    """End only the Ray processes of our head (their command lines name its temp dir), not `ray stop`: that would
    end every Ray on the machine, a user's own included. Its workers end with its raylet."""
    ours = [int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit() and _cmdline(d).find(str(scratch)) >= 0]
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in ours:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(Path(f"/proc/{pid}").exists() for pid in ours):
            time.sleep(0.2)


def _cmdline(proc: Path) -> str:
    try:
        return (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def variant_cli(cwd: Path, env: dict, *overrides: str) -> subprocess.CompletedProcess:
    """python -m pipeline.variant variant.launcher=ray experiment=smoke ... in `cwd` (relative artifacts_dir and
    SQLite store: a Ray task must resolve them where the command runs)."""
    cmd = [sys.executable, "-m", "pipeline.variant", "variant.launcher=ray", "experiment=smoke",
           "train.progress=false", *overrides]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_variant_cells_run_as_ray_tasks_with_the_numbers_of_a_lone_run(tmp_path, ray_head):
    for sub in ("ray", "alone"):
        (tmp_path / sub).mkdir()
    seeds = ["algo=ppo", "shaping=none", "report.matrix.seed=[0,1]"]
    proc = variant_cli(tmp_path / "ray", ray_head, "variant.stage=train", *seeds)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [x for x in proc.stderr.splitlines() if x.startswith("[train ppo-none")]
    assert lines[0] == "[train ppo-none] 2 seeds on 2 Ray task(s)"  # variant.jobs null: the cluster's CPUs
    assert len(lines) == 3 and lines[-1].startswith("[train ppo-none 2/2]")
    # inside the command's folder, as a local pool writes them: run dirs, one FINISHED MLflow run per cell
    out = tmp_path / "ray" / "artifacts" / "runs" / "smoke" / "ppo-none"
    assert all((out / f"s{s}" / "policy.pt").is_file() for s in (0, 1))
    _, found = runs(tmp_path / "ray")
    assert sorted(r.info.run_name for r in found) == ["ppo-none-s0", "ppo-none-s1"]
    assert all(r.info.status == "FINISHED" for r in found)
    # a Ray worker gives the numbers of a lone in-process run
    alone = train.run(smoke_cfg(tmp_path / "alone", "algo=ppo", "shaping=none", "seed=1"))
    assert read_returns(out / "s1") == read_returns(Path(alone["run_dir"]))
    # the evaluate stage on Ray too
    proc = variant_cli(tmp_path / "ray", ray_head, "variant.stage=evaluate", *seeds, "evaluate.episodes=4",
                       "evaluate.trajectories=2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    evals = tmp_path / "ray" / "artifacts" / "eval" / "smoke" / "ppo-none"
    assert all((evals / f"s{s}" / "eval.json").is_file() for s in (0, 1))


def test_a_failing_ray_cell_exits_with_its_own_error_and_output(tmp_path, ray_head):
    # DDPG at a learning rate of 1e30 diverges after its warm-up (tests/pipeline/test_train.py): exit 3, as a
    # local cell's NaNError, with the cell's last output from the node that ran it
    proc = variant_cli(tmp_path, ray_head, "variant.stage=train", "algo=ddpg", "shaping=none",
                       "report.matrix.seed=[0]", "algo.algorithm.learning_rate=1e30", "algo.num_warmup_steps=800",
                       "train.episodes=400")
    assert proc.returncode == 3, proc.stderr[-3000:]
    errors = [x for x in proc.stderr.splitlines() if x.startswith("error:")]
    assert len(errors) == 1 and "NaN" in errors[0] and "FAILED" in errors[0]
    assert "[train ddpg-none] s0 failed; its last output:" in proc.stderr
    assert (tmp_path / "artifacts" / "runs" / "smoke" / "ddpg-none" / "s0" / "checkpoint.pt").is_file()


def test_an_address_where_nothing_listens_is_refused_before_anything_is_written(tmp_path):
    cfg = smoke_cfg(tmp_path, "variant.launcher=ray", f"variant.ray_address=127.0.0.1:{_free_port()}")
    with pytest.raises(ConfigError) as err:
        variant.run(cfg)
    assert str(err.value).startswith("variant.ray_address = '127.0.0.1:") and "nothing answers there" in str(err.value)
    assert not (tmp_path / "artifacts").exists() and not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize("address", ["foo", "5", "ray://host:port"])
def test_a_malformed_address_is_refused_in_one_sentence(tmp_path, address):
    # ray.init would raise a bare ValueError ("Invalid address format") after the cells were checked
    cfg = smoke_cfg(tmp_path, "variant.launcher=ray", f"variant.ray_address={address}")
    with pytest.raises(ConfigError) as err:
        variant.run(cfg)
    assert str(err.value) == (f"variant.ray_address = {address!r} is invalid: must be auto, <host>:<port> or "
                              "ray://<host>:<port> (null: $RAY_ADDRESS, else auto).")
    assert not (tmp_path / "artifacts").exists() and not (tmp_path / "mlflow.db").exists()


def test_hydra_ray_launcher_on_a_running_ray(tmp_path, ray_head):
    # Hydra's Ray launcher (conf/hydra/launcher/ray_cluster.yaml) joins the cluster RAY_ADDRESS names
    proc = sweep(tmp_path, "hydra/launcher=ray_cluster", "algo=ppo,ddpg", env=ray_head)
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_one_run_per_job(tmp_path, {("ppo", "0"), ("ddpg", "0")})
