"""Backdrops behind the body: a generated room (walls, floor, shelves, posters), moving objects
(some in the suit's colours), and a global light flicker. All random choices come from `rng`.

The room is painted at a quarter of the frame size (vectorised rectangle fills and smooth
noise) and upsampled, then a full-size grain is added, so it is cheap to make and has texture
at every scale.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from mirrorfit.render.moving_objects import OBJECT_FIELDS
from mirrorfit.synth.config import SceneConfig


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> np.ndarray:
    """Value noise in about -1..1: random values on a coarse grid, bicubically upsampled."""
    h, w = shape
    coarse = rng.uniform(-1, 1, size=(max(2, h * cells // max(w, 1)), cells)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def _random_colour(
    rng: np.random.Generator, saturation=(0.05, 0.35), value=(0.35, 0.85)
) -> np.ndarray:
    hsv = np.array(
        [[[rng.uniform(0, 180), rng.uniform(*saturation) * 255, rng.uniform(*value) * 255]]],
        dtype=np.float32,
    ).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32) / 255.0


def room_image(size: tuple[int, int], rng: np.random.Generator, detail: float = 0.25) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a generated room seen from the camera."""
    width, height = size
    w, h = max(8, width // 4), max(8, height // 4)
    img = np.empty((h, w, 3), dtype=np.float32)
    horizon = int(h * rng.uniform(0.62, 0.8))
    corner = int(w * rng.uniform(0.15, 0.85))
    rows = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    wall = _random_colour(rng, value=(0.55, 0.85))
    img[:horizon] = wall * (0.9 + 0.15 * rows[:horizon])
    img[:horizon, corner:] *= rng.uniform(0.75, 0.95)  # the other wall, turned from the light
    floor = _random_colour(rng, saturation=(0.15, 0.5), value=(0.25, 0.55))
    depth = (rows[horizon:] - rows[horizon]) / max(1e-6, 1 - rows[horizon])
    img[horizon:] = floor * (0.8 + 0.4 * depth)
    # Floor boards: bands that widen towards the camera.
    board = np.floor(np.sqrt(depth[:, 0, 0]) * rng.integers(8, 16)).astype(int)
    img[horizon:] *= (1.0 + 0.08 * (board % 2) - 0.04)[:, None, None]
    img[horizon - 1 : horizon + 1] *= 0.6  # skirting line

    def box(x0, y0, x1, y1, colour, shade=1.0):
        x0, x1 = sorted((int(np.clip(x0, 0, w)), int(np.clip(x1, 0, w))))
        y0, y1 = sorted((int(np.clip(y0, 0, h)), int(np.clip(y1, 0, h))))
        img[y0:y1, x0:x1] = np.asarray(colour, dtype=np.float32) * shade

    for _ in range(rng.integers(1, 3)):  # shelves full of books
        x0 = rng.uniform(0, w * 0.8)
        sw, sh = rng.uniform(0.12, 0.3) * w, rng.uniform(0.25, 0.5) * h
        y1 = horizon - rng.uniform(0, 0.05) * h
        y0 = y1 - sh
        wood = _random_colour(rng, saturation=(0.3, 0.6), value=(0.2, 0.45))
        box(x0, y0, x0 + sw, y1, wood)
        n_boards = int(rng.integers(3, 6))
        for k in range(n_boards):
            top = y0 + (k + 0.15) * sh / n_boards
            bottom = y0 + (k + 0.9) * sh / n_boards
            x = x0 + 2
            while x < x0 + sw - 3:
                bw = rng.uniform(1.0, 3.5)
                book = _random_colour(rng, saturation=(0.2, 0.9), value=(0.2, 0.9))
                box(x, bottom - rng.uniform(0.6, 1.0) * (bottom - top), x + bw, bottom, book)
                x += bw + rng.uniform(0, 1.0)
    for _ in range(rng.integers(2, 5)):  # posters and pictures
        pw, ph = rng.uniform(0.06, 0.18) * w, rng.uniform(0.08, 0.22) * h
        x0, y0 = (
            rng.uniform(0, w - pw),
            rng.uniform(0.05 * h, max(0.06 * h, horizon - ph - 0.1 * h)),
        )
        box(x0 - 1, y0 - 1, x0 + pw + 1, y0 + ph + 1, _random_colour(rng, value=(0.1, 0.3)))
        box(x0, y0, x0 + pw, y0 + ph, _random_colour(rng, saturation=(0.2, 0.8), value=(0.4, 0.95)))
        for _ in range(rng.integers(1, 4)):
            iw, ih = rng.uniform(0.2, 0.6) * pw, rng.uniform(0.1, 0.5) * ph
            ix, iy = x0 + rng.uniform(0, pw - iw), y0 + rng.uniform(0, ph - ih)
            box(
                ix,
                iy,
                ix + iw,
                iy + ih,
                _random_colour(rng, saturation=(0.3, 1.0), value=(0.2, 1.0)),
            )
    if rng.random() < 0.7:  # a window or a door
        dw = rng.uniform(0.08, 0.16) * w
        dx = rng.uniform(0, w - dw)
        if rng.random() < 0.5:
            dy0, dy1 = rng.uniform(0.1, 0.2) * h, horizon - rng.uniform(0.15, 0.3) * h
            box(dx, dy0, dx + dw, dy1, (0.85, 0.9, 0.95))
            box(dx + dw / 2 - 0.6, dy0, dx + dw / 2 + 0.6, dy1, (0.3, 0.3, 0.3))
        else:
            box(dx, horizon - 0.55 * h, dx + dw, horizon, _random_colour(rng, value=(0.3, 0.7)))
    img *= 1.0 + 0.12 * _smooth_noise(rng, (h, w), 12)[..., None]
    full = cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)
    grain = cv2.resize(
        rng.uniform(-1, 1, size=(height // 2 + 1, width // 2 + 1)).astype(np.float32),
        (width, height),
        interpolation=cv2.INTER_LINEAR,
    )
    full *= 1.0 + 0.5 * detail * grain[..., None]
    return np.clip(full * 255.0 + 0.5, 0, 255).astype(np.uint8)


def plain_image(size: tuple[int, int], rgb: tuple[float, float, float]) -> np.ndarray:
    width, height = size
    colour = np.clip(np.round(np.asarray(rgb) * 255.0), 0, 255).astype(np.uint8)
    return np.broadcast_to(colour, (height, width, 3)).copy()


@dataclass
class MovingObjects:
    """Discs and boxes drifting across the frame, wrapping round at the edges (pixels, seconds)."""

    start: np.ndarray  # (N, 2) centre at t = 0
    velocity: np.ndarray  # (N, 2)
    half_size: np.ndarray  # (N, 2)
    colour: np.ndarray  # (N, 3) 0..1
    shape: np.ndarray  # (N,) 0 disc, 1 box, 2 box with suit-like squares
    pattern: np.ndarray  # (N, 4) squares' colour and pitch (pixels)
    frame_size: tuple[int, int]

    def at(self, time_s: float) -> np.ndarray:
        """(N, OBJECT_FIELDS) float32 rows for the renderer."""
        n = len(self.shape)
        out = np.zeros((n, OBJECT_FIELDS), dtype=np.float32)
        if n == 0:
            return out
        span = np.asarray(self.frame_size, dtype=np.float64) + 2 * self.half_size
        centre = np.mod(self.start + self.velocity * time_s + self.half_size, span) - self.half_size
        out[:, 0:2] = centre
        out[:, 2:4] = self.half_size
        out[:, 4:7] = self.colour
        out[:, 7] = self.shape
        out[:, 8:12] = self.pattern
        return out

    def to_dict(self) -> dict:
        return {
            "start": self.start.tolist(),
            "velocity": self.velocity.tolist(),
            "half_size": self.half_size.tolist(),
            "colour": self.colour.tolist(),
            "shape": self.shape.tolist(),
            "pattern": self.pattern.tolist(),
        }


def make_objects(
    size: tuple[int, int], config: SceneConfig, palette_rgb: np.ndarray, rng: np.random.Generator
) -> MovingObjects:
    """`config.n_objects` objects; a share `suit_coloured` of them wear the suit's colours."""
    width, height = size
    n = config.n_objects
    half = rng.uniform(*config.object_size, size=(n, 1)) * height
    aspect = rng.uniform(0.6, 1.6, size=(n, 1))
    half_size = np.concatenate([half * np.sqrt(aspect), half / np.sqrt(aspect)], axis=1)
    start = rng.uniform(0, 1, size=(n, 2)) * np.array([width, height])
    speed = rng.uniform(*config.object_speed, size=n) * width
    angle = rng.uniform(-0.35, 0.35, size=n) + np.pi * rng.integers(0, 2, size=n)
    velocity = np.stack([np.cos(angle), np.sin(angle)], axis=1) * speed[:, None]
    shape = rng.integers(0, 2, size=n).astype(np.float64)
    colour = (
        np.stack([_random_colour(rng, saturation=(0.2, 0.9), value=(0.3, 0.95)) for _ in range(n)])
        if n
        else np.zeros((0, 3))
    )
    pattern = np.zeros((n, 4))
    suited = rng.random(n) < config.suit_coloured
    palette = np.asarray(palette_rgb, dtype=np.float64)
    for i in np.flatnonzero(suited):
        colour[i] = palette[rng.integers(0, len(palette))]
        if rng.random() < 0.5:  # a board of marker-like squares on the suit's ground
            shape[i] = 2
            colour[i] = palette[0]
            pattern[i, :3] = palette[1 + rng.integers(0, len(palette) - 1)]
            pattern[i, 3] = rng.uniform(0.012, 0.03) * height
    return MovingObjects(
        start, velocity, half_size, colour.astype(np.float64), shape, pattern, (width, height)
    )


@dataclass
class Flicker:
    """Global light flicker: a slow wave plus frame-to-frame jitter around a gain of 1."""

    amplitude: float
    frequency_hz: float
    phase: float
    jitter_seed: int

    def gain(self, frame_index: int, fps: float) -> float:
        if self.amplitude <= 0:
            return 1.0
        wave = np.sin(2 * np.pi * self.frequency_hz * frame_index / fps + self.phase)
        jitter = np.random.default_rng((self.jitter_seed, frame_index)).normal()
        return float(1.0 + self.amplitude * (0.7 * wave + 0.3 * np.clip(jitter, -3, 3)))

    def to_dict(self) -> dict:
        return dict(vars(self))


def make_flicker(amplitude: float, rng: np.random.Generator) -> Flicker:
    return Flicker(
        amplitude=float(amplitude),
        frequency_hz=float(rng.uniform(0.2, 1.5)),
        phase=float(rng.uniform(0, 2 * np.pi)),
        jitter_seed=int(rng.integers(0, 2**31)),
    )


def make_scene(
    size: tuple[int, int],
    background: str,
    scene: SceneConfig,
    palette_rgb: np.ndarray,
    rng_room: np.random.Generator,
    rng_objects: np.random.Generator,
    rng_flicker: np.random.Generator,
) -> tuple[np.ndarray, MovingObjects | None, Flicker]:
    """The backdrop, the moving objects (dynamic only; some in the suit's palette) and the
    flicker of a clip, for `background` in plain | static | dynamic."""
    if background == "plain":
        backdrop = plain_image(size, scene.plain_rgb)
    else:
        backdrop = room_image(size, rng_room, scene.detail)
    dynamic = background == "dynamic"
    objects = None
    if dynamic and scene.n_objects:
        objects = make_objects(size, scene, palette_rgb, rng_objects)
    return backdrop, objects, make_flicker(scene.flicker if dynamic else 0.0, rng_flicker)
