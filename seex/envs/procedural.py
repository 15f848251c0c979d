"""Procedurally generated footage that tops up the built-in video banks (pure NumPy).

``driving_clip`` renders a first-person drive: a perspective road with dashed lane marks and
rumble strips that stream towards the camera, a curving road, roadside posts, cars ahead that
change lanes, and a sky with drifting clouds. ``random`` footage is colourful and unlike
driving: plasma fields, bouncing coloured shapes and rotating colour stripes. Every clip is a
deterministic function of its seed; frames are drawn at 128×128 and box-filtered to 64×64.
"""

import numpy as np

VERSION = 1
SIZE, HI = 64, 128
CLIP_FRAMES = 250
DRIVING_SEEDS = (11, 12, 13, 14)
RANDOM_SEEDS = (21, 22, 23, 24, 25, 26)
_Y, _X = np.mgrid[0:HI, 0:HI].astype(np.float32) / HI


def downsample(image: np.ndarray) -> np.ndarray:
    """Box-filter a float (128, 128, 3) image in [0, 1] to uint8 (64, 64, 3)."""
    pooled = image.reshape(SIZE, 2, SIZE, 2, 3).mean(axis=(1, 3))
    return np.clip(pooled * 255 + 0.5, 0, 255).astype(np.uint8)


def clips(bank: str) -> list[np.ndarray]:
    """The procedural clips of a bank: ``"driving"`` or ``"random"``, each uint8 (T, 64, 64, 3)."""
    if bank == "driving":
        return [driving_clip(seed) for seed in DRIVING_SEEDS]
    makers = (plasma_clip, shapes_clip, stripes_clip)
    return [makers[i % len(makers)](seed) for i, seed in enumerate(RANDOM_SEEDS)]


# --- driving -----------------------------------------------------------------------------------

def driving_clip(seed: int, frames: int = CLIP_FRAMES) -> np.ndarray:
    """A first-person driving clip, uint8 (frames, 64, 64, 3)."""
    rng = np.random.default_rng(seed)
    scene = {
        "horizon": rng.uniform(0.35, 0.5),
        "speed": rng.uniform(0.04, 0.09),
        "bend": rng.uniform(0.15, 0.45),
        "bend_rate": rng.uniform(0.005, 0.02),
        "shade": rng.uniform(0.7, 1.1),
        "cars": rng.uniform(0, 1, (3, 3)),
        "clouds": rng.uniform(0, 1, (5, 3)),
    }
    return np.stack([downsample(_drive_frame(scene, t)) for t in range(frames)])


def _drive_frame(scene: dict, t: int) -> np.ndarray:
    horizon, travelled = scene["horizon"], scene["speed"] * t
    depth_row = np.clip((_Y - horizon) / (1 - horizon), 1e-3, 1.0)  # 0 at horizon, 1 at bottom
    distance = 1.0 / depth_row
    curve = scene["bend"] * np.sin(scene["bend_rate"] * t * 2 * np.pi)
    centre = 0.5 + curve * (1 - depth_row) ** 2
    offset = (_X - centre) / (0.55 * depth_row)  # lateral position in road half-widths
    stripe = np.mod(distance * 0.6 + travelled * 8, 1.0) < 0.5
    ground = np.where(stripe, 0.42, 0.36)
    road = np.abs(offset) < 1.0
    ground = np.where(road, 0.28, ground)
    ground = np.where(road & (np.abs(offset) > 0.9), np.where(stripe, 0.8, 0.2), ground)
    ground = np.where((np.abs(offset) < 0.03) & stripe, 0.9, ground)
    image = np.where(_Y > horizon, ground, _sky(scene, t))
    image = _draw_posts(image, scene, t, centre, depth_row)
    image = _draw_cars(image, scene, t, horizon, curve)
    return np.repeat((image * scene["shade"])[..., None], 3, axis=-1).clip(0, 1)


def _sky(scene: dict, t: int) -> np.ndarray:
    sky = 0.75 - 0.3 * _Y
    for cx, cy, size in scene["clouds"]:
        x = np.mod(cx - 0.002 * t, 1.2) - 0.1
        blob = ((_X - x) / (0.1 + 0.1 * size)) ** 2 + ((_Y - 0.3 * cy) / 0.05) ** 2
        sky = sky + 0.2 * np.exp(-blob)
    return sky


def _draw_posts(image, scene, t, centre, depth_row):
    for k in range(4):
        phase = np.mod(k / 4 + scene["speed"] * t * 1.5, 1.0)  # 0 far → 1 near
        row = scene["horizon"] + (1 - scene["horizon"]) * phase**2
        near = depth_row[int(min(row, 0.999) * HI), 0]
        for side in (-1.0, 1.0):
            x = centre[int(min(row, 0.999) * HI), 0] + side * 0.55 * near * 1.25
            post = (np.abs(_X - x) < 0.012 + 0.02 * near) & (_Y < row) & (_Y > row - 0.3 * near)
            image = np.where(post, 0.1, image)
    return image


def _draw_cars(image, scene, t, horizon, curve):
    for lane, gap, tone in scene["cars"]:
        phase = 0.2 + 0.6 * (0.5 + 0.5 * np.sin(0.02 * t + 6.28 * gap))
        row = horizon + (1 - horizon) * phase**2
        width = 0.55 * (row - horizon) / (1 - horizon)
        lane_x = 0.5 + curve * (1 - phase) ** 2 + (lane - 0.5) * 0.9 * width
        body = (np.abs(_X - lane_x) < 0.35 * width) & (_Y < row) & (_Y > row - 0.5 * width)
        image = np.where(body, 0.05 + 0.6 * tone, image)
        window = body & (_Y < row - 0.3 * width)
        image = np.where(window, 0.15, image)
    return image


# --- random (colourful) ------------------------------------------------------------------------

def hsv_to_rgb(hue: np.ndarray, saturation: float = 0.9, value: float = 0.95) -> np.ndarray:
    """Vectorised HSV → RGB for hue arrays in [0, 1): float (..., 3) in [0, 1]."""
    k = np.mod(np.stack([5.0, 3.0, 1.0], axis=-1) + hue[..., None] * 6, 6)
    return value - value * saturation * np.clip(np.minimum(k, 4 - k), 0, 1)


def plasma_clip(seed: int, frames: int = CLIP_FRAMES) -> np.ndarray:
    """Sum-of-sinusoids plasma with cycling hues, uint8 (frames, 64, 64, 3)."""
    rng = np.random.default_rng(seed)
    waves = rng.uniform([2, 2, 0.02, 0], [9, 9, 0.08, 6.28], (4, 4))
    out = []
    for t in range(frames):
        field = sum(np.sin(fx * _X * 6.28 + fy * _Y * 6.28 + speed * t * 6.28 + phase)
                    for fx, fy, speed, phase in waves)
        out.append(downsample(hsv_to_rgb(np.mod(field / 8 + 0.003 * t, 1.0))))
    return np.stack(out)


def shapes_clip(seed: int, frames: int = CLIP_FRAMES, count: int = 7) -> np.ndarray:
    """Coloured discs and squares bouncing over a slowly shifting gradient."""
    rng = np.random.default_rng(seed)
    position, velocity = rng.uniform(0.1, 0.9, (count, 2)), rng.uniform(-0.02, 0.02, (count, 2))
    size, hue, square = rng.uniform(0.06, 0.18, count), rng.uniform(0, 1, count), rng.random(count)
    out = []
    for t in range(frames):
        image = hsv_to_rgb(np.mod(0.5 * _X + 0.3 * _Y + 0.004 * t, 1.0), 0.5, 0.6)
        for i in range(count):
            dx, dy = np.abs(_X - position[i, 0]), np.abs(_Y - position[i, 1])
            radius = np.maximum(dx, dy) if square[i] < 0.4 else np.hypot(dx, dy)
            inside = radius < size[i]
            image[inside] = hsv_to_rgb(np.array(hue[i]))
        out.append(downsample(image))
        position += velocity
        bounced = (position < 0.05) | (position > 0.95)
        velocity[bounced] *= -1
    return np.stack(out)


def stripes_clip(seed: int, frames: int = CLIP_FRAMES) -> np.ndarray:
    """Rotating, drifting rainbow stripes."""
    rng = np.random.default_rng(seed)
    spin, density, drift = rng.uniform(0.005, 0.02), rng.uniform(2, 6), rng.uniform(0.01, 0.04)
    out = []
    for t in range(frames):
        angle = spin * t * 6.28
        along = (_X - 0.5) * np.cos(angle) + (_Y - 0.5) * np.sin(angle)
        out.append(downsample(hsv_to_rgb(np.mod(along * density + drift * t, 1.0))))
    return np.stack(out)
