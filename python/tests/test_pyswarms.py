"""psonn.compat.pyswarms: pyswarms' own documented examples run by changing the import."""

import warnings

import numpy as np
import pytest

from psonn.compat.pyswarms import ApproximationWarning, GlobalBestPSO, LocalBestPSO


def sphere(x):
    # pyswarms.utils.functions.single_obj.sphere
    return (x**2.0).sum(axis=1)


def rastrigin(x):
    # pyswarms.utils.functions.single_obj.rastrigin
    d = x.shape[1]
    return 10.0 * d + (x**2.0 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1)


# pyswarms 1.3's README, "Basic Usage", as written there but for its first import line.
README_EXAMPLE = """
import psonn.compat.pyswarms as ps
from psonn.compat.pyswarms.utils.functions import single_obj as fx

# Set-up hyperparameters
options = {'c1': 0.5, 'c2': 0.3, 'w':0.9}

# Call instance of PSO
optimizer = ps.single.GlobalBestPSO(n_particles=10, dimensions=2, options=options)

# Perform optimization
best_cost, best_pos = optimizer.optimize(fx.sphere, iters=100)
"""


def test_pyswarms_readme_example_runs_with_its_imports_swapped():
    scope = {}
    exec(README_EXAMPLE, scope)
    optimizer, best_cost = scope["optimizer"], scope["best_cost"]
    assert best_cost < 1e-3 and best_cost == optimizer.swarm.best_cost
    assert len(optimizer.cost_history) == len(optimizer.velocity_history) == 100
    assert optimizer.velocity_history[0].shape == (10, 2)
    s = optimizer.swarm
    assert s.pbest_pos.shape == (10, 2) and s.current_cost.shape == (10,)
    assert s.pbest_cost.dtype == np.float64
    # Each particle's best position scores its best cost.
    from psonn.compat.pyswarms.utils.functions import single_obj as fx

    np.testing.assert_allclose(fx.sphere(s.pbest_pos), s.pbest_cost, rtol=1e-6, atol=1e-12)


def test_the_benchmark_functions_have_pyswarms_minima():
    from psonn.compat.pyswarms.utils.functions import single_obj as fx

    for f, at, value in [
        (fx.sphere, [0, 0], 0.0),
        (fx.rastrigin, [0, 0], 0.0),
        (fx.ackley, [0, 0], 0.0),
        (fx.rosenbrock, [1, 1], 0.0),
        (fx.beale, [3, 0.5], 0.0),
        (fx.booth, [1, 3], 0.0),
        (fx.easom, [np.pi, np.pi], -1.0),
        (fx.goldstein, [0, -1], 3.0),
        (fx.himmelblau, [3, 2], 0.0),
        (fx.levi, [1, 1], 0.0),
        (fx.matyas, [0, 0], 0.0),
        (fx.threehump, [0, 0], 0.0),
    ]:
        assert f(np.array([at], dtype=float))[0] == pytest.approx(value, abs=1e-12), f.__name__


def test_the_basic_optimization_example_global_best_sphere():
    # pyswarms docs, "Basic Optimization": GlobalBestPSO on the sphere.
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    optimizer = GlobalBestPSO(n_particles=10, dimensions=2, options=options)
    cost, pos = optimizer.optimize(sphere, iters=1000)
    assert cost < 1e-6 and pos.shape == (2,)
    assert len(optimizer.cost_history) == 1000
    assert np.all(np.diff(optimizer.cost_history) <= 0)
    assert optimizer.swarm.best_cost == cost


def test_the_basic_optimization_example_local_best_sphere():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9, "k": 2, "p": 2}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the k nearest by distance: no approximation to report
        optimizer = LocalBestPSO(n_particles=10, dimensions=2, options=options)
    cost, pos = optimizer.optimize(sphere, iters=1000)
    assert cost < 1e-6
    assert len(optimizer.mean_neighbor_history) == 1000
    # pyswarms' mean_neighbor_cost is its scalar best cost: the lowest personal best.
    assert optimizer.mean_neighbor_history == optimizer.cost_history


@pytest.mark.parametrize("p", [1, 2])
def test_a_local_best_whose_neighbourhood_is_the_whole_swarm_moves_as_the_global_best(p):
    options = {"c1": 1.5, "c2": 1.5, "w": 0.7}
    runs = []
    for optimizer in (
        GlobalBestPSO(12, 3, options, bounds=(-np.ones(3), np.ones(3))),
        LocalBestPSO(12, 3, {**options, "k": 12, "p": p}, bounds=(-np.ones(3), np.ones(3))),
    ):
        np.random.seed(11)
        cost, pos = optimizer.optimize(rastrigin, iters=60, verbose=False)
        runs.append((cost, pos, np.array(optimizer.pos_history)))
    (g_cost, g_pos, g_hist), (l_cost, l_pos, l_hist) = runs
    assert g_cost == l_cost
    np.testing.assert_array_equal(g_pos, l_pos)
    np.testing.assert_array_equal(g_hist, l_hist)


def test_a_local_best_with_small_neighbourhoods_moves_unlike_the_global_best():
    options = {"c1": 1.5, "c2": 1.5, "w": 0.7}
    hists = []
    for optimizer in (
        GlobalBestPSO(12, 3, options, bounds=(-np.ones(3), np.ones(3))),
        LocalBestPSO(12, 3, {**options, "k": 3, "p": 2}, bounds=(-np.ones(3), np.ones(3))),
    ):
        np.random.seed(11)
        optimizer.optimize(rastrigin, iters=60, verbose=False)
        hists.append(np.array(optimizer.pos_history))
    assert not np.array_equal(hists[0], hists[1])


def test_a_local_best_in_bounds_of_different_widths_says_where_it_measures_distance():
    bounds = (np.array([0.0, -10.0]), np.array([1.0, 10.0]))
    with pytest.warns(ApproximationWarning, match="unit box"):
        LocalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9, "k": 3, "p": 2}, bounds=bounds)


def test_a_static_local_best_or_an_oversized_neighbourhood_is_refused():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9, "k": 3, "p": 2}
    with pytest.raises(ValueError, match="static=True has no psonn equivalent"):
        LocalBestPSO(10, 2, options, static=True)
    with pytest.raises(ValueError, match=r"options\['k'\]: expected 1 to 10"):
        LocalBestPSO(10, 2, {**options, "k": 11})


def test_the_rastrigin_example_with_bounds():
    # pyswarms docs: Rastrigin in [-5.12, 5.12]^2.
    max_bound = 5.12 * np.ones(2)
    min_bound = -max_bound
    bounds = (min_bound, max_bound)
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    np.random.seed(3)
    optimizer = GlobalBestPSO(n_particles=10, dimensions=2, options=options, bounds=bounds)
    cost, pos = optimizer.optimize(rastrigin, iters=1000)
    assert np.all(np.abs(pos) <= 5.12)
    assert cost < 2.5  # a local minimum at worst: 10 particles, as in pyswarms' example
    assert all(np.all(np.abs(p) <= 5.12 + 1e-9) for p in optimizer.pos_history)


def test_a_tolerance_stops_the_call_where_pyswarms_rule_does():
    optimizer = GlobalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9}, ftol=1e-4, ftol_iter=5)
    np.random.seed(6)
    optimizer.optimize(sphere, iters=1000, verbose=False)
    costs = [np.inf] + optimizer.cost_history
    small = [
        abs(costs[i + 1] - costs[i]) < 1e-4 * (1 + abs(costs[i])) for i in range(len(costs) - 1)
    ]
    last = len(small) - 1
    assert last < 999, "the tolerance must end the call early here"
    # It stops at the first iteration i >= ftol_iter whose last five changes were all small.
    assert all(small[last - 4 : last + 1])
    assert not any(i >= 5 and all(small[i - 4 : i + 1]) for i in range(last))


def knapsack(x, value, weight, capacity):
    # pyswarms' Tolerance tutorial's objective: minus the value of the items whose coordinate
    # rounds to 1, less 100 per unit of weight past the capacity.
    take = np.round(x)
    used = take @ np.asarray(weight, dtype=np.float64)
    return -(take @ np.asarray(value, dtype=np.float64) + 100.0 * np.minimum(0.0, capacity - used))


KNAPSACK = dict(value=[7, 7, 1, 5, 9, 8, 7, 5, 8, 6], weight=[10, 4, 4, 3, 7, 3, 2, 3, 2, 8], capacity=50)


def tolerance_tutorial(n_processes):
    # The steps of pyswarms' Tolerance tutorial: 2 particles on a 10-item knapsack in [0, 1]^10,
    # periodic bounds, velocity clamp, vh_strategy 'invert', ftol 1e-3, then ftol_iter 20.
    optimizer = GlobalBestPSO(
        n_particles=2,
        dimensions=10,
        options={"c1": 2, "c2": 2, "w": 0.7},
        bounds=(np.zeros(10), np.ones(10)),
        bh_strategy="periodic",
        ftol=1e-3,
        velocity_clamp=(-0.5, 0.5),
        vh_strategy="invert",
    )
    np.random.seed(0)
    first = optimizer.optimize(
        knapsack, iters=1000, n_processes=n_processes, verbose=False, **KNAPSACK
    )
    stopped_at = len(optimizer.cost_history)
    optimizer.ftol_iter = 20
    second = optimizer.optimize(
        knapsack, iters=1000, n_processes=n_processes, verbose=False, **KNAPSACK
    )
    return first, second, stopped_at, optimizer


def test_the_tolerance_tutorial_runs_with_its_processes_and_stops_early():
    (cost1, pos1), (cost2, pos2), stopped_at, optimizer = tolerance_tutorial(n_processes=2)
    assert stopped_at < 1000, "ftol 1e-3 with ftol_iter 1 stops at the first unchanged best"
    more = len(optimizer.cost_history) - stopped_at
    assert 21 <= more < 1000, f"ftol_iter 20 runs at least 21 more iterations, ran {more}"
    assert cost2 <= cost1 < 0 and pos2.shape == (10,)
    # The same run evaluated in this process: n_processes splits the rows and changes nothing.
    (c1, p1), (c2, p2), at, _ = tolerance_tutorial(n_processes=None)
    assert (c1, c2, at) == (cost1, cost2, stopped_at)
    np.testing.assert_array_equal(p2, pos2)


def test_velocity_handlers_that_act_outside_the_bounds_move_as_unmodified():
    runs = []
    for vh in ("unmodified", "invert", "zero"):
        optimizer = GlobalBestPSO(
            10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9}, bounds=(-np.ones(2), np.ones(2)), vh_strategy=vh
        )
        np.random.seed(1)
        runs.append(optimizer.optimize(rastrigin, 50, verbose=False))
    assert runs[0][0] == runs[1][0] == runs[2][0]


def test_a_linearly_varied_inertia_scales_each_velocity_by_pyswarms_schedule_restarted_each_call():
    # One particle whose every evaluation is its best so far: it is at both its bests, so a
    # move is v <- w v, and each velocity over the one before is the inertia pyswarms'
    # lin_variation gives after iteration i of a call's iters, from 0.9 towards 0.4; a second
    # call starts its schedule again.
    optimizer = GlobalBestPSO(1, 3, {"c1": 0.5, "c2": 0.3, "w": 0.9}, oh_strategy={"w": "lin_variation"})
    calls = iter(range(0, -1000, -1))
    np.random.seed(2)
    for iters in (40, 20):
        optimizer.optimize(lambda x: np.full(len(x), float(next(calls))), iters=iters, verbose=False)
    v = np.array(optimizer.velocity_history)
    schedule = [0.4 + 0.5 * (40 - i) / 40 for i in range(40)] + [0.4 + 0.5 * (20 - i) / 20 for i in range(19)]
    for t, w in enumerate(schedule):
        np.testing.assert_allclose(v[t + 1], w * v[t], rtol=1e-6)


def test_the_options_handler_tutorial_runs():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    optimizer = GlobalBestPSO(
        n_particles=50, dimensions=2, options=options, oh_strategy={"w": "exp_decay", "c1": "lin_variation"}
    )
    np.random.seed(3)
    cost, pos = optimizer.optimize(sphere, iters=100, verbose=False)
    assert cost < 1e-6 and len(optimizer.cost_history) == 100


def test_an_unknown_or_random_option_strategy_is_refused():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    with pytest.raises(ValueError, match="oh_strategy=.*random.*end_opts"):
        GlobalBestPSO(10, 2, options, oh_strategy={"w": "random"})
    with pytest.raises(ValueError, match="oh_strategy\\['w'\\]: expected one of"):
        GlobalBestPSO(10, 2, options, oh_strategy={"w": "cosine"})


def test_a_negative_tolerance_window_is_refused():
    with pytest.raises(ValueError, match="ftol_iter: expected a whole number"):
        GlobalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9}, ftol=1e-4, ftol_iter=-1)


def test_a_second_optimize_continues_the_same_swarm():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    whole, split = GlobalBestPSO(10, 2, options), GlobalBestPSO(10, 2, options)
    np.random.seed(4)
    cost, pos = whole.optimize(sphere, 60, verbose=False)
    np.random.seed(4)
    split.optimize(sphere, 25, verbose=False)
    cost2, pos2 = split.optimize(sphere, 35, verbose=False)
    # 25 evaluations and 35 more are the 60 of one call: the same moves, costs and best.
    assert cost2 == cost
    np.testing.assert_array_equal(pos2, pos)
    assert split.cost_history == whole.cost_history and len(split.cost_history) == 60
    np.testing.assert_array_equal(np.array(split.pos_history), np.array(whole.pos_history))


def test_reset_starts_a_new_swarm():
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    fresh, reused = GlobalBestPSO(10, 2, options), GlobalBestPSO(10, 2, options)
    reused.optimize(sphere, 20, verbose=False)
    reused.reset()
    assert reused.cost_history == [] and reused.swarm.best_pos is None
    runs = []
    for optimizer in (fresh, reused):
        np.random.seed(9)
        runs.append(optimizer.optimize(sphere, 15, verbose=False))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def wrapped_moves(bh_strategy):
    # Rastrigin in [-1, 1]^3 with fast particles: many moves pass a bound. Every position is
    # the previous one plus the velocity pyswarms would report, brought back into the box.
    bounds = (-np.ones(3), np.ones(3))
    optimizer = GlobalBestPSO(
        16, 3, {"c1": 2.0, "c2": 2.0, "w": 0.9}, bounds=bounds, bh_strategy=bh_strategy
    )
    np.random.seed(5)
    optimizer.optimize(rastrigin, iters=30, verbose=False)
    x = np.array(optimizer.pos_history)
    v = np.array(optimizer.velocity_history)
    return x[:-1] + v[1:], x[1:]


def test_the_periodic_boundary_brings_a_particle_back_from_the_other_side():
    free, placed = wrapped_moves("periodic")
    outside = np.abs(free) > 1.0
    assert outside.sum() > 20, "the case must exercise the walls"
    assert np.all(np.abs(placed) <= 1.0)
    # pyswarms' periodic rule: lb + mod(x - ub, width) above, ub - mod(lb - x, width) below.
    expected = np.where(
        free > 1.0, -1.0 + np.mod(free - 1.0, 2.0), np.where(free < -1.0, 1.0 - np.mod(-1.0 - free, 2.0), free)
    )
    np.testing.assert_allclose(placed, expected, atol=1e-5)


def test_the_nearest_boundary_puts_a_particle_on_the_bound_and_keeps_its_velocity():
    free, placed = wrapped_moves("nearest")
    outside = np.abs(free) > 1.0
    assert outside.sum() > 20, "the case must exercise the walls"
    np.testing.assert_allclose(placed, np.clip(free, -1.0, 1.0), atol=1e-6)


def test_per_dimension_bounds_are_kept():
    bounds = (np.array([0.0, -10.0]), np.array([1.0, 10.0]))
    optimizer = GlobalBestPSO(12, 2, {"c1": 1.5, "c2": 1.5, "w": 0.7}, bounds=bounds)
    cost, pos = optimizer.optimize(
        lambda x: (x[:, 0] - 0.25) ** 2 + (x[:, 1] - 7) ** 2, 300, verbose=False
    )
    assert cost < 1e-6 and abs(pos[0] - 0.25) < 1e-3 and abs(pos[1] - 7) < 1e-3


def test_objective_keywords_are_passed_on():
    optimizer = GlobalBestPSO(10, 3, {"c1": 0.5, "c2": 0.3, "w": 0.9})
    cost, pos = optimizer.optimize(lambda x, a: ((x - a) ** 2).sum(1), 500, verbose=False, a=0.3)
    assert np.allclose(pos, 0.3, atol=1e-3)


def test_np_random_seed_makes_a_script_repeatable():
    runs = []
    for _ in range(2):
        np.random.seed(42)
        runs.append(
            GlobalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9}).optimize(
                sphere, 50, verbose=False
            )
        )
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize(
    "kwargs, option",
    [
        (dict(bh_strategy="reflective"), "bh_strategy"),
        (dict(vh_strategy="adjust"), "vh_strategy"),
        (dict(init_pos=np.zeros((10, 2))), "init_pos"),
        (dict(velocity_clamp=(-0.1, 0.5)), "velocity_clamp"),
        (dict(options={"c1": 0.5, "c2": 0.3, "w": 0.9, "z": 1}), "options"),
    ],
)
def test_an_option_psonn_does_not_have_is_refused_by_name(kwargs, option):
    args = dict(n_particles=10, dimensions=2, options={"c1": 0.5, "c2": 0.3, "w": 0.9})
    args.update(kwargs)
    with pytest.raises(ValueError, match=option):
        GlobalBestPSO(**args)


def test_a_process_count_that_is_not_a_positive_integer_is_refused_by_name():
    optimizer = GlobalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3, "w": 0.9})
    with pytest.raises(ValueError, match="n_processes: expected a positive integer, got 0"):
        optimizer.optimize(sphere, 10, n_processes=0)


def test_missing_options_are_a_key_error_as_in_pyswarms():
    with pytest.raises(KeyError, match="w"):
        GlobalBestPSO(10, 2, {"c1": 0.5, "c2": 0.3})


# pyswarms' example "Training a Neural Network" (iris, 4-20-3, softmax loss), its code as written
# there but for the optimizer's import (and verbose=False).
NEURAL_NETWORK_EXAMPLE = """
# Import modules
import numpy as np
from sklearn.datasets import load_iris

# Import PySwarms
import psonn.compat.pyswarms as ps

# Load the iris dataset
data = load_iris()

# Store the features as X and the labels as y
X = data.data
y = data.target

# Forward propagation
def logits_function(p):
    # Neural network architecture
    n_inputs = 4
    n_hidden = 20
    n_classes = 3

    # Roll-back the weights and biases
    W1 = p[0:80].reshape((n_inputs,n_hidden))
    b1 = p[80:100].reshape((n_hidden,))
    W2 = p[100:160].reshape((n_hidden,n_classes))
    b2 = p[160:163].reshape((n_classes,))

    # Perform forward propagation
    z1 = X.dot(W1) + b1  # Pre-activation in Layer 1
    a1 = np.tanh(z1)     # Activation in Layer 1
    logits = a1.dot(W2) + b2 # Pre-activation in Layer 2
    return logits          # Logits for Layer 2

# Forward propagation
def forward_prop(params):
    logits = logits_function(params)

    # Compute for the softmax of the logits
    exp_scores = np.exp(logits)
    probs = exp_scores / np.sum(exp_scores, axis=1, keepdims=True)

    # Compute for the negative log likelihood
    num_samples = 150
    corect_logprobs = -np.log(probs[range(num_samples), y])
    loss = np.sum(corect_logprobs) / num_samples

    return loss

def f(x):
    n_particles = x.shape[0]
    j = [forward_prop(x[i]) for i in range(n_particles)]
    return np.array(j)

# Initialize swarm
options = {'c1': 0.5, 'c2': 0.3, 'w':0.9}

# Call instance of PSO
dimensions = (4 * 20) + (20 * 3) + 20 + 3
optimizer = ps.single.GlobalBestPSO(n_particles=100, dimensions=dimensions, options=options)

# Perform optimization
cost, pos = optimizer.optimize(f, iters=1000, verbose=False)

def predict(pos):
    logits = logits_function(pos)
    y_pred = np.argmax(logits, axis=1)
    return y_pred

accuracy = (predict(pos) == y).mean()
"""


def test_the_neural_network_example_classifies_iris_as_pyswarms_documents():
    pytest.importorskip("sklearn", reason="scikit-learn is not installed (the iris set)")
    np.random.seed(1)
    scope = {}
    exec(NEURAL_NETWORK_EXAMPLE, scope)
    # Measured on this set: pyswarms 1.0 and 0.987 (seeds 1, 2), the drop-in 0.993 and 0.987.
    assert scope["accuracy"] >= 0.97, scope["accuracy"]
    assert scope["cost"] < 0.1 and scope["cost"] == scope["optimizer"].swarm.best_cost
