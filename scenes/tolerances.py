"""Default accuracy bounds, each with the reason for its value.

A scene file may override any of them in its ``[tolerances]`` table (``value`` and ``reason``
both required), so a looser bound is always explained where it is used.
"""

from scenes.model import Tolerance

DEFAULTS: dict[str, Tolerance] = {
    "parity_rel_rmse": Tolerance(
        1e-4,
        "a groove-free surface is shaded by the same formulas on both sides; what remains is float32 "
        "arithmetic in GLSL against Mitsuba's, far below 1e-4",
    ),
    "parity_max_abs_of_peak": Tolerance(
        1e-3,
        "no single pixel of the groove-free surface may differ by more than 0.1 % of the peak: a "
        "convention slip (a half-pixel shift, a missing 1/pi) shows up at once at this level",
    ),
    "center_rel_rmse": Tolerance(
        1e-2,
        "center mode traces the same exact geometry at the same pixel centres; the rest is pixels "
        "whose sample lies within float32 rounding of a facet edge",
    ),
    "facet_agreement": Tolerance(
        0.999,
        "at most 1 pixel in 1000 may see a different facet: those sit on facet edges where float32 "
        "ray parameters decide",
    ),
    "shadow_agreement": Tolerance(
        0.999,
        "at most 1 pixel in 1000 may differ in shadow state: shadow boundaries are edges too",
    ),
    "groove_agreement": Tolerance(
        0.999,
        "at most 1 pixel in 1000 may see a different groove: where two grooves' faces meet, float32 "
        "ray parameters decide which of two coincident surfaces is first",
    ),
    "height_agreement": Tolerance(
        0.999,
        "at most 1 pixel in 1000 may see a point at another height than the reference",
    ),
    "height_agreement_tol": Tolerance(
        1e-5,
        "two hit heights (groove units) are the same point when within 1e-5: float32 positions near "
        "1 carry 1e-7, and the catalogue's smallest feature is 1e-3",
    ),
    "normal_agreement_deg": Tolerance(
        1.0,
        "two normals are the same facet when within 1 degree; distinct facets of the catalogue differ "
        "by far more",
    ),
}
