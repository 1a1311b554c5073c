"""The architecture's one-way imports, checked on the source and in fresh interpreters."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("hw", "synth", "perception", "control", "evaluation", "cli")
#: what each package may import from the project
ALLOWED = {
    "hw": set(),
    "perception": {"hw"},
    "control": {"hw", "perception"},
    "synth": {"hw"},
    "evaluation": {"hw", "synth", "perception", "control"},
    "cli": {"hw", "synth", "perception", "control", "evaluation", "cli"},
}


def _project_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for n in names:
            top = n.split(".")[0]
            if top in PACKAGES:
                found.add(top)
    return found


@pytest.mark.parametrize("pkg", [p for p in PACKAGES if p != "cli"])
def test_imports_go_one_way(pkg):
    for path in sorted((ROOT / pkg).rglob("*.py")):
        bad = _project_imports(path) - ALLOWED[pkg] - {pkg}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def _modules_after(stmt: str) -> set[str]:
    code = f"import sys; {stmt}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return set(out.stdout.split())


def test_import_hw_loads_no_drivers():
    mods = _modules_after("import hw, hw.interface, hw.kinematics, hw.spec")
    for heavy in ("bpy", "serial", "cv2", "pyrender", "OpenGL", "synth"):
        assert heavy not in mods, f"import hw loaded {heavy}"


def test_import_hw_protocols_and_drivers_load_no_io_library():
    # the codecs are pure; the drivers import pyserial only when a port opens
    mods = _modules_after(
        "import hw.protocols.pelco_d, hw.protocols.pelco_p, hw.protocols.visca, "
        "hw.protocols.visca_ip, hw.protocols.roboclaw, hw.protocols.calibration, hw.devices, "
        "hw.drivers.ptz_serial, hw.drivers.visca_ip, hw.drivers.base_roboclaw, hw.hardware_rig"
    )
    for heavy in ("serial", "cv2", "bpy", "pyrender", "synth"):
        assert heavy not in mods, f"importing hw's protocols and PTZ drivers loaded {heavy}"
    codecs = _modules_after(
        "import hw.protocols.pelco_d, hw.protocols.pelco_p, hw.protocols.visca, "
        "hw.protocols.visca_ip, hw.protocols.roboclaw, hw.protocols.calibration"
    )
    for io in ("socket", "select", "serial", "termios"):
        assert io not in codecs, f"the pure codecs of hw.protocols loaded {io}"


def test_import_synth_loads_no_renderer():
    mods = _modules_after("import synth, synth.sim_rig, synth.scene, synth.capture_io")
    for heavy in ("bpy", "pyrender", "OpenGL"):
        assert heavy not in mods, f"import synth loaded {heavy}"


def test_perception_and_control_load_nothing_of_synth():
    mods = _modules_after(
        "import perception, perception.pipeline, control.mission, control.aiming, "
        "control.search_planner"
    )
    loaded = sorted(m for m in mods if m == "synth" or m.startswith("synth."))
    assert not loaded, f"perception/control loaded {loaded}"


def test_hw_knows_no_ground_truth():
    import dataclasses

    import hw
    import hw.interface as hi

    for name in ("FrameTruth", "TargetTruth", "TruthRequest"):
        assert not hasattr(hi, name) and not hasattr(hw, name), name
    assert "truth" not in {f.name for f in dataclasses.fields(hi.Frame)}


# --- the rig code under test gets cannot reach the simulator or its truth ------------------

_LEAVES = (str, bytes, int, float, bool, complex, type(None), range, type)


def _reachable(root, hit, max_depth: int = 10) -> list[str]:
    """Paths of public attributes (and container items) from `root` to objects for which
    `hit(obj)` holds; does not descend into hits, arrays, classes or modules."""
    import types

    import numpy as np

    found, seen = [], set()
    stack = [(root, "rig", 0)]
    while stack:
        obj, path, depth = stack.pop()
        if id(obj) in seen or isinstance(obj, _LEAVES):
            continue
        seen.add(id(obj))
        if hit(obj):
            found.append(path)
            continue
        if depth >= max_depth or isinstance(obj, (np.ndarray, np.generic, types.ModuleType)):
            continue
        if isinstance(obj, dict):
            stack.extend((v, f"{path}[{k!r}]", depth + 1) for k, v in obj.items())
            continue
        if isinstance(obj, (list, tuple, set, frozenset)):
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(obj))
            continue
        for name in dir(obj):
            if name.startswith("_"):
                continue
            try:
                value = getattr(obj, name)
            except Exception:  # noqa: BLE001 - a property that cannot be read leads nowhere
                continue
            stack.append((value, f"{path}.{name}", depth + 1))
    return found


def _is_simulator(obj) -> bool:
    from synth.backend import Backend
    from synth.ground_truth import FrameTruth, TargetTruth, TruthStore
    from synth.sim_rig import SimRig

    return isinstance(obj, (SimRig, TruthStore, FrameTruth, TargetTruth, Backend))


def test_the_rig_view_exposes_no_path_to_the_simulator(tmp_path):
    from control.mission import Mission
    from hw.interface import RigWrapper, rig_view
    from synth.replay import Recorder
    from synth.sim_rig import SimRig

    sim = SimRig("flat", "320x240", seed=0)
    sim.capture()  # a frame taken, truth kept: there is truth to reach
    # the walk finds the simulator where a public path exists (so the check can fail) ...
    assert _reachable(RigWrapper(sim), _is_simulator) == ["rig.inner"]
    # ... and none from the view, nor from the mission built on it (as `chameleon mission`
    # builds it), nor from a view of a recorder that records the truth
    view = sim.rig_view()
    assert _reachable(view, _is_simulator) == []
    assert _reachable(Mission(view), _is_simulator) == []
    rec = Recorder(sim, tmp_path / "rec", truth=sim.truth)
    assert _reachable(rig_view(rec), _is_simulator) == []
    # what the view hands out carries no truth either
    frames = view.capture()
    assert _reachable(frames, _is_simulator) == []
    assert _reachable(view.readings(), _is_simulator) == []
    sim.close()


# --- no figure is computed in cli ----------------------------------------------------------
#
# The rule, precisely: a cli module (1) imports nothing from evaluation.figures (its
# functions compute figures; cli prints what evaluation computed), (2) calls none of the
# statistics and error geometry figures are made of (`FIGURE_CALLS`, however numpy, math
# or statistics is imported or aliased), and (3) defines no function named like a
# figure's helper (`FIGURE_NAMES`: _stats, _summary, _angle_deg, *_error ...). The
# benchmark commands (cli/bench_*.py) may take statistics of their own timings (a speed,
# not a figure scored against truth), and only those.

FIGURE_CALLS = {
    *(f"numpy.{f}" for f in ("percentile", "quantile", "median", "std", "var", "hypot")),
    *(f"numpy.{f}" for f in ("nanpercentile", "nanmedian", "arccos", "arctan2")),
    "numpy.linalg.norm",
    *(f"math.{f}" for f in ("hypot", "acos", "atan2", "dist")),
    *(f"statistics.{f}" for f in ("mean", "fmean", "median", "pstdev", "stdev", "quantiles")),
}
TIMING_CALLS = {c for c in FIGURE_CALLS if c.startswith("statistics.")}
FIGURE_NAMES = re.compile(
    r"^_?(stat|stats|summary|summarise|summarize|rms|angle_deg|\w+_error(_\w+)?)$"
)


def _dotted(node: ast.AST, names: dict[str, str]) -> str | None:
    """The dotted name a call's function resolves to through the module's imports."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name) or node.id not in names:
        return None
    return ".".join([names[node.id], *reversed(parts)])


def figure_computations(source: str, bench: bool = False) -> list[str]:
    """Where `source` (a cli module) computes a figure by the rule above, as
    'line N: what'; `bench` for a benchmark command (its timings' statistics allowed)."""
    tree = ast.parse(source)
    names: dict[str, str] = {}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("evaluation.figures"):
                    found.append(f"line {node.lineno}: imports {a.name}")
                # `import a.b` binds a; `import a.b as c` binds c to a.b
                bound = a.asname or a.name.split(".")[0]
                names[bound] = a.name if a.asname else bound
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full.startswith("evaluation.figures"):
                    found.append(f"line {node.lineno}: imports {full}")
                names[a.asname or a.name] = full
    allowed = TIMING_CALLS if bench else set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            name = _dotted(node.func, names)
            if name in FIGURE_CALLS - allowed:
                found.append(f"line {node.lineno}: calls {name}")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if FIGURE_NAMES.match(node.name):
                found.append(f"line {node.lineno}: defines {node.name}()")
    return sorted(set(found), key=lambda s: int(s.split()[1].rstrip(":")))


def test_no_cli_module_computes_a_figure():
    bad = {}
    for path in sorted((ROOT / "cli").glob("*.py")):
        hits = figure_computations(path.read_text(), bench=path.name.startswith("bench_"))
        if hits:
            bad[path.name] = hits
    assert not bad, (
        f"cli modules compute figures (move the computation into evaluation and print "
        f"what it returns): {bad}"
    )


@pytest.mark.parametrize(
    ("code", "hit"),
    [
        ("from evaluation.figures import stats\n", "imports evaluation.figures.stats"),
        ("from evaluation import figures\n", "imports evaluation.figures"),
        ("import evaluation.figures as f\n", "imports evaluation.figures"),
        ("import numpy as np\nx = np.percentile([1], 95)\n", "calls numpy.percentile"),
        ("import numpy\nx = numpy.linalg.norm([3, 4])\n", "calls numpy.linalg.norm"),
        ("from numpy.linalg import norm as n\nx = n([3, 4])\n", "calls numpy.linalg.norm"),
        ("import math as m\nx = m.hypot(3, 4)\n", "calls math.hypot"),
        ("from math import acos\nx = acos(1.0)\n", "calls math.acos"),
        ("import statistics\nx = statistics.median([1])\n", "calls statistics.median"),
        ("def _stats(v):\n    return v\n", "defines _stats()"),
        ("def bearing_error_deg(a, b):\n    return a - b\n", "defines bearing_error_deg()"),
        ("def _angle_deg(a, b):\n    return a - b\n", "defines _angle_deg()"),
    ],
)
def test_the_figure_rule_catches_a_deliberately_bad_module(tmp_path, code, hit):
    bad = tmp_path / "bad_cmd.py"
    bad.write_text('"""A cli module that computes a figure."""\n' + code)
    hits = figure_computations(bad.read_text())
    assert len(hits) == 1 and hits[0].endswith(hit), hits


def test_the_figure_rule_lets_printing_and_timing_be():
    ok = (
        "import math\nimport statistics\nimport numpy as np\n"
        "from evaluation.experiment import search_experiment\n"
        "def _print_summary(doc):\n    print(f\"{math.degrees(doc['x']):.2f}\", np.asarray([1]))\n"
    )
    assert figure_computations(ok) == []
    timing = "import statistics\nt = statistics.median([0.1, 0.2])\n"
    assert figure_computations(timing, bench=True) == []
    assert figure_computations(timing) == ["line 2: calls statistics.median"]
