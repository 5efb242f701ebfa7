"""The README is the front door: short, the set-up and test commands, live links."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_is_at_most_200_lines():
    assert len(README.splitlines()) <= 200


def test_readme_states_the_set_up_and_test_commands():
    assert "pip install . && thrustalloc compare" in README
    assert 'pip install -e ".[test]" && python -m pytest' in README  # what .ci/run runs
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert 'pip install -e ".[test]" && python -m pytest' in ci


def test_readme_links_point_at_files_that_exist():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    local = [link for link in links if "://" not in link]
    assert len(local) >= 10
    missing = [link for link in local if not (ROOT / link).exists()]
    assert not missing


#: What the README's block draws, run as a user runs it: in a fresh interpreter (a
#: figure drawn inside the test run could pick up state earlier tests left behind).
_DRAW = """
import sys
import numpy as np
import thrustalloc as ta
from thrustalloc.allocators.saturation import policy_sweep
from thrustalloc.plots import plot_saturation, save_figure

config = ta.load_config("paper16")
C5 = ta.load_demands("paper-table1").wrenches[4]
records = policy_sweep(config, C5, np.linspace(0.5, 4.0, 71))
save_figure(plot_saturation(records, reach=1.0), sys.argv[1])
"""


@pytest.mark.slow
def test_readme_figure_is_what_its_block_draws(tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib (plot extra) is not installed")
    import subprocess
    import sys

    assert "![saturation policies on demand 5](docs/saturation.png)" in README
    block = re.search(
        r"```python\n(import numpy as np\nfrom thrustalloc.allocators.saturation.*?)```",
        README,
        re.S,
    )
    assert block is not None
    for line in block.group(1).splitlines()[1:]:  # the README's own lines are the ones run
        if line.startswith(("from ", "C5 ")):
            assert line in _DRAW, line
    assert "policy_sweep(config, C5, np.linspace(0.5, 4.0, 71))" in block.group(1)
    assert 'save_figure(plot_saturation(records, reach=1.0), "saturation.png")' in block.group(1)
    fresh = tmp_path / "saturation.png"
    subprocess.run([sys.executable, "-c", _DRAW, str(fresh)], check=True, timeout=600)
    # the tight bounding box may differ by a pixel between font builds: the best
    # alignment within 2 pixels, compared pixel by pixel (a sweep of 15 points instead
    # of 71 is RMS 4.5, a shorter range 31)
    expected = _rgb(ROOT / "docs" / "saturation.png")
    actual = _rgb(fresh)
    rms = min(_shifted_rms(expected, actual, dy, dx) for dy in range(-2, 3) for dx in range(-2, 3))
    assert rms < 3.0, (
        f"docs/saturation.png differs from what the README's block draws: RMS {rms:.1f}"
    )


def _shifted_rms(a, b, dy: int, dx: int) -> float:
    from matplotlib.testing.compare import calculate_rms

    b = b[max(dy, 0) :, max(dx, 0) :]
    a = a[max(-dy, 0) :, max(-dx, 0) :]
    h, w = min(a.shape[0], b.shape[0]), min(a.shape[1], b.shape[1])
    return float(calculate_rms(a[:h, :w], b[:h, :w]))


def _rgb(path: Path):
    import numpy as np
    from matplotlib.image import imread

    image = imread(path)[..., :3]
    return (image * 255).round().astype(np.int16)
