"""`chameleon dataset`: layout, formats read by third-party readers, crash safety, executors."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from cli.main import main
from synth.dataset.normals import png16_to_normals
from synth.replay import ReplayRig

ROOT = Path(__file__).resolve().parents[2]
ARGS = ["--resolution", "320x240", "--seed", "5", "--realism", "ideal"]
N = 4


@pytest.fixture(scope="module")
def small_config(tmp_path_factory):
    """Two samples per scene variant, so sets of a few samples still span variants."""
    f = tmp_path_factory.mktemp("cfg") / "c.toml"
    f.write_text("[scene]\nviews_per_variant = 2\n[target]\noccluded = 0.5\n")
    return f


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, small_config):
    out = tmp_path_factory.mktemp("ds") / "set"
    args = ["dataset", *ARGS, "--config", str(small_config), "--count", str(N)]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def realistic_dataset(tmp_path_factory, small_config):
    """The same set under the realistic profile (`dataset`'s default): lens distortion and
    motion warp the frames, so masks, depth and instance ids must follow them."""
    out = tmp_path_factory.mktemp("ds") / "realistic"
    args = ["dataset", *ARGS[:-2], "--config", str(small_config), "--count", str(N)]
    assert main([*args, "--realism", "realistic", "--out", str(out)]) == 0
    return out


def _args(cfg, count=N):
    return ["dataset", *ARGS, "--config", str(cfg), "--count", str(count)]


def _all_files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _png(p: Path) -> np.ndarray:
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert img is not None, p
    return img


def test_manifest_lists_every_file_with_its_sha256(dataset):
    man = json.loads((dataset / "manifest.json").read_text())
    assert man["status"] == "complete" and man["count"] == N
    assert man["job"]["seed"] == 5 and man["job"]["scenes"] == ["flat", "sand"]
    assert man["versions"]["numpy"] == np.__version__
    assert man["realism"]["profile"] == "ideal" and isinstance(man["realism"]["applied"], bool)
    on_disk = {str(p.relative_to(dataset)) for p in dataset.rglob("*") if p.is_file()} - {
        "manifest.json"
    }
    assert set(man["files"]) == on_disk
    for rel, digest in man["files"].items():
        assert hashlib.sha256((dataset / rel).read_bytes()).hexdigest() == digest
    assert man["counts"]["images"] == 2 * N
    assert main(["dataset", "--verify", str(dataset)]) == 0


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_coco_loads_in_pycocotools_and_matches_the_masks(profile, request):
    from pycocotools.coco import COCO

    dataset = request.getfixturevalue("dataset" if profile == "ideal" else "realistic_dataset")
    coco = COCO(str(dataset / "coco.json"))
    names = {c["name"] for c in coco.loadCats(coco.getCatIds())}
    assert names == {"target", "distractor", "rock", "terrain"}
    assert len(coco.getImgIds()) == 2 * N
    seen_kinds = set()
    for img in coco.loadImgs(coco.getImgIds()):
        path = dataset / img["file_name"]
        assert path.is_file() and _png(path).shape[:2] == (img["height"], img["width"])
        ids = _png(path.with_name(path.stem + "_instances.png"))
        assert ids.shape == (img["height"], img["width"])
        target_mask = _png(path.with_name(path.stem + "_mask.png")) > 0
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        got_target = False
        for a in anns:
            m = coco.annToMask(a).astype(bool)
            assert np.array_equal(m, ids == a["instance_id"])
            x, y, w, h = a["bbox"]
            ys, xs = np.nonzero(m)
            assert [x, y, w, h] == [xs.min(), ys.min(), xs.ptp() + 1, ys.ptp() + 1]
            seen_kinds.add(coco.loadCats(a["category_id"])[0]["name"])
            if a["category_id"] == 1:
                got_target = True
                assert np.array_equal(m, target_mask)
        assert got_target == bool(target_mask.any())
    assert {"target", "terrain", "distractor"} <= seen_kinds


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_instance_and_semantic_masks_agree_with_depth_and_legend(profile, request):
    dataset = request.getfixturevalue("dataset" if profile == "ideal" else "realistic_dataset")
    for sdir in sorted((dataset / "samples").iterdir()):
        doc = json.loads((sdir / "sample.json").read_text())
        cat = {e["id"]: e["category_id"] for e in doc["legend"]}
        for side in ("left", "right"):
            ids = _png(sdir / f"{side}_instances.png")
            sem = _png(sdir / f"{side}_semantic.png")
            depth = _png(sdir / f"{side}_depth.png")
            assert ids.shape == sem.shape == depth.shape == _png(sdir / f"{side}.png").shape[:2]
            # the sky (id 0) is where nothing was hit; every object pixel has a depth
            assert np.array_equal(ids == 0, depth == 0)
            lut = np.zeros(256, np.uint8)
            for k, v in cat.items():
                lut[k] = v
            assert np.array_equal(sem, lut[ids])


def test_every_capture_json_conforms_to_its_schema(dataset):
    from tests.docs.schema_check import assert_conforms

    caps = sorted(dataset.glob("samples/*/capture.json"))
    assert len(caps) == N
    for p in caps:
        assert_conforms(json.loads(p.read_text()), "capture")


def test_camera_info_matches_capture_json(dataset):
    sdir = dataset / "samples" / "000000"
    cap = json.loads((sdir / "capture.json").read_text())
    for side in ("left", "right"):
        info = yaml.safe_load((sdir / f"{side}_camera_info.yaml").read_text())
        c = cap["cameras"][side]
        assert (info["image_width"], info["image_height"]) == (c["width"], c["height"])
        K = np.array(info["camera_matrix"]["data"]).reshape(3, 3)
        assert np.array_equal(K, np.array(c["K"]))


def test_replay_rig_plays_the_set_back(dataset):
    rig = ReplayRig(dataset)
    assert len(rig) == N
    for i in range(N):
        f = rig.capture()["left"]
        img = cv2.cvtColor(_png(dataset / "samples" / f"{i:06d}" / "left.png"), cv2.COLOR_BGR2RGB)
        assert np.array_equal(f.image, img)


def test_perceive_runs_on_every_sample_and_the_set_still_verifies(dataset, tmp_path):
    d = tmp_path / "p"
    shutil.copytree(dataset, d)
    assert main(["perceive", str(d)]) == 0
    for sdir in (d / "samples").iterdir():
        doc = json.loads((sdir / "perception.json").read_text())
        assert doc["schema"] == "chameleon.perception/1"
    assert main(["dataset", "--verify", str(d)]) == 0


def test_samples_vary_and_span_scenes_and_modes(dataset):
    docs = [json.loads(p.read_text()) for p in sorted(dataset.glob("samples/*/sample.json"))]
    assert [d["scene"] for d in docs] == ["flat", "flat", "sand", "sand"]  # variants of 2
    assert {d["view"]["mode"] for d in docs} == {"tracking", "search"}
    assert len({tuple(d["view"]["target_position_m"]) for d in docs}) == N
    assert docs[0]["variant"] == docs[1]["variant"] != docs[2]["variant"]


@pytest.mark.slow
def test_workers_and_ray_make_the_serial_set_byte_for_byte(
    dataset, small_config, tmp_path, monkeypatch
):
    serial = _all_files(dataset)
    out = tmp_path / "w2"
    assert main([*_args(small_config), "--workers", "2", "--out", str(out)]) == 0
    assert _all_files(out) == serial

    ray = pytest.importorskip("ray")
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # loopback only
    monkeypatch.setenv("HOME", str(tmp_path))  # Ray writes $HOME/.ray
    ray_tmp = tmp_path / "ray"
    ray_tmp.mkdir()
    # Ray's session files live under tmp_path; its Unix sockets need a path under 108
    # bytes, so Ray is given a short link to that folder
    link = Path(tempfile.mkdtemp(prefix="r", dir="/tmp")) / "t"
    link.symlink_to(ray_tmp)
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        _temp_dir=str(link),
        runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}},
        log_to_driver=False,
    )
    try:
        out = tmp_path / "ray_set"
        args = [*_args(small_config), "--executor", "ray", "--workers", "2"]
        assert main([*args, "--out", str(out)]) == 0
    finally:
        ray.shutdown()
        link.unlink()
        link.parent.rmdir()
    assert _all_files(out) == serial


def test_kill_9_then_the_same_command_finishes_the_set(dataset, small_config, tmp_path):
    """A real SIGKILL mid-run: no partial sample is visible, and rerunning the command
    finishes the set with exactly the samples a clean run makes."""
    out = tmp_path / "killed"
    count = 8
    cmd = [
        sys.executable,
        "-c",
        "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))",
        *_args(small_config, count),
        "--mcap",
        "--out",
        str(out),
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(out.glob("samples/*/sample.json"))) >= 2:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "incomplete"
    assert main(["dataset", "--verify", str(out)]) == 1
    for sdir in (out / "samples").iterdir():  # whole samples only, or hidden temporaries
        if not sdir.name.startswith("."):
            names = set(json.loads((sdir / "sample.json").read_text())["files"])
            assert names | {"sample.json"} == {p.name for p in sdir.iterdir()}

    assert main([*_args(small_config, count), "--mcap", "--out", str(out)]) == 0
    assert main(["dataset", "--verify", str(out)]) == 0
    assert sorted(p.name for p in (out / "samples").iterdir()) == [f"{i:06d}" for i in range(8)]
    for name in ("000000-000001", "000002-000003", "000004-000005", "000006-000007"):
        _check_sequence_mcap(out, name)
    done = _all_files(out)
    for rel, data in _all_files(dataset).items():
        if rel.startswith("samples/"):
            assert done[rel] == data, rel


def test_another_config_is_refused_unless_forced(dataset, small_config, tmp_path, capsys):
    out = tmp_path / "cfg"
    shutil.copytree(dataset, out)
    before = _all_files(out)
    assert main([*_args(small_config), "--seed", "6", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "another config" in err and "seed" in err and "--force" in err
    assert _all_files(out) == before
    assert main([*_args(small_config), "--count", "2", "--out", str(out)]) == 2
    assert "more than --count 2" in capsys.readouterr().err
    assert main([*_args(small_config, 1), "--seed", "6", "--force", "--out", str(out)]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert man["job"]["seed"] == 6 and len(list(out.glob("samples/*"))) == 1


def test_verify_reports_what_is_wrong(dataset, tmp_path, capsys):
    out = tmp_path / "bad"
    shutil.copytree(dataset, out)
    png = out / "samples" / "000001" / "right.png"
    data = bytearray(png.read_bytes())
    data[len(data) // 2] ^= 0xFF
    png.write_bytes(bytes(data))
    (out / "samples" / "000002" / "left_depth.png").unlink()
    assert main(["dataset", "--verify", str(out)]) == 1
    err = capsys.readouterr().err
    assert "samples/000001/right.png: checksum differs" in err
    assert "samples/000002/left_depth.png: missing" in err
    assert "2 problem(s)" in err


def _mcap_messages(path: Path) -> list[tuple[str, str, int, object]]:
    """(topic, schema name, log time ns, decoded message) of an MCAP file, read with the
    `mcap` library and its ROS 2 decoder (not rosbags, which wrote it)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [
            (ch.topic, schema.name, msg.log_time, ros)
            for schema, ch, msg, ros in reader.iter_decoded_messages()
        ]


def _check_sequence_mcap(out: Path, name: str) -> None:
    """Sequence `name` ("<first>-<last>") of the set at `out` against its samples: topics
    and counts, each sample's images (pixels), CameraInfo (K and size as in its
    camera_info YAML) and stamps (sample k of the sequence at k s plus its frames' offset
    from its earliest frame), and the manifest's checksums of its files."""
    from collections import Counter

    first, last = (int(v) for v in name.split("-"))
    n = last - first + 1
    msgs = _mcap_messages(out / "mcap" / name / f"{name}.mcap")
    counts = Counter(t for t, *_ in msgs)
    assert counts == {
        "/tf_static": 1,
        "/tf": 2 * n,
        "/joint_states": n,
        **{f"/{s}/image/compressed": n for s in ("left", "right")},
        **{f"/{s}/camera_info": n for s in ("left", "right")},
    }
    seen = Counter()
    for topic, schema, t_ns, m in msgs:
        if not topic.endswith(("image/compressed", "camera_info")):
            continue
        side = topic.split("/")[1]
        k = round(t_ns / 1e9)  # frames of a sample lie within milliseconds of each other
        sdir = out / "samples" / f"{first + k:06d}"
        cams = json.loads((sdir / "capture.json").read_text())["cameras"]
        stamps = {c: v.get("reported", {}).get("stamp_s", v["stamp_s"]) for c, v in cams.items()}
        want_ns = round((k + stamps[side] - min(stamps.values())) * 1e9)
        assert abs(t_ns - want_ns) <= 1, (topic, t_ns, want_ns)
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t_ns
        assert m.header.frame_id == f"{side}_camera_optical"
        if schema == "sensor_msgs/msg/CompressedImage":
            assert m.format == "png"
            assert bytes(m.data) == (sdir / f"{side}.png").read_bytes()
            img = cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(img, _png(sdir / f"{side}.png"))
        else:
            info = yaml.safe_load((sdir / f"{side}_camera_info.yaml").read_text())
            assert (m.width, m.height) == (info["image_width"], info["image_height"])
            assert list(m.k) == info["camera_matrix"]["data"]
            assert list(m.d) == info["distortion_coefficients"]["data"]
        seen[k] += 1
    assert sorted(seen) == list(range(n)) and set(seen.values()) == {4}
    man = json.loads((out / "manifest.json").read_text())
    for f in (out / "mcap" / name).iterdir():
        rel = f"mcap/{name}/{f.name}"
        assert man["files"][rel] == hashlib.sha256(f.read_bytes()).hexdigest(), rel


def test_mcap_per_sequence_reads_back_with_the_mcap_library(small_config, tmp_path):
    out = tmp_path / "m"

    def args(count):
        return [*_args(small_config, count), "--realism", "realistic", "--out", str(out)]

    assert main([*args(5), "--mcap"]) == 0
    names = sorted(p.name for p in (out / "mcap").iterdir())
    # small_config: two samples a scene variant, so a sequence of two (the last of one)
    assert names == ["000000-000001", "000002-000003", "000004-000004"]
    for name in names:
        _check_sequence_mcap(out, name)
    assert main(["dataset", "--verify", str(out)]) == 0
    # two workers write the sequences as they finish their variants: the same files
    other = tmp_path / "m2"
    two = [*_args(small_config, 5), "--realism", "realistic", "--mcap", "--workers", "2"]
    assert main([*two, "--out", str(other)]) == 0
    mcaps = {k: v for k, v in _all_files(out).items() if k.startswith("mcap/")}
    assert mcaps and {k: v for k, v in _all_files(other).items() if k.startswith("mcap/")} == mcaps
    # a sequence cut short by a kill and the old last sequence of an extended set go; a
    # rerun without --mcap keeps the MCAP files and their checksums
    (out / "mcap" / ".tmp-dead0000" / "000004-000004").mkdir(parents=True)
    assert main([*args(6), "--mcap"]) == 0
    names = sorted(p.name for p in (out / "mcap").iterdir())
    assert names == ["000000-000001", "000002-000003", "000004-000005"]
    _check_sequence_mcap(out, "000004-000005")
    assert main(args(6)) == 0
    assert main(["dataset", "--verify", str(out)]) == 0
    (out / "mcap" / "stray.txt").write_text("x")
    assert main(["dataset", "--verify", str(out)]) == 1


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--count", "0"], ["--count", "0"]),
        (["--scene", "moon"], ["moon"]),
        (["--realism", "bogus"], ["--realism", "bogus"]),
        (["--workers", "0"], ["--workers"]),
        (["--address", "1.2.3.4:6379"], ["--executor ray"]),
    ],
)
def test_bad_input_writes_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "o"
    assert main(["dataset", *ARGS, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert not out.exists()


def test_bad_config_rig_and_out_are_refused(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[light]\nsun_elevation = [10, 20]\n")
    assert main(["dataset", *ARGS, "--config", str(cfg), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "light.sun_elevation" in err
    rig = tmp_path / "rig.toml"
    rig.write_text("[sensor]\ndistortion = [0.1, 0, 0, 0, 0]\n")
    assert main(["dataset", *ARGS, "--rig", str(rig), "--out", str(tmp_path / "d")]) == 2
    assert "distortion" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("keep me")
    assert main(["dataset", *ARGS, "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert f.read_text() == "keep me"
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["dataset", *ARGS, "--out", str(other)]) == 2
    assert "no dataset" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "mine"


@pytest.mark.slow
@pytest.mark.blender
def test_blender_set_has_instance_masks(tmp_path):
    pytest.importorskip("bpy")
    out = tmp_path / "b"
    args = ["dataset", *ARGS, "--scene", "sand", "--backend", "blender", "--preset", "draft"]
    cfg = tmp_path / "c.toml"
    cfg.write_text("[rig]\ntracking_fraction = 1.0\n[rig.tracking]\noffset = [0.0, 0.2]\n")
    args += ["--normals"]
    assert main([*args, "--count", "1", "--config", str(cfg), "--out", str(out)]) == 0
    sdir = out / "samples" / "000000"
    doc = json.loads((sdir / "sample.json").read_text())
    ids = _png(sdir / "left_instances.png")
    mask = _png(sdir / "left_mask.png") > 0
    assert mask.any() and np.array_equal(ids == 1, mask)
    assert np.array_equal(ids == 0, _png(sdir / "left_depth.png") == 0)
    seen = {e["category"] for e in doc["legend"] if (ids == e["id"]).any()}
    assert {"target", "terrain"} <= seen
    # Cycles' normals: unit where a surface is seen (but a few edge pixels), none on the sky
    n = png16_to_normals(_png(sdir / "left_normals.png"), bgr=True)
    have = ~np.isnan(n[..., 0])
    assert not have[ids == 0].any() and have[ids > 0].mean() > 0.99
    assert np.allclose(np.linalg.norm(n[have], axis=-1), 1.0, atol=1e-3)
    # the target's 3-D box, through cv2.projectPoints, holds its mask
    cam = json.loads((sdir / "capture.json").read_text())["cameras"]["left"]
    box = np.array(next(o for o in doc["objects"] if o["id"] == 1)["box"]["corners_world_m"])
    T = np.linalg.inv(np.array(cam["T_world_cam"]))
    uv, _ = cv2.projectPoints(box, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], np.array(cam["K"]), None)
    hull = cv2.convexHull(uv.reshape(-1, 2).astype(np.float32))
    v, u = np.nonzero(mask)
    inside = [
        cv2.pointPolygonTest(hull, (float(a), float(b)), True) for a, b in zip(u, v, strict=True)
    ]
    assert min(inside) > -1.0
    assert main(["dataset", "--verify", str(out)]) == 0
