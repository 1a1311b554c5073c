"""Rig configs: a good one loads; bad ones are refused with file, key and fix; and
`chameleon hw check` against emulated heads, neck and base."""

import json
import math

import pytest

from cli.main import main
from hw.hardware_rig import RigConfigError, load_rig_config
from synth.emulators.base import RoboClawEmulator
from synth.emulators.ptz import SerialPtzEmulator, ViscaIpEmulator

GOOD = """
[rig]
poll_hz = 8
[buses.ptz]
port = "{ptz}"
baud = 9600
[heads.left]
bus = "ptz"
model = "pelco-d"
address = 1
[heads.right]
model = "visca-ip"
host = "127.0.0.1"
port = {vport}
[neck]
bus = "ptz"
model = "pelco-d"
address = 3
[lenses.right]
driver = "head"
[base]
port = "{base}"
watchdog_s = 0.3
"""


def write(tmp_path, text, **kw):
    f = tmp_path / "rig.toml"
    f.write_text(text.format(**{"ptz": "/dev/null", "vport": 52381, "base": "/dev/null", **kw}))
    return f


def test_good_config_loads(tmp_path):
    cfg = load_rig_config(write(tmp_path, GOOD))
    assert cfg.poll_hz == 8.0 and cfg.buses["ptz"].baud == 9600
    assert cfg.heads["left"].bus == "ptz" and cfg.heads["left"].calibration.address == 1
    assert cfg.heads["right"].host == "127.0.0.1" and cfg.heads["right"].port == 52381
    assert cfg.neck.calibration.address == 3 and cfg.neck.name == "neck"
    assert cfg.lenses == {"left": {"driver": "head"}, "right": {"driver": "head"}}
    assert cfg.base["port"] == "/dev/null"


@pytest.mark.parametrize(
    "edit, match",
    [
        (
            (
                'bus = "ptz"\nmodel = "pelco-d"\naddress = 1',
                'bus = "rs485"\nmodel = "pelco-d"\naddress = 1',
            ),
            r"heads.left.bus\] names bus 'rs485', which has no \[buses.rs485\]",
        ),
        (('host = "127.0.0.1"', 'bus = "ptz"'), r"heads.right\] a visca-ip head needs host"),
        (("address = 3", "address = 300"), r"rig.toml: neck.address 300 is out of range"),
        (("poll_hz = 8", "poll_hz = 0"), r"rig.poll_hz\] must be a rate"),
        (("[lenses.right]", "[lenses.middle]"), r"unknown lens 'middle'"),
        (("watchdog_s = 0.3", "watchdog_s = -1"), r"base.watchdog_s must be > 0"),
        (("[heads.left]", "[heads.centre]\n[heads.left]"), r"unknown head\(s\) \['centre'\]"),
        (('port = "{ptz}"\nbaud = 9600', 'port = "{ptz}"\nbaud = 1234'), r"buses.ptz.baud\] 1234"),
        (("[rig]", "[rigg]"), r"unknown table\(s\) \['rigg'\]"),
    ],
)
def test_bad_configs_name_file_and_key(tmp_path, edit, match):
    text = GOOD.replace(*edit)
    with pytest.raises(RigConfigError, match=match) as info:
        load_rig_config(write(tmp_path, text))
    assert "rig.toml" in str(info.value)


def test_missing_file_says_so(tmp_path):
    with pytest.raises(RigConfigError, match="no such file"):
        load_rig_config(tmp_path / "nope.toml")


@pytest.mark.slow
def test_hw_check_against_emulated_devices(tmp_path, capsys):
    with (
        SerialPtzEmulator("pelco-d", [1, 3], wire_baud=0) as ptz,
        ViscaIpEmulator(port=0) as vis,
        RoboClawEmulator(wire_baud=0) as base,
    ):
        f = write(tmp_path, GOOD, ptz=ptz.device, vport=vis.port, base=base.device)
        rc = main(["hw", "check", "--rig-config", str(f), "--json", "--move-base"])
        out = json.loads(capsys.readouterr().out)
        assert rc == 0, out
        by = {d["device"]: d for d in out["devices"]}
        assert set(by) == {"left_head", "right_head", "neck", "base"}
        assert all(d["ok"] for d in by.values())
        # 2 deg test moves, read back within two counts (Pelco 0.02 deg, VISCA 0.14 deg)
        assert abs(by["left_head"]["pan"]["moved_deg"] - 2.0) <= 0.05
        assert abs(by["right_head"]["tilt"]["moved_deg"] - 2.0) <= 2 / 14.4
        assert "tilt" not in by["neck"] and "zoom" not in by["neck"]
        assert by["base"]["forward_m"] > 0.005
        # the heads are back where they started
        assert ptz.heads[1].position("pan") == pytest.approx(0.0, abs=math.radians(0.01))

        # a silent head is reported by name, the others still checked; exit status 1
        ptz.faults.muted.add(3)
        rc = main(["hw", "check", "--rig-config", str(f), "--json"])
        out = json.loads(capsys.readouterr().out)
        by = {d["device"]: d for d in out["devices"]}
        assert rc == 1 and not out["ok"]
        assert not by["neck"]["ok"] and "DeviceTimeout" in by["neck"]["message"]
        assert by["left_head"]["ok"] and by["base"]["ok"]


def test_hw_check_bad_config_exits_2(tmp_path, capsys):
    f = write(tmp_path, GOOD.replace("address = 3", "address = 0"))
    assert main(["hw", "check", "--rig-config", str(f)]) == 2
    assert "neck.address 0" in capsys.readouterr().err
