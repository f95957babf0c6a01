"""The 3D replay (replay.html), the MCAP export (flight.mcap) and the sweep summary page.

Checked from the files, against the saved trajectory.npz and independent geometry: the page's
embedded poses equal the npz's at its frames; its closest pair is the brute-force closest pair;
its meshes lie on the SQ surfaces. The page is opened in a real headless Chromium (DevTools
protocol): no console error, no request outside the file, the scene rendered (WebGL canvas,
traces, a screenshot that is not blank), and moving the slider moves the robot to the npz pose;
without plotly.js the page still paints its panel, slider and static preview of the scene (what
a user sees before plotly.js has run).
flight.mcap is read back with mcap's reader and mcap_ros2's CDR decoder (not the writer's
rosbags): its transforms compose to the npz poses, propellers are rigid on base_link, the
scene meshes lie on the obstacle surfaces.

A short lab mission (T_d = 3 s; ~25 s flown) and a plan-only replay keep it to seconds.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sqam_tools import cli, replay
from sqam_tools.geometry import Superquadric, closest_points
from sqam_tools.model import AerialManipulator
from sqam_tools.scenario import load_scenario, scenario_path
from sqam_tools.config import read_yaml

import headless  # noqa: E402  (tests/ is on sys.path)

QUICK_TD = 3.0


def _quick_scenario(tmp: Path) -> Path:
    raw = read_yaml(scenario_path("lab"))
    raw["robot"] = str(load_scenario("lab").robot)
    raw["duration"] = QUICK_TD
    p = tmp / "lab_quick.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """`sqam run lab_quick.yaml --html --mcap` (the CLI path users take)."""
    tmp = tmp_path_factory.mktemp("replay_run")
    sc = _quick_scenario(tmp)
    out = tmp / "run"
    rc = cli.main(["run", str(sc), "--out", str(out), "--settle", "0.5", "--html", "--mcap"])
    assert rc in (0, 1)  # 1: not safe; the files are written either way
    with np.load(out / "trajectory.npz") as z:
        npz = {k: z[k] for k in z.files}
    return {"out": out, "npz": npz, "scenario": load_scenario(sc), "html": out / "replay.html",
            "mcap": out / "flight.mcap"}


@pytest.fixture(scope="module")
def plan_page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay_plan")
    path = tmp / "plan.html"
    assert cli.main(["plan", "lab", "--html", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def browser():
    with headless.Browser(timeout=600.0) as b:  # generous: a loaded machine is slow, never wrong
        b.call("Network.enable")
        yield b


# -- the page's data -----------------------------------------------------------------------------

def test_replay_poses_equal_the_npz_at_the_sampled_times(flight):
    data = replay.read_embedded(flight["html"])
    npz = flight["npz"]
    t = np.asarray(data["t"])
    k = np.searchsorted(npz["body_poses_t"], t - 1e-9)
    assert np.allclose(npz["body_poses_t"][k], t, atol=1e-6), "frame times are not npz sample times"
    assert len(t) >= 0.8 * replay.DEFAULT_FPS * (npz["t"][-1] - npz["t"][0])  # decimated, not dropped
    assert k[0] == 0 and k[-1] == len(npz["body_poses_t"]) - 1  # first and last pose included
    P = replay.body_poses_of(data)
    assert P.shape == (len(t), 8, 4, 4)
    assert np.max(np.abs(P - npz["body_poses"][k])) <= 0.6 * 10.0 ** -replay.DIGITS
    # per-frame h_co and thrusts are the logged values at those times
    kl = np.searchsorted(npz["t"], t - 1e-9)
    assert np.allclose(data["h_min"], npz["h_min"][kl], atol=1e-6)
    assert np.allclose(data["thrusts"], npz["T"][kl], atol=1e-4)


def test_replay_meshes_lie_on_their_superquadrics(flight):
    data = replay.read_embedded(flight["html"])
    for V, s in zip(data["mesh"]["vertices"], flight["npz"]["body_shapes"]):
        sq = Superquadric(s[:3], s[3:])
        V = np.asarray(V)
        assert len(V) == replay.ROBOT_MESH[0] * replay.ROBOT_MESH[1]
        # on the surface: the radial inside-outside value is 1 (F = 0) up to the 6-decimal rounding
        assert np.max(np.abs(sq.F(V))) < 1e-3
    tri = replay.grid_triangles(*replay.ROBOT_MESH)
    assert tri.min() == 0 and tri.max() == replay.ROBOT_MESH[0] * replay.ROBOT_MESH[1] - 1
    assert len(np.unique(np.sort(tri, axis=1), axis=0)) == len(tri)  # no repeated triangle


def test_replay_closest_pair_is_the_brute_force_closest_pair(flight):
    data = replay.read_embedded(flight["html"])
    npz, sc = flight["npz"], flight["scenario"]
    P = npz["body_poses"][np.searchsorted(npz["body_poses_t"], np.asarray(data["t"]) - 1e-9)]  # exact poses
    robot = [Superquadric(s[:3], s[3:]) for s in npz["body_shapes"]]
    obst = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    c = data["closest"]
    rng = np.random.default_rng(5)
    frames = np.unique(np.r_[0, len(P) - 1, rng.integers(0, len(P), 12), int(np.argmin(c["distance"]))])
    for k in frames:
        d = np.array([[closest_points(robot[i], P[k, i], sq, T).distance for sq, T in obst] for i in range(8)])
        i, j = np.unravel_index(np.argmin(d), d.shape)
        assert abs(c["distance"][k] - d[i, j]) < 1e-5, k
        assert (c["robot"][k], c["obstacle"][k]) == (i, j) or abs(d.ravel()[np.argsort(d, axis=None)[1]] - d[i, j]) < 1e-6
        # the drawn points are on the pair's surfaces, d apart
        pa, pb = np.asarray(c["p_robot"][k]), np.asarray(c["p_obstacle"][k])
        assert abs(np.linalg.norm(pa - pb) - max(d[i, j], 0.0)) < 1e-4 or d[i, j] < 0


def test_plan_replay_shows_the_eq11_targets(plan_page):
    from sqam_tools.planner import plan

    data = replay.read_embedded(plan_page)
    p = plan("lab")
    am = AerialManipulator(p.scenario.robot)
    t = np.asarray(data["t"])
    assert t[0] == 0.0 and abs(t[-1] - p.duration) < 1e-9
    q, th = p.targets(t)
    want = np.array([am.body_poses(a, b) for a, b in zip(q, th)])
    assert np.max(np.abs(replay.body_poses_of(data) - want)) <= 0.6 * 10.0 ** -replay.DIGITS
    assert data["h_min"] is None and data["thrusts"] is None


def test_bad_fps_is_an_error_naming_the_value(flight):
    with pytest.raises(ValueError, match="fps = 0"):
        replay.from_mission(None, flight["out"] / "trajectory.npz", fps=0)


# -- in the browser ------------------------------------------------------------------------------

READY = "window.sqamReplay && window.sqamReplay.ready"


def _robot_trace_xyz(browser, b):
    return np.array(browser.evaluate(
        f"(function(){{const g=document.getElementById('scene'), d=g.data[sqamReplay.data.traces.robot[{b}]];"
        f" return [Array.from(d.x), Array.from(d.y), Array.from(d.z)];}})()")).T


def _wait(browser, expression: str, timeout: float = 20.0) -> None:
    limit = time.monotonic() + timeout
    while not browser.evaluate(f"Boolean({expression})"):
        assert time.monotonic() < limit, f"{expression} not true after {timeout} s"
        time.sleep(0.01)


def _not_blank(png: Path) -> dict:
    from PIL import Image

    im = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = im.shape
    scene = im[int(0.12 * h): int(0.62 * h), : int(0.8 * w)]
    non_white = np.mean(np.any(scene < 235, axis=2))
    blue = np.sum((scene[..., 2] > scene[..., 0] + 40) & (scene[..., 2] > 90))  # the robot's blue propellers
    grey = np.sum((np.abs(scene[..., 0] - scene[..., 1]) < 8) & (np.abs(scene[..., 1] - scene[..., 2]) < 8)
                  & (scene[..., 0] > 60) & (scene[..., 0] < 200))  # the obstacles
    colours = len(np.unique(scene.reshape(-1, 3) // 8, axis=0))
    return {"non_white": non_white, "blue": int(blue), "grey": int(grey), "colours": colours}


def test_replay_renders_in_headless_chromium_and_the_slider_moves_the_robot(flight, browser, tmp_path):
    html = flight["html"]
    browser.events.clear()
    browser.open(html, READY)
    assert browser.errors() == []
    assert browser.requests_outside() == []  # nothing fetched: plotly.js is in the file
    data = replay.read_embedded(html)
    m = len(flight["scenario"].obstacles)
    n_paths = 4 + (flight["scenario"].ring is not None)
    info = browser.evaluate(
        "(function(){const g=document.getElementById('scene');"
        " return {traces: g.data.length, meshes: g._fullData.filter(t => t.type === 'mesh3d' && t.visible).length,"
        " canvases: g.querySelectorAll('canvas').length, gl: !!g._fullLayout.scene._scene.glplot,"
        " slider_max: Number(document.getElementById('slider').max), frame: sqamReplay.frame,"
        " history: document.getElementById('history').data.length,"
        " panel: document.getElementById('panel').textContent};})()")
    assert info["meshes"] == m + 8
    assert info["traces"] == m + 8 + 1 + n_paths
    assert info["canvases"] >= 1 and info["gl"]
    assert info["slider_max"] == len(data["t"]) - 1 and info["frame"] == 0
    assert info["history"] == 1 + 6
    assert "takeoff" in info["panel"] and "min h_co" in info["panel"]
    # the page painted before plotly.js ran, the 3D scene came before the history plot, and the
    # static preview is gone once the scene has drawn
    marks = browser.evaluate("sqamReplay.marks")
    assert marks["panel"] < marks["plotly"] < marks["scene"] <= marks["painted"] <= marks["history"] <= marks["ready"], marks
    assert browser.evaluate("document.getElementById('preview') === null && document.getElementById('loading') === null")
    # frame 0 as the figure was built: the closest pair highlighted, the segment between its points
    c = data["closest"]
    i0, j0 = c["robot"][0], c["obstacle"][0]
    colours = browser.evaluate("(function(){const g=document.getElementById('scene'), t=sqamReplay.data.traces;"
                               " return {robot: t.robot.map(i => g.data[i].color), obstacles: t.obstacles.map(i => g.data[i].color)};})()")
    assert colours["robot"] == [replay.HIGHLIGHT_ROBOT if b == i0 else replay.ROBOT_COLOURS[b] for b in range(8)]
    assert colours["obstacles"] == [replay.HIGHLIGHT_OBSTACLE if o == j0 else replay.OBSTACLE_COLOUR for o in range(m)]
    seg0 = np.array(browser.evaluate("(function(){const d=document.getElementById('scene').data[sqamReplay.data.traces.closest];"
                                     " return [d.x, d.y, d.z];})()")).T
    assert np.allclose(seg0, [c["p_robot"][0], c["p_obstacle"][0]], atol=1e-9)
    shot0 = browser.screenshot(tmp_path / "replay_0.png")
    s = _not_blank(shot0)
    assert s["non_white"] > 0.05 and s["blue"] > 30 and s["grey"] > 500 and s["colours"] > 40, s

    npz = flight["npz"]
    P = replay.body_poses_of(data)
    V = [np.asarray(v) for v in data["mesh"]["vertices"]]
    before = _robot_trace_xyz(browser, 6)
    assert np.allclose(before, V[6] @ P[0, 6, :3, :3].T + P[0, 6, :3, 3], atol=1e-6)
    # move the slider as a user does: set its value, fire 'input'
    k = int(np.argmax(np.linalg.norm(P[:, 6, :3, 3] - P[0, 6, :3, 3], axis=1)))  # the frame farthest away
    renders = browser.evaluate("sqamReplay.renders")
    browser.evaluate(f"(function(){{const s=document.getElementById('slider'); s.value='{k}';"
                     " s.dispatchEvent(new Event('input', {bubbles: true}));})()")
    _wait(browser, f"sqamReplay.frame === {k} && sqamReplay.renders > {renders}")
    kk = np.searchsorted(npz["body_poses_t"], data["t"][k] - 1e-9)
    for b in range(8):  # every body drawn at the npz pose of that frame
        want = V[b] @ npz["body_poses"][kk, b, :3, :3].T + npz["body_poses"][kk, b, :3, 3]
        assert np.allclose(_robot_trace_xyz(browser, b), want, atol=2e-6), b
    assert np.min(np.linalg.norm(_robot_trace_xyz(browser, 6) - before, axis=1)) > 0.05  # the link moved
    panel = browser.evaluate("document.getElementById('panel').textContent")
    assert f"{data['t'][k]:.2f} s" in panel
    # the closest-pair segment follows the frame
    seg = np.array(browser.evaluate("(function(){const d=document.getElementById('scene').data[sqamReplay.data.traces.closest];"
                                    " return [d.x, d.y, d.z];})()")).T
    assert np.allclose(seg, [data["closest"]["p_robot"][k], data["closest"]["p_obstacle"][k]], atol=1e-9)
    shot1 = browser.screenshot(tmp_path / "replay_k.png")
    from PIL import Image

    a = np.asarray(Image.open(shot0).convert("RGB")).astype(int)
    b_ = np.asarray(Image.open(shot1).convert("RGB")).astype(int)
    assert np.mean(np.any(a != b_, axis=2)) > 0.001  # the picture changed
    # play advances the frames by itself
    browser.evaluate("document.getElementById('slider').value='0'; sqamReplay.setFrame(0);"
                     " document.getElementById('speed').value='0.5'; document.getElementById('play').click();")
    _wait(browser, "sqamReplay.frame > 5", timeout=60.0)  # however slow the machine, it moves on
    browser.evaluate("document.getElementById('play').click()")
    assert browser.evaluate("document.getElementById('play').textContent") == "Play"
    assert browser.errors() == []


def _preview(html: Path):
    import base64
    import io

    from PIL import Image

    text = html.read_text(encoding="utf-8")
    i = text.index('<img id="preview"')
    src = text[i:text.index(">", i)].split('src="data:image/png;base64,', 1)[1].split('"', 1)[0]
    return Image.open(io.BytesIO(base64.b64decode(src)))


def test_replay_preview_is_a_picture_of_the_scene(flight):
    im = _preview(flight["html"])
    assert im.size == replay.PREVIEW_PX
    a = np.asarray(im.convert("RGB")).astype(int)
    blue = np.sum((a[..., 2] > a[..., 0] + 40) & (a[..., 2] > 90) & (a[..., 0] < 80))  # the propellers (#1f77b4)
    grey = np.sum((np.abs(a[..., 0] - a[..., 1]) < 8) & (np.abs(a[..., 1] - a[..., 2]) < 8) & (a[..., 0] > 60) & (a[..., 0] < 200))
    assert blue > 200 and grey > 2000, (blue, grey)


def _without_plotly(html: Path, out: Path) -> Path:
    text = html.read_text(encoding="utf-8")
    tag = '<script type="text/plain" id="plotly-js">'
    i = text.index(tag) + len(tag)
    out.write_text(text[:i] + text[text.index("</script>", i):], encoding="utf-8")
    return out


def test_replay_is_readable_before_plotly_runs(flight, browser, tmp_path):
    """The first paint needs no plotly.js: with the file's plotly.js removed the page still shows
    the header, the panel at frame 0, the slider (which moves the panel) and the static preview of
    the scene, without a JavaScript error; it says the interactive views are missing."""
    page = _without_plotly(flight["html"], tmp_path / "no_plotly.html")
    data = replay.read_embedded(page)
    browser.events.clear()
    browser.open(page, "window.sqamReplay && window.sqamReplay.marks.plotly !== undefined")
    _wait(browser, "document.getElementById('preview').complete")
    assert browser.errors() == [] and browser.requests_outside() == []
    info = browser.evaluate("(function(){const p=document.getElementById('preview');"
                            " return {w: p.naturalWidth, shown: p.getBoundingClientRect().width,"
                            " loading: document.getElementById('loading').textContent,"
                            " panel: document.getElementById('panel').textContent, title: document.getElementById('title').textContent,"
                            " ready: sqamReplay.ready, scene: sqamReplay.sceneReady, plotly: typeof Plotly};})()")
    assert info["w"] == replay.PREVIEW_PX[0] and info["shown"] > 300
    assert "lacks plotly.js" in info["loading"] and info["plotly"] == "undefined"
    assert not info["ready"] and not info["scene"]
    assert "takeoff" in info["panel"] and "min h_co" in info["panel"] and info["title"] == data["title"]
    s = _not_blank(browser.screenshot(tmp_path / "no_plotly.png"))
    assert s["blue"] > 30 and s["grey"] > 500, s  # the preview's propellers and obstacles
    k = len(data["t"]) // 2
    browser.evaluate(f"(function(){{const s=document.getElementById('slider'); s.value='{k}';"
                     " s.dispatchEvent(new Event('input', {bubbles: true}));})()")
    _wait(browser, f"sqamReplay.frame === {k}")
    assert f"{data['t'][k]:.2f} s" in browser.evaluate("document.getElementById('panel').textContent")
    assert browser.errors() == []


def test_plan_replay_renders_in_headless_chromium(plan_page, browser, tmp_path):
    browser.events.clear()
    browser.open(plan_page, READY)
    assert browser.errors() == []
    assert browser.requests_outside() == []
    info = browser.evaluate("(function(){const g=document.getElementById('scene');"
                            " return {meshes: g._fullData.filter(t => t.type === 'mesh3d').length,"
                            " history: document.getElementById('history').style.display};})()")
    assert info["meshes"] == len(load_scenario("lab").obstacles) + 8
    assert info["history"] == "none"  # no flight: no h_co / thrust history
    s = _not_blank(browser.screenshot(tmp_path / "plan.png"))
    assert s["non_white"] > 0.05 and s["blue"] > 30, s


# -- MCAP ----------------------------------------------------------------------------------------

def _read_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        header = r.get_header()
        summary = r.get_summary()
        msgs = {}
        for schema, channel, message, ros in r.iter_decoded_messages():
            msgs.setdefault(channel.topic, []).append((message.log_time, schema, channel, ros))
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    return header, summary, msgs, meta


def _T(tr):
    x, y, z, w = tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
    return T


def test_mcap_reads_back_with_an_independent_reader_and_its_poses_equal_the_npz(flight):
    from sqam_tools import export

    header, summary, msgs, meta = _read_mcap(flight["mcap"])
    npz = flight["npz"]
    assert header.profile == "ros2"
    assert set(msgs) == set(export.TOPICS)
    for topic, lst in msgs.items():
        assert lst[0][1].name == export.TOPICS[topic] and lst[0][1].encoding == "ros2msg"
        assert lst[0][2].message_encoding == "cdr"
    tf = msgs["/tf"]
    n = len(npz["body_poses_t"])
    assert len(tf) == n
    names = json.loads(meta["sqam"]["robot_frames"])
    rel0 = None
    for s, (log_time, _, _, m) in enumerate(tf):
        assert log_time == int(round(npz["body_poses_t"][s] * 1e9))
        tr = {x.child_frame_id: x for x in m.transforms}
        assert tr["base_link"].header.frame_id == "world"
        Tb = _T(tr["base_link"].transform)
        rel = np.array([_T(tr[nm].transform) for nm in names])
        assert all(tr[nm].header.frame_id == "base_link" for nm in names)
        assert np.allclose(Tb @ rel, npz["body_poses"][s], atol=1e-9)
        if rel0 is None:
            rel0 = rel
        assert np.allclose(rel[:6], rel0[:6], atol=1e-9)  # propellers are rigid on base_link
    k = np.searchsorted(npz["t"], npz["body_poses_t"] - 1e-9)
    assert np.allclose([m.data for *_, m in msgs["/thrusts"]], npz["T"][k], atol=0)
    assert np.allclose([m.data for *_, m in msgs["/h_co"]], npz["h_min"][k], atol=0)
    assert np.allclose([m.position for *_, m in msgs["/joints"]], npz["theta"][k], atol=0)
    assert np.allclose([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for *_, m in msgs["/target/base"]],
                       npz["q_t"][k, :3], atol=0)
    assert [m.data for *_, m in msgs["/phase"]] == [str(x) for x in npz["phase_names"]]
    assert json.loads(meta["sqam"]["summary"])["scenario"] == "lab"
    # the scene: obstacle meshes lie on the obstacle SQs (world frame), the ring has its radius
    sc = flight["scenario"]
    markers = msgs["/scene/obstacles"][0][3].markers
    obs = [mk for mk in markers if mk.ns == "obstacles"]
    assert len(obs) == len(sc.obstacles)
    for mk, o in zip(obs, sc.obstacles):
        assert mk.type == 11 and mk.header.frame_id == "world" and len(mk.points) % 3 == 0
        T = _T(type("tr", (), {"rotation": mk.pose.orientation, "translation": mk.pose.position})())
        W = np.array([[p.x, p.y, p.z] for p in mk.points]) @ T[:3, :3].T + T[:3, 3]
        assert np.max(np.abs(o.sq3().F(W, o.pose3()))) < 1e-6
    ring = [mk for mk in markers if mk.ns == "ring"]
    if sc.ring is not None:
        R = np.array([[p.x, p.y, p.z] for p in ring[0].points])
        assert np.allclose(np.linalg.norm(R - sc.ring.center, axis=1), sc.ring.radius, atol=1e-12)
    rob = msgs["/scene/robot"][0][3].markers
    assert [mk.header.frame_id for mk in rob] == names and all(mk.frame_locked for mk in rob)


# -- the sweep summary page ----------------------------------------------------------------------

def test_sweep_summary_page_links_the_worst_runs_replays(tmp_path, browser):
    from sqam_tools import replay_sweep, sweep

    out = tmp_path / "sweep"
    sweep.sweep("lab", 1, out, seed0=3, workers=1, duration=QUICK_TD, settle=0.5, check_every=50)
    assert cli.main(["sweep", "lab", "--out", str(out), "--summarize", "--html", "--quiet"]) == 0
    page = out / "summary.html"
    text = page.read_text()
    doc = json.loads((out / "summary.json").read_text())
    rows = {r["run"]: r for r in sweep.read_rows(out / "runs.csv")}
    runs = {doc["worst"][k]["run"] for k in replay_sweep.WORST_KEYS if doc["worst"][k] is not None}
    assert runs
    for i in runs:
        href = f"replays/run_{i}/replay.html"
        assert f'href="{href}"' in text
        # the replay is of that run: the re-flown summary has the CSV row's figures, and the
        # page's poses are its npz's
        s = json.loads((out / f"replays/run_{i}/summary.json").read_text())
        for c in replay_sweep.CHECKED:
            assert s[c] == rows[i][c], (i, c)
        data = replay.read_embedded(out / href)
        with np.load(out / f"replays/run_{i}/trajectory.npz") as z:
            k = np.searchsorted(z["body_poses_t"], np.asarray(data["t"]) - 1e-9)
            assert np.max(np.abs(replay.body_poses_of(data) - z["body_poses"][k])) <= 0.6 * 10.0 ** -replay.DIGITS
    assert "differs from runs.csv" not in text
    browser.events.clear()
    browser.open(page, "window.sqamSummaryReady")
    assert browser.errors() == [] and browser.requests_outside() == []
    assert browser.evaluate("document.getElementById('histograms').data.length") == len(replay_sweep.PANELS)
    assert browser.evaluate("document.querySelectorAll('#worst a').length") >= len(runs)


def test_without_a_ring_the_target_is_marked_at_the_plan_end():
    from sqam_tools.planner import plan

    raw = read_yaml(scenario_path("lab"))
    raw["robot"] = str(load_scenario("lab").robot)
    raw.pop("ring")
    p = plan(raw)
    rep = replay.from_plan(p, fps=2.0)
    _, fig3, _ = replay.page_data(rep)
    names = [tr.get("name") for tr in fig3["data"]]
    assert "ring" not in names
    tr = fig3["data"][names.index("target")]
    am = AerialManipulator(p.scenario.robot)
    q, th = p.targets(np.full(1, p.duration))
    assert np.allclose([tr["x"][0], tr["y"][0], tr["z"][0]], am.eef_pose(q[0], th[0])[:3, 3], atol=1e-12)
    assert np.allclose(am.eef_pose(q[0], th[0])[:2, 3], p.scenario.target[:2], atol=0.02)  # the plan reached it
