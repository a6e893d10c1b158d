"""Pre-bake: ``server.prebake.prebake`` and ``cloudforest-server prebake`` fill the cache, resume, reject bad input.

One small bake (region -50,-50,0,0 at level 0 of mixed-300: the 5 species' model, cloud
and coarse cloud, plus the far and horizon asset of the single tile 0/-1/-1) is shared by
the module; tests that change a cache work on a copy of it.
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from server import recipes
from server.cache import AssetCache
from server.cli import main as cli_main
from server.prebake import prebake
from shared.cloud.asset import BillboardCloud
from shared.world.far_tile import decode_far_plants
from shared.world.tiles import TileKey
from shared.plant.model import PlantModel
from shared.cloud.params import HORIZON_LEVEL
from shared.world.spec import load_world

ROOT = Path(__file__).resolve().parents[2]
REGION = (-50.0, -50.0, 0.0, 0.0)   # exactly the base tile 0/-1/-1 (tiles are 50 m)
TILE = (0, -1, -1)


def expected_assets(world) -> dict[str, str]:
    """asset id -> kind, computed from the recipes (not from prebake's own plan)."""
    out, coarse, sliced = {}, [], []
    for rule in world.species:
        out[recipes.asset_id(recipes.model_recipe(rule.species))] = "model"
        for params in recipes.CHAIN_PARAMS:  # every level of the cloud LOD chain
            out[recipes.asset_id(recipes.cloud_recipe(rule.species, params))] = "cloud"
        cid = recipes.asset_id(recipes.cloud_recipe(rule.species, recipes.COARSE_PARAMS))
        out[cid] = "coarse"
        coarse.append(cid)
        # a horizon tile's slices are drawn from another level of the chain than far tiles merge
        sliced.append(recipes.asset_id(recipes.cloud_recipe(rule.species, recipes.CHAIN_PARAMS[HORIZON_LEVEL])))
    out[recipes.asset_id(recipes.far_recipe(world.to_dict(), TILE, coarse))] = "far"
    out[recipes.asset_id(recipes.horizon_recipe(world.to_dict(), TILE, sliced))] = "horizon"
    return out


def cache_files(root: Path) -> dict[str, tuple[int, str]]:
    """asset file name -> (size, content digest), temporary files included (there must be none).

    Not the mtime: reading an asset touches it on purpose (LRU recency)."""
    import hashlib
    return {p.name: (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in Path(root).glob("*/*") if p.is_file()}


def run_cli(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", "prebake", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def world():
    return load_world("mixed-300")


@pytest.fixture(scope="module")
def baked(tmp_path_factory, world):
    """The region baked once with the function API; (cache dir, summary, summary file)."""
    root = tmp_path_factory.mktemp("prebake") / "cache"
    summary_file = root.parent / "summary.json"
    summary = prebake(world, AssetCache(root), region=REGION, levels=(0,), workers=2, summary_path=summary_file)
    return root, summary, summary_file


@pytest.fixture
def cache_copy(baked, tmp_path):
    dst = tmp_path / "cache"
    shutil.copytree(baked[0], dst)
    return dst


def test_prebake_fills_the_cache_with_every_asset(baked, world):
    root, summary, summary_file = baked
    want = expected_assets(world)
    assert len(want) == (1 + len(recipes.CHAIN_PARAMS)) * len(world.species) + 2 == 27  # model + cloud chain
    assert summary["assets"] == len(want)
    assert summary["baked"] == len(want) and summary["skipped"] == 0 and summary["failed"] == 0
    assert summary["world"] == "mixed-300" and summary["world_id"] == world.id
    assert summary["region"] == list(REGION) and summary["levels"] == [0]
    files = cache_files(root)
    assert set(files) == set(want), "the cache holds exactly the planned assets, no temporary files"
    assert summary["cache_bytes"] == sum(size for size, _ in files.values())
    assert json.loads(summary_file.read_text()) == summary


def test_prebaked_assets_are_valid_payloads(baked, world):
    cache = AssetCache(baked[0])
    for aid, kind in expected_assets(world).items():
        data = cache.get(aid)  # verifies magic, length and SHA-256
        assert data is not None, f"{kind} {aid} is missing or corrupt"
        if kind == "model":
            assert PlantModel.from_bytes(data).n_triangles > 0
        elif kind in ("cloud", "coarse", "horizon"):
            assert BillboardCloud.from_bytes(data).n_billboards > 0
        else:  # a plant list (the default compact wire), each plant inside its tile
            header, pos, *_ = decode_far_plants(data)
            x0, z0, x1, z1 = TileKey(*TILE).bounds(world.tile_size)
            assert len(pos) == header["n_plants"] > 0
            assert np.all((pos[:, 0] >= x0) & (pos[:, 0] <= x1) & (pos[:, 2] >= z0) & (pos[:, 2] <= z1))
    assert cache.corrupt == 0


def test_second_cli_run_skips_everything(baked, world, tmp_path):
    """A second run bakes nothing (how long it takes is bench/, not a test: these machines are shared)."""
    root = baked[0]
    before = cache_files(root)
    summary_file = tmp_path / "again.json"
    r = run_cli("--world", "mixed-300", "--region=-50,-50,0,0", "--levels", "0", "--cache", str(root),
                "--summary", str(summary_file))
    assert r.returncode == 0, r.stderr
    summary = json.loads(summary_file.read_text())
    assert json.loads(r.stdout) == summary
    n = len(expected_assets(world))
    assert summary["assets"] == n and summary["baked"] == 0 and summary["skipped"] == n and summary["failed"] == 0
    assert cache_files(root) == before, "a resumed run must not rewrite cached files"


def test_run_resumes_after_a_partial_bake(cache_copy, world):
    want = expected_assets(world)
    horizon = next(aid for aid, kind in want.items() if kind == "horizon")
    (cache_copy / horizon[:2] / horizon).unlink()
    summary = prebake(world, AssetCache(cache_copy), region=REGION, levels=(0,), workers=1)
    assert summary["baked"] == 1 and summary["skipped"] == len(expected_assets(world)) - 1 and summary["failed"] == 0, summary
    assert set(cache_files(cache_copy)) == set(want)


def test_cli_prebake_of_a_two_tile_region_adds_only_the_new_tile(cache_copy, world, tmp_path):
    # -50..0 x -50..25 covers base tiles 0/-1/-1 and 0/-1/0: only the second one's far + horizon are new
    summary_file = tmp_path / "two.json"
    r = run_cli("--world", "mixed-300", "--region=-50,-50,0,25", "--levels", "0", "--cache", str(cache_copy),
                "--summary", str(summary_file), "--workers", "1")
    assert r.returncode == 0, r.stderr
    summary = json.loads(summary_file.read_text())
    n = len(expected_assets(world))
    assert summary["assets"] == n + 2 and summary["baked"] == 2 and summary["skipped"] == n, summary
    assert len(cache_files(cache_copy)) == n + 2


@pytest.mark.parametrize("region,message", [
    ("0,0,-50,-50", "empty or inverted"),
    ("-50,-50,-50,0", "empty or inverted"),
    ("nan,0,1,1", "finite"),
    ("1,2,3", "four numbers"),
    ("1,2,3,4,5", "four numbers"),
])
def test_bad_region_exits_2_with_a_clear_message(region, message, tmp_path, capsys):
    rc = cli_main(["prebake", "--world", "mixed-300", f"--region={region}", "--levels", "0",
                   "--cache", str(tmp_path / "c"), "--summary", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "error" in err and message in err and "region" in err, err
    assert not (tmp_path / "s.json").exists()
    assert not list((tmp_path / "c").glob("*/*")), "nothing is baked for a bad region"


@pytest.mark.parametrize("region", ["a,b,c,d", "-50,-50,inf,0"])
def test_unparsable_or_infinite_region_names_region(region, tmp_path, capsys):
    rc = cli_main(["prebake", "--world", "mixed-300", f"--region={region}", "--levels", "0",
                   "--cache", str(tmp_path / "c"), "--summary", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "region" in err, err


def test_bad_region_through_the_real_command_exits_2(tmp_path):
    r = run_cli("--world", "mixed-300", "--region=10,10,0,0", "--levels", "0", "--cache", str(tmp_path / "c"),
                "--summary", str(tmp_path / "s.json"))
    assert r.returncode == 2
    assert "cloudforest-server: error:" in r.stderr and "empty or inverted" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s.json").exists()


def test_region_with_negative_x0_as_a_separate_argument(tmp_path, capsys):
    # an inverted region: once argparse accepts the value, prebake rejects it before baking anything
    try:
        rc = cli_main(["prebake", "--world", "mixed-300", "--region", "-50,-50,-60,0", "--levels", "0",
                       "--cache", str(tmp_path / "c"), "--summary", str(tmp_path / "s.json")])
    except SystemExit as exit_:  # argparse's usage error
        rc = exit_.code
    err = capsys.readouterr().err
    assert rc == 2 and "empty or inverted" in err, err


def test_region_outside_a_bounded_world_is_rejected(cache_copy, tmp_path):
    r = run_cli("--world", "mixed-300", "--region=1000,1000,1050,1050", "--levels", "0",
                "--cache", str(cache_copy), "--summary", str(tmp_path / "s.json"), "--workers", "1")
    assert r.returncode == 2 and ("extent" in r.stderr or "outside" in r.stderr), (r.returncode, r.stderr[-500:])


def test_unbounded_world_needs_a_region(tmp_path, world):
    with pytest.raises(ValueError, match="unbounded world needs --region"):
        prebake(load_world("endless"), AssetCache(tmp_path / "c"), region=None, levels=(0,))
    r = run_cli("--world", "endless", "--levels", "0", "--cache", str(tmp_path / "c"),
                "--summary", str(tmp_path / "s.json"))
    assert r.returncode == 2 and "unbounded world needs --region" in r.stderr, r.stderr
    assert not (tmp_path / "s.json").exists()
    assert not list((tmp_path / "c").glob("*/*"))


def test_function_rejects_an_inverted_region_before_baking(tmp_path, world):
    with pytest.raises(ValueError, match="empty or inverted"):
        prebake(world, AssetCache(tmp_path / "c"), region=(0.0, 0.0, -1.0, 5.0), levels=(0,))
    assert not list((tmp_path / "c").glob("*/*"))


def test_unknown_world_exits_2(tmp_path, capsys):
    rc = cli_main(["prebake", "--world", "atlantis", "--region=0,0,1,1", "--levels", "0",
                   "--cache", str(tmp_path / "c"), "--summary", str(tmp_path / "s.json")])
    assert rc == 2 and "unknown world 'atlantis'" in capsys.readouterr().err


def test_corrupt_cached_file_is_baked_again(cache_copy, world):
    coarse = next(aid for aid, kind in expected_assets(world).items() if kind == "coarse")
    path = cache_copy / coarse[:2] / coarse
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)
    summary = prebake(world, AssetCache(cache_copy), region=REGION, levels=(0,), workers=1)
    assert summary["baked"] == 1 and summary["skipped"] == len(expected_assets(world)) - 1, summary
    assert AssetCache(cache_copy).get(coarse) is not None
