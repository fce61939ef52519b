"""pyswarms' own plotters (pyswarms installed beside psonn) on the drop-in's histories: the steps of
pyswarms' "Visualization" tutorial with only the optimizer's import changed."""

import os
import tempfile

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

# pyswarms' reporter opens report.log in the working folder when it is imported: a folder of its
# own, so the checkout stays as it was.
_here = os.getcwd()
os.chdir(tempfile.mkdtemp(prefix="pyswarms-report-"))
try:
    plotters = pytest.importorskip(
        "pyswarms.utils.plotters", reason="pyswarms is not installed (pip install pyswarms)"
    )
    formatters = pytest.importorskip("pyswarms.utils.plotters.formatters")
finally:
    os.chdir(_here)

import psonn.compat.pyswarms as ps  # noqa: E402
from psonn.compat.pyswarms.utils.functions import single_obj as fx  # noqa: E402


@pytest.fixture(scope="module")
def optimizer():
    # The tutorial's optimizer: global best on the sphere, 50 particles, 100 iterations.
    np.random.seed(2)
    opt = ps.single.GlobalBestPSO(
        n_particles=50, dimensions=2, options={"c1": 0.5, "c2": 0.3, "w": 0.9}
    )
    opt.optimize(fx.sphere, iters=100, verbose=False)
    return opt


def test_the_cost_history_plots(optimizer):
    ax = plotters.plot_cost_history(cost_history=optimizer.cost_history)
    line = ax.get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), optimizer.cost_history)
    plt.close("all")


def test_the_swarm_animates_over_a_contour_of_the_objective(optimizer, tmp_path):
    mesher = formatters.Mesher(func=fx.sphere)
    animation = plotters.plot_contour(pos_history=optimizer.pos_history, mesher=mesher, mark=(0, 0))
    path = tmp_path / "contour.gif"
    animation.save(path, writer="pillow", dpi=20)
    assert path.stat().st_size > 0
    plt.close("all")


def test_the_swarm_animates_over_the_objectives_surface(optimizer, tmp_path):
    mesher = formatters.Mesher(func=fx.sphere)
    history_3d = mesher.compute_history_3d(optimizer.pos_history)
    assert len(history_3d) == 100 and history_3d[0].shape == (50, 3)
    designer = formatters.Designer(
        limits=[(-1, 1), (-1, 1), (-0.1, 1)], label=["x-axis", "y-axis", "z-axis"]
    )
    animation = plotters.plot_surface(
        pos_history=history_3d, mesher=mesher, designer=designer, mark=(0, 0, 0)
    )
    path = tmp_path / "surface.gif"
    animation.save(path, writer="pillow", dpi=20)
    assert path.stat().st_size > 0
    plt.close("all")
