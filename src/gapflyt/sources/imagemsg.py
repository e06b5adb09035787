"""Pixels of ROS image messages: ``sensor_msgs/Image`` and ``CompressedImage`` to arrays and back.

The functions work on the messages' fields, so they serve the bag reader and
the bag writer alike and need no ROS install.
"""

from __future__ import annotations

import cv2
import numpy as np

from gapflyt.errors import InvalidInputError

__all__ = [
    "RAW_ENCODINGS", "COMPRESSED_FORMATS", "decode_raw_image", "encode_raw_image",
    "decode_compressed_image", "encode_compressed_image", "mosaic_bayer", "jpeg_components",
]

#: OpenCV names a Bayer pattern by the second row's colours, ROS by the first
#: row's, so ROS ``bayer_rggb8`` is OpenCV's ``BayerBG`` (checked by a test).
_BAYER_TO_RGB = {
    "bayer_rggb8": cv2.COLOR_BayerBG2RGB,
    "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGR2RGB,
    "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
}

#: Channels and bytes per channel of each raw encoding read.
_LAYOUT = {
    "mono8": (1, 1), "8UC1": (1, 1), "rgb8": (3, 1), "bgr8": (3, 1), "rgba8": (4, 1),
    "bgra8": (4, 1), "mono16": (1, 2), "16UC1": (1, 2),
    **{name: (1, 1) for name in _BAYER_TO_RGB},
}

#: Conversions to RGB of the colour encodings that are not RGB already.
_TO_RGB = {"bgr8": cv2.COLOR_BGR2RGB, "bgra8": cv2.COLOR_BGRA2RGB, "rgba8": cv2.COLOR_RGBA2RGB}

#: OpenCV decodes colour as BGR or BGRA: to RGB by channel count.
_DECODED_TO_RGB = {3: cv2.COLOR_BGR2RGB, 4: cv2.COLOR_BGRA2RGB}

#: Encodings of ``sensor_msgs/Image`` that :func:`decode_raw_image` reads.
RAW_ENCODINGS = tuple(_LAYOUT)

#: ``CompressedImage.format`` values written, and the codec each names.
COMPRESSED_FORMATS = {"jpeg": ".jpg", "png": ".png"}


def decode_raw_image(encoding: str, height: int, width: int, step: int, data,
                     is_bigendian: bool = False) -> np.ndarray:
    """Pixels of a ``sensor_msgs/Image`` as RGB uint8 (H, W, 3) or gray uint8 (H, W).

    Bayer mosaics are demosaicked to RGB; 16-bit gray (``mono16``, ``16UC1``)
    is reduced to 8 bits by 1/257, as image files are; alpha is dropped.

    Raises
    ------
    InvalidInputError
        For an encoding outside :data:`RAW_ENCODINGS`, or a data size that does
        not match height × step.
    """
    if encoding not in _LAYOUT:
        raise InvalidInputError(
            f"image encoding {encoding!r} is not supported; supported: {', '.join(RAW_ENCODINGS)}")
    channels, depth = _LAYOUT[encoding]
    buf = np.frombuffer(memoryview(data), dtype=np.uint8)
    row_bytes = width * channels * depth
    if height < 1 or width < 1 or step < row_bytes or buf.size < height * step:
        raise InvalidInputError(
            f"{encoding} image of {width}x{height} px with step {step} needs {height * step} bytes "
            f"(step >= {row_bytes}), got {buf.size}")
    rows = buf[: height * step].reshape(height, step)[:, :row_bytes]
    if depth == 2:
        pixels = rows.copy().view(">u2" if is_bigendian else "<u2").reshape(height, width)
        return (pixels // 257).astype(np.uint8)
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    if encoding in _BAYER_TO_RGB:
        return cv2.cvtColor(np.ascontiguousarray(pixels), _BAYER_TO_RGB[encoding])
    if encoding in _TO_RGB:
        # OpenCV swaps channels in one vectorised pass; numpy's reversed-stride copy is ~20x slower.
        return cv2.cvtColor(pixels, _TO_RGB[encoding])
    return np.ascontiguousarray(pixels)


def mosaic_bayer(rgb: np.ndarray, encoding: str) -> np.ndarray:
    """The Bayer mosaic (H, W) uint8 that a sensor with pattern `encoding` records of `rgb`."""
    if encoding not in _BAYER_TO_RGB:
        raise InvalidInputError(f"{encoding!r} is not a Bayer encoding; use one of {', '.join(_BAYER_TO_RGB)}")
    pattern = encoding[len("bayer_"):-1]
    out = np.empty(rgb.shape[:2], np.uint8)
    for (dy, dx), colour in zip(((0, 0), (0, 1), (1, 0), (1, 1)), pattern):
        out[dy::2, dx::2] = rgb[dy::2, dx::2, "rgb".index(colour)]
    return out


def encode_raw_image(image: np.ndarray, encoding: str) -> tuple[int, int, int, bytes]:
    """Fields ``(height, width, step, data)`` of a ``sensor_msgs/Image`` holding `image`.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W, 3) RGB or (H, W) gray
    encoding : {"rgb8", "bgr8", "mono8", "mono16", "bayer_rggb8", ...}
        ``mono*`` needs a gray image, the others an RGB one; ``mono16`` stores
        value × 257 little-endian.
    """
    img = np.asarray(image)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise InvalidInputError(f"image must be uint8 (H, W) or (H, W, 3), got {img.dtype} {img.shape}")
    gray_encodings = ("mono8", "8UC1", "mono16", "16UC1")
    if (encoding in gray_encodings) != (img.ndim == 2):
        raise InvalidInputError(
            f"encoding {encoding!r} needs a {'gray' if encoding in gray_encodings else 'RGB'} image, "
            f"got shape {img.shape}")
    if encoding in ("mono16", "16UC1"):
        pixels = (img.astype("<u2") * 257).view(np.uint8).reshape(img.shape[0], -1)
    elif encoding in _BAYER_TO_RGB:
        pixels = mosaic_bayer(img, encoding)
    elif encoding == "bgr8":
        pixels = img[..., ::-1]
    elif encoding in ("rgb8", "mono8", "8UC1"):
        pixels = img
    else:
        raise InvalidInputError(f"cannot write encoding {encoding!r}")
    pixels = np.ascontiguousarray(pixels)
    return img.shape[0], img.shape[1], pixels.nbytes // img.shape[0], pixels.tobytes()


def decode_compressed_image(fmt: str, data) -> np.ndarray:
    """Pixels of a ``sensor_msgs/CompressedImage`` (JPEG or PNG) as RGB or gray uint8.

    Raises
    ------
    InvalidInputError
        For ``compressedDepth`` images, or bytes that OpenCV cannot decode.
    """
    if "compresseddepth" in fmt.lower():
        raise InvalidInputError(f"compressed depth images ({fmt!r}) are not supported")
    buf = np.frombuffer(memoryview(data), dtype=np.uint8)
    # A three-component JPEG is decoded by libjpeg straight to RGB: no BGR image to swap afterwards.
    flags = cv2.IMREAD_COLOR_RGB if jpeg_components(buf) == 3 else cv2.IMREAD_UNCHANGED
    img = cv2.imdecode(buf, flags) if buf.size else None
    if img is None:
        raise InvalidInputError(f"cannot decode a compressed image of format {fmt!r} ({buf.size} bytes)")
    if img.dtype == np.uint16:
        img = (img // 257).astype(np.uint8)
    if img.ndim == 3 and flags != cv2.IMREAD_COLOR_RGB:
        img = (cv2.cvtColor(img, _DECODED_TO_RGB[img.shape[2]]) if img.shape[2] in _DECODED_TO_RGB
               else np.ascontiguousarray(img[..., 0]))  # gray with alpha
    return img


#: JPEG start-of-frame markers (SOF0-SOF15 less DHT, JPG and DAC), whose segment gives the component count.
_JPEG_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def jpeg_components(buf: np.ndarray) -> int | None:
    """Number of colour components of a JPEG from its frame header (1 gray, 3 colour, 4 CMYK); None if not a JPEG.

    Only the marker segments before the frame header are walked (a few hundred bytes).
    """
    data = memoryview(buf)
    if len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        length = (data[pos + 2] << 8) | data[pos + 3]
        if marker in _JPEG_SOF_MARKERS:
            return int(data[pos + 9]) if pos + 9 < len(data) else None
        if marker in (0xD9, 0xDA) or length < 2:  # end of image or start of scan before a frame header
            return None
        pos += 2 + length
    return None


def encode_compressed_image(image: np.ndarray, fmt: str = "jpeg", quality: int = 95) -> bytes:
    """JPEG or PNG bytes of an RGB or gray uint8 image, for a ``CompressedImage``."""
    if fmt not in COMPRESSED_FORMATS:
        raise InvalidInputError(f"compressed format must be one of {', '.join(COMPRESSED_FORMATS)}, got {fmt!r}")
    img = np.asarray(image)
    bgr = img[..., ::-1] if img.ndim == 3 else img
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(COMPRESSED_FORMATS[fmt], np.ascontiguousarray(bgr), params)
    if not ok:
        raise InvalidInputError(f"OpenCV could not encode a {img.shape} image as {fmt}")
    return buf.tobytes()
