"""The notebooks as a student sees them: run in JupyterLab in a real (headless) browser, outputs drawn.

nbmake runs each notebook's kernel but draws nothing, so a widget whose front end fails, a figure that does
not load or a video the browser cannot decode passes it. This test starts its own JupyterLab on 127.0.0.1
over copies of the notebooks (the repository's files are never opened, so never saved), opens each one in
Debian's Chromium driven by Playwright, runs all cells in quick mode and checks the page: no error output,
no "Error displaying widget", and at least the widget views, figures and playable videos that the notebook
is known to show (EXPECTED). It skips where /usr/bin/chromium or the playwright package is missing.
"""

import json
import math
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).parent.parent
NOTEBOOKS = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.ipynb"))
CHROMIUM = Path("/usr/bin/chromium")


def run_timeout_s() -> float:
    """Seconds each notebook may take to run all its cells: 6 minutes (quick mode takes under 3 on 2 busy
    cores), or RBF_TUTORIAL_BROWSER_TIMEOUT_S for a machine busier than that (other runs beside the tests)."""
    raw = os.environ.get("RBF_TUTORIAL_BROWSER_TIMEOUT_S", "")
    if not raw:
        return 6 * 60
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        pytest.fail(
            f"RBF_TUTORIAL_BROWSER_TIMEOUT_S must be a positive, finite number of seconds, got {raw!r}",
            pytrace=False,
        )
    return value


VIEWPORT = {"width": 1280, "height": 1000}

# What each notebook shows at least, measured in quick mode; notebooks not listed are only checked for errors.
# Widget views are ipywidgets elements: in 01 two interact() boxes, three sliders and two output widgets
# (holding two of the figures); in 03 the training progress bar (tqdm.auto: a box, a bar and two labels).
EXPECTED = {
    "00_setup.ipynb": {"widgets": 0, "figures": 0, "videos": 3},
    "01_rbf_q_function.ipynb": {"widgets": 7, "figures": 5, "videos": 0},
    "02_bandit_quantile_regression.ipynb": {"widgets": 0, "figures": 8, "videos": 0},
    "03_vanilla_rbf_dqn.ipynb": {"widgets": 4, "figures": 3, "videos": 2},
    "04_double.ipynb": {"widgets": 0, "figures": 4, "videos": 0},
    "05_distributional.ipynb": {"widgets": 1, "figures": 5, "videos": 0},
    "06_prioritized_replay.ipynb": {"widgets": 1, "figures": 5, "videos": 0},
    "07_dueling.ipynb": {"widgets": 0, "figures": 2, "videos": 0},
    "08_noisy_nets.ipynb": {"widgets": 0, "figures": 4, "videos": 0},
    "09_n_step.ipynb": {"widgets": 0, "figures": 6, "videos": 0},
    "10_rainbow.ipynb": {"widgets": 0, "figures": 3, "videos": 0},
    "11_mujoco.ipynb": {"widgets": 0, "figures": 12, "videos": 0},
    "12_gallery.ipynb": {"widgets": 0, "figures": 10, "videos": 9},
}

# JupyterLab user settings: every cell attached to the page (no windowing, so all outputs are in the DOM
# to count), no blank space past the last cell and no toast about Jupyter news in the screenshot.
LAB_SETTINGS = {
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {
        "windowingMode": "none",
        "scrollPastEnd": False,
    },
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {
        "fetchNews": "false",
        "checkForUpdates": False,
    },
}

RUN_ALL = """async () => {
    const panel = window.jupyterapp.shell.currentWidget;
    await panel.context.ready;
    await panel.sessionContext.ready;
    window.jupyterapp.commands.execute('notebook:run-all-cells');  // not awaited: polled for instead
}"""

# The notebook's state from its model: kernel status, code cells still without an execution count, errors.
STATE = """() => {
    const panel = window.jupyterapp.shell.currentWidget;
    const code = Array.from(panel.content.model.cells).map((cell, index) => [cell, index])
        .filter(([cell]) => cell.type === 'code');
    const outputs = code.flatMap(([cell, index]) =>
        Array.from({length: cell.outputs.length}, (_, i) => [cell.outputs.get(i).toJSON(), index]));
    return {
        kernel: panel.sessionContext.session?.kernel?.status ?? 'none',
        not_run: code.filter(([cell]) => cell.executionCount === null).map(([, index]) => index),
        errors: outputs.filter(([output]) => output.output_type === 'error')
            .map(([output, index]) => `cell ${index}: ${output.ename}: ${output.evalue}`),
    };
}"""

# What the outputs show, from the DOM (widget views and error text included, which the model does not hold).
SHOWN = """() => {
    const outputs = '.jp-Notebook .jp-OutputArea-output';
    const all = selector => Array.from(document.querySelectorAll(selector));
    const text = document.querySelector('.jp-Notebook').innerText;
    return {
        widgets: all(`${outputs} .jupyter-widgets`).length,
        figures: all(`${outputs} img`).filter(img => img.complete && img.naturalWidth > 0).length,
        videos: all(`${outputs} video`).filter(video => video.readyState >= 1 && video.videoWidth > 0).length,
        tracebacks: all(`${outputs}[data-mime-type="application/vnd.jupyter.stderr"]`)
            .map(node => node.innerText).filter(t => t.includes('Traceback')).map(t => t.slice(-400)),
        widget_errors: text.split('Error displaying widget').length - 1,
        widgets_loading: text.split('Loading widget...').length - 1,
    };
}"""


def free_port() -> int:
    """A TCP port on the loopback interface that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def write_lab_settings(folder: Path) -> None:
    """LAB_SETTINGS as JupyterLab user-settings files under folder."""
    for name, values in LAB_SETTINGS.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(json.dumps(values))


def wait_until_up(server: subprocess.Popen, url: str, token: str, log: Path, timeout_s: float = 120) -> None:
    """Poll the server's status API until it answers; fail with its log if it exits or never answers."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if server.poll() is not None:
            pytest.fail(f"JupyterLab exited with {server.returncode}:\n{log.read_text()[-3000:]}")
        try:
            with urllib.request.urlopen(f"{url}/api/status?token={token}", timeout=5):
                return
        except OSError:
            time.sleep(0.5)
    pytest.fail(f"JupyterLab did not answer within {timeout_s} s:\n{log.read_text()[-3000:]}")


def stop(server: subprocess.Popen) -> None:
    """End the server's process group: SIGTERM (it shuts its kernels down), SIGKILL if it lingers."""
    os.killpg(server.pid, signal.SIGTERM)
    try:
        server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


@pytest.fixture(scope="module")
def browser():
    """Headless Debian Chromium under Playwright; skips where either is missing."""
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} is missing (Debian: apt-get install chromium)")
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the playwright package is missing (pip install -r requirements.txt)"
    )
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM))
        yield chromium
        chromium.close()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server over copies of the notebooks, in quick mode; yields (url, token)."""
    root = tmp_path_factory.mktemp("lab")
    notebooks = root / "notebooks"
    notebooks.mkdir()
    for path in NOTEBOOKS:
        shutil.copy(path, notebooks)
    (root / "data").symlink_to(REPO / "data")  # the notebooks read ../data
    write_lab_settings(root / "settings")
    env = {
        **os.environ,
        "RBF_TUTORIAL_QUICK": "1",
        "JUPYTER_CONFIG_DIR": str(root / "config"),
        "JUPYTER_RUNTIME_DIR": str(root / "runtime"),
        "JUPYTERLAB_SETTINGS_DIR": str(root / "settings"),
        "JUPYTERLAB_WORKSPACES_DIR": str(root / "workspaces"),
    }
    env.setdefault("MUJOCO_GL", "egl")  # as rbf_tutorial sets it; a user's own choice wins
    port, token = free_port(), secrets.token_hex(16)
    log = root / "server.log"
    flags = ["--no-browser", "--allow-root", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}"]
    flags += ["--ServerApp.port_retries=0", f"--IdentityProvider.token={token}"]
    flags += [f"--ServerApp.root_dir={notebooks}", "--LabApp.expose_app_in_browser=True"]  # window.jupyterapp
    with log.open("w") as out:
        server = subprocess.Popen(
            [sys.executable, "-m", "jupyter", "lab", *flags],
            cwd=notebooks,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(server, url, token, log)
        yield url, token
    finally:
        stop(server)


def run_all_cells(page, timeout_s: float) -> dict:
    """Run all cells of the open notebook; wait until the kernel is idle and every code cell has run
    (or one raised). Returns the final STATE; on timeout, the state then."""
    page.evaluate(RUN_ALL)
    deadline = time.monotonic() + timeout_s
    while True:
        state = page.evaluate(STATE)
        if state["kernel"] == "dead" or (
            state["kernel"] == "idle" and (not state["not_run"] or state["errors"])
        ):
            return state
        if time.monotonic() > deadline:
            return state
        page.wait_for_timeout(1000)


def settled(page, minimum: dict, timeout_s: float = 30) -> dict:
    """SHOWN, read until it reaches minimum and holds still for a second (widget views and videos
    appear after the kernel is done)."""
    deadline = time.monotonic() + timeout_s
    shown = page.evaluate(SHOWN)
    while time.monotonic() < deadline:
        page.wait_for_timeout(1000)
        before, shown = shown, page.evaluate(SHOWN)
        if shown == before and all(shown[key] >= count for key, count in minimum.items()):
            break
    return shown


def screenshot_whole_notebook(page, path: Path) -> None:
    """A screenshot of the whole notebook: JupyterLab scrolls inside a fixed-size page, so the viewport is
    first stretched to the notebook's height."""
    scroller = page.locator(".jp-Notebook .jp-WindowedPanel-outer")
    height = scroller.evaluate("node => node.scrollHeight")
    page.set_viewport_size({"width": VIEWPORT["width"], "height": min(height + 200, 16_000)})
    scroller.evaluate("node => { node.scrollTop = 0; }")
    page.wait_for_timeout(500)
    page.screenshot(path=path, full_page=True)


def problems(state: dict, shown: dict, minimum: dict, limit_s: float) -> list[str]:
    """What a student would trip over, one line each; empty when the notebook ran clean."""
    found = [f"error output: {error}" for error in state["errors"]]
    found += [f"traceback on stderr: ...{text}" for text in shown["tracebacks"]]
    if state["kernel"] != "idle" or state["not_run"]:
        found.append(
            f"kernel {state['kernel']} at the end (limit {limit_s:.0f} s); not run: {state['not_run']}"
        )
    if shown["widget_errors"]:
        found.append(f"{shown['widget_errors']} 'Error displaying widget'")
    if shown["widgets_loading"]:
        found.append(f"{shown['widgets_loading']} widgets still 'Loading widget...'")
    found += [
        f"{shown[key]} {key}, expected at least {count}"
        for key, count in minimum.items()
        if shown[key] < count
    ]
    return found


@pytest.mark.browser
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.name)
def test_notebook_runs_clean_in_the_browser(browser, lab, path, tmp_path):
    url, token = lab
    minimum = EXPECTED.get(path.name, {})
    limit_s = run_timeout_s()  # checked here, so a bad value fails only the browser tests
    screenshot = tmp_path / f"{path.stem}.png"
    page = browser.new_page(viewport=VIEWPORT)
    page.set_default_timeout(120_000)  # JupyterLab loads slowly on busy cores
    try:
        page.goto(f"{url}/doc/tree/{path.name}?token={token}")
        page.wait_for_function("() => window.jupyterapp?.shell.currentWidget?.sessionContext !== undefined")
        start = time.monotonic()
        state = run_all_cells(page, limit_s)
        seconds = time.monotonic() - start
        shown = settled(page, minimum)
        screenshot_whole_notebook(page, screenshot)
        page.evaluate("() => window.jupyterapp.shell.currentWidget.sessionContext.shutdown()")
    finally:
        page.close()
    counts = {key: shown[key] for key in ("widgets", "figures", "videos")}
    print(f"{path.name}: ran in {seconds:.0f} s; {counts}")
    found = problems(state, shown, minimum, limit_s)
    report = "\n".join(found)
    assert not found, f"{path.name} in the browser ({seconds:.0f} s; screenshot {screenshot}):\n{report}"
