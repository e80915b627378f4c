"""Reading image files that may be anything: one line naming the file, never a traceback.

:func:`read_image` opens a photograph for a command (``vsynth real``'s figures today; the
image inputs of ``fit`` and ``render``): the header is read first and its declared size
checked against :data:`MAX_PIXELS` before any pixel is decoded (Pillow's decompression-bomb
guard, raised to an error), then the pixels are decoded completely (a truncated file is an
error, not a grey band), and only 8- or 16-bit grey, RGB or RGBA (palette images converted)
images of at least :data:`MIN_SIDE` pixels a side are accepted.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from .errors import InvalidInput

#: The most pixels an input image may declare (8k × 8k; Pillow itself warns beyond 89 M).
MAX_PIXELS = 8192 * 8192
#: The fewest pixels a side: smaller is no photograph to match features in.
MIN_SIDE = 8
_MODES = {"L": "grey", "I;16": "grey", "I;16B": "grey", "I;16L": "grey", "I": "grey", "RGB": "rgb",
          "RGBA": "rgb", "P": "rgb", "LA": "grey", "PA": "rgb", "CMYK": "rgb", "YCbCr": "rgb"}  # fmt: skip


def read_image(path: str, name: str | None = None, *, grey: bool = False) -> np.ndarray:
    """The image at ``path`` → ``(H, W)`` uint8 (``grey``) or ``(H, W, 3)`` uint8 RGB.

    Raises InvalidInput naming ``name`` (default: the path) for a missing or unreadable
    file, a file that is no image Pillow knows, a declared size beyond :data:`MAX_PIXELS`
    or under :data:`MIN_SIDE` a side, a truncated or corrupt image, or an unsupported mode.
    """
    from PIL import Image, UnidentifiedImageError

    name = name or path
    if not os.path.isfile(path):
        raise InvalidInput(f"{name}: {'is a directory' if os.path.isdir(path) else 'no such file'}, not an image")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                w, h = img.size
                if w * h > MAX_PIXELS:
                    raise InvalidInput(f"{name}: declares {w}×{h} pixels, over the {MAX_PIXELS:,} allowed")
                if min(w, h) < MIN_SIDE:
                    raise InvalidInput(f"{name}: {w}×{h} pixels, at least {MIN_SIDE} a side needed")
                if img.mode not in _MODES:
                    raise InvalidInput(f"{name}: unsupported image mode {img.mode!r}")
                img.load()  # decode everything now: a truncated file fails here
                converted = _convert(img, grey)
        truncated = [w for w in caught if "runcated" in str(w.message)]
        if truncated:  # Pillow decoded what was there and warned (TIFF): a partial image is no image
            raise InvalidInput(f"{name}: truncated or corrupt image ({_short(truncated[0].message)})")
    except InvalidInput:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise InvalidInput(f"{name}: not a readable image ({_short(exc)})") from None
    except (OSError, ValueError, SyntaxError, EOFError, MemoryError, IndexError, TypeError) as exc:
        raise InvalidInput(f"{name}: truncated or corrupt image ({_short(exc)})") from None
    return converted


def _convert(img, grey: bool) -> np.ndarray:
    if img.mode.startswith("I"):  # 16- or 32-bit grey: scale to 8 bits by the largest value
        a = np.asarray(img, dtype=np.float64)
        top = a.max() if a.size and a.max() > 255 else 255.0
        a = np.clip(a / top * 255.0, 0, 255).round().astype(np.uint8)
        return a if grey else np.repeat(a[..., None], 3, axis=2)
    return np.asarray(img.convert("L" if grey else "RGB"), dtype=np.uint8)


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:120]
