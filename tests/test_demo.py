"""``course demo`` writes its plot, animations and summary, and the controllers balance."""

import json

import pytest
from PIL import Image

from course_lib.cli.demo import run_demo


@pytest.mark.slow
def test_demo_writes_plot_animations_and_summary(tmp_path):
    out = run_demo(tmp_path / "demo", seed=0)
    summary = json.loads((out / "summary.json").read_text())
    for name in ("cartpole", "upkie_like", "upkie_pybullet"):
        assert summary[name]["seconds_balanced"] == pytest.approx(10.0), summary[name]
        assert not summary[name]["fell"]
    assert Image.open(out / "balancing.png").size[0] > 800
    for gif in ("cartpole.gif", "upkie_like.gif"):
        with Image.open(out / gif) as image:
            assert image.n_frames >= 50
