"""examples/02_scripted_episode.py keeps working (it is the quickest doc of the sim + expert)."""

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "02_scripted_episode.py"


def test_example_runs_and_succeeds(capsys):
    spec = importlib.util.spec_from_file_location("example02", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    attrs = mod.main(seed=4)
    assert attrs["outcome"]["outcome"] in ("I", "II")
    assert "outcome" in capsys.readouterr().out


def test_render_cli_writes_gif_and_sheet(tmp_path):
    from PIL import Image

    from worker.demos import render_cli

    res = render_cli.main(["--seed", "4", "--out", str(tmp_path), "--size", "48"])
    gif = Image.open(res["video"])
    assert gif.n_frames > 50 and gif.size == (96, 48)  # two cameras side by side
    sheet = Image.open(res["sheet"])
    assert sheet.size[1] == 8 * 48
