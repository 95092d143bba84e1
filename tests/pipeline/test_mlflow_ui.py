"""A real `mlflow server` over the store the DVC pipeline wrote, read over its REST API and in headless Chromium.

The browser is Debian's `chromium` driven through Debian's `chromedriver` by Selenium (nothing is downloaded at
run time; .ci/run installs both). Screenshots go to test-artifacts/mlflow_ui/ (or $LYAPNAV_TEST_ARTIFACTS).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import torch
from test_dvc import CELLS, ROOT, TINY_MATRIX, run_pipeline

from pipeline.models import on_store
from pipeline.tracking import EXPERIMENT_KIND, experiment_url

# one worker under pytest-xdist runs the session's DVC smoke pipeline for these three files (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("smoke_pipeline")

WAIT_S = 60
SHOTS = Path(os.environ.get("LYAPNAV_TEST_ARTIFACTS", ROOT / "test-artifacts")) / "mlflow_ui"
RUN_NAMES = [cell.replace("/", "-") for cell in CELLS]  # folder <algo>-<shaping>/s<seed>, run <algo>-<shaping>-s<seed>


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    return run_pipeline(tmp_path_factory)


@pytest.fixture(scope="module")
def server(repo, tmp_path_factory):
    """`mlflow server` on 127.0.0.1 over the pipeline's sqlite store; always stopped in teardown."""
    tmp = tmp_path_factory.mktemp("mlflow-server")
    port = free_port()
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", f"sqlite:///{repo / 'mlflow.db'}",
           "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
    log = open(tmp / "server.log", "w")
    # no job runner (MLflow 3 starts one by default, with a pool of workers): the test only reads runs
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    # cwd = the repo: the runs' artifacts are stored as mlruns/ relative to where the pipeline ran
    proc = subprocess.Popen(cmd, cwd=repo, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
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
            assert proc.poll() is None, (tmp / "server.log").read_text()[-2000:]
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
    assert set(by_name) == {*RUN_NAMES, "report"}
    for cell in RUN_NAMES:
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


def test_the_experiment_says_it_holds_model_training_runs(server):
    exp = api(server, "experiments/get-by-name", experiment_name="lyapnav-tiny")["experiment"]
    tags = {t["key"]: t["value"] for t in exp.get("tags", [])}
    assert {k: tags.get(k) for k in EXPERIMENT_KIND} == EXPERIMENT_KIND


def test_train_runs_log_what_defines_them_and_where_they_come_from(server):
    runs = {r["info"]["run_name"]: r for r in _runs(server)}
    for name in RUN_NAMES:
        data = runs[name]["data"]
        params = {p["key"]: p["value"] for p in data["params"]}
        assert {k.split(".")[0] for k in params} == {"env", "algo", "shaping", "train", "seed"}
        assert not {"train.run_dir", "train.progress", "train.overwrite"} & set(params)
        # every run has every shaping strength: none is lyapunov at eta = 0
        assert float(params["shaping.eta"]) == (0.0 if params["shaping.name"] == "none" else 0.4)
        tags = {t["key"]: t["value"] for t in data["tags"]}
        assert tags["mlflow.source.name"] == "python -m pipeline.train" and tags["mlflow.source.type"] == "LOCAL"
        assert len(tags["mlflow.source.git.commit"]) == 40 and tags["mlflow.user"]
        # the summary metrics a researcher sorts by, beside the per-episode series
        history = api(server, "metrics/get-history", run_id=runs[name]["info"]["run_id"],
                      metric_key="train/return_ma20")["metrics"]
        assert [int(m["step"]) for m in sorted(history, key=lambda m: m["step"])] == list(range(12))
        metrics = {m["key"]: m["value"] for m in data["metrics"]}
        returns = api(server, "metrics/get-history", run_id=runs[name]["info"]["run_id"],
                      metric_key="train/episode_return")["metrics"]
        last = [m["value"] for m in sorted(returns, key=lambda m: m["step"])]
        assert metrics["train/final_return_mean100"] == pytest.approx(sum(last) / len(last))  # 12 < 100 episodes
        assert metrics["train/return_ma20"] == pytest.approx(sum(last[-20:]) / len(last[-20:]))


def _runs(server: str) -> list[dict]:
    exp = api(server, "experiments/get-by-name", experiment_name="lyapnav-tiny")["experiment"]
    return api(server, "runs/search", {"experiment_ids": [exp["experiment_id"]], "max_results": 100})["runs"]


@pytest.fixture(scope="module")
def browser():
    """Headless Debian Chromium through Debian's chromedriver (apt-get install chromium chromium-driver)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    assert chromium and driver, "this test drives Debian's chromium: apt-get install chromium chromium-driver"
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                "--window-size=1600,1000"):
        opts.add_argument(arg)
    SHOTS.mkdir(parents=True, exist_ok=True)
    # both paths given: Selenium Manager has nothing to look up or download
    d = webdriver.Chrome(service=Service(driver), options=opts)
    try:
        yield d
    finally:
        d.quit()


def page_text(browser, url: str, wanted: list[str], shot: str) -> str:
    """Open `url`, wait until every string of `wanted` is on the page, save a screenshot; the page's text."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(url)
    text = lambda: browser.find_element(By.TAG_NAME, "body").text  # noqa: E731
    try:
        WebDriverWait(browser, WAIT_S, poll_frequency=0.5).until(lambda _: all(w in text() for w in wanted))
    except TimeoutException:
        pass  # the assertion below names what is missing
    finally:
        browser.save_screenshot(str(SHOTS / shot))
    body = text()
    missing = [w for w in wanted if w not in body]
    assert not missing, f"{url} shows no {missing} within {WAIT_S} s (see {SHOTS / shot}):\n{body[:1500]}"
    return body


def test_experiment_page_lists_the_runs_without_a_toggle(server, browser):
    exp = api(server, "experiments/get-by-name", experiment_name="lyapnav-tiny")["experiment"]
    # the link the report stage prints (pipeline.tracking.experiment_url), opened in a fresh browser
    body = page_text(browser, experiment_url(server, exp["experiment_id"]), RUN_NAMES + ["report"],
                     "experiment_runs.png")
    assert "Send your first trace" not in body  # MLflow's GenAI landing page


def test_compare_view_of_lyapunov_and_none_shows_the_summary_metrics(server, browser):
    runs = {r["info"]["run_name"]: r for r in _runs(server)}
    ids = [runs[f"ddpg-{s}-s0"]["info"]["run_id"] for s in ("lyapunov", "none")]
    exp_id = runs[RUN_NAMES[0]]["info"]["experiment_id"]
    query = urllib.parse.urlencode({"runs": json.dumps(ids), "experiments": json.dumps([exp_id]),
                                    "workflowType": "machine_learning"})
    page_text(browser, f"{server}/#/compare-runs?{query}", ["Metrics", "eval/origin/collision_rate"],
              "compare_lyapunov_none.png")
    # the metrics table shows seven rows at a time (rows outside its box are not in the page): scroll it as a
    # user would, reading every row, and end on its last rows, the train/* summaries
    rows = scroll_table(browser, "eval/origin/collision_rate", shot="compare_metrics")
    wanted = ["train/final_return_mean100", "train/return_ma20", "train/final_collision_rate100",
              "train/final_goals_mean100", "eval/origin/success_rate", "eval/random/spl"]
    assert not [w for w in wanted if w not in rows], rows
    params = scroll_table(browser, "algo.actor.action_high")
    assert "shaping.eta" in params and "shaping.scale" in params


SCROLL_BOX = """
// the deepest rendered element holding exactly the row's name (document order: parents come first)
const first = [...document.querySelectorAll('body *')].filter(e => e.textContent.trim() === arguments[0] &&
    e.getClientRects().length > 0).pop();
// MLflow draws the table as two ReactVirtualized grids, names and values, each rendering only the rows in view;
// the values grid has the scrollbar and the names grid follows it: return the table and that grid
let table = first;
while (table && table.querySelectorAll('.ReactVirtualized__Grid').length < 2) table = table.parentElement;
if (!table) return null;
const bar = [...table.querySelectorAll('.ReactVirtualized__Grid')].find(g => g.scrollHeight > g.clientHeight + 2 &&
    /(auto|scroll)/.test(getComputedStyle(g).overflowY));
return bar ? [table, bar] : null;
"""


def scroll_table(browser, first_row: str, shot: str | None = None) -> str:
    """The text of every row of the scrolling table whose first row is `first_row`, read top to bottom.

    With `shot`, screenshots <shot>_top.png (the table in view, unscrolled) and <shot>_bottom.png (its last rows).
    """
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:  # the table renders after the page's other sections
        table, bar = WebDriverWait(browser, WAIT_S, poll_frequency=0.5).until(
            lambda b: b.execute_script(SCROLL_BOX, first_row))
    except TimeoutException:
        raise AssertionError(f"no scrolling table starts with {first_row} within {WAIT_S} s") from None
    browser.execute_script("arguments[0].scrollIntoView({block: 'center'})", table)
    if shot:
        browser.save_screenshot(str(SHOTS / f"{shot}_top.png"))
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin

    seen, last = [table.text], -1
    for _ in range(200):
        # the mouse wheel over the values grid, a few rows at a time, as a user scrolls it (the names follow)
        ActionChains(browser).scroll_from_origin(ScrollOrigin.from_element(bar), 0, 100).perform()
        time.sleep(0.3)  # the grids render the rows now in view
        seen.append(table.text)
        top = browser.execute_script("return arguments[0].scrollTop", bar)
        if top == last:
            break
        last = top
    if shot:
        browser.save_screenshot(str(SHOTS / f"{shot}_bottom.png"))
    return "\n".join(seen)


def test_every_variant_is_in_the_model_registry(server, browser):
    names = [f"lyapnav-ddpg-{s}" for s in TINY_MATRIX["shaping"]]
    page_text(browser, f"{server}/#/models?workflowType=machine_learning", names, "model_registry.png")


def test_the_registered_model_acts_as_policy_pt(repo):
    """mlflow.pyfunc.load_model("models:/lyapnav-ddpg-<shaping>/latest") gives the run's policy, action for action."""
    import mlflow

    obs = torch.randn(64, 26, generator=torch.Generator().manual_seed(0))
    obs[:, :24] = obs[:, :24].abs()  # LiDAR ranges are positive
    for shaping in TINY_MATRIX["shaping"]:
        run_dir = repo / "artifacts/runs/tiny" / f"ddpg-{shaping}/s0"
        with on_store(f"sqlite:///{repo / 'mlflow.db'}"):  # this process's tracking URI for the block only
            model = mlflow.pyfunc.load_model(f"models:/lyapnav-ddpg-{shaping}/latest")
        assert model.metadata.run_id == json.loads((run_dir / "run.json").read_text())["run_id"]
        schema = model.metadata.signature
        assert schema.inputs.inputs[0].shape == (-1, 26) and schema.outputs.inputs[0].shape == (-1, 2)
        actions = model.predict(obs.numpy())["actions"]
        expected = torch.jit.load(str(run_dir / "policy.pt")).eval()(obs).detach().numpy()
        assert actions.shape == (64, 2)
        np.testing.assert_allclose(actions, expected, atol=1e-5)
