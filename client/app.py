"""The thin client: stream + scene + renderer, driven by the caller's camera.

Used the same way by the window and the headless fly-through: ``update()``
once per frame (camera to the server, arrived tiles into the scene, a bounded
number of GPU uploads), then ``render()``.
"""
from __future__ import annotations

import time

from shared.render.camera import Camera
from shared.cloud.asset import BillboardCloud
from shared.render.lighting import Light
from shared.plant.model import PlantModel
from shared.wire.messages import CameraView, TileRef
from shared.world.spec import WorldSpec
from shared.world.tiles import LodConfig

from .assets import AssetClient
from .decode import TileDecoder
from .renderer import ForestRenderer, RenderOptions
from .retry import RetryPolicy
from .scene import Scene
from .stream import StreamClient

# what a surface bake counts against the per-frame upload budget: about its textures' bytes
SURFACE_BAKE_BYTES = 1 << 20


class ForestClient:
    """Stream, scene and renderer for one server: the whole client behind two calls a frame.

    ``ctx`` is the caller's moderngl context (a window's or a standalone EGL one);
    ``memory_bytes`` bounds the decoded tiles on hand, ``upload_budget`` the GPU bytes
    uploaded per frame; ``surfaces`` bakes canopy surfaces for the tiles the camera looks down
    on (draw them with ``RenderOptions(surfaces=True)``).
    """

    def __init__(self, server_url: str, ctx, world: str | None = None, cache_dir=None,
                 memory_bytes: int = 512 << 20, upload_budget: int = 6 << 20, surfaces: bool = False):
        self.server_url = server_url.rstrip("/")
        ws_url = "ws" + self.server_url[4:] + "/ws" if self.server_url.startswith("http") else self.server_url
        self.ctx = ctx
        self.assets = AssetClient(self.server_url, cache_dir)
        self.renderer = ForestRenderer(ctx)
        self.scene: Scene | None = None
        self.memory_bytes = memory_bytes
        self.upload_budget = upload_budget
        self.surfaces = bool(surfaces)
        self.welcome = None
        self.errors: list[dict] = []
        self.tileset_seq = 0
        self.camera_seq = 0
        self._last_cam = None
        self.decoder = TileDecoder()
        self.retry = RetryPolicy()
        self._decode_errors_seen = 0
        self._backlog: list[tuple[TileRef, int, bytes]] = []  # tiles that came before the species
        self._decoder_world = None
        # last: the stream thread's first hello reads self.scene (through _have)
        self.stream = StreamClient(ws_url, world, have=self._have).start()

    def _have(self):
        return self.scene.have() if self.scene is not None else ()

    @property
    def tile_bytes(self) -> dict:
        """Payload bytes received per tile kind (instances, far, horizon)."""
        return dict(self.decoder.bytes_by_kind)

    # ---- setup -------------------------------------------------------------------------
    def wait_ready(self, timeout: float = 300.0) -> None:
        """Wait for the welcome, then fetch and upload every species' model and clouds."""
        deadline = time.time() + timeout
        while self.welcome is None:
            if time.time() > deadline:
                raise TimeoutError(f"no welcome from {self.server_url} within {timeout:.0f} s")
            self._drain(block=0.05)
            fatal = [e for e in self.errors if e.get("code") in ("unknown_world", "bad_version")]
            if fatal:  # the server said no: waiting out the timeout would change nothing
                raise RuntimeError(f"{self.server_url}: {fatal[0].get('message', fatal[0]['code'])}")
        species = self.welcome["species"]
        models = [PlantModel.from_bytes(self.assets.get(s["model"])) for s in species]
        chains = [[BillboardCloud.from_bytes(self.assets.get(i)) for i in self._chain(s)] for s in species]
        coarse = [chain[self._chain(s).index(s["coarse"])] for s, chain in zip(species, chains)]
        level = min(self.scene.lod.surface_level, len(chains[0]) - 1) if chains else 0
        # Canopy surfaces are opt-in: without them no tile is merged for one, and no texture
        # array of the surface level is made.
        surface = [chain[level] for chain in chains] if self.surfaces else None
        self.renderer.set_species(models, chains, coarse, surface)
        # far tiles arrive as plant lists merged with these coarse clouds, off the render thread,
        # and with surfaces every tile's plants are merged with the surface level's for its own
        self.decoder.configure(self.scene.world, self.scene.heights, coarse, surface)
        self._decoder_world = self.scene.world.id

    @staticmethod
    def _chain(species: dict) -> list[str]:
        """A species' cloud LOD chain (an older server names only the full and the coarse cloud)."""
        return list(species.get("chain") or [species["cloud"], species["coarse"]])

    # ---- per frame ----------------------------------------------------------------------
    def update(self, camera: Camera, viewport, far: float = 3000.0) -> None:
        """Send the camera when it moved, take in arrived tiles, upload some to the GPU."""
        view = CameraView(camera.position, camera.forward, camera.fov, tuple(int(v) for v in viewport), far)
        if not view.same_as(self._last_cam):
            self._last_cam = view
            self.camera_seq = self.stream.set_camera(view)
            self.retry.camera_moved()
        self._drain()
        if self._last_cam is not None and self.retry.due():  # tiles went missing: the same camera again
            self.camera_seq = self.stream.set_camera(self._last_cam)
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
                lod = LodConfig.from_dict(m["lod"]) if "lod" in m else LodConfig()
                levels = len(self._chain(m["species"][0])) if m["species"] else 1
                if (self.scene is None or self.scene.world.id != world.id or self.scene.lod != lod
                        or self.scene.levels != levels):
                    self.scene = Scene(world, lod, self.memory_bytes, levels=levels)
                    self.retry = RetryPolicy()   # tiles of another world
            elif t == "tileset" and self.scene is not None:
                self.scene.set_tileset(m["tiles"])
                self.tileset_seq = m["seq"]
            elif t == "tile" and self.scene is not None:
                self._backlog.append((TileRef(*m["key"], m["kind"]), m["lod"], m["data"]))
            elif t == "error":
                self.errors.append(m)
                if m.get("code") == "busy":   # skipped, not refused: it will bake if asked again
                    self.retry.ask_later()
        if self.scene is not None and self._decoder_world == self.scene.world.id:
            for ref, lod, data in self._backlog:
                self.decoder.submit(ref, lod, data)
            self._backlog.clear()
            for d in self.decoder.take():
                self.scene.put(d.ref, d.lod, d.payload, d.nbytes, d.bounds, d.canopy, d.surface)
                self.retry.arrived(d.ref)
            failed = [ref for ref, _ in self.decoder.errors[self._decode_errors_seen:]]
            self._decode_errors_seen = len(self.decoder.errors)
            again = [ref for ref in failed if self.retry.decode_failed(ref)]
            if again:  # the server counts them as held until told otherwise
                self.stream.release(again)
        if self.scene is not None:
            evicted = self.scene.evict()
            for ref in evicted:
                self.renderer.release(ref.kind, ref)
                self.renderer.release("terrain", ref.key)
            self.stream.release(evicted)

    def _upload(self) -> None:
        """GPU uploads of arrived tiles, nearest first, within a byte budget per frame,
        so that a burst of tiles never makes one long frame."""
        if self.scene is None or self.renderer.far_pass is None:
            return
        budget = self.upload_budget
        due = self._surfaces_due()
        for ref, lod, dist in self.scene.wanted:
            if budget <= 0:
                break
            if not self.renderer.has("terrain", ref.key):
                budget -= self.renderer.upload("terrain", ref.key, (self.scene.world, *ref.key))
            if ref.kind in ("far", "horizon") and ref in self.scene.tiles and not self.renderer.has(ref.kind, ref):
                tile = self.scene.tiles[ref]
                budget -= self.renderer.upload(ref.kind, ref, tile.payload, tile.canopy)
            if ref in due and not self.renderer.has_surface(ref):
                self.renderer.bake_surface(ref, due[ref], self.scene.lod.surface_texels)
                budget -= SURFACE_BAKE_BYTES

    def _surfaces_due(self) -> dict:
        """{TileRef: FarTile} of the tiles on hand whose canopy surface the camera may call for soon:
        instance and far tiles reaching beyond 0.8 x the surface distance, with the eye above the
        middle of their crowns' height range (from below, their surface never shows)."""
        cam = self._last_cam
        if not self.surfaces or cam is None or self.renderer.far_pass is None:
            return {}
        ts = self.scene.world.tile_size
        start = 0.8 * self.scene.lod.surface_distance(cam.focal_px, ts)
        eye_y = float(cam.position[1])
        due = {}
        for ref, _, dist in self.scene.wanted:
            tile = self.scene.tiles.get(ref)
            # dist is the tile's nearest point: its plants reach a diagonal further
            if tile is None or dist + 1.5 * ts * 2 ** ref.level < start or ref.kind not in ("instances", "far"):
                continue
            src = tile.surface
            if src is not None and eye_y > 0.5 * float(src.bounds[0][1] + src.bounds[1][1]):
                due[ref] = src
        return due

    def complete(self) -> bool:
        """Every tile of the current tile set (for the latest camera) is on hand and uploaded
        (but those given up as undecodable, :class:`client.retry.RetryPolicy`)."""
        if self.scene is None or self.tileset_seq < self.camera_seq:
            return False
        for ref, _, _ in self.scene.wanted:
            if not self.renderer.has("terrain", ref.key):
                return False
            if ref in self.retry.given_up:
                continue
            if ref not in self.scene.tiles:
                return False
            if ref.kind in ("far", "horizon") and not self.renderer.has(ref.kind, ref):
                return False
        return all(self.renderer.has_surface(r) for r in self._surfaces_due())

    def render(self, camera: Camera, light: Light, aspect: float, options: RenderOptions, focal_px: float):
        """Draw the current scene into the bound framebuffer; returns the renderer's FrameStats."""
        occluded = self.renderer.occluded(camera, aspect, options)
        frame = self.scene.frame(camera.position, camera.projection(aspect) @ camera.view(), focal_px, occluded,
                                 self.renderer.surface_boxes() if options.surfaces else None)
        stats = self.renderer.draw(frame, camera, light, aspect, options)
        stats.plants = frame.plants
        return stats

    def close(self) -> None:
        """Stop the stream and release every GPU object."""
        self.stream.stop()
        self.decoder.close()
        self.renderer.close()
        self.assets.close()
