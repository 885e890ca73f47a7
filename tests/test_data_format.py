"""The recording format (phm.data.format) and the dataset folder (phm.data.manifest), on real
MCAP files read back by the real mcap reader, with real corrupt files."""

import json
import math
import struct

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from phm.data import (
    Channel,
    DataFormatError,
    Dataset,
    Recording,
    encode_recording,
    from_simulated,
    read_info,
    read_recording,
    rebuild_manifest,
    verify_dataset,
    write_recording,
)
from phm.data import format as F
from phm.data import files as FILES
from phm.data.gear_train import GEAR_TRAIN_KEYS, GearTrain
from phm.data.manifest import entry_from_info, export_csv, read_manifest


@pytest.fixture(scope="module")
def simulated():
    from simulator.api import Scenario, simulate

    return simulate(Scenario(duration_s=0.15, crack_depth_m=0.6e-3, seed=5, t_start_s=3361.0))


def bench_recording(n=3000, seed=0, labels=None, rid="bench-1"):
    """A test-bench style recording (no simulator): two ADC channels, one float channel."""
    rng = np.random.default_rng(seed)
    chans = {
        "accel": Channel("accel", "m/s^2", 20000.0, rng.integers(-2000, 2000, n).astype(np.int16), scale=0.01,
                         offset=0.5, t0_s=12.0, n_clipped=3),
        "angle": Channel("angle", "rad", 20000.0, rng.integers(0, 65536, n).astype(np.uint16), scale=2 * np.pi / 65536,
                         offset=0.0, t0_s=12.0, wrap_counts=65536),
        "torque_ref": Channel("torque_ref", "N m", 20000.0, rng.standard_normal(n), role="truth", t0_s=12.0),
    }
    return Recording(chans, conditions={"rig": "B2", "speed_rpm": 1500.0, "load": [1, 2.5]},
                     labels=labels if labels is not None else {"cracked": False, "depth_m": 0.0},
                     provenance={"operator": "Zoë", "nan_value": math.nan}, recording_id=rid)


# --------------------------------------------------------------------------------------
# Round trip
# --------------------------------------------------------------------------------------


def test_simulated_round_trip_is_bit_exact(tmp_path, simulated):
    rec = from_simulated(simulated, "sim-1")
    path = tmp_path / "sim.mcap"
    written = write_recording(rec, path)
    assert not list(tmp_path.glob("*.tmp")) and path.stat().st_size == written.size_bytes
    back = read_recording(path)
    assert list(back.channels) == list(simulated.measurements) + list(simulated.truth)
    for name, m in simulated.measurements.items():
        ch = back[name]
        assert ch.role == "sensor" and ch.is_counts
        assert ch.counts.dtype == m.counts.dtype and np.array_equal(ch.counts, m.counts)
        assert (ch.scale, ch.offset, ch.unit, ch.sample_rate_hz, ch.t0_s, ch.n_clipped, ch.wrap_counts) == (
            m.scale, m.offset, m.unit, m.sample_rate_hz, m.t0_s, m.n_clipped, m.wrap_counts)
    for name, x in simulated.truth.items():
        assert back[name].data.dtype == np.float64
        assert back[name].data.tobytes() == np.asarray(x, dtype=np.float64).tobytes()  # bit for bit
    assert back.labels == simulated.labels and back.conditions == simulated.conditions
    assert back.provenance == simulated.provenance and back.recording_id == "sim-1"
    # the frame is the simulator's own frame, column for column
    pd.testing.assert_frame_equal(back.to_frame(), simulated.to_frame(), check_exact=True)
    # writing the read-back recording reproduces the file byte for byte
    assert encode_recording(back) == path.read_bytes()


def test_standard_reader_decodes_every_topic(tmp_path, simulated):
    rec = from_simulated(simulated, "sim-1")
    path = tmp_path / "sim.mcap"
    write_recording(rec, path, block_samples=512, preview_rate_hz=1000.0)
    n = simulated.n_samples
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"protobuf"}
        assert {c.message_encoding for c in summary.channels.values()} == {"protobuf"}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {f"/sensor/{k}" for k in simulated.measurements} | {f"/truth/{k}" for k in simulated.truth} | {
            "/preview"}
        ia = []
        previews = []
        for _, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/sensor/ia":
                ia.extend(decoded.counts)
                assert decoded.scale == simulated.measurements["ia"].scale
                assert message.log_time == round((simulated.t0_s + decoded.first_sample / 8000.0) * 1e9)
            elif channel.topic == "/preview":
                previews.append(decoded)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert np.array_equal(ia, simulated.measurements["ia"].counts)
    assert len(previews) == math.ceil(n / 8)  # 8 kHz decimated to 1 kHz, one message per sample
    assert previews[1].t_s == pytest.approx(simulated.t0_s + 8 / 8000.0)
    assert previews[1].ia == pytest.approx(simulated.measurements["ia"].to_physical()[8], rel=1e-6)
    assert json.loads(metadata["phm.labels"]["crack_depth_m"]) == 0.6e-3
    assert metadata["phm.recording"]["format_version"] == "1"
    assert all(isinstance(v, str) for md in metadata.values() for v in md.values())


_channel = st.builds(
    lambda kind, n, seed, scale, offset: (kind, n, seed, scale, offset),
    st.sampled_from(["int16", "uint16", "int32", "int8", "float64", "float32"]),
    st.integers(1, 700), st.integers(0, 2**32 - 1),
    st.floats(1e-6, 1e3), st.floats(-1e3, 1e3))

_json = st.recursive(
    st.none() | st.booleans() | st.integers(-2**53, 2**53) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=6)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chans=st.lists(_channel, min_size=1, max_size=4), block=st.sampled_from([16, 100, 256]),
       labels=st.dictionaries(st.text(min_size=1, max_size=6), _json, max_size=4),
       rate=st.floats(10.0, 1e5), t0=st.floats(0.0, 1e4))
def test_round_trip_property(tmp_path, chans, block, labels, rate, t0):
    channels = {}
    for k, (kind, n, seed, scale, offset) in enumerate(chans):
        rng = np.random.default_rng(seed)
        name = f"c{k}"
        dt = np.dtype(kind)
        if dt.kind == "f":
            x = rng.standard_normal(n).astype(dt)
            specials = np.array([np.nan, np.inf, -np.inf, -0.0], dtype=dt)
            x[: min(n, 4)] = specials[: min(n, 4)]
            channels[name] = Channel(name, "V", rate, x, role="truth" if k % 2 else "sensor", t0_s=t0)
        else:
            info = np.iinfo(dt)
            x = rng.integers(info.min, info.max, n, endpoint=True).astype(dt)
            channels[name] = Channel(name, "A", rate, x, scale=scale, offset=offset, t0_s=t0)
    rec = Recording(channels, conditions={"c": labels}, labels=labels, provenance={"p": [1, "x"]})
    path = tmp_path / "p.mcap"
    write_recording(rec, path, block_samples=block, preview_rate_hz=rate / 3)
    back = read_recording(path)
    for name, ch in rec.channels.items():
        got = back[name]
        assert got.data.dtype == ch.data.dtype and got.data.tobytes() == ch.data.tobytes()
        assert (got.scale, got.offset, got.sample_rate_hz, got.t0_s, got.role) == (
            ch.scale, ch.offset, ch.sample_rate_hz, ch.t0_s, ch.role)
    assert json.dumps(back.labels, sort_keys=True) == json.dumps(rec.labels, sort_keys=True)
    assert json.dumps(back.conditions) == json.dumps(rec.conditions)


def test_bench_recording_frame_and_channel_selection(tmp_path):
    rec = bench_recording()
    write_recording(rec, tmp_path / "b.mcap", block_samples=1000)
    back = read_recording(tmp_path / "b.mcap", channels=["angle"])
    assert list(back.channels) == ["angle"] and back["angle"].wrap_counts == 65536
    frame = read_recording(tmp_path / "b.mcap").to_frame()
    assert list(frame.columns) == ["time_s", "accel_m_s^2", "angle_rad", "torque_ref"]
    assert frame["accel_m_s^2"].to_numpy().tobytes() == (rec["accel"].counts * 0.01 + 0.5).tobytes()
    assert frame["time_s"].iloc[1] == 12.0 + 1 / 20000.0


def test_invalid_channels_and_metadata_are_rejected():
    with pytest.raises(ValueError, match="Channel.name"):
        Channel("bad name", "V", 1000.0, np.zeros(4))
    with pytest.raises(ValueError, match="sample_rate_hz"):
        Channel("x", "V", 0.0, np.zeros(4))
    with pytest.raises(ValueError, match="not JSON-encodable"):
        Recording({"x": Channel("x", "V", 1000.0, np.zeros(4))}, labels={"when": object()})


# --------------------------------------------------------------------------------------
# The gear train (metadata record phm.gear_train)
# --------------------------------------------------------------------------------------


def _metadata_and_messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        messages = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)]
    return meta, messages


def test_gear_train_round_trip_through_the_mcap_reader(tmp_path, simulated):
    assert simulated.gear_train == {"sun_teeth": 20, "planet_teeth": 19, "ring_teeth": 58, "n_planets": 3,
                                    "fixed_member": "ring", "input_member": "sun", "output_member": "carrier",
                                    "pole_pairs": 4}
    rec = from_simulated(simulated, "sim-1")
    write_recording(rec, tmp_path / "sim.mcap")
    meta, messages = _metadata_and_messages(tmp_path / "sim.mcap")
    record = meta[F.METADATA_GEAR_TRAIN]
    assert list(record) == list(GEAR_TRAIN_KEYS)  # complete, in the documented order
    assert {k: json.loads(v) for k, v in record.items()} == simulated.gear_train
    assert record["fixed_member"] == '"ring"' and record["sun_teeth"] == "20"  # JSON texts
    assert read_recording(tmp_path / "sim.mcap").gear_train == simulated.gear_train
    assert read_info(tmp_path / "sim.mcap").gear_train == simulated.gear_train
    # only the record is added: the same recording without a gear train has the same messages
    # and the same other records, and no phm.gear_train record at all
    rec.gear_train = {}
    write_recording(rec, tmp_path / "none.mcap")
    meta_none, messages_none = _metadata_and_messages(tmp_path / "none.mcap")
    assert messages_none == messages and meta_none == {k: v for k, v in meta.items() if k != F.METADATA_GEAR_TRAIN}
    assert read_recording(tmp_path / "none.mcap").gear_train == {} == read_info(tmp_path / "none.mcap").gear_train
    # a partial record is written complete (pole pairs and arrangement filled in)
    rec.gear_train = {"sun_teeth": 18, "planet_teeth": 18, "ring_teeth": 54, "n_planets": 3}
    write_recording(rec, tmp_path / "thesis.mcap")
    assert read_recording(tmp_path / "thesis.mcap").gear_train == GearTrain.thesis().to_metadata()


@pytest.mark.parametrize("change, key", [({"ring_teeth": 59}, "ring_teeth"), ({"teeth": 3}, "teeth"),
                                         ({"fixed_member": "sun"}, "fixed_member"), ({"n_planets": 4}, "n_planets"),
                                         ({"sun_teeth": "20"}, "sun_teeth")])
def test_invalid_gear_train_is_refused_before_writing(tmp_path, change, key):
    rec = bench_recording()
    rec.gear_train = {**GearTrain.ema().to_metadata(), **change}
    with pytest.raises(ValueError, match=rf"recording 'bench-1'.*phm.gear_train.*{key}"):
        write_recording(rec, tmp_path / "x.mcap")
    assert list(tmp_path.iterdir()) == []
    rec.gear_train = {"sun_teeth": 20, "planet_teeth": 19, "ring_teeth": 58}
    with pytest.raises(ValueError, match=r"misses \['n_planets'\]"):
        encode_recording(rec)


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(FILES.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_recording(bench_recording(), tmp_path / "x.mcap")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------
# Corrupt files: each one reported by name with the reason
# --------------------------------------------------------------------------------------


@pytest.fixture()
def good_file(tmp_path):
    path = tmp_path / "good.mcap"
    write_recording(bench_recording(n=20000), path)
    return path


def _chunk_span(path):
    with open(path, "rb") as f:
        ci = make_reader(f).get_summary().chunk_indexes[0]
    return ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length


def test_truncated_file(good_file):
    data = good_file.read_bytes()
    good_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError, match="truncated") as exc:
        read_recording(good_file)
    assert exc.value.path == str(good_file) and str(good_file) in str(exc.value)
    good_file.write_bytes(data[:5])
    with pytest.raises(DataFormatError, match="truncated"):
        read_recording(good_file)


def test_flipped_byte_inside_a_chunk(good_file):
    start, end = _chunk_span(good_file)
    data = bytearray(good_file.read_bytes())
    data[(start + end) // 2] ^= 0x40
    good_file.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match="corrupt: .*CRC mismatch") as exc:
        read_recording(good_file)
    assert str(good_file) in str(exc.value)


def test_chunk_crc_is_checked_without_the_data_section_crc(good_file):
    """A file from a writer without a data-section CRC still has chunk CRCs; the reader
    validates them (mcap's default does not)."""
    data = bytearray(good_file.read_bytes())
    footer = len(data) - 8 - 29
    _, _, summary_start, _, _ = struct.unpack_from("<BQQQI", data, footer)
    struct.pack_into("<I", data, summary_start - 4, 0)  # DataEnd.data_section_crc = 0: "not computed"
    start, end = _chunk_span(good_file)
    data[end - 200] ^= 0x01  # inside the compressed records of the chunk
    good_file.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match="corrupt") as exc:
        read_recording(good_file)
    assert "chunk CRC mismatch" in exc.value.reason


def test_flipped_byte_in_metadata_is_caught(good_file):
    data = bytearray(good_file.read_bytes())
    k = data.index(b"Zo")  # inside the provenance metadata record, outside every chunk
    data[k] ^= 0x20
    good_file.write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match="data section CRC mismatch"):
        read_info(good_file)


def test_not_mcap_and_empty_files(tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(DataFormatError, match="not an MCAP file"):
        read_recording(garbage)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(DataFormatError, match="empty file"):
        read_recording(empty)
    with pytest.raises(DataFormatError, match="file not found"):
        read_recording(tmp_path / "nope.mcap")


def test_missing_channel(tmp_path, good_file):
    with pytest.raises(DataFormatError, match="missing channel 'vibration'"):
        read_recording(good_file, channels=["accel", "vibration"])
    # a file whose metadata lists a channel that is not in it
    from mcap.writer import Writer

    path = tmp_path / "lying.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("phm.recording", {"format": "phm.data.recording", "format_version": "1",
                                         "recording_id": "x", "channels": '["ia"]'})
        w.finish()
    with pytest.raises(DataFormatError, match="missing channel 'ia'"):
        read_recording(path)


def test_wrong_schema_version_and_foreign_mcap(tmp_path, monkeypatch):
    monkeypatch.setattr(F, "FORMAT_VERSION", 2)
    data = encode_recording(bench_recording())
    monkeypatch.undo()
    path = tmp_path / "v2.mcap"
    path.write_bytes(data)
    with pytest.raises(DataFormatError, match="unsupported format version '2'"):
        read_recording(path)
    from mcap.writer import Writer

    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        w.register_channel("/x", "json", 0)
        w.finish()
    with pytest.raises(DataFormatError, match="not a phm recording"):
        read_recording(foreign)


def test_checksum_mismatch(good_file):
    with pytest.raises(DataFormatError, match="checksum mismatch"):
        read_recording(good_file, expected_sha256="0" * 64)


# --------------------------------------------------------------------------------------
# Manifest, verify, Dataset
# --------------------------------------------------------------------------------------


@pytest.fixture()
def dataset_dir(tmp_path):
    d = tmp_path / "ds"
    d.mkdir()
    for i in range(6):
        labels = {"cracked": i % 2 == 1, "depth_m": 0.1e-3 * i, "severity": ["healthy", "mild", "severe"][i % 3]}
        rec = bench_recording(n=500 + i, seed=i, labels=labels, rid=f"r{i}")
        rec.conditions["speed_rpm"] = 1000.0 + 500 * (i // 2)
        write_recording(rec, d / f"r{i}.mcap")
    rebuild_manifest(d)
    return d


def test_manifest_rebuilds_identically_from_the_files(dataset_dir):
    first = (dataset_dir / "manifest.jsonl").read_bytes()
    rows = [json.loads(line) for line in first.decode().splitlines()]
    assert [r["path"] for r in rows] == [f"r{i}.mcap" for i in range(6)]
    assert set(rows[0]) == {"path", "sha256", "size_bytes", "recording_id", "format_version", "duration_s",
                            "sample_rate_hz", "n_samples", "labels", "conditions"}
    (dataset_dir / "manifest.jsonl").unlink()
    entries, bad = rebuild_manifest(dataset_dir)
    assert not bad and (dataset_dir / "manifest.jsonl").read_bytes() == first
    assert read_manifest(dataset_dir) == entries


def test_dataset_filters_and_reads_lazily(dataset_dir, monkeypatch):
    ds = Dataset(dataset_dir)
    assert len(ds) == 6
    assert [e.recording_id for e in ds.filter(cracked=True).entries] == ["r1", "r3", "r5"]
    assert [e.recording_id for e in ds.filter(severity=["healthy", "severe"], speed_rpm=1500.0).entries] == ["r2", "r3"]
    assert len(ds.filter(depth_m=lambda d: d > 0.25e-3)) == 3
    assert len(ds.filter(where=lambda e: e.n_samples > 503)) == 2
    with pytest.raises(ValueError, match="'colour' is neither a label nor a condition"):
        ds.filter(colour="red")
    frame = ds.frame()
    assert list(frame["severity"]) == ["healthy", "mild", "severe"] * 2 and "speed_rpm" in frame

    import phm.data.manifest as M

    reads = []
    real = M.read_recording
    monkeypatch.setattr(M, "read_recording", lambda *a, **k: reads.append(a[0]) or real(*a, **k))
    it = iter(ds.filter(cracked=True))
    assert reads == []  # nothing read until asked
    rec = next(it)
    assert len(reads) == 1 and rec.recording_id == "r1" and rec.labels["cracked"] is True


def test_verify_reports_every_bad_file_by_name(dataset_dir):
    assert verify_dataset(dataset_dir)["ok"]
    d = dataset_dir
    data = (d / "r0.mcap").read_bytes()
    (d / "r0.mcap").write_bytes(data[:-100])  # truncated
    start, end = _chunk_span(d / "r1.mcap")
    b = bytearray((d / "r1.mcap").read_bytes())
    b[(start + end) // 2] ^= 0xFF
    (d / "r1.mcap").write_bytes(bytes(b))  # flipped byte, same size
    (d / "r2.mcap").write_bytes(b"garbage" * (len((d / "r2.mcap").read_bytes()) // 7))
    (d / "r3.mcap").unlink()
    write_recording(bench_recording(rid="extra"), d / "extra.mcap")
    (d / "r4.mcap.tmp").write_bytes(b"half a file")
    report = verify_dataset(d)
    assert not report["ok"] and report["checked"] == 6
    bad = {b["path"]: b["reason"] for b in report["bad"]}
    assert set(bad) == {"r0.mcap", "r1.mcap", "r2.mcap", "r3.mcap", "extra.mcap"}
    assert "size" in bad["r0.mcap"]
    assert "checksum mismatch" in bad["r1.mcap"]
    assert "missing" in bad["r3.mcap"] and "not in the manifest" in bad["extra.mcap"]
    assert [w["path"] for w in report["warnings"]] == ["r4.mcap.tmp"]
    # the Dataset never silently uses a bad file
    ds = Dataset(d)
    with pytest.raises(DataFormatError, match="r1.mcap: checksum mismatch"):
        ds.read(1)
    # rebuilding the manifest from the files leaves the corrupt ones out, with reasons
    entries, bad_files = rebuild_manifest(d, write=False)
    assert {e.path for e in entries} == {"extra.mcap", "r4.mcap", "r5.mcap"}
    reasons = {b["path"]: b["reason"] for b in bad_files}
    assert "truncated" in reasons["r0.mcap"] and "CRC" in reasons["r1.mcap"] and "not an MCAP" in reasons["r2.mcap"]


def test_export_csv_matches_the_recordings(dataset_dir, tmp_path):
    out = export_csv(dataset_dir, tmp_path / "csv")
    assert out["recordings"] == 6 and not out["bad"]
    index = pd.read_csv(tmp_path / "csv" / "recordings.csv")
    assert list(index["csv"]) == [f"r{i}.csv" for i in range(6)] and "severity" in index
    frame = pd.read_csv(tmp_path / "csv" / "r2.csv")
    want = read_recording(dataset_dir / "r2.mcap").to_frame()
    assert list(frame.columns) == list(want.columns)
    np.testing.assert_array_equal(frame.to_numpy(), want.to_numpy())  # full precision, exact


def test_entry_from_info_is_relative(dataset_dir):
    e = entry_from_info(read_info(dataset_dir / "r3.mcap"), dataset_dir)
    assert e.path == "r3.mcap" and e.n_samples == 503 and e.duration_s == 503 / 20000.0
