"""psonn.compat.pyswarms.backend: pyswarms' "Custom Optimization Loop" tutorial as written there
but for its import lines, and each operator and handler against pyswarms' own (pyswarms
installed beside psonn) on the same random numbers."""

import numpy as np
import pytest

import psonn.compat.pyswarms.backend as P
from psonn.compat.pyswarms.backend.handlers import BoundaryHandler, VelocityHandler
from psonn.compat.pyswarms.backend.topology import Ring, Star

# pyswarms' tutorial "Writing your own optimization loop", its code cells in order, the two
# import lines of pyswarms swapped for psonn's (its prints kept).
TUTORIAL = """
# Import modules
import numpy as np

# Import sphere function as objective function
from psonn.compat.pyswarms.utils.functions.single_obj import sphere as f

# Import backend modules
import psonn.compat.pyswarms.backend as P
from psonn.compat.pyswarms.backend.topology import Star

# Some more magic so that the notebook will reload external python modules;
# see http://stackoverflow.com/questions/1907993/autoreload-of-modules-in-ipython

my_topology = Star() # The Topology Class
my_options = {'c1': 0.6, 'c2': 0.3, 'w': 0.4} # arbitrarily set
my_swarm = P.create_swarm(n_particles=50, dimensions=2, options=my_options) # The Swarm Class

print('The following are the attributes of our swarm: {}'.format(my_swarm.__dict__.keys()))

iterations = 100 # Set 100 iterations
for i in range(iterations):
    # Part 1: Update personal best
    my_swarm.current_cost = f(my_swarm.position) # Compute current cost
    my_swarm.pbest_cost = f(my_swarm.pbest_pos)  # Compute personal best pos
    my_swarm.pbest_pos, my_swarm.pbest_cost = P.compute_pbest(my_swarm) # Update and store

    # Part 2: Update global best
    # Note that gbest computation is dependent on your topology
    if np.min(my_swarm.pbest_cost) < my_swarm.best_cost:
        my_swarm.best_pos, my_swarm.best_cost = my_topology.compute_gbest(my_swarm)

    # Let's print our output
    if i%20==0:
        print('Iteration: {} | my_swarm.best_cost: {:.4f}'.format(i+1, my_swarm.best_cost))

    # Part 3: Update position and velocity matrices
    # Note that position and velocity updates are dependent on your topology
    my_swarm.velocity = my_topology.compute_velocity(my_swarm)
    my_swarm.position = my_topology.compute_position(my_swarm)

print('The best cost found by our swarm is: {:.4f}'.format(my_swarm.best_cost))
print('The best position found by our swarm is: {}'.format(my_swarm.best_pos))
"""


@pytest.fixture(autouse=True)
def elsewhere(tmp_path, monkeypatch):
    # pyswarms' reporter, made on import and by every topology it builds, opens report.log in the
    # working folder: a folder of each test's own, so the checkout stays as it was.
    monkeypatch.chdir(tmp_path)


def pyswarms_backend():
    return pytest.importorskip(
        "pyswarms.backend", reason="pyswarms is not installed (pip install pyswarms)"
    )


def test_the_custom_loop_tutorial_runs_as_written_and_moves_toward_the_sphere_minimum(capsys):
    np.random.seed(4)
    scope = {}
    exec(TUTORIAL, scope)
    swarm = scope["my_swarm"]
    assert swarm.best_cost < 0.01
    np.testing.assert_allclose(scope["f"](swarm.best_pos[None, :]), [swarm.best_cost])
    assert swarm.best_pos.shape == (2,) and np.abs(swarm.best_pos).max() < 0.1
    out = capsys.readouterr().out
    assert "Iteration: 81 | my_swarm.best_cost" in out and "The best cost found" in out


def test_the_custom_loop_tutorial_moves_its_swarm_as_pyswarms_does_on_the_same_seed():
    real = pyswarms_backend()
    ours = TUTORIAL
    theirs = TUTORIAL.replace("psonn.compat.pyswarms", "pyswarms")
    results = []
    for text in (ours, theirs):
        np.random.seed(11)
        scope = {"print": lambda *a, **k: None}
        exec(text, scope)
        results.append(scope["my_swarm"])
    assert real.__name__ == "pyswarms.backend"
    mine, pys = results
    np.testing.assert_array_equal(mine.position, pys.position)
    np.testing.assert_array_equal(mine.pbest_cost, pys.pbest_cost)
    assert mine.best_cost == pys.best_cost


@pytest.mark.parametrize(
    "strategy", ["nearest", "reflective", "periodic", "intermediate", "shrink"]
)
def test_each_boundary_strategy_brings_particles_back_as_pyswarms_does(strategy):
    real = pyswarms_backend()
    lb, ub = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 6.0])
    rng = np.random.default_rng(3)
    last = rng.uniform(lb, ub, size=(40, 3))
    moved = last + rng.normal(0.0, 1.5, size=(40, 3))
    out = []
    for handler in (BoundaryHandler(strategy), real.handlers.BoundaryHandler(strategy)):
        np.random.seed(5)
        handler(last.copy(), (lb, ub))  # the memory of the strategies that keep one
        out.append(handler(moved.copy(), (lb, ub)))
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-12)
    if strategy != "shrink":  # pyswarms' shrink may leave a particle outside
        assert np.all((out[0] >= lb - 1e-12) & (out[0] <= ub + 1e-12))


def test_the_random_strategy_draws_each_particle_outside_anew_inside_the_bounds():
    # pyswarms 1.3 assigns one draw to every particle outside (the same point for all): psonn
    # draws each particle anew.
    lb, ub = np.array([0.0, 0.0]), np.array([1.0, 2.0])
    position = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, -3.0], [-1.0, 9.0]])
    np.random.seed(2)
    new = BoundaryHandler("random")(position, (lb, ub))
    assert new[0].tolist() == [0.5, 0.5]
    assert np.all((new >= lb) & (new <= ub))
    assert len({tuple(r) for r in new[1:]}) == 3


@pytest.mark.parametrize("strategy", ["unmodified", "adjust", "invert", "zero"])
def test_each_velocity_strategy_acts_as_pyswarms_does(strategy):
    real = pyswarms_backend()
    lb, ub = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    rng = np.random.default_rng(8)
    before = rng.uniform(-1, 1, size=(30, 2))
    position = before + rng.normal(0, 1, size=(30, 2))
    velocity = rng.normal(0, 2, size=(30, 2))
    out = []
    for handler in (VelocityHandler(strategy), real.handlers.VelocityHandler(strategy)):
        handler(velocity.copy(), (-0.5, 0.5), position=before, bounds=(lb, ub))
        out.append(handler(velocity.copy(), (-0.5, 0.5), position=position, bounds=(lb, ub)))
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-12)


def test_a_ring_learns_from_its_k_nearest_particles_as_pyswarms_does():
    real = pyswarms_backend()
    from pyswarms.backend.topology import Ring as PyRing

    rng = np.random.default_rng(1)
    position = rng.uniform(-3, 3, size=(25, 4))
    cost = (position**2).sum(axis=1) + rng.uniform(0, 1, 25)
    for p in (1, 2):
        got = []
        for ring, make in ((Ring(), P.Swarm), (PyRing(), real.swarms.Swarm)):
            s = make(position=position.copy(), velocity=np.zeros_like(position))
            s.pbest_pos, s.pbest_cost = position.copy(), cost.copy()
            got.append(ring.compute_gbest(s, p=p, k=4))
        np.testing.assert_array_equal(got[0][0], got[1][0])
        assert got[0][1] == got[1][1]


def test_a_star_keeps_the_swarms_best_when_no_personal_best_is_below_it():
    s = P.create_swarm(n_particles=5, dimensions=2, options={"c1": 1, "c2": 1, "w": 0.5})
    s.pbest_cost = np.full(5, 3.0)
    s.best_pos, s.best_cost = np.array([9.0, 9.0]), 1.0
    pos, cost = Star().compute_gbest(s)
    assert cost == 1.0 and pos.tolist() == [9.0, 9.0]


def test_a_missing_option_an_unknown_strategy_and_a_discrete_swarm_are_refused_by_name():
    s = P.create_swarm(n_particles=4, dimensions=2, options={"c1": 1.0, "w": 0.5})
    s.best_pos = s.position[0]
    with pytest.raises(KeyError, match="c2"):
        Star().compute_velocity(s)
    with pytest.raises(ValueError, match="unknown boundary strategy 'bounce'"):
        BoundaryHandler("bounce")
    with pytest.raises(ValueError, match="discrete"):
        P.create_swarm(n_particles=4, dimensions=2, discrete=True)
    with pytest.raises(ValueError, match="k must be 1 to the 4 particles"):
        s.pbest_cost = np.zeros(4)
        Ring().compute_gbest(s, p=2, k=9)
