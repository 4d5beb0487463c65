"""The exported controller (uavland_jax/deploy/, export.py, eval.py --policy-file): the NumPy and C
controllers against the JAX one, open and closed loop, on the shipped pretrained policy and on
every perception and vertical; the shipped files; bad input."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from scripts import eval_script, export_script
from uavland_jax.agents.ddpg.networks import Actor
from uavland_jax.deploy import c_source, export, numpy_controller, onnx_actor
from uavland_jax.deploy.parity import command_gaps, record_jax, replay
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.training.load import SavedPolicy, load_policy

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained" / "ddpg"
WINDOW = 50


def hosts(path: Path) -> dict:
    return {runtime: export.host_controller(path, runtime) for runtime in export.RUNTIMES}


def synthetic_readings(n=16, steps=60, seed=0) -> dict:
    """Readings of UAVs closing in on and descending onto platforms in straight lines, with noise
    (sigma 1) and every 7th reading held, in parity.record_jax's layout: they take every branch
    of the rules (far, near, high, low) without an env to compile."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None, None] * 0.05
    plat = rng.uniform(-10, 10, (1, n, 2)) + rng.uniform(-3, 3, (1, n, 2)) * t
    start = plat[:1] + rng.uniform(-6, 6, (1, n, 2))
    blend = np.minimum(t / (0.6 * t[-1]), 1.0)
    uav = start + (plat - start) * blend
    height = np.broadcast_to(5.0 * (1 - t[..., 0] / t[-1, 0]) + 0.05, (steps, n))
    velocity = np.gradient(uav, 0.05, axis=0)
    truth = np.concatenate([uav, height[..., None], velocity, np.gradient(height, 0.05, axis=0)[..., None], plat,
                            np.zeros((steps, n, 1)), np.gradient(plat, 0.05, axis=0), np.zeros((steps, n, 1))], -1)
    readings = (truth + rng.normal(0, 1.0, truth.shape)).astype(np.float32)
    readings[0, :, 2], readings[0, :, 3:6] = 5.0, 0.0
    for step in range(7, steps, 7):
        readings[step] = readings[step - 1]
    return dict(reading=readings, modes=np.zeros(n, np.int32), alive=np.ones((steps, n), bool))


def replay_jax(saved, recorded) -> np.ndarray:
    """The JAX controller's commands for the recorded readings (its step jitted; no env compiled)."""
    env = Evaluator({}, 1).env
    controller = saved.controller(env)
    readings, n = recorded["reading"], recorded["modes"].shape[0]
    episode = Evaluator({}, 1).episodes_of(Condition("landing", 0.0))[1]
    episode = jax.tree.map(lambda x: jnp.broadcast_to(x[:1], (n,) + x.shape[1:]), episode)
    carry = jax.jit(jax.vmap(controller.init))(jnp.asarray(readings[0]), episode)
    act = jax.jit(jax.vmap(controller.act))
    commands = []
    for reading in readings:
        carry, _ = act(carry, jnp.asarray(reading))
        commands.append(np.asarray(carry[1]))
    return np.stack(commands)


def error_lines(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


def test_the_shipped_policy_loads_and_its_c_files_are_the_exporters():
    controller = numpy_controller.load(PRETRAINED)
    assert controller.settings["format_version"] == numpy_controller.FORMAT_VERSION
    for name, text in c_source.c_files(controller).items():
        assert (PRETRAINED / name).read_text() == text, f"pretrained/ddpg/{name} is stale: run export.py again"
    assert (PRETRAINED / "MODEL_CARD.md").is_file()


@pytest.mark.slow
def test_the_exported_controllers_fly_the_jax_controllers_episodes():
    """Open loop: the JAX episodes' readings through NumPy and C give its commands to float32
    rounding; closed loop: each flies its own episodes to the same landings; the ONNX actor is Flax's."""
    saved = export.exported_policy(PRETRAINED)
    runtimes = hosts(PRETRAINED)
    evaluator = Evaluator({k: (lambda env, h=h: h) for k, h in runtimes.items()}, 8)
    inputs = []
    for sigma in (0.0, 2.0):
        condition = Condition("landing", sigma, WINDOW)
        recorded = record_jax(saved, evaluator, condition)
        inputs.append(recorded["actor_input"][recorded["alive"]])
        landed_jax = recorded["landed"].reshape(4, -1).sum(1)
        for name, host in runtimes.items():
            gaps = command_gaps(replay(host, recorded), recorded, 1e-4)
            # float32's own rounding here is about 4e-4 m/s (benchmarks/export_parity.py).
            assert gaps["max"] < 1e-3 and gaps["within"] > 0.99, (name, sigma, gaps)
            landed = evaluator.run(name, condition)[0]["landed"].reshape(4, -1).sum(1)
            assert np.abs(landed - landed_jax).max() <= 1, (name, sigma, landed, landed_jax)
    sample = np.concatenate(inputs)[:2000]
    actor = Actor(hidden=saved.settings["hidden"])
    flax = np.asarray(actor.apply(saved.params, jnp.asarray(sample)))
    assert np.abs(onnx_actor.run_onnx(PRETRAINED / onnx_actor.ONNX_FILE, sample) - flax).max() < 1e-5


@pytest.mark.parametrize("filter_, vertical", [("kalman", "fixed"), ("kalman", "actor"), ("none", "rules")])
def test_every_perception_and_vertical_agree_in_numpy_c_and_jax(tmp_path, filter_, vertical):
    """The branches the pretrained policy does not take, with a random actor of the right shape."""
    settings = json.loads((PRETRAINED / numpy_controller.SETTINGS_FILE).read_text())
    inputs, outputs = (12 if filter_ == "none" else 8), (3 if vertical == "actor" else 2)
    settings["policy"] = dict(filter=filter_, vertical=vertical, vertical_priority=filter_ == "kalman")
    settings["actor"].update(input_size=inputs, output_size=outputs)
    params = Actor(hidden=16, action_size=outputs).init(jax.random.key(3), jnp.zeros(inputs))["params"]
    settings["actor"]["hidden"] = 16
    weights = {f"{layer}_{kind}": np.asarray(params[layer][kind])
               for layer in ("fc1", "fc2") for kind in ("kernel", "bias")}
    export.write_controller(tmp_path, export.controller_bytes(settings, weights))
    saved = export.exported_policy(tmp_path)
    recorded = synthetic_readings()
    recorded["command"] = replay_jax(saved, recorded)
    for name, host in hosts(tmp_path).items():
        gaps = command_gaps(replay(host, recorded), recorded, 1e-4)
        assert gaps["max"] < 1e-3 and gaps["within"] > 0.99, (name, gaps)


def test_export_writes_a_runs_controller_that_flies_as_the_run(tiny_run, tmp_path, capsys):
    out = tmp_path / "export"
    assert export_script.main(["--checkpoint", str(tiny_run), "--out", str(out), "--no-onnx"]) == 0
    assert "flash" in capsys.readouterr().out
    for name in ("controller.json", "controller.npz", "uavland.h", "uavland.c"):
        assert (out / name).is_file()
    from_run, from_file = load_policy(tiny_run), export.exported_policy(out)
    recorded = synthetic_readings()
    np.testing.assert_array_equal(replay_jax(from_run, recorded), replay_jax(from_file, recorded))  # the same bits
    # Writing the C files of an exported controller again gives the same files.
    again = tmp_path / "again"
    assert export_script.main(["--policy-file", str(out), "--out", str(again), "--no-onnx"]) == 0
    for name in ("controller.json", "uavland.c", "uavland.h"):
        assert (again / name).read_text() == (out / name).read_text()


def test_the_numpy_reference_runs_without_jax():
    script = f"""
import importlib.util, sys
sys.modules["jax"] = None  # importing jax now fails
spec = importlib.util.spec_from_file_location("reference", {str(numpy_controller.__file__)!r})
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
controller = module.load({str(PRETRAINED)!r})
reading = [[1.0, 2.0, 5.0, 0, 0, 0, 1.5, 2.0, 0, 1.0, 0, 0]]
state = controller.init(reading)
for _ in range(3):
    state, command = controller.step(state, reading)
print(command.shape, command.dtype)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(1, 3) float32"


def sealed(folder: Path) -> None:
    """The digest of the files of an export changed by hand, as if export.py had written them."""
    names = json.loads((folder / numpy_controller.DIGEST_FILE).read_text())
    (folder / numpy_controller.DIGEST_FILE).write_text(numpy_controller.digest({n: (folder / n).read_bytes()
                                                                               for n in names}))


def test_bad_exports_get_one_error_line(tmp_path, capsys, monkeypatch):
    other = tmp_path / "other"
    shutil.copytree(PRETRAINED, other)
    settings = json.loads((other / "controller.json").read_text())
    (other / "controller.json").write_text(json.dumps(dict(settings, format_version=99)))
    sealed(other)
    damaged = tmp_path / "damaged"
    shutil.copytree(PRETRAINED, damaged)
    (damaged / "controller.json").write_text(json.dumps({k: v for k, v in settings.items() if k != "kalman"}))
    sealed(damaged)
    for main, argv in ((eval_script.main, ["--policy-file", str(other)]),
                       (eval_script.main, ["--policy-file", str(damaged), "--runtime", "numpy"]),
                       (export_script.main, ["--policy-file", str(other), "--out", str(tmp_path / "o")]),
                       (eval_script.main, ["--policy-file", str(tmp_path / "missing")]),
                       (eval_script.main, ["--controller", "pid", "--runtime", "c"]),
                       (export_script.main, ["--out", str(tmp_path / "o")])):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        assert len(error_lines(capsys)) == 1, argv
    assert not (tmp_path / "o").exists()  # nothing written

    dqn = SavedPolicy("dqn-multi", None, {}, None, None, {})
    monkeypatch.setattr(export_script, "load_policy", lambda *args: dqn)
    with pytest.raises(SystemExit):
        export_script.main(["--checkpoint", str(tmp_path), "--out", str(tmp_path / "o")])
    (line,) = error_lines(capsys)
    assert "dqn-multi" in line and "ddpg, ddpg-faithful, ddpg-2d, ddpg-3d, td3" in line
    assert not (tmp_path / "o").exists()


def test_a_c_compiler_that_refuses_gets_one_line(tmp_path):
    (tmp_path / "uavland.h").write_text("")
    (tmp_path / "uavland.c").write_text("int f(void) { return; }\n")  # -Werror: a return without a value
    with pytest.raises(c_source.CompileError, match="failed"):
        c_source.CLibrary(tmp_path)



def with_weight(folder: Path, value) -> None:
    with np.load(folder / "controller.npz") as weights:
        arrays = dict(weights)
    arrays["fc2_kernel"][3, 1] = value
    np.savez(folder / "controller.npz", **arrays)


def with_settings(folder: Path, change) -> None:
    settings = json.loads((folder / "controller.json").read_text())
    change(settings)
    (folder / "controller.json").write_text(json.dumps(settings))


def truncated(folder: Path) -> None:
    data = (folder / "controller.npz").read_bytes()
    (folder / "controller.npz").write_bytes(data[:len(data) // 2])


def flipped(folder: Path) -> None:
    data = bytearray((folder / "controller.json").read_bytes())
    data[100] ^= 0x01
    (folder / "controller.json").write_bytes(bytes(data))


# (how the export is damaged, whether its digest is made again to match, what the error line says)
DAMAGED_EXPORTS = {
    "nan weight, sealed": (lambda f: with_weight(f, np.nan), True, "weights are not all finite"),
    "inf weight, sealed": (lambda f: with_weight(f, np.inf), True, "weights are not all finite"),
    "nan weight": (lambda f: with_weight(f, np.nan), False, "controller.npz is damaged"),
    "truncated weights, sealed": (truncated, True, "cannot read the actor's weights"),
    "truncated weights": (truncated, False, "controller.npz is damaged"),
    "hidden disagrees, sealed": (lambda f: with_settings(f, lambda s: s["actor"].update(hidden=32)), True,
                                 "do not fit its settings"),
    "nan setting, sealed": (lambda f: with_settings(f, lambda s: s["env"].update(dt=float("nan"))), True,
                            "env.dt is not finite"),
    "flipped byte": (flipped, False, "controller.json is damaged"),
    "no digest": (lambda f: (f / "digest.json").unlink(), False, "has no digest.json"),
}


@pytest.mark.parametrize("case", DAMAGED_EXPORTS)
def test_a_damaged_export_is_refused_by_every_reader(case, tmp_path, capsys):
    """eval.py (JAX and NumPy), export.py and the NumPy reference's load: one line naming the defect,
    exit 2, the damaged folder as it was, nothing written."""
    damage, seal, says = DAMAGED_EXPORTS[case]
    folder = tmp_path / "export"
    shutil.copytree(PRETRAINED, folder)
    damage(folder)
    if seal:
        sealed(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    for main, argv in ((eval_script.main, ["--policy-file", str(folder), "--episodes", "2"]),
                       (eval_script.main, ["--policy-file", str(folder), "--runtime", "numpy", "--episodes", "2"]),
                       (export_script.main, ["--policy-file", str(folder), "--out", str(tmp_path / "out")])):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        (line,) = error_lines(capsys)
        assert exit_.value.code == 2 and says in line, (argv, line)
    with pytest.raises(numpy_controller.FormatError, match=says):
        numpy_controller.load(folder)
    assert not (tmp_path / "out").exists()
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_export_refuses_a_runs_non_finite_actor_before_writing(tmp_path, capsys, monkeypatch):
    saved = export.exported_policy(PRETRAINED)
    params = jax.tree.map(lambda x: x.at[0].set(jnp.nan) if x.ndim == 1 else x, saved.params)
    monkeypatch.setattr(export_script, "load_policy", lambda *args: saved._replace(params=params))
    with pytest.raises(SystemExit) as exit_:
        export_script.main(["--checkpoint", str(tmp_path / "run"), "--out", str(tmp_path / "out")])
    (line,) = error_lines(capsys)
    assert exit_.value.code == 2 and "not all finite" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("out", ["", "."])
def test_export_refuses_the_current_folder(out, capsys):
    with pytest.raises(SystemExit) as exit_:
        export_script.main(["--policy-file", str(PRETRAINED), "--out", out])
    (line,) = error_lines(capsys)
    assert exit_.value.code == 2 and "--out" in line


def test_an_export_is_sealed_last_and_verifies(tmp_path):
    written = export.write_controller(tmp_path, {"controller.json": "{}", "controller.npz": b"\x00"})
    assert [p.name for p in written] == ["controller.json", "controller.npz", "digest.json"]
    assert numpy_controller.read_files(tmp_path) == {"controller.json": b"{}", "controller.npz": b"\x00"}
