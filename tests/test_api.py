"""The public Python API: shellwave.run(scene, **sections) and the Run it returns."""

import numpy as np
import pytest

import shellwave
from shellwave.errors import InputError


def test_run_a_builtin_scene_with_section_overrides(shared_tmp):
    r = shellwave.run("telegraph-sphere", out=shared_tmp / "api", mesh={"size": 0.3},
                      time={"t_end": 0.3}, output={"every": 10})
    assert r.path == shared_tmp / "api" and (r.path / "summary.json").is_file()
    assert r.summary["steps"] == 30 and r.summary["scene"]["mesh"]["size"] == 0.3
    X, times, values = r.fields("c")
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.3]) and len(values) == 4
    c = r.last("c")
    assert c.shape == (len(X),) and np.isfinite(c).all()
    assert 0.0 < c.max() < 1.0   # the pulse (C0 = 1) has spread out by t = 0.3


def test_a_scene_object_and_its_overrides(shared_tmp):
    scene = shellwave.load_scene("telegraph-sphere", ["mesh.size=0.3", "time.t_end=0.1"])
    r = shellwave.run(scene, out=shared_tmp / "obj", time={"dt": 0.05})
    assert r.summary["steps"] == 2 and r.summary["scene"]["time"]["dt"] == 0.05


def test_bad_overrides_name_the_key():
    with pytest.raises(InputError, match="mesh.sise"):
        shellwave.run("telegraph-sphere", mesh={"sise": 0.3})
    with pytest.raises(InputError, match="mesh: pass a dict"):
        shellwave.run("telegraph-sphere", mesh=0.3)
