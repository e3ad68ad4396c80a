"""One plotting style for the recording, the comparison view and the figures.

- One hue per axis, everywhere: x, p, φ, τp, Ix, Ŵ1_x share :data:`AXIS_RGB[0]`; y, q, θ, Iy the
  second; z, r, ψ, Iz the third. Rotors 1–4 have four hues of their own.
- A reference (true value, desired value, limit) is the same hue, lighter (Rerun cannot dash a
  line) or dashed (matplotlib), thinner, and drawn on top of the flown or estimated line.
- Every series name carries its unit.
- Y ranges show the steady part: the first :data:`TRANSIENT_S` seconds are left out of the range
  by default (the data is still drawn; on request the range includes them).
"""

from __future__ import annotations

import numpy as np

TRANSIENT_S = 0.5

# Tableau-like hues, colour-blind safe enough and distinct on dark and light backgrounds.
AXIS_RGB = ((228, 26, 28), (77, 175, 74), (55, 126, 184))  # x/p/φ/Ix: red, y/q/θ/Iy: green, z/r/ψ/Iz: blue
# Okabe & Ito (2008), the colour-blind-safe qualitative palette: orange, sky blue, bluish green,
# yellow, blue, vermillion, reddish purple.
OKABE_ITO_RGB = ((230, 159, 0), (86, 180, 233), (0, 158, 115), (240, 228, 66), (0, 114, 178), (213, 94, 0), (204, 121, 167))
# Rotors 1-4: four hues apart from each other under every common colour-vision deficiency (the
# earlier purple/pink and orange/brown pairs were not).
ROTOR_RGB = (OKABE_ITO_RGB[0], OKABE_ITO_RGB[1], OKABE_ITO_RGB[2], OKABE_ITO_RGB[6])
# Shadow estimators beside the control-role one (drawn in the axis hue): hues no axis uses.
ESTIMATOR_RGB = ((152, 78, 163), (255, 127, 0), (166, 86, 40), (247, 129, 191), (23, 190, 207), (188, 189, 34))
NEUTRAL_RGB = (150, 150, 150)
# An event's marker and label, a hue no series uses: near black in the figures (white paper),
# near white in the recording (dotted vertical lines on Rerun's dark background).
EVENT_RGB = (40, 40, 40)
RECORDING_EVENT_RGB = (235, 235, 235)
# A truth shared by every run of a comparison: drawn once, in no run's hue.
SHARED_TRUTH_RGB = (200, 200, 200)
FLOWN_RGB = (255, 90, 60)
DESIRED_RGB = (80, 160, 255)
SETPOINT_RGB = (40, 220, 255)
THRUST_RGB = (255, 200, 0)
# Runs of a comparison: one hue per run, reused cyclically.
RUN_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
RUN_HUE_NAMES = ("blue", "orange", "green", "red", "purple", "brown", "pink", "grey", "olive", "cyan")


def lighter(rgb: tuple[int, int, int], amount: float = 0.5) -> tuple[int, int, int]:
    """The same hue mixed toward white by ``amount`` (0: unchanged, 1: white)."""
    return tuple(int(round(c + (255 - c) * amount)) for c in rgb)  # type: ignore[return-value]


def mpl(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """An RGB triple as matplotlib wants it (0–1)."""
    return tuple(c / 255.0 for c in rgb)  # type: ignore[return-value]


def steady_range(t: np.ndarray, series: list[np.ndarray], include_transient: bool = False,
                 transient_s: float = TRANSIENT_S, pad: float = 0.1, min_span: float = 0.0,
                 whole: list[np.ndarray] | None = None) -> tuple[float, float] | None:
    """A y range that holds every series after the transient (all of it on request) and every
    ``whole`` series (references: desired and true values have no transient) over the whole
    flight, padded by ``pad`` of the span on each side; None when there is nothing finite."""
    t = np.asarray(t, dtype=float)
    keep = np.ones(len(t), bool) if include_transient or len(t) == 0 or t[-1] - t[0] <= 2 * transient_s else t >= t[0] + transient_s
    values = [np.asarray(s, dtype=float)[keep[: len(s)]] if np.ndim(s) and len(s) == len(t) else np.atleast_1d(np.asarray(s, dtype=float))
              for s in series]
    values += [np.atleast_1d(np.asarray(s, dtype=float)) for s in (whole or [])]
    values = [v[np.isfinite(v)] for v in values]
    values = [v for v in values if v.size]
    if not values:
        return None
    lo, hi = min(float(v.min()) for v in values), max(float(v.max()) for v in values)
    span = max(hi - lo, min_span, 1e-12 * max(1.0, abs(hi)))
    mid = 0.5 * (lo + hi)
    lo, hi = min(lo, mid - span / 2), max(hi, mid + span / 2)
    return lo - pad * span, hi + pad * span


def legend_fraction(n_series: int, plot_px: float = 280.0) -> float:
    """The share of a plot's height a top legend of ``n_series`` rows takes in a plot
    ``plot_px`` high (280: a third of a 1080p screen), measured on Rerun 0.41: 23 px a row plus
    14 px of margins."""
    return min(0.7, (23.0 * n_series + 14.0) / plot_px)


def plot_height_px(rows: int, screen_px: float = 840.0) -> float:
    """About how high each plot of a column of ``rows`` plots is on a 1080p screen."""
    return screen_px / max(rows, 1)


def room_for_legend(y_range: tuple[float, float] | None, data: list[tuple[np.ndarray, np.ndarray]], n_series: int,
                    right_share: float = 0.4, plot_px: float = 280.0) -> tuple[float, float] | None:
    """Raise the top of ``y_range`` just enough that a legend in the top right corner (the right
    ``right_share`` of the time axis, :func:`legend_fraction` of the height) covers no data;
    ``data`` is (t, values) per series."""
    if y_range is None:
        return None
    lo, hi = y_range
    right_max = -np.inf
    for t, v in data:
        t, v = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
        if len(t) == 0 or len(t) != len(v):
            continue
        t_end = max((float(np.max(tt)) for tt, _ in data if len(tt)), default=0.0)
        right = t >= t_end * (1.0 - right_share)
        if np.any(right & np.isfinite(v)):
            right_max = max(right_max, float(np.max(v[right & np.isfinite(v)])))
    if not np.isfinite(right_max):
        return y_range
    h = legend_fraction(n_series, plot_px)
    gap = 0.06 * (hi - lo)
    top = (right_max + gap - h * lo) / (1.0 - h)
    return lo, max(hi, top)
