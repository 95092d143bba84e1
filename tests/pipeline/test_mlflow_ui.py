"""A real `mlflow server` over the store the DVC pipeline wrote: every run is there, with its metrics."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request

import pytest
from test_dvc import CELLS, TINY_MATRIX, smoke_pipeline  # noqa: F401  (the session fixture)

WAIT_S = 30


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server(smoke_pipeline, tmp_path):  # noqa: F811
    """`mlflow server` on 127.0.0.1 over the pipeline's sqlite store; always stopped in teardown."""
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "mlflow",
        "server",
        "--backend-store-uri",
        f"sqlite:///{smoke_pipeline / 'mlflow.db'}",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        "1",
    ]
    log = open(tmp_path / "server.log", "w")
    # no job runner (MLflow 3 starts one by default, with a pool of workers): the test only reads runs
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + WAIT_S
        while True:
            try:
                with urllib.request.urlopen(f"{url}/health", timeout=2) as resp:
                    if resp.status == 200:
                        break
            except OSError:
                pass
            assert proc.poll() is None, (tmp_path / "server.log").read_text()[-2000:]
            assert time.time() < deadline, f"mlflow server did not answer within {WAIT_S} s"
            time.sleep(0.5)
        yield url
    finally:
        # the server forks workers into its own session: stop that group, then make sure
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


def api(url: str, path: str, body: dict | None = None, **query) -> dict:
    """One MLflow REST call: GET with a query string, or POST with a JSON body."""
    full = f"{url}/api/2.0/mlflow/{path}" + (f"?{urllib.parse.urlencode(query)}" if query else "")
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(full, data=data, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as resp:
        return json.loads(resp.read())


def test_every_run_of_the_experiment_is_served_with_its_metrics(server):
    exp = api(server, "experiments/get-by-name", experiment_name="lyapnav-tiny")["experiment"]
    runs = api(server, "runs/search", {"experiment_ids": [exp["experiment_id"]], "max_results": 100})["runs"]
    by_name = {r["info"]["run_name"]: r for r in runs}
    # a cell's folder is <algo>-<shaping>/s<seed>; its MLflow run is named <algo>-<shaping>-s<seed>
    names = [cell.replace("/", "-") for cell in CELLS]
    assert set(by_name) == {*names, "report"}
    for cell in names:
        run = by_name[cell]
        tags = {t["key"]: t["value"] for t in run["data"]["tags"]}
        assert tags["algo"] == "ddpg" and tags["seed"] == "0" and tags["shaping"] in TINY_MATRIX["shaping"]
        assert run["info"]["status"] == "FINISHED"
        metrics = {m["key"] for m in run["data"]["metrics"]}
        assert {"train/episode_return", "eval/origin/success_rate", "eval/random/spl",
                "eval/random/collision_rate"} <= metrics
        history = api(
            server, "metrics/get-history", run_id=run["info"]["run_id"], metric_key="train/episode_return"
        )
        assert sorted(int(m["step"]) for m in history["metrics"]) == list(range(12))
    report = by_name["report"]
    assert any(m["key"].startswith("report/ddpg/random/success_rate/") for m in report["data"]["metrics"])
    files = api(server, "artifacts/list", run_id=report["info"]["run_id"]).get("files", [])
    assert {"report.md", "metrics.json", "results"} <= {f["path"] for f in files}
