"""A real recorded run (recorder, world and agents as processes over Zenoh): the file holds every
message with the world's positions; replay re-drives live agents to the same actions and names
the first divergence of an altered file; viz writes an .rrd the rerun SDK reads back; a file cut
short still replays and visualises up to its last complete chunk, with a warning."""

from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader
from mcap.writer import Writer
from recording_harness import vgai

from vgai_world.core.trajectory import Trajectory
from vgai_world.recording import codec, foxglove, load_run, read_recording
from vgai_world.runtime import protocol as P


def test_round_trip_counts_schemas_and_positions(recorded):
    assert recorded.recorder_rc == 0, recorded.recorder_log
    assert "MISSING" not in recorded.recorder_log
    n, steps, run = recorded.cfg.n, recorded.cfg.steps, recorded.run
    counts: dict[str, int] = {}
    with open(recorded.mcap, "rb") as f:  # the standard mcap reader, through the summary
        reader = make_reader(f)
        assert reader.get_summary() is not None, "file was not finished"
        schemas = {}
        for schema, channel, msg in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas.setdefault(schema.name, json.loads(schema.data))
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            jsonschema.validate(json.loads(msg.data), schemas[schema.name])
            assert msg.publish_time > 0
    root = f"vgai/@v1/{run}"
    for i in range(n):
        for leaf in ("obs", "inbox", "action", "outbox"):
            assert counts[f"{root}/agent/{i}/{leaf}"] == steps, (leaf, i, counts)
    assert counts[f"{root}/world/state"] == steps
    assert counts[f"{root}/world/links"] == steps
    assert counts[f"{root}/world/end"] == 1
    rec, _ = read_recording(recorded.mcap)
    assert rec.config["n"] == n and not rec.truncated

    data = load_run(recorded.mcap)
    world, _ = Trajectory.load(recorded.world_out / "trajectory.npz")
    np.testing.assert_array_equal(data.positions, world.positions[:steps])
    np.testing.assert_array_equal(data.velocities, world.velocities[:steps])
    np.testing.assert_array_equal(codec.array(data.end, "positions"), world.positions[steps])
    from vgai_world.recording.viz import cost_so_far

    assert cost_so_far(data)[-1] == pytest.approx(world.cost, rel=1e-12)
    with open(recorded.mcap, "rb") as f:  # the world's own running cost, step by step
        live = {d["t"]: float(codec.array(d, "cost")[0]) for d in
                (json.loads(m.data) for _, c, m in make_reader(f).iter_messages(
                    topics=[f"{root}/world/state"]))}
    np.testing.assert_allclose([live[t] for t in range(steps)], cost_so_far(data), rtol=1e-12)
    for t in range(steps):  # the recorded actions are what the world applied (no saturation hit)
        acts = np.stack([data.actions[t][i] for i in range(n)])
        np.testing.assert_allclose(np.clip(acts, -30, 30), world.actions[t], rtol=0, atol=0)


def test_replace_world_check_passes_on_the_fresh_recording(recorded):
    r = vgai("replay", str(recorded.mcap), "--replace", "world", "--check")
    assert r.returncode == 0, r.stdout + r.stderr
    n, steps = recorded.cfg.n, recorded.cfg.steps
    assert f"passed: {n * steps} actions over {steps} steps" in r.stdout


def _altered(src, dst, t_alter: int, agent: int) -> None:
    """Copy of a recording with one recorded action changed by 1e-3."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        w = Writer(out)
        w.start(profile="vgai", library="test")
        sids, cids = {}, {}
        for schema, channel, msg in reader.iter_messages():
            if schema.id not in sids:
                sids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in cids:
                cids[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                      sids[schema.id], dict(channel.metadata))
            data = msg.data
            if channel.topic.endswith(f"/agent/{agent}/action"):
                doc = json.loads(data)
                if doc["t"] == t_alter:
                    doc["action"][0] += 1e-3
                    data = json.dumps(doc).encode()
            w.add_message(cids[channel.id], msg.log_time, data, msg.publish_time, msg.sequence)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        w.finish()


def test_replace_world_check_reports_the_first_divergence(recorded, tmp_path):
    bad = tmp_path / "altered.mcap"
    _altered(recorded.mcap, bad, t_alter=7, agent=2)
    r = vgai("replay", str(bad), "--replace", "world", "--check")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "FAILED: 1 divergences" in r.stdout
    assert "first divergence at step 7, agent 2: action" in r.stdout


def test_replay_republishes_every_message_byte_for_byte(recorded, topology):
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on(s: zenoh.Sample) -> None:
        with lock:
            got.append((str(s.key_expr), s.payload.to_bytes()))

    sub = topology.session.declare_subscriber("vgai/@v1/again/**",
                                              zenoh.handlers.Callback(on, indirect=False))
    try:
        r = vgai("replay", str(recorded.mcap), "--speed", "0", "--as-run", "again", "--connect",
                 topology.endpoint)
        assert r.returncode == 0, r.stderr
        from vgai_world.recording.replay import rekey, wire_messages

        want = [(rekey(m.key, recorded.run, "again"), m.payload)
                for m in wire_messages(recorded.mcap)]
        t_end = time.monotonic() + 10
        while len(got) < len(want) and time.monotonic() < t_end:
            time.sleep(0.05)  # poll the delivery condition until its deadline
        assert f"replayed {len(want)} messages" in r.stdout
        with lock:
            assert sorted(got) == sorted(want)
    finally:
        sub.undeclare()


EXPECTED_ENTITIES = {"/swarm/agents", "/swarm/trails", "/swarm/velocity",
                     "/swarm/links/delivered", "/swarm/links/dropped", "/metrics/cost",
                     "/metrics/spread", "/counters/obs", "/counters/action",
                     "/counters/delivered", "/counters/dropped", "/summary",
                     "/world3d/agents", "/world3d/velocity", "/world3d/links/delivered"}


def test_viz_writes_an_rrd_the_rerun_reader_opens(recorded, tmp_path):
    from rerun.chunk import RrdReader

    out, png = tmp_path / "run.rrd", tmp_path / "run.png"
    r = vgai("viz", str(recorded.mcap), "--out", str(out), "--png", str(png))
    assert r.returncode == 0, r.stderr
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    chunks = list(reader.stream())
    entities = {c.entity_path for c in chunks}
    assert EXPECTED_ENTITIES <= entities, EXPECTED_ENTITIES - entities
    steps_logged = set()
    for c in chunks:
        if c.entity_path == "/swarm/agents":
            batch = c.to_record_batch()
            steps_logged |= set(batch.column("step").to_pylist())
    assert steps_logged == set(range(recorded.cfg.steps))
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 100 and (img < 250).any()


def test_viz_png_has_axes_scale_bar_velocity_legend_and_the_cost(recorded, tmp_path,
                                                                  monkeypatch):
    """`vgai viz --png`: the title names the run and its cost (eq. 2, the world's own figure),
    the axes note says what x and y are, a metre scale bar, and a velocity legend arrow drawn at
    the agents' arrow scale (ARROW_S seconds of travel), labelled with its speed."""
    from vgai_world.recording import viz

    texts, arrows = [], []
    put, arrow = cv2.putText, cv2.arrowedLine
    monkeypatch.setattr(cv2, "putText", lambda img, t, *a, **k: (texts.append(t),
                                                                 put(img, t, *a, **k))[1])
    monkeypatch.setattr(cv2, "arrowedLine", lambda img, p, q, *a, **k: (
        arrows.append((p, q)), arrow(img, p, q, *a, **k))[1])
    run = load_run(recorded.mcap)
    viz.write_png(run, tmp_path / "run.png")
    _, msgs = read_recording(recorded.mcap)
    last = max((m.doc for m in msgs if m.topic.endswith("/world/state")), key=lambda d: d["t"])
    title = re.fullmatch(rf"run {recorded.run}: N={recorded.cfg.n}, {recorded.cfg.steps} "
                         r"steps, cost \(velocity spread\) (\S+)", texts[-1])
    assert title and float(title.group(1)) == pytest.approx(
        float(codec.array(last, "cost")[0]), rel=1e-3)  # the world's own cost, eq. (2)
    assert "x right, y up, in metres; ring: start, dot: end" in texts
    assert sum(bool(re.fullmatch(r"[0-9.e+-]+ m", t)) for t in texts) == 1  # the scale bar
    (legend,) = [t for t in texts if t.startswith("final velocity")]
    speed = float(re.fullmatch(r"final velocity, ([0-9.]+) m/s \(arrow: 0.25 s of travel\)",
                               legend).group(1))
    assert len(arrows) == recorded.cfg.n + 1  # one per agent and the legend's
    (p, q), size, margin = arrows[-1], 900, 60
    tips = run.positions[-1] + run.velocities[-1] * viz.ARROW_S
    pts = np.concatenate([run.positions.reshape(-1, 2), tips])
    scale = (size - 2 * margin) / float(max(pts.max(0) - pts.min(0)))
    assert p[1] == q[1] and q[0] - p[0] == int(speed * viz.ARROW_S * scale) >= 30


def _cut_short(src: Path, dst: Path, frac: float) -> Path:
    """``dst``: ``src`` cut at ``frac`` of its data section, as a crash would leave it."""
    data = src.read_bytes()
    # cut inside the data section: in a short run the summary (schemas, indexes, statistics)
    # can be over a third of the file, and a cut there loses no message. MCAP's footer record
    # (opcode, length, summary_start, summary_offset_start, summary_crc) precedes the 8-byte
    # closing magic; summary_start is its first field.
    summary_start = int.from_bytes(data[-28:-20], "little") or len(data)
    dst.write_bytes(data[:int(summary_start * frac) + 3])
    return dst


@pytest.mark.parametrize("frac", [0.3, 0.7])
def test_truncated_recording_replays_and_visualises_with_a_warning(recorded, tmp_path, frac):
    cut = _cut_short(recorded.mcap, tmp_path / "cut.mcap", frac)
    run, full = load_run(cut), load_run(recorded.mcap)
    assert run.recording.truncated and not full.recording.truncated
    assert 0 < len(run.steps) <= len(full.steps)
    assert sum(run.counts.values()) < sum(full.counts.values())
    np.testing.assert_array_equal(run.positions, full.positions[:len(run.steps)])
    r = vgai("viz", str(cut), "--out", str(tmp_path / "cut.rrd"))
    assert r.returncode == 0, r.stderr
    assert "truncated" in r.stdout and "WARNING" in r.stderr
    r = vgai("replay", str(cut), "--replace", "world", "--check")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "replay check passed" in r.stdout and "truncated recording" in r.stdout
    assert "WARNING" in r.stderr


def _scalars(chunks: list, entity: str) -> dict[int, float]:
    """step -> value of the Scalars logged at ``entity`` (its static series style skipped)."""
    out: dict[int, float] = {}
    for c in chunks:
        if c.entity_path == entity:
            batch = c.to_record_batch()
            col = next((n for n in batch.schema.names if n.endswith(":scalars")), None)
            if col is None:
                continue
            for step, v in zip(batch.column("step").to_pylist(), batch.column(col).to_pylist(),
                               strict=True):
                out[step] = v[0]
    return out


def _blueprint_views(reader) -> dict[str, dict]:
    """view id -> {"class", "origin": str, "query": list of expressions} of the .rrd's
    blueprint (each a list-of-one column but the query)."""
    views: dict[str, dict] = {}
    for c in reader.stream(store=reader.blueprints()[0]):
        parts = c.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        batch = c.to_record_batch()
        v = views.setdefault(parts[1], {})
        for key, col in (("class", "ViewBlueprint:class_identifier"),
                         ("origin", "ViewBlueprint:space_origin"),
                         ("query", "ViewContents:query")):
            if col in batch.schema.names:
                value = batch.column(col).to_pylist()[-1]
                v[key] = value if key == "query" else value[0]
    return views


def test_viz_compare_puts_each_run_under_its_name_with_its_own_cost(recorded, recorded_lossy,
                                                                     tmp_path):
    """Two runs with the same run id (same seed, another radio) in one .rrd: each under its own
    runs/<name>/ (the second renamed rec-2), every step of each, each run's cost equal to its
    own recording's, and a blueprint of one 2-D view per run and one plot of both costs."""
    from rerun.chunk import RrdReader

    from vgai_world.recording.viz import cost_so_far

    out, png = tmp_path / "cmp.rrd", tmp_path / "cmp.png"
    r = vgai("viz", str(recorded.mcap), str(recorded_lossy.mcap), "--out", str(out),
             "--png", str(png))
    assert r.returncode == 0, r.stderr
    assert recorded.run == recorded_lossy.run == "rec"
    assert f"  rec: {recorded.mcap}," in r.stdout and f"  rec-2: {recorded_lossy.mcap}," in r.stdout
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    chunks = list(reader.stream())
    entities = {c.entity_path for c in chunks}
    names = {"rec": recorded, "rec-2": recorded_lossy}
    for name in names:
        want = {f"/runs/{name}{e}" for e in EXPECTED_ENTITIES}
        assert want <= entities, want - entities
    assert all(e.startswith("/runs/") or e.startswith("/__") for e in entities), entities
    costs = {}
    for name, rec in names.items():
        costs[name] = _scalars(chunks, f"/runs/{name}/metrics/cost")
        assert sorted(costs[name]) == list(range(rec.cfg.steps))
        np.testing.assert_allclose([costs[name][t] for t in range(rec.cfg.steps)],
                                   cost_so_far(load_run(rec.mcap)), rtol=1e-6)
    # the radios differ, so the costs do: a run logged under the other's name would show
    assert costs["rec"][recorded.cfg.steps - 1] != pytest.approx(
        costs["rec-2"][recorded.cfg.steps - 1], rel=1e-3)
    views = _blueprint_views(reader)
    swarm = sorted(v["origin"] for v in views.values() if v.get("class") == "2D")
    assert swarm == ["/runs/rec-2/swarm", "/runs/rec/swarm"]
    (plot,) = [v for v in views.values() if v.get("class") == "TimeSeries"]
    assert sorted(plot["query"]) == ["/runs/rec-2/metrics/cost", "/runs/rec/metrics/cost"]
    img = cv2.imread(str(png))
    assert img is not None and img.shape == (900 + 450, 2 * 900, 3)


def test_viz_compare_png_has_one_panel_per_run_and_one_plot_of_every_cost(
        recorded, recorded_lossy, tmp_path, monkeypatch):
    """`vgai viz A B --png`: one titled trajectory panel per run side by side, then one plot
    with a curve in each run's colour and a legend of each run's final cost."""
    from vgai_world.recording import compare, viz

    texts = []
    put = cv2.putText
    monkeypatch.setattr(cv2, "putText", lambda img, t, *a, **k: (texts.append(t),
                                                                 put(img, t, *a, **k))[1])
    runs = [load_run(recorded.mcap), load_run(recorded_lossy.mcap)]
    names = compare.run_names(runs)
    assert names == ["rec", "rec-2"]
    compare.write_compare_png(runs, names, tmp_path / "cmp.png", size=600)
    img = cv2.imread(str(tmp_path / "cmp.png"))
    assert img.shape == (600 + 300, 2 * 600, 3)
    titles = [m.groups() for t in texts
              if (m := re.fullmatch(r"run (\S+): N=4, 15 steps, cost \(velocity spread\) (\S+)",
                                    t))]
    finals = [viz.cost_so_far(run)[-1] for run in runs]
    assert [n for n, _ in titles] == names
    assert [float(c) for _, c in titles] == pytest.approx(finals, rel=1e-3)
    for k in range(2):  # each panel drew its trajectories, in its own half
        assert (img[60:540, k * 600 + 5:(k + 1) * 600 - 5] < 200).any()
    legend = [t for t in texts if re.fullmatch(r"rec(-2)?: [0-9.]+", t)]
    assert legend == [f"{n}: {c:.4g}" for n, c in zip(names, finals, strict=True)]
    plot = img[600:].astype(int)
    for colour in compare.palette(2)[:, ::-1]:  # BGR: each run's curve, right of the legend
        near = (np.abs(plot[:, 400:] - colour).sum(-1) < 30)
        assert near.sum() > 100, colour


def test_viz_compare_shows_a_truncated_run_with_a_warning(recorded, recorded_lossy, tmp_path):
    cut = _cut_short(recorded_lossy.mcap, tmp_path / "cut.mcap", 0.5)
    r = vgai("viz", str(recorded.mcap), str(cut), "--out", str(tmp_path / "cmp.rrd"))
    assert r.returncode == 0, r.stderr
    assert "WARNING" in r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if ln.startswith("  rec-2: ")]
    assert "truncated recording" in line and "shown up to its last complete chunk" in line
    from rerun.chunk import RrdReader

    chunks = list(RrdReader(tmp_path / "cmp.rrd").stream())
    steps = {name: set() for name in ("rec", "rec-2")}
    for c in chunks:
        for name in steps:
            if c.entity_path == f"/runs/{name}/swarm/agents":
                steps[name] |= set(c.to_record_batch().column("step").to_pylist())
    assert steps["rec"] == set(range(recorded.cfg.steps))
    assert steps["rec-2"] == set(range(len(load_run(cut).steps)))
    assert 0 < len(steps["rec-2"]) < recorded_lossy.cfg.steps


def test_viz_compare_bad_input_is_a_one_line_error(recorded, tmp_path):
    missing = tmp_path / "nope" / "run.mcap"
    for argv, says in (([str(recorded.mcap), str(missing), "--out", str(tmp_path / "a.rrd")],
                        f"{missing}: no such recording"),
                       ([str(recorded.mcap), str(recorded.mcap)], "give --out FILE.rrd")):
        r = vgai("viz", *argv)
        err = [ln for ln in r.stderr.splitlines() if ln.startswith("vgai viz:")]
        assert r.returncode == 2 and len(err) == 1 and says in err[0], r.stderr
        assert "Traceback" not in r.stderr
    assert not list(tmp_path.glob("*.rrd"))


@pytest.mark.parametrize(("given", "shown"), [
    (["a", "b"], ["a", "b"]),
    (["rec", "rec"], ["rec", "rec-2"]),
    (["a", "a", "a"], ["a", "a-2", "a-3"]),
    (["a", "a", "a-2"], ["a", "a-3", "a-2"]),  # a name given as is is never taken by a repeat
])
def test_compare_names_are_unique_in_the_order_given(given, shown):
    from vgai_world.recording.compare import unique_names

    assert unique_names(given) == shown


def test_sigterm_finishes_the_file_and_malformed_payloads_are_kept(topology, tmp_path):
    import base64
    import signal

    out = tmp_path / "sig.mcap"
    rec = topology.spawn(["record", "--run", "sig", "--connect", topology.endpoint, "--out",
                          str(out)], tmp_path / "rec.log")
    topology.wait_token("vgai/@v1/sig/recorder/alive")
    s = topology.session
    s.put("vgai/@v1/sig/agent/0/action", b"VGAI\x07garbage")
    s.put("vgai/@v1/sig/agent/0/action", P.encode_action(0, 0, np.array([1.0, -2.0])))
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end:  # both flushed to disk (flush-every 0.5 s) -> in the file
        rec_, msgs = read_recording(out) if out.exists() else (None, [])
        if len(msgs) >= 2:
            break
        time.sleep(0.1)  # poll the condition until its deadline
    assert len(msgs) >= 2, "the recorder did not flush its open chunk while idle"
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(timeout=20) == 0, (tmp_path / "rec.log").read_text()
    with open(out, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # finished: summary and footer written
        topics = [c.topic for _, c, _ in reader.iter_messages()]
    assert "vgai/@v1/sig/agent/0/action" in topics
    _, msgs = read_recording(out)
    bad = [m.doc for m in msgs if m.topic == "vgai/@v1/sig/recorder/malformed"]
    assert len(bad) == 1 and base64.b64decode(bad[0]["payload"]) == b"VGAI\x07garbage"
    assert "version" in bad[0]["reason"]


def test_host_replies_are_recorded_per_agent_and_bad_items_kept_as_malformed(topology,
                                                                             tmp_path):
    """A ``host/<h>/reply`` pair is written as its items on their agents' keys; an item for an
    agent the host does not serve, an item of the other half's type, and a reply that is no
    pair each go to recorder/malformed alone."""
    import signal

    out = tmp_path / "rep.mcap"
    rec = topology.spawn(["record", "--run", "rep", "--connect", topology.endpoint, "--out",
                          str(out)], tmp_path / "rec.log")
    topology.wait_token("vgai/@v1/rep/recorder/alive")
    key = P.host_key("rep", "agents-0-2", "reply")
    box = P.encode_outbox(0, 0, np.arange(3, dtype=np.float32))
    act = P.encode_action(0, 1, np.array([0.5, -0.5]))
    foreign = P.encode_action(0, 5, np.zeros(2))  # agent 5 is not host agents-0-2's
    topology.session.put(key, P.encode_pair([box], [act, foreign, box]))  # box: wrong half
    topology.session.put(key, P.encode_batch([box, act, act], 0))  # three parts: no pair
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end:
        msgs = read_recording(out)[1] if out.exists() else []
        if len(msgs) >= 5:
            break
        time.sleep(0.1)  # poll the condition until its deadline
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(timeout=20) == 0, (tmp_path / "rec.log").read_text()
    _, msgs = read_recording(out)
    topics = sorted(m.topic for m in msgs if not m.topic.endswith("/recorder/summary"))
    assert topics == ["vgai/@v1/rep/agent/0/outbox", "vgai/@v1/rep/agent/1/action"] + \
        ["vgai/@v1/rep/recorder/malformed"] * 3, topics
    reasons = sorted(m.doc["reason"] for m in msgs if m.topic.endswith("/malformed"))
    assert any("agent 5" in r for r in reasons) and any("'outbox'" in r for r in reasons)
    assert any("a reply is two batches" in r for r in reasons), reasons


def test_recorder_process_with_a_world_that_waits_for_it(topology, tmp_path):
    """The `vgai swarm --record` wiring: world (--wait-recorder) first, then the recorder child,
    then the agents; nothing is lost although nobody waited for the recorder by hand."""
    from vgai_world.core.config import FlockConfig
    from vgai_world.recording.launch import RecorderProcess

    cfg = FlockConfig(n=3, steps=8, seed=2)
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    world = topology.spawn(["world", "--run", "wr", "--config", str(tmp_path / "c.json"),
                            "--connect", topology.endpoint, "--controller", "local",
                            "--wait-recorder", "true", "--wait-timeout", "60"],
                           tmp_path / "world.log")
    out = tmp_path / "wr.mcap"
    with RecorderProcess("wr", topology.endpoint, out, config=cfg.to_dict(),
                         log=tmp_path / "rec.log") as rp:
        rp.wait_ready()
        topology.spawn(["agent", "--run", "wr", "--ids", "0:3", "--config",
                        str(tmp_path / "c.json"), "--connect", topology.endpoint],
                       tmp_path / "agents.log")
        assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
    assert rp.returncode == 0, rp.report_text
    assert "world reports: steps=8" in rp.report_text and "MISSING" not in rp.report_text
    data = load_run(out)
    assert len(data.steps) == 8 and data.recording.config["n"] == 3
    assert json.loads(data.recording.metadata["vgai.run"]["full"])["controller"] == "local"


def test_camera_images_are_foxglove_raw_images_and_reach_viz(topology, tmp_path):
    from rerun.chunk import RrdReader

    from vgai_world.core.config import FlockConfig
    from vgai_world.recording.launch import RecorderProcess

    n, steps = 3, 4
    cfg = FlockConfig(n=n, steps=steps, seed=0)
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    world = topology.spawn(["world", "--run", "img", "--config", str(tmp_path / "c.json"),
                            "--connect", topology.endpoint, "--images", "true",
                            "--wait-recorder", "true"], tmp_path / "world.log")
    out = tmp_path / "img.mcap"
    with RecorderProcess("img", topology.endpoint, out, log=tmp_path / "rec.log") as rp:
        rp.wait_ready()
        topology.spawn(["agent", "--run", "img", "--ids", f"0:{n}", "--config",
                        str(tmp_path / "c.json"), "--connect", topology.endpoint],
                       tmp_path / "agents.log")
        assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
    assert rp.returncode == 0, rp.report_text
    per_topic: dict[str, int] = {}
    with open(out, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            if channel.topic.endswith("/image"):
                assert schema.name == "foxglove.RawImage"
                img = codec.image_from_doc(json.loads(msg.data))
                assert img.dtype == np.uint8 and img.size > 0
                assert img.std() > 0 or channel.topic.startswith("/")  # a strip is not blank
                per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    views = {f"/agent_{i}/{cam}/image": steps for i in range(n) for cam, _ in foxglove.CAMERAS}
    assert per_topic == {**{f"vgai/@v1/img/agent/{i}/obs/image": steps for i in range(n)},
                         **views}  # each strip, and each of its 4 views for the 3-D panel
    r = vgai("viz", str(out), "--out", str(tmp_path / "img.rrd"))
    assert r.returncode == 0, r.stderr
    ents = {c.entity_path for c in RrdReader(tmp_path / "img.rrd").stream()}
    assert {f"/camera/agent_{i}" for i in range(n)} <= ents
    assert {f"/world3d/agent_{i}/front" for i in range(n)} <= ents  # the cameras' frusta
    r = vgai("replay", str(out), "--replace", "world", "--check")  # obs rebuilt with images
    assert r.returncode == 0 and "passed" in r.stdout, r.stdout + r.stderr


def _random_checkpoint(arch: str, out: Path) -> Path:
    """A ci-preset checkpoint with untrained weights: any weights must pass this test."""
    from vgai_train.checkpoint import untrained_checkpoint

    return untrained_checkpoint(arch, out)


def test_replay_check_reproduces_a_recurrent_vision_controller(topology, tmp_path):
    """vis-grnn: camera images in, hidden state carried across steps; the spawned agents get
    the recorded controller and checkpoint from the recording's config and must match it bit
    for bit."""
    from vgai_world.core.config import FlockConfig
    from vgai_world.recording.launch import RecorderProcess

    ckpt = _random_checkpoint("vis-grnn", tmp_path / "ckpt")
    n, steps = 4, 8
    cfg = FlockConfig(n=n, steps=steps, seed=2, k_nn=3)
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    common = ["--run", "vis", "--config", str(tmp_path / "c.json"), "--connect",
              topology.endpoint, "--controller", "vis-grnn", "--checkpoint", str(ckpt)]
    world = topology.spawn(["world", *common, "--wait-recorder", "true"], tmp_path / "world.log")
    out = tmp_path / "vis.mcap"
    with RecorderProcess("vis", topology.endpoint, out, log=tmp_path / "rec.log") as rp:
        rp.wait_ready()
        topology.spawn(["agent", *common, "--ids", f"0:{n}"], tmp_path / "agents.log")
        assert world.wait(timeout=180) == 0, (tmp_path / "world.log").read_text()[-2000:]
    assert rp.returncode == 0, rp.report_text
    r = vgai("replay", str(out), "--replace", "world", "--check", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"passed: {n * steps} actions over {steps} steps" in r.stdout


def test_a_recorder_killed_mid_run_leaves_a_readable_file(topology, tmp_path):
    """kill -9 (no chance to finish): the chunks committed so far read back, and the file is
    a valid MCAP (its provisional end, recording.durable), not a truncated one."""
    import signal

    from vgai_world.core.config import FlockConfig

    cfg = FlockConfig(n=3, steps=400, seed=3)
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    out = tmp_path / "crash.mcap"
    rec = topology.spawn(["record", "--run", "crash", "--connect", topology.endpoint, "--out",
                          str(out), "--flush-every", "0.1"], tmp_path / "rec.log")
    topology.wait_token("vgai/@v1/crash/recorder/alive")
    world = topology.spawn(["world", "--run", "crash", "--config", str(tmp_path / "c.json"),
                            "--connect", topology.endpoint, "--wait-recorder", "true",
                            "--out", str(tmp_path / "world")], tmp_path / "world.log")
    topology.spawn(["agent", "--run", "crash", "--ids", "0:3", "--config",
                    str(tmp_path / "c.json"), "--connect", topology.endpoint],
                   tmp_path / "agents.log")
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:  # some steps on disk, run still going
        if out.exists() and out.stat().st_size > 20_000:
            break
        time.sleep(0.02)  # poll the file size until its deadline
    assert world.poll() is None, "the run ended before the recorder could be killed"
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10)
    assert world.wait(timeout=120) == 0  # the run itself does not depend on the recorder
    data = load_run(out)
    assert not data.recording.truncated and 0 < len(data.steps) < cfg.steps
    full, _ = Trajectory.load(tmp_path / "world" / "trajectory.npz")
    np.testing.assert_array_equal(data.positions, full.positions[:len(data.steps)])
    r = vgai("viz", str(out), "--out", str(tmp_path / "crash.rrd"))
    assert r.returncode == 0 and "truncated" not in r.stdout, r.stderr


def test_replay_keeps_the_recorded_pace_scaled_by_speed(recorded, topology):
    from vgai_world.recording.replay import republish, wire_messages

    ms = list(wire_messages(recorded.mcap))
    span = (ms[-1].publish_time - ms[0].publish_time) / 1e9
    assert span > 0
    # Pick the speed so the paced replay should last 0.5 s whatever pace the run was recorded at.
    speed = span / 0.5
    t0 = time.monotonic()
    n, _ = republish(topology.session, recorded.mcap, speed=speed, as_run="paced")
    paced = time.monotonic() - t0
    t0 = time.monotonic()
    republish(topology.session, recorded.mcap, speed=0, as_run="fast")
    fast = time.monotonic() - t0
    assert n == len(ms)
    assert paced >= span / speed * 0.99, (paced, span)
    assert fast < paced


def _without_steps(src: Path, dst: Path, lost: range) -> Path:
    """``dst``: ``src`` with every message of the steps ``lost`` gone, as a lost chunk in the
    middle of a recording leaves it (schemas, channels and metadata kept)."""
    import json as _json

    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as g:
        reader, w = make_reader(f), Writer(g)
        head = reader.get_header()
        w.start(profile=head.profile, library=head.library)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, md.metadata)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, ch, msg in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                     schemas.get(ch.schema_id, 0), ch.metadata)
            try:
                t = _json.loads(msg.data).get("t")
            except (ValueError, AttributeError):
                t = None
            if t in lost:
                continue
            w.add_message(channels[ch.id], msg.log_time, msg.data, msg.publish_time,
                          msg.sequence)
        w.finish()
    return dst


def test_check_stops_at_a_gap_with_a_verdict(recorded, tmp_path):
    """A recording missing steps 5..7 (a lost chunk): the check compares steps 0..4, stops
    there at once (not ~10 s per missing step) and says where and why, exit 1."""
    gap = _without_steps(recorded.mcap, tmp_path / "gap.mcap", range(5, 8))
    t0 = time.monotonic()
    r = vgai("replay", str(gap), "--replace", "world", "--check")
    took = time.monotonic() - t0
    assert r.returncode == 1, r.stdout + r.stderr[-3000:]
    assert "stopped at a gap: the recording holds no agent messages of steps 5..7" in r.stdout
    assert "over 5 steps: they matched" in r.stdout, r.stdout
    assert took < 60, f"{took:.0f} s: it waited on steps it could not replay"
