"""psonn.train: the CLI's flags as keywords, the same bits as the CLI, arrays in and out."""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import psonn


def cli_run(cli, tmp_path, *flags):
    out = tmp_path / "cli"
    cli("train", "--quiet", "--out", out, *flags)
    model = json.loads((out / "model.json").read_text())
    with open(out / "convergence.csv") as f:
        rows = list(csv.DictReader(f))
    key = [k for k in rows[0] if k != "iteration"][0]
    return np.array(model["weights"], dtype=np.float32), np.array([float(r[key]) for r in rows])


def test_the_paper_run_gives_the_cli_s_bits(cli, tmp_path):
    weights, convergence = cli_run(
        cli, tmp_path, "--iterations", 300, "--seed", 3, "--backend", "cpu"
    )
    run = psonn.train(iterations=300, seed=3, backend="cpu", progress=False)
    assert run.weights.tobytes() == weights.tobytes()
    np.testing.assert_array_equal(run.convergence, convergence)


@pytest.mark.parametrize("method", ["bp", "lm", "pso-lm"])
def test_every_method_gives_the_cli_s_bits(cli, tmp_path, method):
    flags = ["--method", method, "--iterations", 120, "--seed", 2, "--backend", "cpu"]
    if method == "pso-lm":
        flags += ["--polish-every", 40, "--polish-steps", 20]
    weights, convergence = cli_run(cli, tmp_path, *flags)
    extra = dict(polish_every=40, polish_steps=20) if method == "pso-lm" else {}
    run = psonn.train(method=method, iterations=120, seed=2, backend="cpu", progress=False, **extra)
    assert run.weights.tobytes() == weights.tobytes()
    np.testing.assert_array_equal(run.convergence, convergence)


def test_arrays_give_the_bits_of_the_same_numbers_in_a_csv_file(cli, tmp_path):
    rng = np.random.default_rng(5)
    x = rng.uniform(-2, 2, (80, 2))
    y = np.c_[np.sin(x[:, 0]) * x[:, 1], x[:, 0] ** 2]
    path = tmp_path / "data.csv"
    with open(path, "w") as f:
        f.write("a,b,p,q\n")
        for row in np.c_[x, y]:
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    flags = [
        "--layers",
        "2,6,2",
        "--iterations",
        150,
        "--seed",
        9,
        "--backend",
        "cpu",
        "--range",
        "a=-2:2",
    ]
    weights, convergence = cli_run(
        cli, tmp_path, "--data", path, "--inputs", "a,b", "--outputs", "p,q", *flags
    )
    run = psonn.train(
        x,
        y,
        inputs=["a", "b"],
        outputs=["p", "q"],
        layers=(2, 6, 2),
        iterations=150,
        seed=9,
        backend="cpu",
        range={"a": (-2, 2)},
        progress=False,
    )
    assert run.weights.tobytes() == weights.tobytes()
    np.testing.assert_array_equal(run.convergence, convergence)


def test_the_gpu_backend_gives_the_cli_s_bits_on_it(cli, tmp_path, gpu):
    if gpu["agreement"] != "bit-identical":
        pytest.skip(f"{gpu['name']} is held to the stated bounds, not to the CPU's bits")
    weights, convergence = cli_run(
        cli, tmp_path, "--iterations", 100, "--particles", 64, "--backend", "gpu"
    )
    run = psonn.train(iterations=100, particles=64, backend="gpu", progress=False)
    assert run.weights.tobytes() == weights.tobytes()
    np.testing.assert_array_equal(run.convergence, convergence)


def test_float32_and_fortran_order_train_as_float64():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 1, (40, 2)).astype(np.float32)
    y = (x[:, :1] * x[:, 1:]).astype(np.float32)
    kw = dict(layers=(2, 4, 1), iterations=30, backend="cpu", progress=False)
    a = psonn.train(x, y, **kw)
    b = psonn.train(np.asfortranarray(x.astype(np.float64)), y.astype(np.float64), **kw)
    assert a.weights.tobytes() == b.weights.tobytes()


def test_a_saved_model_predicts_as_the_run(tmp_path):
    run = psonn.train(iterations=50, backend="cpu", progress=False)
    run.save(tmp_path / "run")
    model = psonn.load(tmp_path / "run" / "model.json")
    x = np.array([[0.0, 100.0], [10.0, 120.0], [-5.0, 80.0]])
    predicted = run.predict(x)
    assert predicted.shape == (3, 2)
    np.testing.assert_array_equal(model.predict(x), predicted)
    assert model.inputs == ["theta2_ref", "l2_ref"]
    assert run.summary["method"] == "pso" and run.summary["iterations"] == 50


def test_a_narx_model_simulates_a_record():
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 400)
    y = np.zeros(400)
    for t in range(1, 400):
        y[t] = 0.8 * y[t - 1] + 0.3 * np.tanh(u[t - 1])
    run = psonn.train(
        u,
        y,
        lags="2,2",
        layers=(4, 5, 1),
        split="halves",
        iterations=60,
        backend="cpu",
        progress=False,
    )
    sim = run.model.simulate(u, y)
    assert sim["one_step"].shape == sim["free_run"].shape == (398, 1)
    assert sim["fits"]["free_run"][0]["output"] == "y0"
    with pytest.raises(ValueError, match="simulate"):
        run.predict(u.reshape(-1, 1))


def test_a_state_space_model_trains_from_arrays_and_simulates_as_its_report():
    rng = np.random.default_rng(2)
    u = rng.uniform(-1, 1, 300)
    y = np.zeros(300)
    for t in range(1, 300):
        y[t] = 0.8 * y[t - 1] + 0.3 * np.tanh(u[t - 1])
    run = psonn.train(
        u,
        y,
        model="ss",
        lags=(2, 2),
        hidden=4,
        split="halves",
        iterations=40,
        backend="cpu",
        progress=False,
    )
    assert run.summary["state_space"] == {"states": 2, "hidden": 4}
    assert run.summary["config"]["fit"]["mode"] == "simulation"
    sim = run.model.simulate(u, y)
    assert sim["free_run"].shape == (298, 1)
    assert np.all(np.isfinite(sim["free_run"]))
    with pytest.raises(ValueError, match='model="ss"'):
        psonn.train(u, y, hidden=4, lags=(2, 2), layers=(4, 5, 1), progress=False)


def test_progress_reaches_the_last_iteration():
    seen = []
    psonn.train(
        iterations=200, backend="cpu", progress=lambda i, total, best: seen.append((i, total, best))
    )
    assert seen and seen[-1][0] == 200 and all(t == 200 for _, t, _ in seen)
    assert [i for i, _, _ in seen] == sorted(i for i, _, _ in seen)


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        (dict(particles=0), ValueError, "particles"),
        (dict(particles="many"), ValueError, "particles"),
        (dict(method="sgd"), ValueError, "method"),
        (dict(swarm_size=3), TypeError, "swarm_size"),
        (dict(init_from_arx="yes"), TypeError, "init_from_arx"),
        (dict(json=True), TypeError, "json"),
    ],
)
def test_a_bad_keyword_is_refused_by_name(kwargs, error, text):
    with pytest.raises(error, match=text):
        psonn.train(iterations=5, backend="cpu", progress=False, **kwargs)


@pytest.mark.parametrize(
    "x, y, text",
    [
        (np.array([[0.0, np.nan]]), np.array([[1.0]]), "x: nan at row 0, column 1"),
        (np.zeros((3, 2)), np.array([[1.0], [2.0]]), "y: 2 rows, expected 3"),
        (np.zeros((0, 2)), np.zeros((0, 1)), "x: empty"),
        (np.zeros((2, 2, 2)), np.zeros((2, 1)), "x: expected a \\(rows, columns\\) array"),
    ],
)
def test_bad_arrays_are_refused_naming_the_argument(x, y, text):
    with pytest.raises(ValueError, match=text):
        psonn.train(x, y, backend="cpu", progress=False)


def test_an_array_of_text_is_a_type_error():
    with pytest.raises(TypeError, match="x: expected numbers"):
        psonn.train(np.array([["a", "b"]]), np.array([[1.0]]), backend="cpu")


def test_a_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(OSError, match="nope.csv"):
        psonn.train(
            data=tmp_path / "nope.csv", inputs=["a"], outputs=["b"], layers=(1, 3, 1), backend="cpu"
        )


def test_a_results_folder_that_cannot_be_written_is_an_os_error(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    run = psonn.train(iterations=2, backend="cpu", progress=False)
    with pytest.raises(OSError, match="a-file"):
        run.save(blocker / "run")


def test_a_dataframe_s_column_names_name_the_model_s_columns():
    pd = pytest.importorskip("pandas")
    t = np.linspace(0.0, 1.0, 40)
    x = pd.DataFrame({"theta": t, "reach": t**2})
    y = pd.DataFrame({"force": 2 * t, "flow": t + 1})
    run = psonn.train(x, y, layers=(2, 3, 2), iterations=2, backend="cpu", progress=False)
    assert run.model.inputs == ["theta", "reach"]
    assert run.model.outputs == ["force", "flow"]


def test_a_notice_is_a_user_warning_at_the_caller_s_line_shown_once_per_line(tmp_path):
    script = tmp_path / "caller.py"
    script.write_text(
        textwrap.dedent(
            """\
            import warnings
            import psonn

            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("default")
                for _ in range(2):
                    psonn.train(iterations=2, progress=False)
            for w in caught:
                print(w.category.__name__, w.filename, w.lineno, w.message)
            """
        )
    )
    line = 7
    # No adapter at all (wgpu finds no DX12 adapter on Linux): the automatic backend's notice.
    env = dict(os.environ, WGPU_BACKEND="dx12")
    out = subprocess.run(
        [sys.executable, str(script)], env=env, capture_output=True, text=True, check=True
    )
    notices = [l for l in out.stdout.splitlines() if "using the CPU backend" in l]
    assert len(notices) == 1, out.stdout
    assert notices[0].startswith(f"UserWarning {script} {line} "), out.stdout


def test_an_exception_in_the_progress_callback_stops_the_run_and_resume_finishes_it_bit_for_bit(
    tmp_path,
):
    flags = dict(
        iterations=20000, seed=4, backend="cpu", checkpoint_every=500, out=tmp_path / "run"
    )

    def interrupt(i, total, best):
        if i >= 1000:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match="resume="):
        psonn.train(progress=interrupt, **flags)
    assert (tmp_path / "run" / "checkpoint.bin").exists()
    resumed = psonn.train(progress=False, resume=tmp_path / "run", **flags)
    whole = psonn.train(progress=False, iterations=20000, seed=4, backend="cpu")
    assert resumed.weights.tobytes() == whole.weights.tobytes()
    np.testing.assert_array_equal(resumed.convergence, whole.convergence)


def test_ctrl_c_raises_keyboard_interrupt_promptly_and_leaves_a_checkpoint(tmp_path):
    script = textwrap.dedent(
        f"""
        import signal, sys, psonn
        # Python's own handler, whatever SIGINT disposition this process inherited (a shell
        # starts background jobs with SIGINT ignored, and Python then leaves it ignored).
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("ready", flush=True)
        try:
            psonn.train(iterations=2_000_000, particles=400, backend="cpu", progress=lambda *a: None,
                        checkpoint_every=1000, out={str(tmp_path / "run")!r})
        except KeyboardInterrupt as e:
            print("interrupted:", e, flush=True)
            sys.exit(3)
        """
    )
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    import time

    time.sleep(1.5)
    child.send_signal(signal.SIGINT)
    try:
        out, _ = child.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        child.kill()
        pytest.fail("no KeyboardInterrupt within 20 s of SIGINT")
    assert child.returncode == 3, out
    assert "interrupted: training stopped at iteration" in out
    assert (tmp_path / "run" / "checkpoint.bin").exists()


def test_help_lists_every_flag_of_the_command_as_a_keyword():
    doc = psonn.train.__doc__
    for keyword in ("particles=…", "init_range=…", "init_from_arx=True", "model=…", "seed=…"):
        assert f"    {keyword}: " in doc, keyword
    assert "json=" not in doc, "the summary is Run.summary, not a keyword"
    assert "    grid=…: " in psonn.identify.__doc__
