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

    Args:
        model: ``mujoco.MjModel`` (modified: ``vis.quality.offsamples`` in fast mode).
        camera: camera id or name.
        background_geoms: names of geoms the video replaces.
        quality: ``"paper"`` or ``"fast"``.
    """

    def __init__(self, model, camera, background_geoms=(), quality: str = "paper"):
        import mujoco

        self._mujoco = mujoco
        if quality == "fast":
            model.vis.quality.offsamples = 0
        self._renderer = mujoco.Renderer(model, SIZE, SIZE)
        if quality == "fast":
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._camera = model.camera(camera).id if isinstance(camera, str) else int(camera)
        self._tables = category_tables(model, background_geoms)

    def render(self, data) -> tuple[np.ndarray, np.ndarray]:
        """Render the current state.

        Args:
            data: ``mujoco.MjData`` of the model.

        Returns:
            ``(rgb, category)``: uint8 (64, 64, 3) and uint8 (64, 64) with values in
            {SKY, BACKGROUND, AGENT, STATIC}.
        """
        renderer = self._renderer
        renderer.update_scene(data, camera=self._camera)
        rgb = renderer.render()
        renderer.enable_segmentation_rendering()
        try:
            segmentation = renderer.render()
        finally:
            renderer.disable_segmentation_rendering()
        return rgb, self.categorise(segmentation)

    def categorise(self, segmentation: np.ndarray) -> np.ndarray:
        """int32 (H, W, 2) (object id, object type) → uint8 (H, W) categories."""
        ids, types = segmentation[..., 0], segmentation[..., 1]
        category = np.full(ids.shape, STATIC, np.uint8)
        category[types == -1] = SKY
        for kind, table in self._tables.items():
            where = types == kind
            category[where] = table[ids[where]]
        return category

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
