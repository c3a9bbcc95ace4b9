"""The 3D view (backend/viewer.py): the scene follows the device's kinematic tree, every tab shows the session
it asked for, a wrong token shows nothing, and dragging the hand becomes the patient's hand force."""
from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from backend import viewer as v
from tests.e2e.harness import CHROMIUM, CHROMIUM_ARGS, free_port


def test_client_paths_name_a_session_and_a_token():
    assert v.parse_client_path("/s/12/eyJhbGciOi.J9-x_y") == (12, "eyJhbGciOi.J9-x_y")
    assert v.parse_client_path("/s/12/eyJhbGciOi.J9?x=1") == (12, "eyJhbGciOi.J9")
    for bad in (None, "", "/", "/s/12", "/s/x/abcdefghijkl", "/s/12/short", "/s/12/../../etc/passwd"):
        assert v.parse_client_path(bad) is None


def test_viewer_port_is_off_unless_configured(monkeypatch):
    monkeypatch.delenv(v.VIEWER_PORT_ENV, raising=False)
    assert v.viewer_port(None) is None
    monkeypatch.setenv(v.VIEWER_PORT_ENV, "0")
    assert v.viewer_port(None) is None
    monkeypatch.setenv(v.VIEWER_PORT_ENV, "8081")
    assert v.viewer_port(None) == 8081
    monkeypatch.setenv(v.VIEWER_PORT_ENV, "80000")
    with pytest.raises(ValueError, match="EXO_VIEWER_PORT"):
        v.viewer_port(None)


def test_dragging_pulls_with_a_bounded_spring():
    f = v.spring_force([0.1, 0, 0], [0, 0, 0])
    assert np.allclose(f, [30.0, 0, 0])                      # 300 N/m over 0.1 m
    big = v.spring_force([1.0, 1.0, 0], [0, 0, 0])
    assert math.isclose(float(np.linalg.norm(big)), v.DRAG_FORCE_MAX_N)
    assert np.all(v.spring_force([np.nan, 0, 0], [0, 0, 0]) == 0)


@pytest.mark.parametrize("device,trajectory", [
    ("motor3", {"kind": "line"}),
    ("pam3", {"kind": "sine", "frequency_hz": 0.1, "amplitude_deg": 10, "offset_deg": 20}),
])
def test_scene_nodes_follow_the_kinematic_tree_and_compose_to_the_model_pose(device, trajectory):
    import mujoco

    sm = v.build_scene_model(1, {"device": device, "trajectory": trajectory})
    m = sm.model
    for b in range(1, m.nbody):                              # /exo/<parent path>/<body>
        parent = sm.body_paths[int(m.body_parentid[b])]
        assert sm.body_paths[b] == f"{parent}/{m.body(b).name}"
    assert any(p.count("/") >= 4 for p in sm.body_paths)     # a chain, not a flat list
    assert sm.path_points is not None and sm.path_points.shape[1] == 3 and len(sm.path_points) > 10
    q = np.asarray(sm.q0) + 0.1
    poses = sm.poses(q)
    d = mujoco.MjData(m)
    d.qpos[:len(q)] = q
    mujoco.mj_kinematics(m, d)
    world = {0: (np.array([1.0, 0, 0, 0]), np.zeros(3))}
    for b in range(1, m.nbody):                              # T_world_b = T_world_parent T_parent_b
        qp, pp = world[int(m.body_parentid[b])]
        rq, rp = poses[b - 1]
        world[b] = (v._quat_mul(qp, rq), pp + v._quat_rot(qp, rp))
        assert np.allclose(world[b][1], d.xpos[b], atol=1e-9)
    assert np.allclose(sm.hand(q), d.site_xpos[sm.hand_site], atol=1e-9)


@pytest.mark.browser
def test_two_tabs_show_their_own_session_and_a_drag_becomes_a_hand_force(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    configs = {1: {"device": "motor3", "trajectory": {"kind": "line"}},
               2: {"device": "pam3", "trajectory": {"kind": "sine", "frequency_hz": 0.1, "amplitude_deg": 10,
                                                    "offset_deg": 20}}}
    t0 = time.monotonic()
    asked: list[int] = []

    def frames(sid):
        asked.append(sid)
        t = time.monotonic() - t0
        q = [0.35, 0.26 + 0.1 * math.sin(t), 1.2] if sid == 1 else [0.3, 0.5, 0.8]
        return json.dumps({"type": "frame", "t_s": t, "state": "running", "q_rad": q,
                           "x_ee_m": [0.55, 0.08, 1.0], "x0_m": [0.55, 0.08, 1.01],
                           "game": {"enabled": True, "ball_m": [0.6, 0.1, 1.1], "flash_on": True, "complete": False}})

    forces: list[tuple[int, list[float], int]] = []
    lock = threading.Lock()

    def send(sid, f, user):
        with lock:
            forces.append((sid, f, user))

    viewer = v.SessionViewer(host="127.0.0.1", port=free_port(), frame_source=frames,
                             authorize=lambda sid, tok: (7, configs[sid]) if tok == "good-token-123" and sid in configs
                             else None, send_hand_force=send).start()
    try:
        with sync_api.sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            pages = {}
            for sid, tok in ((1, "good-token-123"), (2, "good-token-123"), (3, "wrong-token-456")):
                pg = b.new_page(viewport={"width": 480, "height": 320})
                ws = f"ws://127.0.0.1:{viewer.port}/s/{sid}/{tok}"
                pg.goto(f"http://127.0.0.1:{viewer.port}/?websocket={ws}")
                pages[sid] = pg
            pages[1].locator("text=Session 1 ·").wait_for(timeout=60_000)
            pages[2].locator("text=Session 2 ·").wait_for(timeout=60_000)
            pages[3].locator("text=not found, or your sign-in has expired").wait_for(timeout=60_000)
            deadline = time.monotonic() + 30
            while len(viewer.views) < 2 and time.monotonic() < deadline:
                time.sleep(0.1)
            views = sorted(viewer.views.values(), key=lambda x: x.session_id)
            assert [x.session_id for x in views] == [1, 2]      # the wrong token got no scene
            assert views[0].scene.device == "motor3" and views[1].scene.device == "pam3"
            assert {1, 2} <= set(asked)
            pages[1].screenshot(path=str(tmp_path / "viewer-1.png"))

            # a drag of session 1's gizmo: the push thread sends a spring force toward it, then zero on release
            view = views[0]
            target = view.hand + np.array([0.05, 0.0, 0.0])
            viewer.requests.put(("drag", view, ("start", tuple(target))))
            deadline = time.monotonic() + 30
            while not forces and time.monotonic() < deadline:
                time.sleep(0.05)
            viewer.requests.put(("drag", view, ("end", tuple(target))))
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                with lock:
                    if forces and forces[-1][1] == [0.0, 0.0, 0.0]:
                        break
                time.sleep(0.05)
            with lock:
                got = list(forces)
            b.close()
    finally:
        viewer.stop()
    sid, f, user = got[0]
    assert sid == 1 and user == 7
    assert f[0] == pytest.approx(15.0, rel=0.05) and abs(f[1]) < 1e-6   # 300 N/m x 0.05 m, toward the drag
    assert got[-1][1] == [0.0, 0.0, 0.0]
