"""sg_dqn_nav.ros.bag_yaml: the recorder's fast emitter for rosbags' metadata.yaml and QoS strings writes
documents that load to the same tree as ruamel's, and bags written with it read back the same."""
import io
import random
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rosbags")

import rosbags.rosbag2.writer as rosbags_writer  # noqa: E402
from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: E402
from ruamel.yaml import YAML  # noqa: E402

from msg_adapters import topics as T  # noqa: E402
from msg_adapters.cdr import clock_cdr, odometry_cdr  # noqa: E402
from sg_dqn_nav.ros.bag_yaml import BlockYaml, dump_block_yaml, fast_rosbags_yaml  # noqa: E402
from sg_dqn_nav.ros.bags import custom_metadata, rosbags_qos, typestore  # noqa: E402

TRICKY = ["", "12.5", "1e3", "0x1F", "007", "null", "Null", "~", "yes", "no", "on", "off", "true", "False", ".inf",
          "-.nan", "a: b", "a:b", "# c", "a #c", "- x", "-", "? q", "'single'", '"double"', "back\\slash", " lead",
          "trail ", "{x: 1}", "[1, 2]", "*alias", "&anchor", "!tag", "%dir", "@at", "`tick", "|", ">", "a,b",
          "---", "...", "=", "<<", "/odom", "nav_msgs/msg/Odometry", "RIHS01_abc", "sg_dqn_nav 0.1.0"]


def _ruamel_text(data) -> str:
    ruamel = YAML(typ="safe")
    ruamel.default_flow_style = False
    out = io.StringIO()
    ruamel.dump(data, out)
    return out.getvalue()


def _random_document(rng: random.Random, depth: int = 0):
    if depth > 3 or rng.random() < 0.3:
        return rng.choice(TRICKY + [0, -7, 2**62, True, False, None, [], {}])
    if rng.random() < 0.5:
        return [_random_document(rng, depth + 1) for _ in range(rng.randint(1, 4))]
    return {rng.choice(TRICKY) + str(i): _random_document(rng, depth + 1) for i in range(rng.randint(1, 4))}


def test_documents_load_to_the_same_tree_as_ruamels():
    rng = random.Random(3)
    for _ in range(300):
        doc = {"root": _random_document(rng)}
        text = dump_block_yaml(doc)
        # (ruamel writes YAML 1.2, so a 1.1 reader such as PyYAML can read some of its plain scalars, e.g. yes,
        # as bools; every string here is quoted, so both read it as written)
        assert yaml.safe_load(text) == doc == YAML(typ="safe").load(text) == YAML(typ="safe").load(_ruamel_text(doc))


def test_the_metadata_of_a_bag_reads_back_the_same(tmp_path: Path):
    """A bag written with the fast emitter: the same metadata.yaml tree (PyYAML, ruamel), and rosbags reads
    its connections, offered QoS, counts and custom data as it reads the ruamel-written bag's."""
    def write(folder: Path) -> None:
        writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        connections = {name: writer.add_connection(name, T.TOPICS[name].type_name, typestore=typestore(),
                                                   offered_qos_profiles=[rosbags_qos(T.TOPICS[name].qos)])
                       for name in (T.CLOCK, T.ODOM)}
        for i in range(5):
            stamp = i * 250_000_000
            writer.write(connections[T.CLOCK], stamp, clock_cdr(stamp))
            writer.write(connections[T.ODOM], stamp, odometry_cdr([i, 0, 0, 0, 0.3, 4, 0, 1, 0], stamp))
        for key, value in {"scenario": "simple", "time": "12.5", "case_id": "7", "outcome": "null"}.items():
            writer.set_custom_data(key, value)
        writer.close()

    with fast_rosbags_yaml():
        write(tmp_path / "bag")
    write(tmp_path / "ref")
    ours, ref = ((tmp_path / n / "metadata.yaml").read_text().replace(f"{n}.mcap", "X") for n in ("bag", "ref"))
    assert ours != ref  # (written by the other emitter)
    assert yaml.safe_load(ours) == yaml.safe_load(ref) == YAML(typ="safe").load(ours)
    read = {}
    for name in ("bag", "ref"):
        with Reader(tmp_path / name) as reader:
            read[name] = ([(c.topic, c.msgtype, c.msgcount, c.ext.offered_qos_profiles) for c in reader.connections],
                          custom_metadata(tmp_path / name), [t for _, t, _ in reader.messages()])
    assert read["bag"] == read["ref"]
    assert read["bag"][1]["time"] == "12.5" and read["bag"][1]["outcome"] == "null"


@pytest.mark.parametrize("doc", [{"a": 1.5}, {"a": "é"}, {"a": "tab\there"}, {"a": "new\nline"}, {1: "x"}, {"a": (1,)},
                                 [], {}, "text"])
def test_what_is_outside_the_subset_goes_to_ruamel(doc):
    with pytest.raises(ValueError):
        dump_block_yaml(doc)
    out = io.StringIO()
    BlockYaml(typ="safe").dump(doc, out)
    assert out.getvalue() == _ruamel_text(doc)


def test_the_swap_is_undone_on_error_and_can_be_turned_off():
    original = rosbags_writer.YAML
    with pytest.raises(RuntimeError):
        with fast_rosbags_yaml():
            assert rosbags_writer.YAML is BlockYaml
            raise RuntimeError("write failed")
    assert rosbags_writer.YAML is original
    with fast_rosbags_yaml(enabled=False):
        assert rosbags_writer.YAML is original
