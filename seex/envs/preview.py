"""Preview strips: a row of observations over a row of agent masks, as an image or a PNG."""

from pathlib import Path

import numpy as np


def preview_strip(task: str, distractors="driving", steps: int = 8, seed: int = 0,
                  render: str = "paper") -> np.ndarray:
    """Roll out uniformly random actions and tile the frames above their agent masks.

    Args:
        task: one of :data:`seex.envs.TASKS`.
        distractors: as for :func:`seex.envs.make_env`.
        steps: frames in the strip (the reset frame, then ``steps - 1`` steps).
        seed: env and action seed.
        render: ``"paper"`` or ``"fast"``.

    Returns:
        uint8 (2 · 64, steps · 64, 3): observations on top, masks below (agent white on black).
    """
    from seex.envs import make_env

    if steps < 1:
        raise ValueError(f"steps must be ≥ 1, got {steps}")
    env = make_env(task, distractors=distractors, seed=seed, render=render)
    try:
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        frames, masks = [obs["image"]], [info["agent_mask"]]
        for _ in range(steps - 1):
            obs, _, terminated, truncated, info = env.step(env.action_space.sample())
            frames.append(obs["image"])
            masks.append(info["agent_mask"])
            if terminated or truncated:
                break
    finally:
        env.close()
    mask_images = [np.repeat(m[..., None], 3, axis=-1).astype(np.uint8) * 255 for m in masks]
    return np.concatenate([np.concatenate(frames, 1), np.concatenate(mask_images, 1)], 0)


def write_preview(path, task: str, distractors="driving", steps: int = 8, seed: int = 0,
                  render: str = "paper", scale: int = 2) -> Path:
    """Write :func:`preview_strip` to ``path`` as a PNG (upscaled ``scale``× without smoothing).

    Returns:
        The path written.
    """
    from PIL import Image

    strip = preview_strip(task, distractors, steps=steps, seed=seed, render=render)
    image = Image.fromarray(strip)
    if scale > 1:
        image = image.resize((image.width * scale, image.height * scale), Image.NEAREST)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path, format="PNG")
    return path
