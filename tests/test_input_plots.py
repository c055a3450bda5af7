"""3D rod pictures with equal scales and a side view (issue 15, item 14), on a rod of known
shape: a circular loop in a vertical plane (its top view is a segment)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rodcont.rod.monitors import RodView  # noqa: E402
from rodcont.rod.plots import rod_figure, side_direction  # noqa: E402

ANGLE = np.deg2rad(30.0)  # the loop's plane contains e_z and (cos 30°, sin 30°, 0)
RADIUS = 1.0 / (2 * np.pi)  # a rod of length 1 closed into one circle


def _loop() -> RodView:
    s = np.linspace(0.0, 1.0, 2 * 200 + 1)  # 200 pieces of degree 2
    phi = s / RADIUS
    e = np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0])
    R = RADIUS * ((1 - np.cos(phi))[:, None] * e + np.sin(phi)[:, None] * [0, 0, 1])
    t = np.cos(phi)[:, None] * [0, 0, 1] + np.sin(phi)[:, None] * e
    # frame: rotation by phi about the loop's normal n = e_z × e ... any unit quaternion does
    n = np.cross([0, 0, 1], e)
    q = np.hstack([np.cos(phi / 2)[:, None], np.sin(phi / 2)[:, None] * n])
    z = np.zeros_like(R)
    return RodView(s=s, R=R, t=t, q=q, M=z, F=z, degree=2, turns=1.0, length=1.0, K=(1.0, 1.0, 1.0))


def _extent(ax) -> np.ndarray:
    """(x span, y span) of everything drawn in a 2D axes."""
    pts = np.vstack(
        [c.get_offsets() for c in ax.collections] + [ln.get_xydata() for ln in ax.lines]
    )
    return np.ptp(pts, axis=0)


def test_side_direction_is_the_loop_plane():
    e = side_direction(_loop().R)
    assert abs(abs(e @ [np.cos(ANGLE), np.sin(ANGLE)]) - 1) < 1e-12  # measured 2e-16


def test_equal_scales_and_a_side_view():
    v = _loop()
    fig = rod_figure(v, "UZ1")
    try:
        ax3, side, top = fig.axes  # before: 3D and top view only
        lims = np.array([ax3.get_xlim3d(), ax3.get_ylim3d(), ax3.get_zlim3d()])
        spans = lims[:, 1] - lims[:, 0]
        assert np.ptp(spans) < 1e-12 * spans[0]  # one scale on the three axes
        assert np.allclose(ax3.get_box_aspect(), ax3.get_box_aspect()[0])
        # every point inside the cube (the old mean-centred limits cut the loop)
        assert np.all(v.R >= lims[:, 0]) and np.all(v.R <= lims[:, 1])
        assert ax3.name == "3d" and ax3._focal_length == np.inf  # orthographic: no distortion
        d = 2 * RADIUS  # the loop's diameter, seen face on from the side, edge on from above
        width, height = _extent(side)
        assert abs(width - d) < 0.02 * d and abs(height - d) < 0.02 * d  # stripe: 1.5 % of L
        assert _extent(top)[0] > 0.9 * d * np.cos(ANGLE)
        for a in (side, top):
            assert a.get_aspect() == 1.0  # equal scales in the 2D views
    finally:
        plt.close(fig)
