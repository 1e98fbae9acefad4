"""The examples run from the project root, as the README says, and write what they promise."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, f"examples/{script}", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_reconstruct_one(tmp_path):
    pytest.importorskip("matplotlib")
    out = _run("reconstruct_one.py", "--out", str(tmp_path))
    assert "closed and manifold: True" in out
    for suffix in (".obj", ".city.json", ".png"):
        assert (tmp_path / f"gable{suffix}").stat().st_size > 500
    assert json.loads((tmp_path / "gable.city.json").read_text())["CityObjects"]["gable"]["attributes"]["faces"] == 7


def test_complete_and_reconstruct(tmp_path):
    pytest.importorskip("matplotlib")
    out = _run("complete_and_reconstruct.py", "--out", str(tmp_path))
    before, after = [line for line in out.splitlines() if "completion:" in line and "volume error" in line]
    assert float(before.split("volume error ")[1].split("%")[0]) < -20  # the crop cost a wing
    assert abs(float(after.split("volume error ")[1].split("%")[0])) < 3
    for name in ("cropped_before.png", "cropped_after.png", "cropped_after.obj"):
        assert (tmp_path / name).stat().st_size > 500


def test_city_tile(tmp_path):
    pytest.importorskip("laspy")
    _run("city_tile.py", "--out", str(tmp_path))
    lines = (tmp_path / "tile.city.jsonl").read_text().splitlines()
    assert len(lines) == 4 and json.loads(lines[0])["type"] == "CityJSON"
    assert all(json.loads(line)["type"] == "CityJSONFeature" for line in lines[1:])


def test_batch_folder(tmp_path):
    data = ROOT.parent / "shared" / "data" / "city3d"
    if not data.is_dir():
        pytest.skip(f"real data folder {data} is absent (it lives beside the project, not in it)")
    out = _run("batch_folder.py", "--out", str(tmp_path), "--limit", "3")
    assert "buildings modelled" in out
    assert len((tmp_path / "summary.csv").read_text().splitlines()) == 4
