"""`chameleon record --rig-config`: a hardware rig recorded through its real drivers (Pelco-D
bytes on a pty, JPEG frames over HTTP from `synth.emulators.rig.EmulatedRig`), into the
capture layout the replay rig reads and a ROS 2 MCAP file an independent reader decodes."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from cli.main import main


@pytest.mark.slow
def test_record_a_hardware_rig_through_its_drivers(tmp_path, capsys):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from synth.emulators.rig import EmulatedRig
    from synth.replay import ReplayRig

    out = tmp_path / "rec"
    with EmulatedRig(tmp_path / "emu", fps=5) as emu:
        rc = main(["record", "--rig-config", str(tmp_path / "emu" / "rig.toml"),
                   "--captures", "3", "--interval-s", "0.2", "--tilt-deg", "-5",
                   "--out", str(out)])  # fmt: skip
        true_tilt = math.degrees(emu.head_axes.joints_at(time.monotonic()).left_tilt_rad)
    assert rc == 0, capsys.readouterr().err
    index = json.loads((out / "recording.json").read_text())
    assert len(index["captures"]) == 3
    # the emulated head was commanded -5 deg and holds it (Pelco-D counts 0.01 deg)
    assert abs(true_tilt + 5.0) <= 0.011
    replay = ReplayRig(out)
    for _ in range(3):
        frames = replay.capture()
        for side, f in frames.items():
            assert f.image.shape == (240, 320, 3) and f.image.std() > 2.0  # a rendered scene
            # the joints the drivers read back: the commanded tilt, to a count
            assert abs(math.degrees(f.joints.tilt_rad(side)) + 5.0) <= 0.011
            assert np.all(np.isfinite(f.intrinsics.K))
    topics: dict[str, int] = {}
    with open(out / "mcap" / "mcap.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, _msg in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
    images = [t for t in topics if t.endswith("compressed")]
    assert len(images) == 2 and all(topics[t] == 3 for t in images), topics
