"""Run files are self-contained for viewers: /tf and calibrations copied from the sequence, joints
as foxglove.PointCloud (Rerun maps it to Points3D); every file has the same MCAP header and a
data-section CRC, which the reader checks."""

import pytest
from mcap.reader import make_reader
from mcap.records import DataEnd
from mcap.stream_reader import StreamReader

from bpfsim.mcapio import LIBRARY, PROFILE, header, read_mcap
from bpfsim.runlog import cloud_points, read_run

pytestmark = pytest.mark.osmesa


@pytest.fixture(scope="module")
def run_file(regress_seq, tmp_path_factory):
    from bpfsim.commands.track import run_tracking

    out = tmp_path_factory.mktemp("run") / "apf.mcap"
    run_tracking(regress_seq.path, out, method="apf", particles=10, layers=2, seed=5, frames=6, sequence=regress_seq)
    return out


def _messages(path, topics):
    with open(path, "rb") as f:
        return {ch.topic: (schema, ch, msg) for schema, ch, msg in make_reader(f).iter_messages(topics=topics)}


def test_run_file_holds_tf_and_calibrations_of_its_sequence(regress_seq, run_file):
    topics = ["/tf"] + [f"/cam{i}/calibration" for i in range(regress_seq.n_cameras)]
    seq, run = _messages(regress_seq.path, topics), _messages(run_file, topics)
    assert set(run) == set(topics)
    for t in topics:
        assert run[t][2].data == seq[t][2].data, f"{t} differs from the sequence's"
        assert run[t][0].name == seq[t][0].name and run[t][1].message_encoding == "protobuf"
    assert run["/tf"][0].name == "foxglove.FrameTransforms"
    assert run["/cam0/calibration"][0].name == "foxglove.CameraCalibration"


def test_joints_are_a_rerun_mapped_foxglove_pointcloud(run_file):
    with open(run_file, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    for topic in ("/run/joints", "/run/truth_joints"):
        assert by_topic[topic].name == "foxglove.PointCloud" and by_topic[topic].encoding == "protobuf"
    c = read_mcap(run_file, topics={"/run/joints", "/run/truth_joints"})
    log = read_run(run_file)
    assert len(c.messages["/run/joints"]) == len(log.frames) == 6
    for (_, est), (_, true), frame in zip(c.messages["/run/joints"], c.messages["/run/truth_joints"], log.frames):
        assert est.frame_id == "world" and [f.name for f in est.fields][:3] == ["x", "y", "z"]
        # float32 points: within 1e-6 m of the recorded joints (m, about 1.5 m from the origin)
        assert abs(cloud_points(est) - frame["joints"]).max() < 1e-6
        assert abs(cloud_points(true) - frame["truth_joints"]).max() < 1e-6


def test_sequence_and_run_files_share_one_header_and_write_the_data_crc(regress_seq, run_file):
    assert header(regress_seq.path) == header(run_file) == (PROFILE, LIBRARY)
    assert LIBRARY.startswith("bpf ") and "mcap " in LIBRARY and any(ch.isdigit() for ch in LIBRARY)
    for path in (regress_seq.path, run_file):
        with open(path, "rb") as f:
            ends = [r for r in StreamReader(f, validate_crcs=True).records if isinstance(r, DataEnd)]
        assert len(ends) == 1 and ends[0].data_section_crc != 0


def test_a_damaged_file_is_reported(regress_seq, tmp_path):
    # sequence chunks are not compressed (PNG does not shrink), so only the CRC can see a flipped
    # byte inside an image
    data = bytearray(regress_seq.path.read_bytes())
    k = len(data) // 2                     # inside the data section (the summary is small)
    data[k] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    c = read_mcap(bad, topics={"/gt/joints"})
    assert not c.complete and "CRC" in c.error, c.error
    assert read_mcap(regress_seq.path, topics={"/gt/joints"}).complete
