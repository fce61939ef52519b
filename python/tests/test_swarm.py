"""psonn.Swarm: ask/tell on a user's batched objective, resident between calls."""

import numpy as np
import pytest

import psonn


def sphere(x):
    return (x**2).sum(axis=1)


def test_optimize_finds_the_sphere_s_minimum():
    swarm = psonn.Swarm(4, 30, 300, bounds=(-5, 5), seed=2)
    best, position = swarm.optimize(sphere, progress=False)
    assert best < 1e-4 and position.shape == (4,)
    assert swarm.iteration == 300 and swarm.finished
    assert len(swarm.history) == 301
    assert np.all(np.diff(swarm.history) <= 0)


def test_a_fitness_beyond_float32_s_precision_is_minimised_in_float64():
    # 1e9 + small: in float32 every particle would score 1e9 and the swarm would not move on.
    swarm = psonn.Swarm(dimensions=2, particles=20, iterations=300, seed=1)
    best, position = swarm.optimize(lambda x: 1e9 + ((x - 0.3) ** 2).sum(1), progress=False)
    assert best - 1e9 < 1e-6, best - 1e9
    np.testing.assert_allclose(position, [0.3, 0.3], atol=1e-3)
    assert swarm.history.dtype == np.float64 and swarm.history[-1] == best


def test_told_values_are_kept_to_the_last_bit():
    swarm = psonn.Swarm(2, 4, 5, seed=3)
    told = np.array([1.0000000001, 1.0, 0.3333333333333333, 5.0])
    swarm.ask()
    swarm.tell(told)
    assert swarm.personal_best_fitness.tobytes() == told.tobytes()
    assert swarm.best_fitness == 0.3333333333333333


def test_kept_velocities_are_the_swarm_s_own():
    kept = psonn.Swarm(3, 8, 20, seed=4, keep_velocities=True)
    plain = psonn.Swarm(3, 8, 20, seed=4)
    for _ in range(5):
        for s in (kept, plain):
            s.tell(sphere(s.ask()))
        assert kept.velocities.tobytes() == plain.velocities.tobytes()
    assert np.any(kept.velocities != 0)


def test_ask_gives_every_particle_and_the_same_rows_until_told():
    swarm = psonn.Swarm(3, 10, 5, bounds=(-1, 1))
    first = swarm.ask()
    assert first.shape == (10, 3) and first.dtype == np.float64
    assert np.all((first >= -1) & (first <= 1))
    np.testing.assert_array_equal(swarm.ask(), first)
    swarm.tell(sphere(first))
    assert swarm.best_fitness == pytest.approx(sphere(first).min(), rel=1e-6)


def test_the_same_seed_gives_the_same_run():
    runs = [psonn.Swarm(5, 20, 50, seed=11, bounds=(-3, 3)) for _ in range(2)]
    for s in runs:
        s.optimize(sphere, progress=False)
    assert runs[0].history.tobytes() == runs[1].history.tobytes()
    assert runs[0].best_position.tobytes() == runs[1].best_position.tobytes()


def test_coefficients_set_after_the_start_move_the_swarm_as_if_it_had_been_built_with_them():
    built = psonn.Swarm(3, 12, 30, seed=4, bounds=(-2, 2), inertia="0.5", c1=1.25, c2=0.75)
    changed = psonn.Swarm(3, 12, 30, seed=4, bounds=(-2, 2), inertia="0.9", c1=2, c2=2)
    for swarm in (built, changed):
        swarm.tell(sphere(swarm.ask()))
    changed.set_coefficients(0.5, 1.25, 0.75)
    for swarm in (built, changed):
        swarm.optimize(sphere, progress=False)
    assert changed.history.tobytes() == built.history.tobytes()
    assert changed.positions.tobytes() == built.positions.tobytes()


def test_coefficients_are_set_only_between_a_tell_and_the_next_ask():
    swarm = psonn.Swarm(2, 8, 10, seed=1)
    swarm.ask()
    with pytest.raises(RuntimeError, match="tell\\(\\) their fitness first"):
        swarm.set_coefficients(0.5, 1.0, 1.0)
    constricted = psonn.Swarm(2, 8, 10, seed=1, velocity="constriction")
    constricted.tell(sphere(constricted.ask()))
    with pytest.raises(ValueError, match="velocity='inertia'"):
        constricted.set_coefficients(0.5, 1.0, 1.0)


def test_a_checkpoint_resumes_bit_for_bit(tmp_path):
    whole = psonn.Swarm(3, 16, 80, seed=5, bounds=(-2, 2), topology="ring")
    whole.optimize(sphere, progress=False)
    half = psonn.Swarm(3, 16, 80, seed=5, bounds=(-2, 2), topology="ring")
    half.optimize(sphere, 40, progress=False)
    half.checkpoint(tmp_path / "swarm.bin")
    half.close()
    resumed = psonn.Swarm(
        3, 16, 80, seed=5, bounds=(-2, 2), topology="ring", resume=tmp_path / "swarm.bin"
    )
    assert resumed.iteration == 40
    resumed.optimize(sphere, progress=False)
    assert resumed.history.tobytes() == whole.history.tobytes()
    assert resumed.best_position.tobytes() == whole.best_position.tobytes()


def test_a_checkpoint_of_other_settings_is_refused(tmp_path):
    swarm = psonn.Swarm(3, 16, 80, seed=5)
    swarm.optimize(sphere, 3, progress=False)
    swarm.checkpoint(tmp_path / "swarm.bin")
    with pytest.raises(ValueError, match="checkpoint"):
        psonn.Swarm(3, 16, 80, seed=6, resume=tmp_path / "swarm.bin")


def test_tell_refuses_a_wrong_count_nan_and_a_tell_without_ask():
    swarm = psonn.Swarm(2, 8, 10)
    x = swarm.ask()
    with pytest.raises(ValueError, match="7 values for 8 positions"):
        swarm.tell(sphere(x)[:7])
    bad = sphere(x)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN at row 3"):
        swarm.tell(bad)
    swarm.tell(sphere(x))
    with pytest.raises(RuntimeError, match="tell\\(\\) without ask\\(\\)"):
        swarm.tell(sphere(x))


def test_infinite_fitness_marks_an_infeasible_point():
    swarm = psonn.Swarm(2, 8, 20, bounds=(-1, 1), seed=3)
    best, pos = swarm.optimize(lambda x: np.where(x[:, 0] > 0, sphere(x), np.inf), progress=False)
    assert np.isfinite(best) and pos[0] > 0


def test_the_state_is_refused_while_positions_are_out():
    swarm = psonn.Swarm(2, 8, 10)
    swarm.ask()
    with pytest.raises(RuntimeError, match="tell\\(\\) their fitness first"):
        _ = swarm.best_position


def test_a_finished_swarm_asks_no_more():
    swarm = psonn.Swarm(2, 4, 2)
    swarm.optimize(sphere, progress=False)
    with pytest.raises(RuntimeError, match="has run its 2 iterations"):
        swarm.ask()


def test_an_exception_in_the_objective_leaves_the_swarm_where_it_was():
    calls = []

    def flaky(x):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return sphere(x)

    swarm = psonn.Swarm(2, 8, 10, seed=1)
    with pytest.raises(KeyboardInterrupt):
        swarm.optimize(flaky, progress=False)
    swarm.optimize(flaky, progress=False)
    again = psonn.Swarm(2, 8, 10, seed=1)
    again.optimize(sphere, progress=False)
    assert swarm.history.tobytes() == again.history.tobytes()


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        (dict(dimensions=0), ValueError, "dimensions"),
        (dict(particles=0), ValueError, "particles"),
        (dict(inertia=3.0), ValueError, "inertia"),
        (dict(topology="star"), ValueError, "topology"),
        (dict(layers="2,3"), TypeError, "layers"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, error, text):
    args = dict(dimensions=2, particles=8, iterations=10)
    args.update(kwargs)
    with pytest.raises(error, match=text):
        psonn.Swarm(**args)


def rastrigin(x):
    return (10.0 + x**2 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1)


def test_comprehensive_learning_finds_rastrigin_s_minimum_more_often_than_gbest():
    def final(velocity, seed, **k):
        swarm = psonn.Swarm(10, 10, 3000, bounds=(-5.12, 5.12), seed=seed, velocity=velocity, **k)
        best, _ = swarm.optimize(rastrigin, progress=False)
        assert np.all(np.diff(swarm.history) <= 0)
        return best

    clpso = [final("comprehensive", s) for s in range(1, 6)]
    gbest = [final("inertia", s) for s in range(1, 6)]
    assert np.mean(clpso) < 0.5 * np.mean(gbest), (clpso, gbest)


def test_comprehensive_learning_refuses_a_social_acceleration_in_python_s_words():
    with pytest.raises(ValueError, match="leave c2 out") as refused:
        psonn.Swarm(3, 10, 5, velocity="comprehensive", c2=1.0)
    assert "--" not in str(refused.value)
