import json

import numpy as np
from PIL import Image

from server.bake_cli import main
from shared.plant.model import PlantModel


def test_plant_command_writes_model_views_and_counts(tmp_path, capsys):
    assert main(["plant", "fern", "--out", str(tmp_path), "--size", "96", "--seed", "4"]) == 0
    out = capsys.readouterr().out
    assert "triangles" in out and "branches by level" in out
    m = PlantModel.load(tmp_path / "fern.npz")
    counts = json.loads((tmp_path / "fern_counts.json").read_text())
    assert counts["triangles"] == m.n_triangles and f"{m.n_triangles:,}" in out
    for view in ("front", "side", "top", "three_quarter"):
        img = np.asarray(Image.open(tmp_path / f"fern_{view}.png"))
        assert img.shape == (96, 96, 3)
        assert img.std() > 5, f"{view} view is blank"


def test_plant_command_imports_files_with_up_axis(tmp_path, ez_tree_dir, capsys):
    src = ez_tree_dir / "aspen_medium.obj"
    assert main(["plant", str(src), "--out", str(tmp_path), "--size", "64", "--up", "z", "--scale", "0.1"]) == 0
    m = PlantModel.load(tmp_path / "aspen_medium.npz")
    ext = np.ptp(m.positions, axis=0)
    assert ext[1] < ext.max(), "with --up z the tall Y axis of the file lies down"
    assert m.meta["scale"] == 0.1


def test_plant_command_errors_cleanly(tmp_path, capsys):
    assert main(["plant", "no-such-tree", "--out", str(tmp_path)]) == 2
    assert "neither a species preset" in capsys.readouterr().err
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not an obj file\n")
    assert main(["plant", str(bad), "--out", str(tmp_path)]) == 2
    assert "bad.obj" in capsys.readouterr().err


def test_cloud_command_names_the_option_and_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["cloud", "fern", "--billboards", "0", "--out", str(out)]) == 2
    assert "--billboards" in capsys.readouterr().err
    assert main(["cloud", "no-such-tree", "--out", str(out)]) == 2
    assert not out.exists()


def test_cloud_command_writes_a_labelled_preview(tmp_path, capsys):
    assert main(["cloud", "fern", "--detail", "0.3", "--billboards", "4", "--views", "2", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "IoU" in text and "floor" in text
    preview = np.asarray(Image.open(tmp_path / "fern_preview.png"))
    assert preview.shape[1] == 3 * 256 and preview.shape[0] == 3 * (256 + 18)
    assert json.loads((tmp_path / "fern_metrics.json").read_text())["metrics"]["iou"] > 0


def test_cloud_command_says_which_plan_it_kept(tmp_path, capsys):
    assert main(["cloud", "hazel", "--detail", "0.3", "--billboards", "16", "--views", "0", "--out", str(tmp_path)]) == 0
    line = [l for l in capsys.readouterr().out.splitlines() if l.startswith("plan kept: ")]
    assert len(line) == 1 and "planner IoU" in line[0] and "slabs:axes_diagonals IoU" in line[0]
