"""64×64 RGB + segmentation rendering of a MuJoCo scene, with a per-pixel category map.

One scene update per step feeds two renders: RGB (with the requested quality) and MuJoCo's
segmentation (object id and type per pixel; MuJoCo renders it without multisampling). The
segmentation is mapped to :data:`SKY`, :data:`BACKGROUND` (geoms the video replaces),
:data:`AGENT` and :data:`STATIC` through lookup tables built once from the model:

* a geom or site is AGENT when its body can move relative to the world, i.e. a joint lies
  between it and the world body (``body_weldid != 0``); the type is checked as well as the id
  (a site and a geom can share an id). Spatial tendons count as AGENT.
* SKY is "no object" (id -1, the skybox); BACKGROUND is the domain's listed geoms.

Quality modes: ``"paper"`` keeps the model's stock shadows and multisampling; ``"fast"`` turns
the shadow pass off and sets ``vis.quality.offsamples = 0`` (no multisampling) before the GL
context is made. Geometry, camera and lighting are unchanged.
"""

import numpy as np

SIZE = 64
SKY, BACKGROUND, AGENT, STATIC = 0, 1, 2, 3


def dilate(mask: np.ndarray) -> np.ndarray:
    """Grow a boolean (H, W) mask by one pixel (4-neighbourhood).

    Measured on walker (paper render, shadows and reflections off, 18 frames): the agent's
    segmentation misses 17 % of the pixels its geometry changes (anti-aliased edges); dilated
    by one pixel it misses none; a 2× supersampled segmentation max-pooled misses 2.5 %.
    """
    grown = mask.copy()
    grown[1:] |= mask[:-1]
    grown[:-1] |= mask[1:]
    grown[:, 1:] |= mask[:, :-1]
    grown[:, :-1] |= mask[:, 1:]
    return grown


def category_tables(model, background_geoms: tuple[str, ...]) -> dict[int, np.ndarray]:
    """Lookup tables ``{mjtObj type: uint8 category per object id}`` for geoms and sites."""
    import mujoco

    movable_body = model.body_weldid != 0
    geoms = np.where(movable_body[model.geom_bodyid], AGENT, STATIC).astype(np.uint8)
    for name in background_geoms:
        geoms[model.geom(name).id] = BACKGROUND
    sites = np.where(movable_body[model.site_bodyid], AGENT, STATIC).astype(np.uint8)
    tendons = np.full(max(model.ntendon, 1), AGENT, np.uint8)
    return {int(mujoco.mjtObj.mjOBJ_GEOM): geoms, int(mujoco.mjtObj.mjOBJ_SITE): sites,
            int(mujoco.mjtObj.mjOBJ_TENDON): tendons}


class SceneRenderer:
    """Renders one camera of a model at 64×64: RGB and the category map.

    Owns its GL context (from :func:`seex.envs.gl.gl_context_class`), MuJoCo render context,
    scene and camera; one scene update feeds both the RGB and the segmentation pass.

    Args:
        model: ``mujoco.MjModel`` (modified: ``vis.quality.offsamples`` in fast mode).
        camera: camera id or name.
        background_geoms: names of geoms the video replaces.
        quality: ``"paper"`` or ``"fast"``.
    """

    def __init__(self, model, camera, background_geoms=(), quality: str = "paper"):
        import mujoco

        from seex.envs.gl import gl_context_class

        self._mj, self._model = mujoco, model
        if quality == "fast":
            model.vis.quality.offsamples = 0
        self._gl = gl_context_class()(SIZE, SIZE)
        self._gl.make_current()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self.scene = mujoco.MjvScene(model, maxgeom=2000)
        if quality == "fast":
            self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = model.camera(camera).id if isinstance(camera, str) else camera
        self._rect = mujoco.MjrRect(0, 0, SIZE, SIZE)
        self._tables = category_tables(model, background_geoms)

    def render(self, data) -> tuple[np.ndarray, np.ndarray]:
        """Render the current state.

        Args:
            data: ``mujoco.MjData`` of the model.

        Returns:
            ``(rgb, category)``: uint8 (64, 64, 3) and uint8 (64, 64) with values in
            {SKY, BACKGROUND, AGENT, STATIC}.
        """
        self._update(data)
        rgb = self._read(segment=False)
        segments = self._read(segment=True)
        ids, types = self._scene_objects()
        lut = np.concatenate([[SKY], self.classify(ids, types), [STATIC]]).astype(np.uint8)
        return rgb, lut[np.minimum(segments, len(lut) - 1)]  # unknown colour → STATIC

    def classify(self, ids: np.ndarray, types: np.ndarray) -> np.ndarray:
        """Categories of objects given by (id, type), int arrays of one shape → uint8."""
        category = np.full(np.shape(ids), STATIC, np.uint8)
        category[types == -1] = SKY
        for kind, table in self._tables.items():
            where = (types == kind) & (ids >= 0) & (ids < len(table))
            category[where] = table[ids[where]]
        return category

    def _update(self, data) -> None:
        mj = self._mj
        self._gl.make_current()
        mj.mjv_updateScene(self._model, data, self._option, None, self._camera,
                           mj.mjtCatBit.mjCAT_ALL, self.scene)

    def _read(self, segment: bool) -> np.ndarray:
        """Draw the updated scene: RGB uint8 (64, 64, 3), or int (64, 64) segment index
        (0: nothing drawn, k: the scene's geom with segid k - 1), top row first."""
        mj, flags = self._mj, self.scene.flags
        pixels = np.empty((SIZE, SIZE, 3), np.uint8)
        saved = flags.copy()
        if segment:
            flags[mj.mjtRndFlag.mjRND_SEGMENT] = flags[mj.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mj.mjr_render(self._rect, self.scene, self._context)
            mj.mjr_readPixels(pixels, None, self._rect, self._context)
        finally:
            np.copyto(flags, saved)
        pixels = pixels[::-1]
        if not segment:
            return np.ascontiguousarray(pixels)
        return pixels.astype(np.int32) @ np.array([1, 1 << 8, 1 << 16], np.int32)

    def _scene_objects(self) -> tuple[np.ndarray, np.ndarray]:
        """(object id, object type) of the scene's geoms by segid: two int32 (ngeom,)."""
        count = self.scene.ngeom
        ids, types = np.full(count, -2, np.int32), np.full(count, -2, np.int32)
        for geom in self.scene.geoms[:count]:
            if 0 <= geom.segid < count:
                ids[geom.segid], types[geom.segid] = geom.objid, geom.objtype
        return ids, types

    def close(self) -> None:
        """Free the MuJoCo render context and the GL context."""
        if self._gl is not None:
            self._gl.make_current()
            self._context.free()
            self._gl.free()
            self._gl = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 -- interpreter shutdown: GL libraries may be gone
            pass
