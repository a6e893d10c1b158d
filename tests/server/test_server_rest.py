"""REST against a real uvicorn server on loopback."""
import asyncio
import os
import signal
import subprocess
import time

import httpx
import numpy as np
import pytest

from shared.cloud.asset import BillboardCloud
from shared.cloud.params import CLOUD_CHAIN, COARSE_BUDGET, COARSE_LEVEL
from shared.wire.instances import decode_instances
from shared.world.spec import load_world


def species(server):
    return httpx.get(server.url + "/api/worlds/mixed-300/species").json()


def test_worlds_and_specs(server):
    worlds = httpx.get(server.url + "/api/worlds").json()
    names = {w["name"] for w in worlds}
    assert {"mixed-300", "forest-1000", "small-forest-300", "endless"} <= names
    w = load_world("mixed-300")
    spec = httpx.get(server.url + f"/api/worlds/{w.id}").json()
    assert spec["id"] == w.id and spec["seed"] == w.seed
    assert [s["name"] for s in species(server)] == list(w.species_names)
    for s in species(server):  # the cloud LOD chain, finest first; far tiles merge its coarse level
        assert len(s["chain"]) == len(CLOUD_CHAIN) and s["chain"][0] == s["cloud"]
        assert s["chain"][COARSE_LEVEL] == s["coarse"]


def test_instance_tile_matches_local_generation(server):
    w = load_world("mixed-300")
    r = httpx.get(server.url + "/api/worlds/mixed-300/tiles/0/1/-2")
    assert r.status_code == 200
    plants = decode_instances(w, 1, -2, r.content)
    from shared.world.placement import plants_in_tile
    local = plants_in_tile(w, 1, -2)
    assert len(plants) == len(local) > 0
    assert np.allclose(plants.positions, local.positions, atol=0.05)


def test_asset_etag_304_and_views(server):
    aid = species(server)[0]["coarse"]
    r = httpx.get(server.url + f"/api/assets/{aid}", timeout=120)
    assert r.status_code == 200 and r.headers["etag"] == f'"{aid}"' and "immutable" in r.headers["cache-control"]
    cloud = BillboardCloud.from_bytes(r.content)
    assert cloud.n_billboards > 0
    assert cloud.id == aid, "a served cloud has one id: its own is the asset id it is served by"
    assert cloud.meta["params"]["n_billboards"] == COARSE_BUDGET  # the recipe carries the full parameters
    r2 = httpx.get(server.url + f"/api/assets/{aid}", headers={"If-None-Match": f'"{aid}"'})
    assert r2.status_code == 304 and not r2.content
    png = httpx.get(server.url + f"/api/assets/{aid}/atlas.png?layer=normal")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    glb = httpx.get(server.url + f"/api/assets/{aid}/cloud.glb")
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"


@pytest.mark.parametrize("path,status", [
    ("/api/assets/zzzz", 400),
    ("/api/assets/" + "0" * 32, 404),
    ("/api/assets/..%2f..%2fetc%2fpasswd", 404),
    ("/api/worlds/atlantis", 404),
    ("/api/worlds/mixed-300/tiles/0/999/0", 404),
    ("/api/worlds/mixed-300/tiles/99/0/0", 400),
    ("/api/worlds/mixed-300/tiles/1/0/0", 400),
    ("/api/worlds/mixed-300/tiles/a/0/0", 400),
    ("/api/worlds/mixed-300/tiles/0/99999999999999999999/0", 400),
    ("/api/worlds/mixed-300/tiles/0/0/0/sideways", 400),
    ("/api/assets/" + "0" * 32 + "/atlas.png?layer=x", 400),
])
def test_bad_requests_get_json_4xx(server, path, status):
    r = httpx.get(server.url + path)
    assert r.status_code == status, r.text
    if r.headers.get("content-type", "").startswith("application/json"):
        assert "detail" in r.json()


def test_single_flight_under_50_concurrent_requests(server):
    aid = species(server)[3]["coarse"]
    before = server.health()["bakes"]

    async def main():
        async with httpx.AsyncClient(timeout=180) as c:
            return await asyncio.gather(*(c.get(server.url + f"/api/assets/{aid}") for _ in range(50)))

    res = asyncio.run(main())
    assert all(r.status_code == 200 for r in res)
    assert len({r.content for r in res}) == 1
    assert server.health()["bakes"] - before == 1


def test_truncated_cache_file_is_rebaked(server):
    aid = species(server)[4]["coarse"]
    good = httpx.get(server.url + f"/api/assets/{aid}", timeout=120).content
    path = os.path.join(server.cache_dir, aid[:2], aid)
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)
    again = httpx.get(server.url + f"/api/assets/{aid}", timeout=120)
    assert again.status_code == 200 and again.content == good
    assert os.path.getsize(path) > len(good)


def test_killed_worker_leaves_nothing_served(server):
    aid = species(server)[1]["cloud"]  # a full cloud: a few seconds of baking

    async def request():
        async with httpx.AsyncClient(timeout=120) as c:
            return await c.get(server.url + f"/api/assets/{aid}")

    async def main():
        task = asyncio.create_task(request())
        deadline = time.time() + 30
        killed = []
        while time.time() < deadline and not killed:
            await asyncio.sleep(0.3)
            out = subprocess.run(["pgrep", "-P", str(server.proc.pid)], capture_output=True, text=True).stdout
            for pid in out.split():
                if "multiprocessing" in open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="ignore"):
                    await asyncio.sleep(0.2)  # the bake is queued or running in the worker
                    os.kill(int(pid), signal.SIGKILL)
                    killed.append(pid)
        return await task, killed

    r, killed = asyncio.run(main())
    assert killed, "no worker process found to kill"
    assert r.status_code == 503 and r.json()["error"] == "bake_failed"
    assert not os.path.exists(os.path.join(server.cache_dir, aid[:2], aid))
    ok = httpx.get(server.url + f"/api/assets/{aid}", timeout=180)
    assert ok.status_code == 200 and BillboardCloud.from_bytes(ok.content).n_billboards > 0


def test_instance_tiles_are_served_from_memory_the_second_time():
    from server.bakery import Bakery
    from server.cache import AssetCache
    from server.forest import Forest
    from shared.world.tiles import TileKey
    import tempfile
    w = load_world("mixed-300")
    f = Forest(w, AssetCache(tempfile.mkdtemp()), Bakery(1))
    f.instance_cache_bytes = 200_000  # about two tiles

    async def run():
        a = await f.instances(w, TileKey(0, 0, 0))
        body = await f.instance_body(w, TileKey(0, 0, 0))
        b = await f.instances(w, TileKey(0, 0, 0))
        again = await f.instance_body(w, TileKey(0, 0, 0))
        for x in range(1, 5):
            await f.instances(w, TileKey(0, x, 0))
        return a, b, body, again

    a, b, body, again = asyncio.run(run())
    # the memory holds the tile's frame body (shared by every send; the same object: no second
    # encoding), the payload its tail
    assert a == b and body is again and body.endswith(a)
    assert f._instances_bytes <= 200_000 and (w.id, 0, 0) not in f._instances


def test_compact_wire_far_tiles_are_plant_lists_and_horizon_atlases_webp(server):
    """The default wire: a far tile is its plant list (the client merges it with the coarse
    clouds it holds), a horizon tile's atlases are WebP with 1-bit coverage."""
    import json

    from shared.wire import npzio
    from shared.world.far_tile import decode_far_plants
    coarse = [s["coarse"] for s in species(server)]
    r = httpx.get(server.url + "/api/worlds/mixed-300/tiles/1/0/0/far", timeout=120)
    assert r.status_code == 200
    header, pos, *_ = decode_far_plants(r.content)
    assert header["layers"] == coarse and len(pos) == header["n_plants"] > 0
    assert len(r.content) < 12 * len(pos) + 2000
    h = httpx.get(server.url + "/api/worlds/mixed-300/tiles/2/0/0/horizon", timeout=180)
    assert h.status_code == 200
    entries = json.loads(bytes(npzio.loads(h.content)["header"]).decode())["atlases"]
    assert {e["codec"] for e in entries.values()} == {"webp"} and set(entries) == {"color", "normal", "visibility"}
    assert BillboardCloud.from_bytes(h.content).n_billboards > 0


def test_exact_wire_recipes_differ_and_bad_modes_are_refused():
    from server import recipes
    from server.bakery import Bakery
    from server.cache import AssetCache
    from server.forest import Forest
    from shared.world.tiles import TileKey
    import tempfile
    w = load_world("mixed-300")
    forests = {m: Forest(w, AssetCache(tempfile.mkdtemp()), Bakery(1), wire=m) for m in recipes.WIRE_MODES}
    far = {m: f._tile_recipe(w, TileKey(1, 0, 0), "far") for m, f in forests.items()}
    assert far["compact"]["format"] == "plants" and far["exact"]["format"] == "merged"
    assert forests["exact"].species(w)[0].cloud != forests["compact"].species(w)[0].cloud
    assert recipes.asset_id(far["exact"]) != recipes.asset_id(far["compact"])
    with pytest.raises(ValueError, match="wire 'webp'"):
        Forest(w, AssetCache(tempfile.mkdtemp()), Bakery(1), wire="webp")
    assert forests["exact"].species(w)[0].model != forests["compact"].species(w)[0].model


def test_models_compact_on_the_default_wire_and_exact_as_before():
    """The exact wire's model is the generated model's file byte for byte; the compact one
    is its quantised form, and a cloud's recipe names the exact model whatever the wire."""
    from server import jobs, recipes
    from shared.plant.generator import generate
    from shared.plant.model import PlantModel
    exact, compact = (recipes.model_recipe("fern", wire=m) for m in ("exact", "compact"))
    assert "format" not in exact and compact["format"] == "compact"
    for wire in recipes.WIRE_MODES:
        assert recipes.cloud_recipe("fern", recipes.CLOUD_PARAMS, wire=wire)["model"] == exact
    model = generate("fern", seed=0, detail=recipes.MODEL_DETAIL)
    assert jobs.run(exact) == model.to_bytes()
    data = jobs.run(compact)
    assert len(data) < 0.8 * len(model.to_bytes())
    back = PlantModel.from_bytes(data)
    np.testing.assert_array_equal(back.triangles, model.triangles)
    assert np.abs(back.positions - model.positions).max() < 1e-3
