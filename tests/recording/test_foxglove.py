"""Recordings in standard viewers: every message of the Foxglove-native channels validates
against the schema embedded in the file and decodes with Foxglove's official message
definitions (foxglove-schemas-protobuf, see foxglove_official.py), the embedded schemas have
the official fields and types, the channels carry the recorded positions, log_time is
wall-clock anchored (or simulation time on request) and the run's metadata is one record."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from foxglove_official import decode, schema_shape, shape
from google.protobuf.json_format import ParseError
from mcap.reader import make_reader

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.controller import AgentObs
from vgai_world.recording import codec, foxglove
from vgai_world.recording.writer import RunWriter
from vgai_world.runtime import protocol as P

FOXGLOVE_TOPICS = {"/tf", "/swarm/drones", "/swarm/links", "/swarm/link_radius",
                   "/swarm/metrics", "/run/counters"}
EMBEDDED = {**{k: v for k, v in foxglove.SCHEMAS.items() if k.startswith("foxglove.")},
            codec.RAW_IMAGE: codec.RAW_IMAGE_SCHEMA}
"""Every Foxglove message type a recording holds, with the JSON Schema the recorder embeds."""


def _channels(path: Path) -> dict[str, tuple[str, dict, dict, list[tuple[int, dict]]]]:
    """topic -> (schema name, embedded schema, channel metadata, [(log_time, doc)])."""
    out: dict = {}
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            entry = out.setdefault(channel.topic, (schema.name, json.loads(schema.data),
                                                   dict(channel.metadata), []))
            entry[3].append((msg.log_time, json.loads(msg.data)))
    return out


def _validator(schema: dict) -> jsonschema.protocols.Validator:
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def _validate_all(chans: dict) -> dict[str, int]:
    """Every message of a Foxglove channel (the derived ``/...`` topics and the camera images)
    validated against the schema embedded in the file and decoded with Foxglove's official
    definition of its type; returns how many messages of each type were decoded."""
    decoded: dict[str, int] = {}
    for topic, (name, schema, meta, msgs) in chans.items():
        if topic.startswith("/"):
            assert "@" not in topic and meta["source"].startswith(P.ROOT + "/"), (topic, meta)
        elif not name.startswith("foxglove."):
            continue
        ours = _validator(schema)
        for _, doc in msgs:
            ours.validate(doc)
            if name.startswith("foxglove."):
                decode(name, doc)
                decoded[name] = decoded.get(name, 0) + 1
    return decoded


def test_recorded_run_has_foxglove_channels_matching_the_state(recorded):
    n, steps = recorded.cfg.n, recorded.cfg.steps
    chans = _channels(recorded.mcap)
    assert FOXGLOVE_TOPICS <= set(chans), FOXGLOVE_TOPICS - set(chans)
    decoded = _validate_all(chans)
    assert decoded == {"foxglove.SceneUpdate": (2 + 1) * steps,  # drones, links, link radius
                       "foxglove.FrameTransforms": steps}
    for topic in FOXGLOVE_TOPICS - {"/run/counters"}:
        assert len(chans[topic][3]) == steps, topic
    states = {d["t"]: (lt, d) for lt, d in chans[f"vgai/@v1/{recorded.run}/world/state"][3]}
    for (lt, tf), (_, drones), (_, met) in zip(chans["/tf"][3], chans["/swarm/drones"][3],
                                                chans["/swarm/metrics"][3], strict=True):
        slt, st = states[met["t"]]
        assert lt == slt and foxglove.stamp(lt) == tf["transforms"][0]["timestamp"]
        pos = codec.array(st, "positions")
        got = np.array([[x["translation"]["x"], x["translation"]["y"], x["translation"]["z"]]
                        for x in tf["transforms"]])
        np.testing.assert_array_equal(got[:, :2], pos)
        assert (got[:, 2] == ALTITUDE).all() and len(tf["transforms"]) == n
        assert [e["id"] for e in drones["entities"]] == [f"agent_{i}" for i in range(n)]
        sph = np.array([[e["spheres"][0]["pose"]["position"][k] for k in "xy"]
                        for e in drones["entities"]])
        np.testing.assert_array_equal(sph, pos)
        assert met["cost"] == codec.array(st, "cost")[0]
        assert met["msgs_action"] == n and met["msgs_obs"] == n
        assert met["sim_time"] == pytest.approx(met["t"] * recorded.cfg.ts)
    links = chans["/swarm/links"][3]
    delivered = [len(d["entities"][0]["lines"][0]["points"]) // 2 for _, d in links]
    met = [d for _, d in chans["/swarm/metrics"][3]]
    assert delivered == [m["links_delivered"] for m in met] and sum(delivered) > 0
    (_, counters), = chans["/run/counters"][3]
    assert counters["steps"] == steps and all(isinstance(v, int) for v in counters.values())


def test_log_time_is_wall_clock_anchored_and_run_metadata_is_one_record(recorded):
    steps, ts = recorded.cfg.steps, recorded.cfg.ts
    with open(recorded.mcap, "rb") as f:
        meta = [m for m in make_reader(f).iter_metadata() if m.name == "vgai.run"]
    assert len(meta) == 1, [m.metadata for m in meta]
    run = dict(meta[0].metadata)
    assert json.loads(run["full"])["controller"] == "local" and run["log_time"] == "wall"
    start = int(run["start_ns"])
    assert time.time_ns() - 3600e9 < start < time.time_ns()  # this run's date, not 1970
    chans = _channels(recorded.mcap)
    lts = [lt for lt, _ in chans[f"vgai/@v1/{recorded.run}/world/state"][3]]
    assert lts == [start + round(t * ts * 1e9) for t in range(steps)]  # 1x playback = real time


def _synthetic(path: Path, log_time: str, n: int = 3, h: int = 8, w: int = 12,
               **writer: bool) -> RunWriter:
    """Two steps of a run with camera strips, written straight through a RunWriter."""
    rng = np.random.default_rng(0)
    k = "vgai/@v1/syn"
    with RunWriter(path, "syn", 0.01, log_time=log_time, **writer) as wr:
        wr.set_config({"comm": "disk", "radius": 1.5, "ts": 0.01})
        t0 = 1_700_000_000 * 10**9
        for t in range(2):
            pub = t0 + t * 10**7 + 5
            pos, vel = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
            status = np.ones((n, n), np.uint8) - np.eye(n, dtype=np.uint8)
            status[0, 1] = P.LinkStatus.LOST
            wr.write(f"{k}/world/links", P.encode_links(t, status), pub)
            for i in range(n):
                img = rng.integers(0, 255, (h, 4 * w), dtype=np.uint8)
                wr.write(f"{k}/agent/{i}/obs", P.encode_obs(AgentObs(t, i, pos[i], vel[i], img)),
                         pub)
            wr.write(f"{k}/world/state", P.encode_state(t, pos, vel, 0 * vel,
                                                         np.zeros(n, np.uint8), 0.5), pub)
        wr.write(f"{k}/world/end", P.encode_end(2, pos, vel, {"steps": 2}), pub)
    return wr


def test_cameras_get_optical_frames_and_calibrations(tmp_path):
    n, h, w = 3, 8, 12
    wr = _synthetic(tmp_path / "syn.mcap", "wall", n, h, w)
    chans = _channels(tmp_path / "syn.mcap")
    decoded = _validate_all(chans)
    assert decoded == {"foxglove.SceneUpdate": 3 * 2, "foxglove.FrameTransforms": 2,
                       "foxglove.CameraCalibration": 4 * n * 2,
                       codec.RAW_IMAGE: n * 2 + 4 * n * 2}  # the strips, and every view alone
    img = decode(codec.RAW_IMAGE, chans["vgai/@v1/syn/agent/1/obs/image"][3][1][1])
    assert (img.width, img.height, img.encoding, img.frame_id) == (4 * w, h, "mono8", "agent_1")
    assert len(img.data) == img.step * img.height
    strip = np.frombuffer(img.data, np.uint8).reshape(h, 4 * w)
    for k, (cam, _) in enumerate(foxglove.CAMERAS):  # each view on its frustum, in 3-D
        name, _, meta, msgs = chans[f"/agent_1/{cam}/image"]
        assert name == codec.RAW_IMAGE and meta["source"] == "vgai/@v1/syn/agent/1/obs/image"
        view = decode(name, msgs[1][1])
        cal = chans[f"/agent_1/{cam}/calibration"][3][1][1]
        assert (view.frame_id, view.width, view.height) == (cal["frame_id"], cal["width"],
                                                             cal["height"])
        np.testing.assert_array_equal(np.frombuffer(view.data, np.uint8).reshape(h, w),
                                      strip[:, k * w:(k + 1) * w])
        assert msgs[1][0] == chans["vgai/@v1/syn/agent/1/obs/image"][3][1][0]  # same log_time
    for i in range(n):
        for cam, _ in foxglove.CAMERAS:
            name, _, meta, msgs = chans[f"/agent_{i}/{cam}/calibration"]
            assert name == "foxglove.CameraCalibration" and len(msgs) == 2
            cal = msgs[0][1]
            assert (cal["width"], cal["height"], cal["frame_id"]) == (w, h, f"agent_{i}/{cam}")
            assert cal["K"][0] == w / 2  # 90 deg horizontal field of view
            assert meta["source"] == f"vgai/@v1/syn/agent/{i}/obs/image"
    tf = chans["/tf"][3][0][1]["transforms"]
    children = {x["child_frame_id"]: x for x in tf}
    assert len(tf) == n + 4 * n and children["agent_0/front"]["parent_frame_id"] == "agent_0"
    assert wr.start_ns == 1_700_000_000 * 10**9 + 5
    assert chans["/swarm/link_radius"][3][0][1]["entities"][0]["cylinders"][0]["size"]["x"] == 3.0
    dropped = chans["/swarm/links"][3][0][1]["entities"][1]["lines"][0]["points"]
    assert len(dropped) == 2  # the one lost link, 0 -> 1


def test_camera_views_can_be_left_out(tmp_path):
    """``vgai record --no-camera-views``: the calibrations (frusta) stay, the per-view images
    go; the strips, which replay reads, are always there."""
    _synthetic(tmp_path / "nv.mcap", "wall", camera_views=False)
    chans = _channels(tmp_path / "nv.mcap")
    assert not [t for t in chans if t.endswith("/image") and t.startswith("/")]
    assert "/agent_0/front/calibration" in chans and "vgai/@v1/syn/agent/0/obs/image" in chans


def test_sim_log_time_is_the_old_behaviour(tmp_path):
    _synthetic(tmp_path / "sim.mcap", "sim")
    chans = _channels(tmp_path / "sim.mcap")
    assert [lt for lt, _ in chans["vgai/@v1/syn/world/state"][3]] == [0, 10**7]
    assert chans["/tf"][3][1][1]["transforms"][0]["timestamp"] == {"sec": 0, "nsec": 10**7}


@pytest.mark.parametrize("azimuth", [a for _, a in foxglove.CAMERAS])
def test_optical_frames_look_along_the_camera_azimuth(azimuth):
    r = foxglove.optical_rotation(azimuth)
    a = math.radians(azimuth)
    np.testing.assert_allclose(r @ [0, 0, 1], [math.cos(a), math.sin(a), 0], atol=1e-12)
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, -1], atol=1e-12)  # image y is down
    q = foxglove.quat_from_matrix(r)
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    back = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(back, r, atol=1e-12)


def test_camera_names_follow_the_render_contract():
    from vgai_world.render.scene import CAMERA_ORDER

    assert tuple(name for name, _ in foxglove.CAMERAS) == CAMERA_ORDER


@pytest.mark.parametrize("name", sorted(EMBEDDED))
def test_embedded_schemas_have_the_official_fields_and_types(name):
    """Field for field, at every level: the same names, JSON types, repetition and enum
    values as Foxglove's own definition (foxglove-schemas-protobuf)."""
    ours = EMBEDDED[name]
    assert ours["title"] == name
    assert schema_shape(ours) == shape(name)


@pytest.mark.parametrize("name, doc, why", [
    ("foxglove.SceneUpdate", {"entities": [{"id": "a", "colour": {}}]}, "no field named"),
    ("foxglove.SceneUpdate", {"entities": [{"id": 3}]}, "id"),
    ("foxglove.SceneUpdate", {"entities": [{"spheres": [{"size": {"x": "1"}}]}]}, "size.x"),
    ("foxglove.SceneUpdate", {"entities": [{"frame_locked": 1}]}, "frame_locked"),
    ("foxglove.SceneUpdate", {"entities": [{"lines": [{"type": 7}]}]}, "LinePrimitive.Type"),
    ("foxglove.FrameTransforms", {"transforms": [{"timestamp": {"sec": 1, "nanosec": 0}}]},
     "Foxglove time"),
    ("foxglove.FrameTransforms", {"transforms": [{"timestamp": {"sec": 1, "nsec": 10**9}}]},
     "Foxglove time"),
    ("foxglove.FrameTransforms", {"transforms": {"child_frame_id": "a"}}, "transforms"),
    ("foxglove.CameraCalibration", {"k": [1.0] * 9}, "no field named"),
    ("foxglove.RawImage", {"width": 1.5}, "width"),
])
def test_decoding_rejects_what_foxglove_does_not_define(name, doc, why):
    """The check above is not vacuous: a wrong field name, type, enum value or time fails."""
    with pytest.raises((ParseError, ValueError), match=why):
        decode(name, doc)
