"""Input checks shared by the recognition core.

Every public entry point of :mod:`gesturebot.recognition` turns what it is given into a
C-contiguous float64 array through these functions, so that bad input is refused with a
:class:`ValueError` that names the problem *before* anything is computed or stored.
"""

from __future__ import annotations

import numbers

import numpy as np


def as_sequence(
    x: object,
    name: str = "sequence",
    *,
    allow_1d: bool = False,
    min_frames: int = 1,
    max_frames: int | None = None,
    dims: int | None = None,
    max_abs: float | None = None,
) -> np.ndarray:
    """Return ``x`` as a C-contiguous float64 array of shape (frames, dims).

    Raises ``ValueError`` naming the problem when ``x`` is not numeric, not 2-D (or 1-D
    when ``allow_1d``), has too few or too many frames, the wrong number of dimensions
    per frame, any non-finite value, or (with ``max_abs``) a value larger in magnitude.
    """
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged lists and the like
        raise ValueError(f"{name} is not a numeric array: {exc}") from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise ValueError(f"{name} must be numeric, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real, got dtype {arr.dtype}")
    if arr.ndim == 1 and allow_1d:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        shape_hint = "(frames,) or (frames, dims)" if allow_1d else "(frames, dims)"
        raise ValueError(f"{name} must be a 2-D array of shape {shape_hint}, got shape {arr.shape}")
    n, d = arr.shape
    if d == 0:
        raise ValueError(f"{name} has 0 dimensions per frame")
    if n < min_frames:
        raise ValueError(
            f"{name} has {n} frame{'s' if n != 1 else ''}; at least {min_frames} "
            f"{'are' if min_frames != 1 else 'is'} needed"
        )
    if max_frames is not None and n > max_frames:
        raise ValueError(f"{name} has {n} frames, more than the limit of {max_frames}")
    if dims is not None and d != dims:
        raise ValueError(f"{name} has {d} dimensions per frame, but the known gestures have {dims}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    finite = np.isfinite(arr)
    if not finite.all():
        frame, dim = np.argwhere(~finite)[0]
        bad = arr[frame, dim]
        count = int((~finite).sum())
        raise ValueError(
            f"{name} has {count} non-finite value{'s' if count != 1 else ''}; "
            f"the first is {bad} at frame {frame}, dimension {dim}"
        )
    if max_abs is not None:
        big = np.abs(arr) > max_abs
        if big.any():
            frame, dim = np.argwhere(big)[0]
            raise ValueError(
                f"{name} has a value of {arr[frame, dim]:g} at frame {frame}, dimension {dim}; "
                f"values beyond ±{max_abs:g} are not plausible features"
            )
    return arr


#: Any R at least this large allows every cell of any sequence the kernels can hold, so it
#: is clamped here: the kernels' int64 band arithmetic then cannot overflow.
BAND_CLAMP = 1 << 40


#: The kernels' "no band": what :func:`as_band` makes of the API's ``None``.
NO_BAND = -1


def as_band(band: object) -> int:
    """Return the band half-width R as the kernels take it: an int number of frames ≥ 0
    (clamped to ``BAND_CLAMP``), or :data:`NO_BAND` (-1) for None.

    The API says "no band" with ``None``, the numba kernels with -1; this is the one
    place in the recognition core where the first becomes the second. ``ValueError`` for
    anything but None or a non-negative whole number.
    """
    if band is None:
        return NO_BAND
    if isinstance(band, bool) or not isinstance(band, numbers.Integral):
        raise ValueError(
            f"band must be a non-negative whole number of frames or None, got {band!r}"
        )
    if band < 0:
        raise ValueError(f"band must be a non-negative whole number of frames or None, got {band}")
    return min(int(band), BAND_CLAMP)


def positive_int(value: object, name: str, *, minimum: int = 1) -> int:
    """Return ``value`` as an int ≥ ``minimum`` or raise ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be a whole number ≥ {minimum}, got {value!r}")
    return int(value)


def finite_float(
    value: object, name: str, *, minimum: float | None = None, strict: bool = False
) -> float:
    """Return ``value`` as a finite float, optionally bounded below, or raise ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    out = float(value)
    if not np.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (out <= minimum if strict else out < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '≥'} {minimum}, got {value!r}")
    return out
