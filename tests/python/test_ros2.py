"""The ROS 2 face (docs/ros2.md) read with what a ROS 2 user's tools use, none of it ours:

- the payloads decoded by rosbags' CDR deserializer with its own built-in ROS 2 Jazzy message
  definitions (rosbags.typesys, Stores.ROS2_JAZZY), and compared with the state the bridge
  publishes on our own key `phri/<robot>/state`: names, values and order;
- the type hashes in the keys and tokens against rosbags' REP 2011 implementation
  (`Typestore.hash_rihs01`) and the RIHS01 value published with ROS 2 for std_msgs/String;
- the key expressions and liveliness tokens against rmw_zenoh's design (ros2/rmw_zenoh
  docs/design.md, "Graph Cache", "Publishers", "Quality of Service"; the formats in
  rmw_zenoh_cpp/src/detail/liveliness_utils.cpp: `TopicInfo`'s `<domain>/<topic>/<type>/<hash>`
  and `Entity`'s `@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<ns>/<node>/...`);
- the attachment with eclipse-zenoh's own deserializer (zenoh.ext.z_deserialize), its gid
  against the xxhash package's XXH3-128 of the token;
- a run's ROS 2 MCAP with mcap-ros2-support's decoder (which decodes with the file's schemas)
  and again with rosbags' built-in definitions, counted against the JSON MCAP.
"""
import io
import json
import math
import os
import re
import subprocess
import tempfile
import threading
import time

import pytest
import xxhash
import zenoh
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore

from helpers import ROOT, wait
from test_server_e2e import System, demonstration_csv, run_cycle

TYPES = get_typestore(Stores.ROS2_JAZZY)
# Published with ROS 2 (std_msgs/msg/String.json of the Jazzy packages, `type_hashes`).
STRING_RIHS01 = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"

TOPICS = {
    "joint_states": "sensor_msgs/msg/JointState",
    "tf": "tf2_msgs/msg/TFMessage",
    "robot_description": "std_msgs/msg/String",
    "pose": "geometry_msgs/msg/PoseStamped",
    "pose_desired": "geometry_msgs/msg/PoseStamped",
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "signals/k": "std_msgs/msg/Float64",
    "signals/tau": "std_msgs/msg/Float64",
    "signals/xi": "std_msgs/msg/Float64",
    "signals/tank": "std_msgs/msg/Float64",
    "signals/beta": "std_msgs/msg/Float64",
}


def dds_name(t):
    """rmw_zenoh's type name in keys: `pkg::msg::dds_::Name_`."""
    pkg, kind, name = t.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def urdf_joints():
    """The URDF's revolute joints, in order, and each one's origin and axis."""
    text = open(os.path.join(ROOT, "sim", "urdf", "lwr4plus.urdf")).read()
    joints = []
    for name, body in re.findall(r'<joint name="([^"]+)" type="revolute">([\s\S]*?)</joint>', text):
        xyz = [float(v) for v in re.search(r'<origin xyz="([^"]+)"', body).group(1).split()]
        axis = [float(v) for v in re.search(r'<axis xyz="([^"]+)"', body).group(1).split()]
        joints.append((name, xyz, axis))
    return joints


def rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    ux = (y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0])
    uux = (y * ux[2] - z * ux[1], z * ux[0] - x * ux[2], x * ux[1] - y * ux[0])
    return [v[i] + 2 * w * ux[i] + 2 * uux[i] for i in range(3)]


def compose(a, b):
    """The quaternion product a b, (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@pytest.fixture(scope="module")
def system():
    with tempfile.TemporaryDirectory() as tmp:
        s = System(tmp)
        try:
            s.start_server()
            s.start_bridge()
            conf = zenoh.Config.from_json5(
                '{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},scouting:{multicast:{enabled:false}}}'
                % s.zenoh)
            s.session = zenoh.open(conf)
            yield s
            s.session.close()
        finally:
            s.close()


def collect(system, n_each):
    """Live samples of every ROS 2 topic of the robot (at least `n_each` of each but
    robot_description, which comes once a second) and the states on our own key over the
    same time, keyed by their stamp."""
    ns = "/" + system.robot
    got = {t: [] for t in TOPICS}
    states = {}
    prefix = f"0/{system.robot}/"

    def on_ros(sample):
        key = str(sample.key_expr)
        rest = key[len(prefix):]
        for topic, t in TOPICS.items():
            if rest.startswith(topic + "/" + dds_name(t) + "/"):
                got[topic].append((key, bytes(sample.payload.to_bytes()),
                                   sample.attachment and bytes(sample.attachment.to_bytes())))

    def on_state(sample):
        s = json.loads(sample.payload.to_string())
        states[s["stamp_ns"]] = s

    subs = [system.session.declare_subscriber(prefix + "**", on_ros),
            system.session.declare_subscriber(f"phri/{system.robot}/state", on_state)]
    # robot_description is latched, published once: what comes later reads it from its
    # publisher's cache, as rmw_zenoh's transient local subscription does (zenoh-ext's
    # advanced subscriber, querying the history of the publishers it detects).
    t = TOPICS["robot_description"]
    subs.append(zenoh.ext.declare_advanced_subscriber(
        system.session, f"{prefix}robot_description/{dds_name(t)}/{TYPES.hash_rihs01(t)}", on_ros,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1)))
    wait("every ROS 2 topic", lambda: all(
        len(v) >= (1 if k == "robot_description" else n_each) for k, v in got.items()), 60)
    for s in subs:
        s.undeclare()
    assert ns == "/" + system.robot
    return got, states


def test_live_topics_decode_with_rosbags_and_match_the_robots_own_state(system):
    got, states = collect(system, 30)
    joints = urdf_joints()
    names = [j[0] for j in joints]
    matched = 0
    for key, payload, _ in got["joint_states"]:
        m = TYPES.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
        assert list(m.name) == names
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        s = states.get(stamp)
        if s is not None:
            matched += 1
            assert list(m.position) == s["q"], (list(m.position), s["q"])
    for key, payload, _ in got["pose"]:
        m = TYPES.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped")
        assert m.header.frame_id == f"{system.robot}/lwr_link_0"
        s = states.get(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
        if s is not None:
            p = m.pose.position
            assert [p.x, p.y, p.z] == s["p"]
            o = m.pose.orientation
            assert [o.w, o.x, o.y, o.z] == (s["orientation"] or [1.0, 0.0, 0.0, 0.0])
    for key, payload, _ in got["wrench"]:
        m = TYPES.deserialize_cdr(payload, "geometry_msgs/msg/WrenchStamped")
        s = states.get(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
        if s is not None:
            f, t = m.wrench.force, m.wrench.torque
            assert [f.x, f.y, f.z] == s["f_ext"] and [t.x, t.y, t.z] == s["m_ext"]
    assert matched > 0, "no joint state carried the stamp of a state the bridge published"
    # Each signal's values are the states' own.
    for name in ("k", "tau", "xi", "tank", "beta"):
        seen = {s[name] for s in states.values()}
        values = [TYPES.deserialize_cdr(p, "std_msgs/msg/Float64").data
                  for _, p, _ in got["signals/" + name]]
        assert sum(v in seen for v in values) > 0, (name, values[:5])
    # tf: the chain from the base to the flange, and composed by the URDF's joints the
    # flange is where the bridge's kinematics put the arm (p).
    checked = 0
    for key, payload, _ in got["tf"]:
        m = TYPES.deserialize_cdr(payload, "tf2_msgs/msg/TFMessage")
        frames = [(t.header.frame_id, t.child_frame_id) for t in m.transforms]
        chain = [f"{system.robot}/lwr_link_{i}" for i in range(8)] + [f"{system.robot}/flange"]
        assert frames == list(zip(chain, chain[1:])), frames
        s = states.get(m.transforms[0].header.stamp.sec * 1_000_000_000
                       + m.transforms[0].header.stamp.nanosec)
        if s is None:
            continue
        pos, rot = [0.0, 0.0, 0.0], (0.0, 0.0, 0.0, 1.0)
        for (name, xyz, axis), angle in zip(joints, s["q"]):
            pos = [pos[i] + rotate(rot, xyz)[i] for i in range(3)]
            h = angle / 2
            rot = compose(rot, (axis[0] * math.sin(h), axis[1] * math.sin(h),
                                axis[2] * math.sin(h), math.cos(h)))
        assert max(abs(pos[i] - s["p"][i]) for i in range(3)) < 1e-9, (pos, s["p"])
        # The message's own transforms compose to the same.
        mp, mr = [0.0, 0.0, 0.0], (0.0, 0.0, 0.0, 1.0)
        for t in m.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            mp = [mp[i] + rotate(mr, [tr.x, tr.y, tr.z])[i] for i in range(3)]
            mr = compose(mr, (r.x, r.y, r.z, r.w))
        assert max(abs(mp[i] - s["p"][i]) for i in range(3)) < 1e-9, (mp, s["p"])
        checked += 1
    assert checked > 0
    urdf = TYPES.deserialize_cdr(got["robot_description"][0][1], "std_msgs/msg/String").data
    assert urdf == open(os.path.join(ROOT, "sim", "urdf", "lwr4plus.urdf")).read()


def test_keys_hashes_attachments_and_tokens_are_rmw_zenohs(system):
    got, _ = collect(system, 5)
    zid = str(system.session.info.routers_zid()[0])
    # docs/design.md, "Graph Cache": every entity's liveliness token, kept while it lives.
    tokens = [str(r.ok.key_expr) for r in system.session.liveliness().get("@ros2_lv/0/**", timeout=5)
              if r.ok is not None]
    ns = "%" + system.robot
    node = [t for t in tokens if t.endswith(f"/NN/%/{ns}/phri")]
    assert len(node) == 1, tokens
    parts = node[0].split("/")
    assert parts[:3] == ["@ros2_lv", "0", zid] and parts[3] == parts[4], node
    node_id = parts[3]
    for topic, t in TOPICS.items():
        h = TYPES.hash_rihs01(t)
        # TopicInfo: `<domain>/<topic without its leading slash>/<type>/<hash>`.
        keys = {k for k, _, _ in got[topic]}
        assert keys == {f"0/{system.robot}/{topic}/{dds_name(t)}/{h}"}, (topic, keys)
        # Entity: `@ros2_lv/<domain>/<zid>/<nid>/<id>/MP/<enclave>/<ns>/<node>/<topic>/<type>/<hash>/<qos>`,
        # `/` in names as `%`.
        mangled = f"%{system.robot}%" + topic.replace("/", "%")
        mine = [k for k in tokens if f"/MP/%/{ns}/phri/{mangled}/" in k]
        assert len(mine) == 1, (topic, tokens)
        p = mine[0].split("/")
        assert p[:4] == ["@ros2_lv", "0", zid, node_id] and p[5] == "MP", p
        assert p[10:12] == [dds_name(t), h], p
        # "Quality of Service": fields equal to rmw_zenoh's defaults (reliable, transient
        # local, keep last 42) are empty; robot_description is latched, depth 1, the others
        # volatile (2), depth 10.
        assert p[12] == ("::,1:,:,:,," if topic == "robot_description" else ":2:,10:,:,:,,"), p
        # The attachment: sequence number and source timestamp, then the gid, which is the
        # XXH3-128 of the token (low then high 64 bits, little-endian).
        seqs = []
        for _, _, att in got[topic]:
            seq, stamp, gid = zenoh.ext.z_deserialize(
                tuple[zenoh.ext.Int64, zenoh.ext.Int64, list[zenoh.ext.UInt8]], zenoh.ZBytes(att))
            h128 = xxhash.xxh3_128_intdigest(mine[0].encode())
            want = (h128 & (2**64 - 1)).to_bytes(8, "little") + (h128 >> 64).to_bytes(8, "little")
            assert bytes(gid) == want, topic
            assert abs(stamp - time.time_ns()) < 600e9
            seqs.append(seq)
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), (topic, seqs[:10])
    assert TYPES.hash_rihs01("std_msgs/msg/String") == STRING_RIHS01


def test_a_runs_ros2_mcap_reads_with_readers_we_did_not_write(system):
    s = system
    state = s.robot_state()
    code, demo = s.api.post("/demonstrations", demonstration_csv(state["p"], 1.0),
                            content_type="text/csv")
    assert code == 201, demo
    code, model = s.api.post("/models", {"demonstration_id": demo["id"]})
    assert code == 201, model
    run = run_cycle(s, model["id"])
    code, raw = s.api.call("GET", f"/runs/{run['id']}/mcap?encoding=ros2", raw=True)
    assert code == 200
    code, plain = s.api.call("GET", f"/runs/{run['id']}/mcap", raw=True)
    assert code == 200
    code, bad = s.api.get(f"/runs/{run['id']}/mcap?encoding=ros1")
    assert code == 422 and bad["field"] == "encoding", bad
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "run.ros2.mcap")
        open(path, "wb").write(raw)
        reader = make_reader(open(path, "rb"))
        assert reader.get_header().profile == "ros2"
        counts, last = {}, {}
        decoding = make_reader(io.BytesIO(raw), decoder_factories=[DecoderFactory()])
        for schema, channel, message, _ in decoding.iter_decoded_messages(log_time_order=False):
            topic = channel.topic
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert message.log_time >= last.get(topic, 0), topic
            last[topic] = message.log_time
            counts[topic] = counts.get(topic, 0) + 1
        # The same bytes through rosbags' own definitions of each schema's type.
        decoded = 0
        for schema, _, message in make_reader(io.BytesIO(raw)).iter_messages():
            TYPES.deserialize_cdr(message.data, schema.name)
            decoded += 1
        assert decoded == sum(counts.values())
        json_states = sum(1 for _, c, _ in make_reader(io.BytesIO(plain)).iter_messages()
                          if c.topic.endswith("/state"))
        ns = "/" + s.robot
        assert counts[f"{ns}/joint_states"] == json_states, (counts, json_states)
        assert counts[f"{ns}/tf"] == json_states and counts[f"{ns}/signals/k"] == json_states
        assert counts[f"{ns}/robot_description"] == 1
        # The CLI equivalent writes the same file from the run's MCAP in the data directory.
        runs = os.path.join(s.tmp, "data", "runs")
        src = os.path.join(runs, [f for f in os.listdir(runs) if f.endswith(".mcap")][0])
        out = os.path.join(tmp, "cli.mcap")
        subprocess.run([os.environ["PHRI"], "ros2", "mcap", src, "-o", out], check=True,
                       stdout=subprocess.DEVNULL)
        # Message for message (the mcap crate writes its summary records in no fixed order).
        def messages(data):
            return [(c.topic, s.name, m.log_time, m.sequence, bytes(m.data))
                    for s, c, m in make_reader(io.BytesIO(data)).iter_messages(log_time_order=False)]
        assert messages(open(out, "rb").read()) == messages(raw)


# std_srvs/srv/Trigger's type hash as a public rmw_zenoh client has it (a microcontroller's
# ROS 2 service key, taken from a ROS 2 install).
TRIGGER_RIHS01 = "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"
TRIGGER_RESPONSE = "bool success\nstring message\n"


def trigger_response(payload):
    """A std_srvs/Trigger response read with rosbags, from the service's own .srv text."""
    from rosbags.typesys import get_types_from_msg
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(TRIGGER_RESPONSE, "std_srvs/msg/Trigger_Response"))
    return ts.deserialize_cdr(payload, "std_srvs/msg/Trigger_Response")


def call(session, key, attachment, payload=b"\x00\x01\x00\x00\x00"):
    """A service call as rmw_zenoh's client makes it: a query with the request's CDR (an
    request of no fields has one byte, rosidl's structure_needs_at_least_one_member) and the
    attachment; its one reply."""
    kw = {"payload": payload, "timeout": 10}
    if attachment is not None:
        kw["attachment"] = attachment
    replies = list(session.get(key, **kw))
    assert len(replies) == 1, replies
    return replies[0]


def test_commands_from_ros2_are_off_by_default_and_on_are_the_robots_own_commands(system):
    # Off (the module's server has the defaults): no service, no subscription in the graph.
    tokens = [str(r.ok.key_expr) for r in system.session.liveliness().get("@ros2_lv/0/**", timeout=5)
              if r.ok is not None]
    assert tokens and not any("/SS/" in t or "/MS/" in t for t in tokens), tokens
    with tempfile.TemporaryDirectory() as tmp:
        s = System(tmp)
        with open(os.path.join(tmp, "server.toml"), "a") as f:
            f.write("[ros2]\ncommands = true\n")
        session = None
        try:
            s.start_server()
            s.start_bridge()
            session = zenoh.open(zenoh.Config.from_json5(
                '{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},scouting:{multicast:{enabled:false}}}'
                % s.zenoh))
            ns = "%" + s.robot
            def services():
                t = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=5)
                     if r.ok is not None and "/SS/" in str(r.ok.key_expr)]
                return t if len(t) >= 2 else None
            tokens = wait("the two services in the graph", services, 30)
            keys = {}
            for service in ("start_cycle", "stop"):
                mine = [t for t in tokens if f"/SS/%/{ns}/phri/{ns}%{service}/" in t]
                assert len(mine) == 1, (service, tokens)
                p = mine[0].split("/")
                assert p[10] == "std_srvs::srv::dds_::Trigger_" and p[11] == TRIGGER_RIHS01, p
                keys[service] = f"0/{s.robot}/{service}/std_srvs::srv::dds_::Trigger_/{TRIGGER_RIHS01}"
            subs = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=5)
                    if r.ok is not None and "/MS/" in str(r.ok.key_expr)]
            h = TYPES.hash_rihs01("geometry_msgs/msg/WrenchStamped")
            assert any(f"/MS/%/{ns}/phri/{ns}%operator_force/geometry_msgs::msg::dds_::WrenchStamped_/{h}/" in t
                       for t in subs), subs
            force_key = f"0/{s.robot}/operator_force/geometry_msgs::msg::dds_::WrenchStamped_/{h}"

            # A model on the robot: one cycle through REST.
            code, demo = s.api.post("/demonstrations", demonstration_csv(s.robot_state()["p"], 1.0),
                                    content_type="text/csv")
            assert code == 201, demo
            code, model = s.api.post("/models", {"demonstration_id": demo["id"]})
            assert code == 201, model
            run_cycle(s, model["id"])
            wait("idle", lambda: (s.robot_state() or {}).get("mode") == "idle", 30)

            # A request without rmw_zenoh's attachment: an error that names it, and nothing moves.
            r = call(session, keys["start_cycle"], None)
            assert r.err is not None and "attachment" in r.err.payload.to_string(), r
            seq_before = s.robot_state()["seq"]
            wait("a second of the robot's periods", lambda: s.robot_state()["seq"] > seq_before + 1000, 30)
            assert s.robot_state()["mode"] == "idle"

            # A proper call, as rmw_zenoh's client makes it (its attachment in zenoh's own
            # serialization): the cycle starts; the reply carries the request's sequence
            # number and the client's gid.
            gid = bytes(range(16))
            att = zenoh.ext.z_serialize((zenoh.ext.Int64(7), zenoh.ext.Int64(time.time_ns()), gid))
            r = call(session, keys["start_cycle"], att)
            assert r.ok is not None, r
            resp = trigger_response(bytes(r.ok.payload.to_bytes()))
            assert resp.success, resp.message
            seq, _, back = zenoh.ext.z_deserialize(
                tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], r.ok.attachment)
            assert seq == 7 and back == gid
            wait("the cycle ROS 2 started", lambda: (s.robot_state() or {}).get("mode") in ("moving_to_start", "running"), 30)
            # Asked again while it runs: the bridge's refusal is the response, not an error.
            r = call(session, keys["start_cycle"],
                     zenoh.ext.z_serialize((zenoh.ext.Int64(8), zenoh.ext.Int64(time.time_ns()), gid)))
            resp = trigger_response(bytes(r.ok.payload.to_bytes()))
            assert not resp.success and resp.message, resp
            r = call(session, keys["stop"],
                     zenoh.ext.z_serialize((zenoh.ext.Int64(9), zenoh.ext.Int64(time.time_ns()), gid)))
            assert trigger_response(bytes(r.ok.payload.to_bytes())).success
            wait("stopped", lambda: (s.robot_state() or {}).get("mode") == "idle", 30)

            # The operator's force, a WrenchStamped stream (serialized by rosbags): it reaches
            # the idle arm as teleop (the state's f_op), and when the stream stops it ends
            # (the deadman). A force above the teleop cap is dropped.
            msg = TYPES.types["geometry_msgs/msg/WrenchStamped"]
            Header = TYPES.types["std_msgs/msg/Header"]
            Time = TYPES.types["builtin_interfaces/msg/Time"]
            Wrench = TYPES.types["geometry_msgs/msg/Wrench"]
            Vector3 = TYPES.types["geometry_msgs/msg/Vector3"]

            def wrench(fx):
                return bytes(TYPES.serialize_cdr(msg(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
                                               wrench=Wrench(force=Vector3(x=fx, y=0.0, z=0.0),
                                                             torque=Vector3(x=0.0, y=0.0, z=0.0))),
                                           "geometry_msgs/msg/WrenchStamped"))
            pub = session.declare_publisher(force_key)

            # A stream at 100 Hz, as a ROS node's publisher sends it, until the force is felt.
            streaming = threading.Event()
            streaming.set()

            def stream():
                while streaming.is_set():
                    pub.put(wrench(5.0))
                    time.sleep(0.01)
            streamer = threading.Thread(target=stream)
            streamer.start()
            try:
                wait("the operator's force on the arm",
                     lambda: (s.robot_state() or {}).get("f_op", [0, 0, 0])[0] > 0, 30)
            finally:
                streaming.clear()
                streamer.join()
            wait("the force ended with the stream", lambda: (s.robot_state() or {}).get("f_op") == [0.0, 0.0, 0.0], 30)
            # What reached the bridge, taken or dropped (its health, once a second).
            def health():
                return s.api.get(f"/robots/{s.robot}")[1].get("health") or {}

            def arrived(h=None):
                h = h or health()
                return sum(h.get(k, 0) for k in
                           ("teleop_received", "teleop_stale", "teleop_rejected", "teleop_refused"))
            # The count from a report made after the stream had ended (once a second, in the
            # bridge's time): the stream's last samples are in it.
            ended = s.robot_state()["t"]
            before = arrived(wait("a health report after the stream",
                                  lambda: (lambda h: h if h.get("t", 0) > ended + 1.0 else None)(health()), 30))
            for _ in range(50):
                pub.put(wrench(1e6))
            pub.put(b"not cdr")
            # Then one good sample: one session's samples arrive in order, so once it has
            # arrived, whatever of the bad ones the server forwarded would have too.
            pub.put(wrench(1.0))
            after = wait("the good sample after the bad ones",
                         lambda: (lambda n: n if n > before else None)(arrived()), 30)
            assert after == before + 1, f"{after - before} samples reached the bridge: only the good one may"
            pub.undeclare()
        finally:
            if session is not None:
                session.close()
            s.close()
