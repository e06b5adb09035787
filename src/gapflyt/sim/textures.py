"""Wall textures: photos bundled with scikit-image and seeded procedural ones.

A :class:`Texture` is an RGB float image plus its physical scale, so a wall of
any size shows the texture at a fixed size in metres. Walls are infinite: the
renderer tiles the texture by reflection, which has no seams.

Tuning and held-out textures
----------------------------
The names split in three, so that a benchmark can ask how detection holds on
surfaces its defaults were never tuned on:

:data:`TUNING_TEXTURES`
    What the default detection benchmark, the flight scenes and every tuning
    of the detector so far drew from (the random-scene default,
    :data:`RANDOM_SCENE_TEXTURES`). Tune on these.
:data:`HELD_OUT_TEXTURES`
    Photos and procedural families used by no default and by no tuning: the
    ``shift`` suite (:mod:`gapflyt.sim.shift`) draws its walls from them.
    Do not tune on them.
:data:`LOW_SIGNAL_TEXTURES`
    Nearly textureless ("low-texture") and dark, low-contrast ("dark")
    surfaces, which show the flow methods little parallax: the shift suite
    puts them behind the gap.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError

#: Photos from ``skimage.data`` that ship with scikit-image (no download needed).
PHOTO_TEXTURES = (
    "brick", "grass", "gravel", "coffee", "astronaut", "camera", "rocket", "chelsea",
    "hubble_deep_field", "text", "moon", "page", "coins", "immunohistochemistry",
    "retina", "cell",
)
#: Seeded procedural textures.
PROCEDURAL_TEXTURES = ("newsprint", "low-texture", "noise", "wood", "foliage", "tiles", "dark")
#: Every name :func:`load_texture` accepts.
TEXTURES = PROCEDURAL_TEXTURES + PHOTO_TEXTURES
#: The textures tuned on (see the module docstring): every texture that
#: existed when the defaults were tuned, except "low-texture", on which no
#: flow method can see parallax.
TUNING_TEXTURES = (
    "newsprint", "noise", "brick", "grass", "gravel", "coffee", "astronaut", "camera", "rocket", "chelsea",
    "hubble_deep_field", "text", "moon", "page", "coins", "immunohistochemistry",
)
#: Textures held out from all tuning (see the module docstring).
HELD_OUT_TEXTURES = ("retina", "cell", "wood", "foliage", "tiles")
#: Surfaces that show little parallax: smooth and low-contrast, or dark.
LOW_SIGNAL_TEXTURES = ("low-texture", "dark")
#: Textures random scenes draw from by default: the tuning textures.
RANDOM_SCENE_TEXTURES = TUNING_TEXTURES

#: Smallest texture side after mirror tiling, texels; keeps the mip pyramid deep.
MIN_TEXTURE_SIDE = 1024
#: Texture sides are multiples of this, so each pyramid level halves exactly.
TEXTURE_SIDE_MULTIPLE = 32
#: Physical width of a photo texture on the wall, metres (before mirror tiling).
PHOTO_WIDTH_M = 2.0
#: Close-up material photos look right at a smaller size, metres.
PHOTO_WIDTH_M_BY_NAME = {"brick": 1.5, "grass": 1.0, "gravel": 1.0}
#: Metres per texel of the procedural textures.
PROCEDURAL_METRES_PER_TEXEL = {"newsprint": 0.002, "low-texture": 0.004, "noise": 0.003, "wood": 0.002,
                               "foliage": 0.002, "tiles": 0.003, "dark": 0.003}


@dataclass(eq=False)
class Texture:
    """An RGB texture with a physical scale.

    Parameters
    ----------
    image : ndarray of float32, shape (h, w, 3)
        RGB values in [0, 1]; row 0 is the top of the texture.
    metres_per_texel : float
        Size of one texel on the wall, metres.
    name : str or None
        Name for :func:`load_texture`; None for a custom image (such a texture
        cannot be saved in a scene file).
    seed : int or None
        Seed the texture was generated with (procedural textures).
    """

    image: np.ndarray
    metres_per_texel: float
    name: str | None = None
    seed: int | None = None
    _pyramid: list | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        img = np.asarray(self.image)
        if img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 2:
            raise InvalidInputError(f"texture image must have shape (h, w, 3), got {img.shape}")
        if not np.issubdtype(img.dtype, np.floating):
            raise InvalidInputError(f"texture image must be floating point in [0, 1], got {img.dtype}")
        if not np.all(np.isfinite(img)) or img.min() < 0 or img.max() > 1:
            raise InvalidInputError("texture image values must be finite and in [0, 1]")
        if not (np.isfinite(self.metres_per_texel) and self.metres_per_texel > 0):
            raise InvalidInputError(
                f"metres_per_texel must be positive and finite, got {self.metres_per_texel!r}"
            )
        self.metres_per_texel = float(self.metres_per_texel)
        self.image = img.astype(np.float32, copy=False)

    @property
    def size_m(self) -> tuple[float, float]:
        """Physical (width, height) of one copy of the texture, metres."""
        h, w = self.image.shape[:2]
        return (w * self.metres_per_texel, h * self.metres_per_texel)

    def pyramid(self) -> list[np.ndarray]:
        """uint8 mip pyramid used by the renderer; level ``l`` has texels ``2**l`` times larger."""
        if self._pyramid is None:
            level = np.round(self.image * 255.0).astype(np.uint8)
            levels = [level]
            while min(level.shape[:2]) >= 32:
                # BORDER_REFLECT matches the reflection tiling the renderer uses.
                level = cv2.pyrDown(level, borderType=cv2.BORDER_REFLECT)
                levels.append(level)
            self._pyramid = levels
        return self._pyramid

    def to_dict(self) -> dict:
        """JSON-ready dict: name, seed and metres per texel (the image is regenerated on load)."""
        if self.name is None:
            raise InvalidInputError(
                "a texture built from a custom image has no name and cannot be saved; "
                "use load_texture(name) for scenes that go to a file"
            )
        return {"name": self.name, "seed": self.seed, "metres_per_texel": self.metres_per_texel}

    @classmethod
    def from_dict(cls, data: dict) -> "Texture":
        """Inverse of :meth:`to_dict`; :class:`InvalidInputError` when a key is missing."""
        try:
            return load_texture(data["name"], rng=data.get("seed"),
                                metres_per_texel=data.get("metres_per_texel"))
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"texture dict needs 'name' (and 'seed'): {exc}") from exc


def normalise_texture_name(name) -> str:
    """Canonical name in :data:`TEXTURES` of `name` (case and a few aliases forgiven)."""
    if not isinstance(name, str):
        raise InvalidInputError(f"texture name must be a string, got {type(name).__name__}")
    key = name.strip().lower()
    key = {"low_texture": "low-texture", "lowtexture": "low-texture", "ihc": "immunohistochemistry",
           "hubble": "hubble_deep_field", "newspaper": "newsprint"}.get(key, key)
    if key not in TEXTURES:
        raise InvalidInputError(f"unknown texture {name!r}; valid textures: {', '.join(TEXTURES)}")
    return key


def _seed_from(rng) -> int:
    if rng is None:
        return 0
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, 2**31 - 1))
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        return int(rng)
    raise InvalidInputError(
        f"rng must be None, a non-negative int seed or a numpy Generator, got {rng!r}"
    )


def mirror_tile(image: np.ndarray, min_side: int = MIN_TEXTURE_SIDE,
                multiple: int = TEXTURE_SIDE_MULTIPLE) -> np.ndarray:
    """Tile `image` by reflection until each side is >= `min_side`, then crop to a multiple of `multiple`."""
    h, w = image.shape[:2]
    # Pad symmetrically so the original sits in the middle (where walls put
    # their centre) and no mirror seam crosses the centre of the view.
    pad_y = max(0, -(-(min_side - h) // 2))
    pad_x = max(0, -(-(min_side - w) // 2))
    if pad_y or pad_x:
        image = cv2.copyMakeBorder(image, pad_y, pad_y, pad_x, pad_x, cv2.BORDER_REFLECT)
    h, w = image.shape[:2]
    cy, cx = (h % multiple) // 2, (w % multiple) // 2
    return np.ascontiguousarray(image[cy: cy + h - h % multiple, cx: cx + w - w % multiple])


def _photo(name: str) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return img[:, :, :3].astype(np.float32) / 255.0


def _band_noise(rng: np.random.Generator, shape, sigma_lo: float, sigma_hi: float | None) -> np.ndarray:
    """Zero-mean unit-std noise band-limited by Gaussian blurs (difference of Gaussians)."""
    white = rng.standard_normal(shape).astype(np.float32)
    lo = cv2.GaussianBlur(white, (0, 0), sigma_lo, borderType=cv2.BORDER_REFLECT)
    band = lo if sigma_hi is None else lo - cv2.GaussianBlur(white, (0, 0), sigma_hi,
                                                               borderType=cv2.BORDER_REFLECT)
    return band / max(float(band.std()), 1e-12)


def _newsprint(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Newspaper pages: columns of word-like dark marks, headlines and photo boxes on light paper."""
    gray = np.empty((size, size), np.float32)
    page = 512
    for py in range(0, size, page):  # sheets of slightly different paper tone
        for px in range(0, size, page):
            gray[py:py + page, px:px + page] = rng.uniform(0.8, 0.9)
    gray += 0.015 * _band_noise(rng, gray.shape, 2.0, None)
    margin = 12
    for px in range(0, size, page):
        x = px + margin
        while x < px + page - margin - 40:
            col_w = int(min(rng.integers(80, 130), px + page - margin - x))
            _newsprint_column(gray, rng, x, x + col_w, margin, size - margin)
            x += col_w + int(rng.integers(8, 14))
    rgb = gray[:, :, None] * np.array([1.0, 0.985, 0.94], np.float32)
    return np.clip(rgb, 0.0, 1.0)


def _newsprint_column(gray, rng, x0, x1, y0, y1):
    width = x1 - x0
    y = y0
    while y < y1 - 4:
        roll = rng.random()
        if roll < 0.008 and y1 - y > 90:  # photo box
            h = int(min(rng.integers(60, 200), y1 - y))
            photo = 0.5 + 0.2 * _band_noise(rng, (h, width), 2.5, None) \
                + 0.12 * _band_noise(rng, (h, width), 12.0, None)
            gray[y:y + h, x0:x1] = np.clip(photo, 0.05, 0.95)
            y += h + 6
            continue
        if roll < 0.07:  # headline: tall, very dark words
            h, space, y_gap, ink = int(rng.integers(8, 13)), 5, 6, rng.uniform(0.05, 0.15)
        elif roll < 0.10:  # paragraph break
            y += 6
            continue
        else:  # body text line
            h, space, y_gap, ink = 3, 3, 3, rng.uniform(0.15, 0.35)
        lengths = rng.integers(h, 8 * h, size=width // h + 2)
        spaces = np.full_like(lengths, space)
        runs = np.stack([lengths, spaces], axis=1).ravel()
        marks = np.repeat(np.tile([True, False], lengths.size), runs)[:width]
        # Gaps between letters, so words are not solid bars.
        marks &= rng.random(width) > 0.2
        hh = min(h, y1 - y)
        band = gray[y:y + hh, x0:x1]
        band[:, marks] = ink
        y += h + y_gap


def _low_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    base = 0.55 + 0.035 * _band_noise(rng, (size, size), 40.0, None)
    tint = np.array([1.0, 0.97, 0.92], np.float32) * rng.uniform(0.95, 1.05)
    fine = 0.004 * _band_noise(rng, (size, size), 1.0, None)
    return np.clip((base + fine)[:, :, None] * tint, 0.0, 1.0)


def _noise(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    lum = 0.2 * _band_noise(rng, (size, size), 1.2, 6.0) + 0.1 * _band_noise(rng, (size, size), 8.0, None)
    chroma = 0.06 * _band_noise(rng, (size, size, 3), 4.0, None)
    return np.clip(0.5 + lum[:, :, None] + chroma, 0.0, 1.0)


def _wood(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Planks of wood: grain lines along x bent by smooth noise, a tone per plank."""
    rows = np.arange(size, dtype=np.float32)[:, None]
    # The slow bend is smooth: draw it 8x smaller and upsample (a 30-texel blur at full size is slow).
    coarse = cv2.resize(_band_noise(rng, (size // 8, size // 8), 30.0 / 8, None), (size, size),
                        interpolation=cv2.INTER_CUBIC)
    warp = 6.0 * coarse + 1.5 * _band_noise(rng, (size, size), 6.0, None)
    period = rng.uniform(7.0, 12.0)
    grain = 0.5 + 0.5 * np.sin(2.0 * np.pi * (rows + warp) / period)
    plank_h = int(rng.integers(90, 160))
    tone = rng.uniform(0.75, 1.15, size // plank_h + 1).astype(np.float32)[np.arange(size) // plank_h][:, None]
    lum = (0.42 + 0.16 * grain + 0.03 * _band_noise(rng, (size, size), 1.0, None)) * tone
    lum[np.arange(size) % plank_h < 2] *= 0.45  # dark seams between planks
    rgb = lum[:, :, None] * np.array([1.0, 0.72, 0.45], np.float32)
    return np.clip(rgb, 0.0, 1.0)


def _foliage(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Overlapping leaves: thousands of green ellipses of random size, tone and angle on dark shade."""
    img = np.zeros((size, size, 3), np.float32)
    img[:] = (0.05, 0.12, 0.04)
    count = size * size // 300
    centres = rng.integers(0, size, (count, 2))
    axes = rng.uniform(5.0, 18.0, (count, 1)) * np.array([[1.0, 0.45]]) * rng.uniform(0.8, 1.2, (count, 2))
    angles = rng.uniform(0.0, 180.0, count)
    greens = np.stack([rng.uniform(0.08, 0.35, count), rng.uniform(0.25, 0.7, count),
                       rng.uniform(0.04, 0.25, count)], axis=1)
    for (cx, cy), (a, b), ang, col in zip(centres, axes, angles, greens):
        cv2.ellipse(img, (int(cx), int(cy)), (int(a), max(int(b), 1)), float(ang), 0, 360, col.tolist(), -1,
                    cv2.LINE_AA)
    img += 0.02 * _band_noise(rng, (size, size), 1.0, None)[:, :, None]
    return np.clip(img, 0.0, 1.0)


def _tiles(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Ceramic tiles: a grid of tiles, each its own glaze tone with mottling, in pale grout."""
    tile = int(rng.integers(48, 96))
    grout = max(2, tile // 16)
    n = size // tile + 1
    base = np.array([0.55, 0.6, 0.7], np.float32) * rng.uniform(0.8, 1.2, 3).astype(np.float32)
    tones = np.clip(base[None, None, :] * rng.uniform(0.6, 1.3, (n, n, 1)).astype(np.float32), 0, 1)
    idx = np.arange(size) // tile
    img = tones[idx[:, None], idx[None, :]]
    img = img + 0.04 * _band_noise(rng, (size, size), 3.0, None)[:, :, None]
    in_grout = (np.arange(size) % tile) < grout
    img[in_grout, :, :] = 0.82
    img[:, in_grout, :] = 0.82
    return np.clip(img, 0.0, 1.0)


def _dark(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """A dimly lit surface: mean about 0.07 with weak, coarse and fine, structure."""
    lum = 0.07 + 0.02 * _band_noise(rng, (size, size), 12.0, None) + 0.012 * _band_noise(rng, (size, size), 1.5, None)
    return np.clip(lum[:, :, None] * np.array([1.0, 0.95, 1.05], np.float32), 0.0, 1.0)


#: Generators of the procedural textures, by name.
_PROCEDURAL = {"low-texture": _low_texture, "noise": _noise, "wood": _wood, "foliage": _foliage,
               "tiles": _tiles, "dark": _dark}


@functools.lru_cache(maxsize=24)
def _cached(name: str, seed: int, metres_per_texel: float | None) -> Texture:
    rng = np.random.default_rng(seed)
    if name == "newsprint":
        img = _newsprint(rng, size=2048)  # 4 m of paper: mirror seams rarely in view
    elif name in _PROCEDURAL:
        img = _PROCEDURAL[name](rng)
    else:
        img = _photo(name)
    if metres_per_texel is None:
        metres_per_texel = PROCEDURAL_METRES_PER_TEXEL.get(
            name, PHOTO_WIDTH_M_BY_NAME.get(name, PHOTO_WIDTH_M) / img.shape[1])
    img = mirror_tile(img.astype(np.float32))
    img.flags.writeable = False  # shared between callers through the cache
    return Texture(img, metres_per_texel, name=name, seed=seed)


def load_texture(name: str, rng=None, metres_per_texel: float | None = None) -> Texture:
    """Load a named wall texture.

    Parameters
    ----------
    name : str
        One of :data:`TEXTURES`: procedural "newsprint" (newspaper-covered
        wall), "low-texture" (smooth, low contrast), "noise" (band-limited
        random), or a photo from ``skimage.data`` (:data:`PHOTO_TEXTURES`).
    rng : None, int or numpy.random.Generator
        Seed of the procedural textures (None means seed 0; a Generator gives
        one draw as the seed, so the texture stays reproducible from
        ``Texture.seed``). Photos ignore it.
    metres_per_texel : float, optional
        Physical texel size, metres; default: photos span 2 m, procedural
        textures use :data:`PROCEDURAL_METRES_PER_TEXEL`, brick, grass and gravel
        span about 1 m.

    Returns
    -------
    Texture
        ``image`` float32 (h, w, 3) in [0, 1], read-only and shared (copy it
        before editing), mirror-tiled to at least 1024 texels a side.
    """
    key = normalise_texture_name(name)
    seed = _seed_from(rng) if key in PROCEDURAL_TEXTURES else 0
    if metres_per_texel is not None:
        if not isinstance(metres_per_texel, (int, float, np.integer, np.floating)) or not (
            np.isfinite(metres_per_texel) and metres_per_texel > 0
        ):
            raise InvalidInputError(f"metres_per_texel must be positive, got {metres_per_texel!r}")
        metres_per_texel = float(metres_per_texel)
    return _cached(key, seed, metres_per_texel)
