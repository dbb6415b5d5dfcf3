"""The thor backend through the REAL ai2thor 2.1.0 controller and its Flask/Werkzeug server.

Only the Unity player is faked: a thread that speaks the player's HTTP protocol (POST /train
with the metadata, the next action in the reply) and answers from ``FakeController``'s world.
This checks what the pure fake cannot: the 2.1.0 ``reset``/``step`` API, the Werkzeug 2.0.3
socket, and that everything ThorBackend sends survives the server's JSON encoder (which calls
the removed ``np.asscalar`` on numpy values). Runs only where the ``thor`` extra is installed.
"""

from __future__ import annotations

import importlib.metadata
import json
import threading
import time
import urllib.parse
import urllib.request

import pytest

from replay.thor import AI2THOR_VERSION, QUALITY, ThorBackend
from tests.replay.fake_unity import answer
from tests.replay.thor_fakes import VISIBLE, FakeController, make_episode

controller_mod = pytest.importorskip("ai2thor.controller", reason="needs the thor extra (ai2thor 2.1.0)")
if importlib.metadata.version("ai2thor") != AI2THOR_VERSION:
    pytest.skip("needs ai2thor 2.1.0", allow_module_level=True)


def _fake_player(ctl, world: FakeController, received: list) -> None:
    while ctl.server is None:
        time.sleep(0.02)
    port = ctl.server.wsgi_server.socket.getsockname()[1]
    seq, meta = 0, world.reset("boot").metadata
    while True:
        agent = dict(meta, screenWidth=300, screenHeight=300, thirdPartyCameras=None, colors=[],
                     colorBounds=[], errorCode="" if meta["lastActionSuccess"] else "Failed")
        payload = json.dumps({"sequenceId": seq, "agents": [agent], "activeAgentId": 0})
        body = urllib.parse.urlencode({"metadata": payload, "token": "t"}).encode()
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/train", body) as r:
            action = json.loads(r.read())
        received.append(action)
        seq = action.get("sequenceId", seq)
        if not action.get("action"):  # controller.stop() sends {}
            return
        meta = answer(world, action)


def test_real_controller_and_server(tmp_path):
    ctl = controller_mod.Controller(quality=QUALITY)
    received: list = []
    player = threading.Thread(target=_fake_player, args=(ctl, FakeController(VISIBLE), received), daemon=True)
    player.start()
    ctl.start(start_unity=False, player_screen_width=300, player_screen_height=300)
    ep = make_episode()
    try:
        live = ThorBackend(controller=ctl).replay(ep, None)
    finally:
        ctl.stop()
        player.join(5)
    ref_fake = FakeController(VISIBLE)
    ref = ThorBackend(controller=ref_fake).replay(ep, None)
    assert live == ref
    assert received[0] == {"action": "Reset", "sceneName": "FloorPlan7_physics", "sequenceId": 0}
    assert [a.get("action") for a in received[1:-1]] == [c[1]["action"] for c in ref_fake.calls[1:]]
