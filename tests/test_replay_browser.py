"""The 3D replay in a real browser: headless Chromium (Debian's chromium
and chromium-driver, through selenium) opens replay.html, draws the scene
and plays its animation. Skipped, with the reason, where either is
missing."""

import io
import shutil
import time

import numpy as np
import pytest

from quadbat_drake.passing_diagram import VEHICLES
from quadbat_drake.replay import write_replay
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import BallState, QuadrotorState, size

webdriver = pytest.importorskip("selenium.webdriver",
                                reason="selenium is not installed")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or DRIVER is None,
    reason="no headless Chromium here (apt-get install chromium "
           "chromium-driver)")
LOAD_TIMEOUT = 30.0  # s for the page to make its WebGL canvas


def _logs() -> dict:
    """The quadrotor flying 1.5 m along x over 3 s, the ball falling."""
    times = np.arange(0.0, 3.0 + 1e-9, 0.01)
    quadrotor = np.zeros((len(times), size(QuadrotorState)))
    q = QuadrotorState(quadrotor.T)
    q.x, q.z = 0.5 * times, 0.4
    ball = np.zeros((len(times), size(BallState)))
    b = BallState(ball.T)
    b.x, b.z = 0.3, 2.0 - 0.2 * times
    return {"time": times, "quadrotor_state": quadrotor, "ball_state": ball}


def _pixels(png: bytes) -> np.ndarray:
    import matplotlib.image
    return matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox",
                     "--disable-dev-shm-usage", "--window-size=800,600",
                     "--enable-unsafe-swiftshader", "--use-angle=swiftshader"):
        options.add_argument(argument)
    from selenium.webdriver.chrome.service import Service
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def _passing_logs() -> dict:
    """_logs' flight by both passing vehicles, b 2 m along x."""
    logs = _logs()
    one = logs.pop("quadrotor_state")
    for i, name in enumerate(VEHICLES):
        state = one.copy()
        state[:, 0] += 2.0 * i
        logs[f"{name}_state"] = state
    return logs


@pytest.mark.parametrize("logs", [_logs, _passing_logs],
                         ids=["one vehicle", "passing"])
def test_the_replay_draws_its_scene_and_plays(browser, tmp_path, logs):
    """The page makes a WebGL canvas, draws a scene that is not one flat
    colour, and 1.5 s later shows another frame (the quadrotors have
    moved: the animation plays by itself)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait
    page = tmp_path / "replay.html"
    write_replay(logs(), Scenario(), page)
    browser.get(page.as_uri())
    canvas = WebDriverWait(browser, LOAD_TIMEOUT).until(
        lambda driver: driver.find_elements(By.TAG_NAME, "canvas"))[0]
    assert browser.execute_script(
        "return !!(arguments[0].getContext('webgl2')"
        " || arguments[0].getContext('webgl'))", canvas)
    time.sleep(1.0)  # the scene's first frames
    first = _pixels(canvas.screenshot_as_png)
    time.sleep(1.5)
    second = _pixels(canvas.screenshot_as_png)
    assert first.shape[0] > 100 and first.shape[1] > 100
    assert first.std(axis=(0, 1)).max() > 0.01, "a blank canvas"
    changed = np.abs(second - first).max(axis=-1) > 0.05
    assert changed.mean() > 1e-4, "the animation did not advance"
