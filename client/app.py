"""The thin client: stream + scene + renderer, driven by the caller's camera.

Used the same way by the window and the headless fly-through: ``update()``
once per frame (camera to the server, arrived tiles into the scene, a bounded
number of GPU uploads), then ``render()``.
"""
from __future__ import annotations

import time

import numpy as np

from shared.render.camera import Camera
from shared.cloud.asset import BillboardCloud
from shared.render.lighting import Light
from shared.plant.model import PlantModel
from shared.world.spec import WorldSpec

from .assets import AssetClient
from .renderer import ForestRenderer, RenderOptions
from .scene import Scene
from .stream import StreamClient


class ForestClient:
    def __init__(self, server_url: str, ctx, world: str | None = None, cache_dir=None,
                 memory_bytes: int = 512 << 20, upload_budget: int = 6 << 20):
        self.server_url = server_url.rstrip("/")
        ws_url = "ws" + self.server_url[4:] + "/ws" if self.server_url.startswith("http") else self.server_url
        self.ctx = ctx
        self.assets = AssetClient(self.server_url, cache_dir)
        self.stream = StreamClient(ws_url, world, have=self._have).start()
        self.renderer = ForestRenderer(ctx)
        self.scene: Scene | None = None
        self.memory_bytes = memory_bytes
        self.upload_budget = upload_budget
        self.welcome = None
        self.errors: list[dict] = []
        self.tileset_seq = 0
        self.camera_seq = 0
        self._last_cam = None

    def _have(self):
        return self.scene.have() if self.scene is not None else ()

    # ---- setup -------------------------------------------------------------------------
    def wait_ready(self, timeout: float = 300.0) -> None:
        deadline = time.time() + timeout
        while self.welcome is None:
            if time.time() > deadline:
                raise TimeoutError(f"no welcome from {self.server_url} within {timeout:.0f} s")
            self._drain(block=0.05)
        species = self.welcome["species"]
        models = [PlantModel.from_bytes(self.assets.get(s["model"])) for s in species]
        clouds = [BillboardCloud.from_bytes(self.assets.get(s["cloud"])) for s in species]
        coarse = [BillboardCloud.from_bytes(self.assets.get(s["coarse"])) for s in species]
        self.renderer.set_species(models, clouds, coarse)

    # ---- per frame ----------------------------------------------------------------------
    def update(self, camera: Camera, viewport, far: float = 3000.0) -> None:
        cam = (tuple(np.round(camera.position, 2)), tuple(np.round(camera.forward, 3)), camera.fov,
               tuple(viewport), far)
        if cam != self._last_cam:
            self._last_cam = cam
            self.camera_seq = self.stream.set_camera(camera.position, camera.forward, camera.fov, viewport, far)
        self._drain()
        self._upload()

    def _drain(self, block: float = 0.0) -> None:
        msgs = self.stream.poll()
        if not msgs and block:
            time.sleep(block)
            msgs = self.stream.poll()
        for m in msgs:
            t = m.get("type")
            if t == "welcome":
                self.welcome = m
                world = WorldSpec.from_dict(m["world"])
                if self.scene is None or self.scene.world.id != world.id:
                    self.scene = Scene(world, self.memory_bytes)
            elif t == "tileset" and self.scene is not None:
                self.scene.set_tileset(m["tiles"])
                self.tileset_seq = m["seq"]
            elif t == "tile" and self.scene is not None:
                level, x, z = m["key"]
                self.scene.add(level, x, z, m["kind"], m["lod"], m["data"])
            elif t == "error":
                self.errors.append(m)
        if self.scene is not None:
            evicted = self.scene.evict()
            for key in evicted:
                self.renderer.release(key[3], key)
                self.renderer.release("terrain", key[:3])
            self.stream.release(evicted)

    def _upload(self) -> None:
        """GPU uploads of arrived tiles, nearest first, within a byte budget per frame,
        so that a burst of tiles never makes one long frame."""
        if self.scene is None or self.renderer.far_pass is None:
            return
        budget = self.upload_budget
        for key, lod, dist in self.scene.wanted:
            if budget <= 0:
                break
            kind = key[3]
            if not self.renderer.has("terrain", key[:3]):
                budget -= self.renderer.upload("terrain", key[:3], (self.scene.world, *key[:3]))
            if kind in ("far", "horizon") and key in self.scene.tiles and not self.renderer.has(kind, key):
                budget -= self.renderer.upload(kind, key, self.scene.tiles[key].payload)

    def complete(self) -> bool:
        """Every tile of the current tile set (for the latest camera) is on hand and uploaded."""
        if self.scene is None or self.tileset_seq < self.camera_seq:
            return False
        for key, _, _ in self.scene.wanted:
            if key not in self.scene.tiles or not self.renderer.has("terrain", key[:3]):
                return False
            if key[3] in ("far", "horizon") and not self.renderer.has(key[3], key):
                return False
        return True

    def render(self, camera: Camera, light: Light, aspect: float, options: RenderOptions, focal_px: float):
        frame = self.scene.frame(camera.position, camera.projection(aspect) @ camera.view(), focal_px)
        stats = self.renderer.draw(frame, camera, light, aspect, options)
        stats.plants = frame.plants
        return stats

    def close(self) -> None:
        self.stream.stop()
        self.renderer.close()
        self.assets.close()
