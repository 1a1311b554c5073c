import pytest

from synth.scene import compile_scene, load_scene


@pytest.fixture(scope="session")
def sand_scene():
    return compile_scene(load_scene("sand"), seed=0)


@pytest.fixture(scope="session")
def flat_scene():
    return compile_scene(load_scene("flat"), seed=0)
