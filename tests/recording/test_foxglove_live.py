"""The Foxglove live view: `vgai viz --live --foxglove` serves a running swarm from the official
foxglove-sdk WebSocket server, and a client written here against the published protocol spec
(foxglove/ws-protocol, docs/spec.md), not against the server's code, subscribes and decodes
what a real run sends: Server Info and Advertise (JSON text frames), then Message Data (binary:
opcode 0x01, uint32 subscription id, uint64 log time, little-endian, then the payload). Like the
Foxglove app it offers both subprotocol names: the spec's ``foxglove.websocket.v1`` and
``foxglove.sdk.v1``, the name SDK-based servers (foxglove-sdk, foxglove_bridge 3.x) accept for
the same messages. SceneUpdate, FrameTransforms and RawImage documents are
decoded with Foxglove's own message definitions (``foxglove_official``)."""

from __future__ import annotations

import base64
import json
import struct
import time

import numpy as np
import pytest
from foxglove_official import decode
from recording_harness import vgai

from vgai_world.core.config import FlockConfig
from vgai_world.recording import foxglove as fx
from vgai_world.recording.foxglove_live import layout_path, make_layout
from vgai_world.runtime.transport import free_port

websockets_sync = pytest.importorskip("websockets.sync.client")
pytest.importorskip("foxglove", reason="foxglove-sdk is not installed")

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01


class SpecClient:
    """The client side of the Foxglove WebSocket protocol, as its spec describes it."""

    def __init__(self, ws) -> None:
        self.ws = ws
        assert ws.subprotocol in SUBPROTOCOLS
        self.info: dict | None = None
        self.channels: dict[str, dict] = {}
        """topic -> its Advertise entry."""
        self._subs: dict[int, str] = {}

    def pump(self, timeout: float) -> tuple[str, int, dict] | None:
        """Read one frame: handle text ops, return (topic, log_time, document) of a Message
        Data frame, None for anything else."""
        frame = self.ws.recv(timeout=timeout)
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.info = msg
            elif msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
            return None
        assert frame[0] == OP_MESSAGE_DATA, f"binary opcode {frame[0]}"
        sub, log_time = struct.unpack_from("<IQ", frame, 1)
        return self._subs[sub], log_time, json.loads(frame[13:])

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        for topic in topics:
            sid = len(self._subs)
            self._subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def _wait_for(client: SpecClient, topics: list[str], timeout: float = 60) -> None:
    t_end = time.monotonic() + timeout
    while not set(topics) <= set(client.channels):
        assert time.monotonic() < t_end, f"not advertised within {timeout} s: " \
            f"{sorted(set(topics) - set(client.channels))}"
        assert client.pump(timeout=t_end - time.monotonic()) is None


def test_live_foxglove_serves_a_real_run_to_a_protocol_client(topology, tmp_path):
    n, steps, run = 3, 8, "fgl"
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(FlockConfig(n=n, steps=steps, seed=5).to_dict()))
    # the world first: it serves its config, so the viewer advertises every channel before
    # step 0 and the client subscribes before the agents (and so the run) start
    world = topology.spawn(["world", "--run", run, "--config", str(cfg), "--connect",
                            topology.endpoint, "--controller", "local", "--images"],
                           tmp_path / "world.log")
    port = free_port()
    ready = tmp_path / "viz.ready"
    viz = topology.spawn(["viz", "--live", "--run", run, "--connect", topology.endpoint,
                          "--foxglove", str(port), "--images", "--ready-file", str(ready),
                          "--timeout", "120"], tmp_path / "viz.log")
    t_end = time.monotonic() + 60
    while not ready.exists():
        assert viz.poll() is None, (tmp_path / "viz.log").read_text()[-2000:]
        assert time.monotonic() < t_end, "the live viewer did not get ready within 60 s"
        time.sleep(0.05)  # poll the ready file until its deadline
    state_key = f"vgai/@v1/{run}/world/state"
    cam = fx.image_topic(1, "front")
    wanted = [fx.DRONES_TOPIC, fx.TF_TOPIC, fx.METRICS_TOPIC, state_key, cam,
              fx.calibration_topic(1, "front")]
    with websockets_sync.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                 open_timeout=30, max_size=None) as ws:
        client = SpecClient(ws)
        _wait_for(client, wanted)
        assert client.info is not None and client.info["name"] == f"vgai run {run}"
        assert client.channels[fx.DRONES_TOPIC]["schemaName"] == "foxglove.SceneUpdate"
        assert client.channels[fx.DRONES_TOPIC]["encoding"] == "json"
        assert client.channels[cam]["schemaName"] == "foxglove.RawImage"
        client.subscribe(wanted)
        topology.spawn(["agent", "--run", run, "--ids", f"0:{n}", "--config", str(cfg),
                        "--connect", topology.endpoint, "--controller", "local"],
                       tmp_path / "agents.log")
        got: dict[str, list[tuple[int, dict]]] = {t: [] for t in wanted}
        t_end = time.monotonic() + 120
        while min(map(len, got.values())) < steps:  # every wanted topic, every step
            assert time.monotonic() < t_end, {t: len(v) for t, v in got.items()}
            item = client.pump(timeout=t_end - time.monotonic())
            if item is not None:
                got[item[0]].append(item[1:])
    assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
    assert viz.wait(timeout=60) == 0, (tmp_path / "viz.log").read_text()[-2000:]
    assert f"{steps} steps (run ended)" in (tmp_path / "viz.log").read_text()

    states = {doc["t"]: doc for _, doc in got[state_key]}
    assert sorted(states) == list(range(steps))
    for (log_time, doc), t in zip(got[fx.DRONES_TOPIC], range(steps), strict=True):
        scene = decode("foxglove.SceneUpdate", doc)  # Foxglove's definition, strictly
        assert len(scene.entities) == n
        stamp = scene.entities[0].timestamp
        assert stamp.seconds * 10**9 + stamp.nanos == log_time  # header time = log time
        pos = np.array(states[t]["positions"], float).reshape(n, 2)
        for i, e in enumerate(scene.entities):
            assert e.id == fx.agent_frame(i)
            c = e.spheres[0].pose.position
            assert (c.x, c.y) == pytest.approx(tuple(pos[i]), abs=1e-9)
    for _, doc in got[fx.TF_TOPIC]:
        tf = decode("foxglove.FrameTransforms", doc)
        assert {x.child_frame_id for x in tf.transforms} >= {fx.agent_frame(i) for i in range(n)}
    (cal_time, cal), = got[fx.calibration_topic(1, "front")][:1]
    calib = decode("foxglove.CameraCalibration", cal)
    for _, doc in got[cam]:
        img = decode("foxglove.RawImage", doc)
        assert (img.width, img.height) == (calib.width, calib.height)
        assert img.frame_id == fx.camera_frame(1, "front")
        px = np.frombuffer(base64.b64decode(doc["data"]), np.uint8)
        assert px.size == img.height * img.step and px.std() > 1  # a rendered view, not blank
    assert [doc["t"] for _, doc in got[fx.METRICS_TOPIC]] == list(range(steps))


def test_shipped_layout_is_the_sdk_layout_and_shows_advertised_topics():
    shipped = json.loads(layout_path().read_text())
    assert shipped == json.loads(make_layout().to_json()), (
        "regenerate: python -c 'from vgai_world.recording.foxglove_live import *; import json; "
        "layout_path().write_text(json.dumps(json.loads(make_layout().to_json()), indent=1) "
        "+ chr(10))'")
    deriver = fx.FoxgloveChannels()
    deriver.configure(FlockConfig(n=4).to_dict())
    advertised = {topic for topic, _, _ in deriver.channels("r", 4, images=True)}
    metrics = {"cost", "spread", "t", "sim_time", "fallback"} | {
        f"links_{c.name.lower()}" for c in fx.P.LinkStatus if c != fx.P.LinkStatus.NO_LINK}
    used: set[str] = set()

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k in ("imageTopic", "calibrationTopic") or (k == "value" and
                                                               isinstance(v, str)):
                    used.add(v)
                elif k == "topics":
                    used.update(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(shipped)
    assert used, "the layout names no topic"
    for ref in used:
        topic, _, field = ref.partition(".")
        assert topic in advertised, f"the layout shows {topic}, which no run advertises"
        assert not field or field in metrics, f"{ref}: no such metric"


def test_foxglove_needs_live(recorded, tmp_path):
    r = vgai("viz", str(recorded.mcap), "--foxglove", cwd=tmp_path)
    assert r.returncode == 2 and "--foxglove streams a running swarm" in r.stderr
    assert r.stderr.count("\n") <= 2, r.stderr


def test_foxglove_port_taken_is_a_one_line_error(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = vgai("viz", "--live", "--run", "x", "--foxglove", str(port), "--connect",
                 f"tcp/127.0.0.1:{free_port()}", cwd=tmp_path, timeout=60)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "could not start the Foxglove server" in r.stderr and "Traceback" not in r.stderr


def test_swarm_foxglove_starts_the_live_server(tmp_path):
    port = free_port()
    r = vgai("swarm", "--n", "4", "--steps", "6", "--controller", "local", "--run", "sfx",
             "--foxglove", str(port), cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert f"Foxglove ws://127.0.0.1:{port}" in r.stderr, r.stderr[-2000:]
    assert "live view of run sfx: 6 steps (run ended)" in r.stderr, r.stderr[-2000:]


def test_the_cli_default_port_is_the_servers():
    from vgai.cli_config import DEFAULT_FOXGLOVE_PORT
    from vgai_world.recording.foxglove_live import DEFAULT_PORT

    assert DEFAULT_FOXGLOVE_PORT == DEFAULT_PORT == 8765
