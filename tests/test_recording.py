"""Episodes recorded as MCAP (actors/recording.py), read back with the mcap
library's reader and its protobuf decoder: readers we did not write."""

import json
import time

import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from curiosity_mapper.actors.env import EnvConfig
from curiosity_mapper.actors.frontier import explorer_for
from curiosity_mapper.actors.recording import EpisodeRecorder, occupancy_cells
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.interfaces import PoseSourceLost
from curiosity_mapper.evaluate import run_episode
from curiosity_mapper.wiring import make_env

SCHEMAS = {
    "/world": "foxglove.Grid",
    "/scan": "foxglove.LaserScan",
    "/tf": "foxglove.FrameTransforms",
    "/ground_truth": "foxglove.PoseInFrame",
    "/map": "foxglove.Grid",
    "/particles": "foxglove.PosesInFrame",
    "/novelty": "foxglove.SceneUpdate",
    "/goal": "foxglove.PoseInFrame",
    "/step": "curiosity_mapper.Step",
}


class JsonDecoder(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return (lambda data: json.loads(data)) if message_encoding == "json" else None


def read(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoder()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages = [(ch.topic, msg.log_time, decoded) for _, ch, msg, decoded in
                    reader.iter_decoded_messages(log_time_order=False)]  # fmt: skip
    return schemas, messages


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A frontier episode on env2 with the in-process RBPF, 60 actions."""
    env = make_env(EnvConfig(world="env2", pose_source="rbpf", max_actions=60))
    recorder = EpisodeRecorder(tmp_path_factory.mktemp("rec"), label="frontier")
    episode = run_episode(env, explorer_for(env), 0, 0, recorder)
    final_map = occupancy_cells(env.pose_source.map())
    yield env, recorder, episode, final_map
    env.close()


def test_topics_schemas_counts_and_time_order(recorded):
    env, recorder, episode, _ = recorded
    assert not recorder.failed and len(recorder.files) == 1
    schemas, messages = read(recorder.files[0])
    assert schemas == SCHEMAS
    count = {t: sum(1 for topic, _, _ in messages if topic == t) for t in SCHEMAS}
    n = episode["actions"]
    assert n == env.actions and n > 10
    assert count["/world"] == 1
    for topic in ("/scan", "/tf", "/ground_truth", "/particles", "/novelty"):
        assert count[topic] == n + 1  # the reset's state, then one per action
    assert count["/step"] == n and count["/map"] == 1 + n // 10 + 1
    assert 0 < count["/goal"] <= n  # while frontier drives towards one
    times = [t for _, t, _ in messages]
    assert times == sorted(times) and times[-1] == int(n * 0.5 * 1e9)  # simulated time


def test_the_last_map_is_the_map_the_episode_ended_with(recorded):
    env, recorder, _, final_map = recorded
    _, messages = read(recorder.files[0])
    grid = [m for topic, _, m in messages if topic == "/map"][-1]
    h, w = final_map.shape
    assert grid.column_count == w and grid.row_stride == w and grid.cell_stride == 1
    cells = np.frombuffer(grid.data, dtype=np.int8).reshape(h, w)
    assert np.array_equal(cells, final_map) and (cells >= 0).mean() > 0.2
    assert grid.cell_size.x == pytest.approx(env.pose_source.map().resolution)


def test_scan_frames_and_particles_say_what_the_robot_saw(recorded):
    env, recorder, _, _ = recorded
    _, messages = read(recorder.files[0])
    scan = [m for topic, _, m in messages if topic == "/scan"][-1]
    assert scan.frame_id == "base_link" and len(scan.ranges) == 80
    np.testing.assert_allclose(scan.ranges, env.sim.ranges, rtol=1e-6)
    tf = [m for topic, _, m in messages if topic == "/tf"][-1]
    assert [(t.parent_frame_id, t.child_frame_id) for t in tf.transforms] == [
        ("map", "odom"),
        ("odom", "base_link"),
    ]
    # map -> odom -> base_link composes to the SLAM estimate
    (mo, ob) = tf.transforms
    th = 2 * np.arctan2(mo.rotation.z, mo.rotation.w)
    x = mo.translation.x + np.cos(th) * ob.translation.x - np.sin(th) * ob.translation.y
    y = mo.translation.y + np.sin(th) * ob.translation.x + np.cos(th) * ob.translation.y
    np.testing.assert_allclose([x, y], env.estimates[-1][:2], atol=1e-6)
    particles = [m for topic, _, m in messages if topic == "/particles"][-1]
    assert len(particles.poses) == env.pose_source.cfg.particles
    step = [m for topic, _, m in messages if topic == "/step"][-1]
    assert set(step) >= {"action_v", "action_w", "reward", "completeness", "entropy"}


def test_an_unwritable_folder_is_refused_and_a_failing_recording_never_stops_an_episode(
    tmp_path,
):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(ConfigError, match="cannot record into"):
        EpisodeRecorder(blocker / "sub")
    env = make_env(EnvConfig(world="env1", max_actions=20))
    recorder = EpisodeRecorder(tmp_path / "rec")
    (tmp_path / "rec").rmdir()  # the folder goes away before the first file
    episode = run_episode(env, explorer_for(env), 0, 0, recorder)
    assert episode["actions"] == 20 and recorder.failed and recorder.files == []


class CutMap:
    """The env's own pose source, whose map requests fail while ``cut`` holds
    the request's number: a SLAM link cut off for a while, as in the fault tests."""

    def __init__(self, inner, cut):
        self.inner, self.cut, self.requests = inner, cut, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def map(self):
        self.requests += 1
        if self.requests in self.cut:
            raise PoseSourceLost("did not answer slam.map (cut off in the test)")
        return self.inner.map()


class Spin:
    """Turns on the spot: a driver that never asks for the map itself."""

    finished = False

    def reset(self):
        pass

    def __call__(self, obs):
        return np.array([0.0, 0.5], np.float32)


def test_a_map_out_of_reach_skips_that_message_and_the_recording_goes_on(tmp_path):
    env = make_env(EnvConfig(world="env1", pose_source="truth", max_actions=30))
    recorder = EpisodeRecorder(tmp_path, label="cut", map_every=5)
    env.pose_source = CutMap(env.pose_source, cut={2, 3})  # the maps at actions 5 and 10
    episode = run_episode(env, Spin(), 0, 0, recorder)
    n = episode["actions"]
    assert n == 30 and not recorder.failed and recorder.skipped == 2
    _, messages = read(recorder.files[0])
    maps = [(t, m) for topic, t, m in messages if topic == "/map"]
    assert [t for t, _ in maps] == [int(a * 0.5 * 1e9) for a in (0, 15, 20, 25, 30, 30)]
    assert sum(1 for topic, _, _ in messages if topic == "/step") == n  # nothing else lost
    final = occupancy_cells(env.pose_source.map())
    cells = np.frombuffer(maps[-1][1].data, dtype=np.int8).reshape(final.shape)
    assert np.array_equal(cells, final)
    env.close()


def test_recording_costs_little(tmp_path):
    """Steps/s with and without a recorder (known poses: the recorder's own
    share is largest when mapping is cheap); the figures go to the log."""
    env = make_env(EnvConfig(world="env2", max_actions=100))
    rates = {}
    for name, recorder in (("off", None), ("on", EpisodeRecorder(tmp_path))):
        t0 = time.perf_counter()
        episode = run_episode(env, explorer_for(env), 0, 0, recorder)
        rates[name] = episode["actions"] / (time.perf_counter() - t0)
    size = (tmp_path / "episode_env2_0001.mcap").stat().st_size
    print(json.dumps({"steps_per_s": rates, "bytes": size}))
    assert size < 2_000_000 and rates["on"] > 0.3 * rates["off"]


def test_the_shipped_foxglove_layout_is_the_generators_and_names_recorded_topics():
    from curiosity_mapper.actors.recording import layout

    with open("deploy/foxglove/layout.json") as fh:
        shipped = fh.read()
    assert shipped == layout()
    doc = json.loads(shipped)
    scene = doc["content"]["items"][0]["content"]
    assert scene["panelType"] == "ThreeDee" and scene["config"]["fixedFrame"] == "map"
    assert set(scene["config"]["topics"]) <= set(SCHEMAS)
