"""ROS 2 over Zenoh without ROS: what `vgai world --ros2` publishes is checked against rmw_zenoh's
documented format (ros2/rmw_zenoh docs/design.md: data keys, attachment, liveliness tokens) and
decoded with rosbags' CDR deserializer against the standard message definitions (rosbags'
typestore of ROS 2 Jazzy), not with our own reader; the RIHS01 type hashes in the keys are
recomputed with rosbags' implementation of REP-2011."""

from __future__ import annotations

import json
import queue
import re
import threading

import numpy as np
import pytest
import zenoh

from vgai_world.core.config import FlockConfig
from vgai_world.core.constants import ALTITUDE
from vgai_world.runtime import protocol as P
from vgai_world.runtime import ros2, ros2_cdr

typesys = pytest.importorskip("rosbags.typesys")
TYPESTORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)

HASH = r"RIHS01_[0-9a-f]{64}"
NODE_TOKEN = re.compile(r"@ros2_lv/(\d+)/([0-9a-f]+)/(\d+)/(\d+)/NN/%/%/([A-Za-z0-9_]+)")
ENTITY_TOKEN = re.compile(r"@ros2_lv/(\d+)/([0-9a-f]+)/(\d+)/(\d+)/(MP|MS)/%/%/([A-Za-z0-9_]+)/"
                          r"(%[A-Za-z0-9_%]+)/([A-Za-z0-9_:]+)/(" + HASH + r")/(.*)")
"""rmw_zenoh's token of a publisher or subscription (design.md, "Graph Cache")."""


def test_type_names_and_hashes_are_rosidls():
    for rtype in ros2_cdr.TYPES.values():
        assert rtype.rihs01 == TYPESTORE.hash_rihs01(rtype.name), rtype.name
        pkg, _, short = rtype.name.split("/")
        assert rtype.dds == f"{pkg}::msg::dds_::{short}_"


def test_cdr_encodings_decode_with_rosbags():
    pose = TYPESTORE.deserialize_cdr(ros2_cdr.pose_stamped(1_700_000_000_123_456_789, "world",
                                                           (1.5, -2.0, 10.0)),
                                     "geometry_msgs/msg/PoseStamped")
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert pose.header.frame_id == "world"
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (1.5, -2, 10)
    assert pose.pose.orientation.w == 1.0
    xyz = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
    tf = TYPESTORE.deserialize_cdr(ros2_cdr.tf_message(5, "world", ["drone_0", "drone_1"], xyz),
                                   "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in tf.transforms] == ["drone_0", "drone_1"]
    assert [t.transform.translation.z for t in tf.transforms] == [2.0, 5.0]
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    m = TYPESTORE.deserialize_cdr(ros2_cdr.image(7, "drone_1", img), "sensor_msgs/msg/Image")
    assert (m.height, m.width, m.encoding, m.step, m.is_bigendian) == (2, 3, "rgb8", 9, 0)
    assert bytes(m.data) == img.tobytes()
    mono = TYPESTORE.deserialize_cdr(ros2_cdr.image(7, "d", img[..., 0]), "sensor_msgs/msg/Image")
    assert (mono.encoding, mono.step, len(mono.data)) == ("mono8", 3, 6)


def test_twist_reads_what_rosbags_writes_and_refuses_the_rest():
    msg = TYPESTORE.types["geometry_msgs/msg/Twist"]
    vec = TYPESTORE.types["geometry_msgs/msg/Vector3"]
    payload = bytes(TYPESTORE.serialize_cdr(msg(linear=vec(x=0.5, y=-1.25, z=0.0),
                                                angular=vec(x=0.0, y=0.0, z=2.0)),
                                            "geometry_msgs/msg/Twist"))
    lin, ang = ros2_cdr.read_twist(payload)
    assert lin.tolist() == [0.5, -1.25, 0.0] and ang.tolist() == [0.0, 0.0, 2.0]
    assert ros2_cdr.read_twist(ros2_cdr.twist((1, 2, 3)))[0].tolist() == [1, 2, 3]
    for bad, why in ((payload[:-1], "52 bytes"), (b"\x00\x07" + payload[2:], "encapsulation"),
                     (ros2_cdr.twist((float("nan"), 0, 0)), "non-finite")):
        with pytest.raises(ros2_cdr.CdrError, match=why):
            ros2_cdr.read_twist(bad)


def test_world_ros2_topics_are_rmw_zenoh_conformant(topology, tmp_path):
    n, steps, run, domain = 3, 6, "r2", 7
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(FlockConfig(n=n, steps=steps, seed=3).to_dict()))
    samples: queue.SimpleQueue = queue.SimpleQueue()
    tokens: dict[str, bool] = {}
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        att = s.attachment.to_bytes() if s.attachment is not None else b""
        samples.put((str(s.key_expr), s.payload.to_bytes(), att))

    def on_token(s: zenoh.Sample) -> None:
        with lock:
            tokens[str(s.key_expr)] = s.kind == zenoh.SampleKind.PUT

    session = topology.session
    subs = [session.declare_subscriber(f"{domain}/vgai/**", on_sample),
            session.declare_subscriber(f"{domain}/tf/**", on_sample),
            session.declare_subscriber(P.world_key(run, "state"), on_sample),
            session.liveliness().declare_subscriber(f"@ros2_lv/{domain}/**", on_token,
                                                    history=True)]
    try:
        world = topology.spawn(["world", "--run", run, "--config", str(cfg), "--connect",
                                topology.endpoint, "--controller", "local", "--images",
                                "--ros2", "--ros2-domain", str(domain)], tmp_path / "world.log")
        topology.spawn(["agent", "--run", run, "--ids", f"0:{n}", "--config", str(cfg),
                        "--connect", topology.endpoint, "--controller", "local"],
                       tmp_path / "agents.log")
        assert world.wait(timeout=120) == 0, (tmp_path / "world.log").read_text()[-2000:]
    finally:
        for s in subs:
            s.undeclare()
    got: dict[str, list[tuple[bytes, bytes]]] = {}
    while not samples.empty():
        key, payload, att = samples.get()
        got.setdefault(key, []).append((payload, att))
    state_key = P.world_key(run, "state")
    positions = [P.decode(p).arrays[0] for p, _ in got.pop(state_key)]
    assert len(positions) == steps

    # data keys: <domain>/<topic>/<DDS type>/<type hash>, and nothing else
    want = {ros2.topic_key(domain, ros2.TF_TOPIC, ros2.TF)}
    for i in range(n):
        want |= {ros2.topic_key(domain, ros2.pose_topic(i), ros2.POSE),
                 ros2.topic_key(domain, ros2.image_topic(i), ros2.IMAGE)}
    assert set(got) == want
    for key in got:
        dom, *topic, dds, rihs = key.split("/")
        assert dom == str(domain) and re.fullmatch(HASH, rihs)
        assert dds.endswith("_") and "::msg::dds_::" in dds

    gids = set()
    for key, items in got.items():
        rtype = next(t for t in ros2_cdr.TYPES.values() if key.endswith(f"/{t.dds}/{t.rihs01}"))
        assert rtype.rihs01 == TYPESTORE.hash_rihs01(rtype.name)
        assert len(items) == steps
        seqs, gid = [], None
        for t, (payload, att) in enumerate(items):
            assert len(att) == 33  # int64 seq, int64 timestamp, uint8 16, 16-byte GID
            seq, stamp = np.frombuffer(att[:16], "<i8").tolist()
            assert att[16] == 16
            gid = att[17:] if gid is None else gid
            assert att[17:] == gid  # one GID per publisher
            seqs.append(seq)
            msg = TYPESTORE.deserialize_cdr(payload, rtype.name)
            header = msg.transforms[0].header if rtype is ros2.TF else msg.header
            assert header.stamp.sec * 10**9 + header.stamp.nanosec == stamp
            if rtype is ros2.POSE:
                i = int(key.split("/")[2].removeprefix("drone_"))
                p = msg.pose.position
                assert (p.x, p.y, p.z) == (*positions[t][i].tolist(), ALTITUDE)
                assert msg.header.frame_id == "world"
            elif rtype is ros2.TF:
                assert [x.child_frame_id for x in msg.transforms] == [f"drone_{i}"
                                                                      for i in range(n)]
                xy = [(x.transform.translation.x, x.transform.translation.y)
                      for x in msg.transforms]
                assert np.array(xy).tolist() == positions[t].tolist()
            else:
                assert msg.encoding in ("mono8", "rgb8") and msg.height > 0
                assert len(msg.data) == msg.height * msg.step
                assert np.asarray(msg.data).std() > 1  # a rendered strip, not a blank
        assert seqs == list(range(1, steps + 1))
        gids.add(bytes(gid))
    assert len(gids) == len(got)  # a GID per publisher

    # liveliness: the node and one MP token per topic, withdrawn when the world left
    assert tokens and not any(tokens.values()), "tokens still up after the world exited"
    nodes = [m for k in tokens if (m := NODE_TOKEN.fullmatch(k))]
    assert [(m[1], m[5]) for m in nodes] == [(str(domain), "vgai_world")]
    zid = nodes[0][2]
    pubs = {}
    for k in tokens:
        if (m := ENTITY_TOKEN.fullmatch(k)) is not None:
            assert (m[1], m[2], m[3], m[5], m[6]) == (str(domain), zid, nodes[0][3], "MP",
                                                        "vgai_world")
            assert m[10] == ros2.QOS_DEFAULT
            pubs[m[7].replace("%", "/")] = (m[8], m[9])
    assert len(pubs) + len(nodes) == len(tokens)
    assert {f"{domain}/{topic.strip('/')}/{dds}/{h}" for topic, (dds, h) in pubs.items()} == want


def test_replay_ros2_bridges_a_recording(recorded, topology, tmp_path):
    from recording_harness import vgai

    from vgai_world.recording.reader import load_run

    data = load_run(recorded.mcap)
    n, steps = data.n, len(data.steps)
    samples: queue.SimpleQueue = queue.SimpleQueue()
    sub = topology.session.declare_subscriber(
        "0/vgai/*/pose/**", lambda s: samples.put((str(s.key_expr), s.payload.to_bytes())))
    try:
        r = vgai("replay", str(recorded.mcap), "--speed", "0", "--as-run", "r2_replay",
                 "--ros2", "--connect", topology.endpoint, cwd=tmp_path)
    finally:
        sub.undeclare()
    assert r.returncode == 0, r.stderr[-2000:]
    poses: dict[int, list[tuple[float, float]]] = {}
    while not samples.empty():
        key, payload = samples.get()
        p = TYPESTORE.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped").pose.position
        poses.setdefault(int(key.split("/")[2].removeprefix("drone_")), []).append((p.x, p.y))
    assert sorted(poses) == list(range(n))
    for i, xy in poses.items():
        assert np.array(xy).tolist() == data.positions[:steps, i].tolist()


def test_ros2_bad_input_is_a_one_line_error(recorded, tmp_path):
    from recording_harness import vgai

    from vgai_world.runtime.transport import free_port as _free_port

    r = vgai("replay", str(recorded.mcap), "--ros2", "--ros2-domain", "300", cwd=tmp_path)
    assert r.returncode == 2 and "0..232" in r.stderr and "Traceback" not in r.stderr
    r = vgai("agent", "--run", "x", "--id", "auto", "--controller", "ros2", "--connect",
             f"tcp/127.0.0.1:{_free_port()}", "--world-timeout", "1", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    r = vgai("world", "--run", "x", "--ros2-domain", "-1", cwd=tmp_path)
    assert r.returncode == 2 and "ros2_domain=-1" in r.stderr and "Traceback" not in r.stderr


def test_export_ros2_is_a_bag_that_independent_readers_decode(recorded, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from recording_harness import vgai

    from vgai_world.recording.reader import load_run

    out = tmp_path / "ros2.mcap"
    r = vgai("export", str(recorded.mcap), "--ros2", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    data = load_run(recorded.mcap)
    n, steps = data.n, len(data.steps)
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        poses: dict[str, list] = {}
        tfs = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
            # mcap-ros2-support decodes with the schema text we wrote, rosbags with the
            # standard definitions: the two must agree
            std = TYPESTORE.deserialize_cdr(message.data, schema.name)
            if schema.name == "geometry_msgs/msg/PoseStamped":
                p = decoded.pose.position
                assert (p.x, p.y, p.z) == (std.pose.position.x, std.pose.position.y,
                                           std.pose.position.z)
                stamp = decoded.header.stamp
                assert stamp.sec * 10**9 + stamp.nanosec == message.log_time
                poses.setdefault(channel.topic, []).append((p.x, p.y))
            else:
                assert schema.name == "tf2_msgs/msg/TFMessage"
                assert [t.child_frame_id for t in decoded.transforms] == [
                    t.child_frame_id for t in std.transforms] == [f"drone_{i}" for i in range(n)]
                tfs += 1
    assert tfs == steps
    assert sorted(poses) == sorted(ros2.pose_topic(i) for i in range(n))
    for i in range(n):
        assert np.array(poses[ros2.pose_topic(i)]).tolist() == data.positions[:steps, i].tolist()


def test_msgdefs_are_the_standard_definitions():
    """Each ros2msg schema we write, parsed by mcap-ros2-support, decodes our CDR into the
    fields (names, order, values) that rosbags' standard definition gives."""
    from mcap_ros2._dynamic import generate_dynamic

    img = np.arange(12, dtype=np.uint8).reshape(2, 6)
    samples = {"geometry_msgs/msg/PoseStamped": ros2_cdr.pose_stamped(3, "w", (1.0, 2.0, 3.0)),
               "tf2_msgs/msg/TFMessage": ros2_cdr.tf_message(4, "w", ["a"], np.ones((1, 3))),
               "sensor_msgs/msg/Image": ros2_cdr.image(5, "d", img),
               "geometry_msgs/msg/Twist": ros2_cdr.twist((1.0, 0.5, 0.0), (0.0, 0.0, 2.0))}
    assert set(samples) == set(ros2_cdr.TYPES)

    def same(ours, std, path: str) -> None:
        if hasattr(std, "__dataclass_fields__"):
            names = [k for k in std.__dataclass_fields__ if k != "__msgtype__"]
            assert list(ours.__slots__) == names, path
            for k in names:
                same(getattr(ours, k), getattr(std, k), f"{path}.{k}")
        elif isinstance(std, list | np.ndarray) and not isinstance(ours, bytes | str):
            assert len(ours) == len(std), path
            for k, (a, b) in enumerate(zip(ours, std, strict=True)):
                same(a, b, f"{path}[{k}]")
        else:
            assert (bytes(ours) == bytes(std)) if isinstance(ours, bytes) else ours == std, path

    for name, payload in samples.items():
        ours = generate_dynamic(name, ros2_cdr.msgdef(name))[name](payload)
        same(ours, TYPESTORE.deserialize_cdr(payload, name), name)


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_ros2_agent_tracks_the_commanded_velocity_until_the_command_goes_stale():
    from vgai_agent.ros2_cmd import Ros2CmdAgent, Ros2Commands
    from vgai_world.core.controller import AgentObs, PolicyUnavailable

    clock = _Clock()
    commands = Ros2Commands(None, [2], clock=clock)  # not entered: no session needed
    agent = Ros2CmdAgent(2, commands, tau=0.5, stale=1.0, u_limit=100.0)
    obs = AgentObs(t=0, agent=2, position=np.array([1.0, 2.0]), velocity=np.array([0.2, 0.0]))
    with pytest.raises(PolicyUnavailable, match="none yet"):
        agent.step(obs, [])
    commands.set(2, [1.2, -0.5])
    u, out = agent.step(obs, [])
    assert u.tolist() == pytest.approx([2.0, -1.0])  # (v_cmd - v) / tau
    assert out.tolist() == [1.0, 2.0, 0.2, 0.0, *u.tolist()]  # what `local` broadcasts
    clock.now += 0.9
    agent.step(obs, [])  # zero-order hold while fresh
    clock.now += 0.2
    with pytest.raises(PolicyUnavailable, match="1.1 s old"):
        agent.step(obs, [])


def test_an_external_ros2_node_flies_one_drone(topology, tmp_path):
    n, steps, run, drone = 4, 100, "r2cmd", 1
    v_cmd = (0.6, -0.3)
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(FlockConfig(n=n, steps=steps, seed=2).to_dict()))
    session = topology.session
    # the commander speaks only rmw_zenoh's format: its node and publisher tokens, the Twist
    # in CDR (written by rosbags), the 33-byte attachment
    zid = str(session.zid())
    node = session.liveliness().declare_token(f"@ros2_lv/0/{zid}/0/0/NN/%/%/teleop")
    twist_t = ros2_cdr.TYPES["geometry_msgs/msg/Twist"]
    pub_token = (f"@ros2_lv/0/{zid}/0/1/MP/%/%/teleop/%vgai%drone_{drone}%cmd/{twist_t.dds}/"
                 f"{twist_t.rihs01}/::,10:,:,:,,")
    token = session.liveliness().declare_token(pub_token)
    key = f"0/vgai/drone_{drone}/cmd/{twist_t.dds}/{twist_t.rihs01}"
    msg = TYPESTORE.types["geometry_msgs/msg/Twist"]
    vec = TYPESTORE.types["geometry_msgs/msg/Vector3"]
    payload = bytes(TYPESTORE.serialize_cdr(
        msg(linear=vec(x=v_cmd[0], y=v_cmd[1], z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)),
        "geometry_msgs/msg/Twist"))
    stop = threading.Event()
    tokens: dict[str, bool] = {}
    watch = session.liveliness().declare_subscriber(
        "@ros2_lv/0/**", lambda s: tokens.__setitem__(str(s.key_expr),
                                                       s.kind == zenoh.SampleKind.PUT),
        history=True)
    states: list[bytes] = []
    state_sub = session.declare_subscriber(P.world_key(run, "state"),
                                           lambda s: states.append(s.payload.to_bytes()))

    def commander() -> None:
        seq = 0
        while not stop.wait(0.01):  # 100 Hz, a teleop node's rate
            seq += 1
            session.put(key, payload, attachment=ros2.attachment(seq, 0, bytes(16)))

    th = threading.Thread(target=commander, daemon=True)
    th.start()
    try:
        world = topology.spawn(["world", "--run", run, "--config", str(cfg), "--connect",
                                topology.endpoint, "--controller", "local", "--out",
                                str(tmp_path / "w")], tmp_path / "world.log")
        others = [i for i in range(n) if i != drone]
        topology.spawn(["agent", "--run", run, "--ids", ",".join(map(str, others)), "--config",
                        str(cfg), "--connect", topology.endpoint, "--controller", "local"],
                       tmp_path / "agents.log")
        topology.spawn(["agent", "--run", run, "--id", str(drone), "--config", str(cfg),
                        "--connect", topology.endpoint, "--controller", "ros2"],
                       tmp_path / "ros2.log")
        assert world.wait(timeout=180) == 0, (tmp_path / "world.log").read_text()[-2000:]
    finally:
        stop.set()
        th.join()
        for d in (state_sub, watch, token, node):
            d.undeclare()
    summary = json.loads((tmp_path / "w" / "summary.json").read_text())
    assert summary["counters"]["policy_error"] == 0 and summary["counters"]["late"] == 0
    vel = np.array([P.decode(b).arrays[1] for b in states])
    assert len(vel) == steps
    assert vel[-1, drone].tolist() == pytest.approx(v_cmd, abs=0.02)
    assert np.abs(vel[-1, others] - np.array(v_cmd)).max() > 0.05  # the others flock on
    # the agent's subscription was in the ROS graph, in rmw_zenoh's format
    subs = [k for k in tokens if (m := ENTITY_TOKEN.fullmatch(k)) and m[5] == "MS"]
    assert len(subs) == 1, tokens
    m = ENTITY_TOKEN.fullmatch(subs[0])
    assert (m[6], m[7], m[8], m[9]) == ("vgai_agent", f"%vgai%drone_{drone}%cmd", twist_t.dds,
                                        twist_t.rihs01)


def test_ros2_under_access_control(tmp_path):
    """A secure run with ROS 2 on: the ROS side connects with its own credentials through the
    Zenoh session config written for it, sees the poses, flies the drone of its `--controller
    ros2` host (which uses its own host credentials), and can neither forge a pose nor hear a
    key of the run."""
    from recording_harness import Topology

    from vgai_world.runtime.security import run_principals, write_run_secrets
    from vgai_world.runtime.transport import Endpoints, free_port, open_session

    n, steps, run, drone, domain = 4, 120, "r2sec", 1, 0
    others = [0, 2, 3]
    ep = f"tcp/127.0.0.1:{free_port()}"
    secrets = write_run_secrets(tmp_path / "s", run,
                                run_principals([others, [drone]], ros2_domain=domain),
                                ros2_endpoint=ep)
    assert secrets.ros2_session is not None and secrets.ros2_session.stat().st_mode & 0o077 == 0
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(FlockConfig(n=n, steps=steps, seed=4).to_dict()))
    topo = Topology.__new__(Topology)  # its process handling, around a router with the ACL
    topo.tmp, topo.endpoint, topo.procs = tmp_path, ep, []
    topo.session = open_session(Endpoints(mode="router", listen=[ep], acl=secrets.router_config))
    ros_a = zenoh.open(zenoh.Config.from_file(str(secrets.ros2_session)))
    ros_b = zenoh.open(zenoh.Config.from_file(str(secrets.ros2_session)))
    twist_t, pose_t = ros2.TWIST, ros2.POSE
    forged = ros2_cdr.pose_stamped(0, "world", (1234.5, 0.0, 0.0))
    poses: dict[int, list[tuple[float, float]]] = {}
    run_keys: list[str] = []

    def on_pose(s: zenoh.Sample) -> None:
        p = TYPESTORE.deserialize_cdr(s.payload.to_bytes(), pose_t.name).pose.position
        poses.setdefault(int(str(s.key_expr).split("/")[2][6:]), []).append((p.x, p.y))

    subs = [ros_b.declare_subscriber(f"{domain}/vgai/*/pose/**", on_pose),
            ros_b.declare_subscriber(f"vgai/@v1/{run}/**",
                                     lambda s: run_keys.append(str(s.key_expr)))]
    stop = threading.Event()
    key = ros2.topic_key(domain, ros2.cmd_topic(drone), twist_t)
    v_cmd = (-0.4, 0.5)

    def commander() -> None:
        seq = 0
        while not stop.wait(0.01):
            seq += 1
            ros_a.put(key, ros2_cdr.twist((*v_cmd, 0.0)),
                      attachment=ros2.attachment(seq, 0, bytes(16)))
            ros_a.put(ros2.topic_key(domain, ros2.pose_topic(0), pose_t), forged)

    th = threading.Thread(target=commander, daemon=True)
    th.start()
    try:
        creds = secrets.credentials
        world = topo.spawn(["world", "--run", run, "--config", str(cfg), "--connect", ep,
                            "--credentials", str(creds["world"]), "--controller", "local",
                            "--ros2", "--ros2-domain", str(domain)], tmp_path / "world.log")
        topo.spawn(["agent", "--run", run, "--ids", "0,2,3", "--config", str(cfg), "--connect",
                    ep, "--credentials", str(secrets.host(others)), "--controller", "local"],
                   tmp_path / "agents.log")
        topo.spawn(["agent", "--run", run, "--id", str(drone), "--config", str(cfg),
                    "--connect", ep, "--credentials", str(secrets.host([drone])),
                    "--controller", "ros2"], tmp_path / "ros2.log")
        assert world.wait(timeout=180) == 0, (tmp_path / "world.log").read_text()[-2000:]
    finally:
        stop.set()
        th.join()
        for s in subs:
            s.undeclare()
        ros_a.close()
        ros_b.close()
        topo.close()
    assert sorted(poses) == list(range(n))
    assert all(len(v) == steps for v in poses.values()), {i: len(v) for i, v in poses.items()}
    assert not any(x == 1234.5 for x, _ in poses[0]), "a forged pose got through"
    assert run_keys == [], run_keys[:3]
    xy = np.array(poses[drone])
    # the last 20 steps at the commanded velocity: 20 x T_s x v_cmd
    assert (xy[-1] - xy[-21]).tolist() == pytest.approx([0.2 * v for v in v_cmd], abs=0.01)


def test_swarm_ros2_writes_the_ros2_session_config(tmp_path):
    from recording_harness import vgai

    r = vgai("swarm", "--n", "4", "--steps", "5", "--controller", "local", "--ros2", "--run",
             "r2s", "--secrets", str(tmp_path / "s"), cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    session = tmp_path / "s" / "ros2" / "zenoh_session.json5"
    assert f"ZENOH_SESSION_CONFIG_URI={session}" in r.stderr
    doc = json.loads(session.read_text())
    user, password = (tmp_path / "s" / "ros2" / "credentials").read_text().strip().split(":")
    assert doc["transport"]["auth"]["usrpwd"] == {"user": user, "password": password}
    assert doc["mode"] == "client" and doc["connect"]["endpoints"][0].startswith("tcp/127.0.0.1:")
