"""Scene files, `mote run`, pictures and exports: a file is the scene it says, a run on disk
holds the trajectory the simulation took (in either format, and after Ctrl-C or a
divergence), and the exports hold the same numbers."""

import json
import pickle
import signal
import struct
from pathlib import Path

import numpy as np
import pytest

import mote
from mote.__main__ import main
from mote.problems import cloth
from mote.runs import frames, load_run, run_scene, run_simulation, scene_arrays

SCENES = Path(__file__).resolve().parents[2] / "examples" / "scenes"

CHAIN = """
[scene]
gravity = [0.0, -9.8, 0.0]

[[chain]]
count = 6
spacing = 0.1
direction = [1.0, 0.0, 0.0]
mass = 0.02
stiffness = 100
damping = 0.01

[[collider]]
shape = "half_space"
normal = [0.0, 1.0, 0.0]
offset = -0.3
material = { restitution = 0.5, friction = 0.2 }

[integrator]
name = "velocity_verlet"

[run]
dt = 1e-3
duration = 0.5
record_every = 10
"""


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_cloth_100_file_is_the_benchmark_cloth():
    scene = mote.Scene.from_toml(SCENES / "cloth-100.toml")
    reference = cloth(100)
    np.testing.assert_array_equal(scene.positions, reference.positions)
    np.testing.assert_array_equal(scene.masses, reference.masses)
    np.testing.assert_array_equal(scene.pinned, reference.pinned)
    for key in ("pairs", "stiffness", "damping", "rest_length"):
        np.testing.assert_array_equal(scene.springs[key], reference.springs[key])


def test_scene_file_settings_and_integrator():
    file = mote.SceneFile.read(SCENES / "stiff_chain.toml")
    method = file.integrator
    assert isinstance(method, mote.KenCarp4)
    assert method.rtol == 1e-6 and method.atol == (1e-9, 1e-6)
    assert file.run == {"dt": 0.01, "duration": 1.0, "record_every": 1}
    assert file.output == {"format": "auto", "vtk": False, "ply": False, "render": False}
    assert file.scene.particle_count == 20 and file.scene.pinned[0]
    assert "stiff_chain.toml" in repr(file)


def test_a_loaded_scene_writes_reads_and_pickles_to_the_same_scene(tmp_path):
    scene = mote.Scene.from_toml(SCENES / "cloth_on_sphere.toml")
    text = scene.to_toml()
    again = mote.Scene.from_toml(write(tmp_path, text))
    copy = pickle.loads(pickle.dumps(scene))
    runs = []
    for s in (scene, again, copy):
        assert s.colliders == scene.colliders
        sim = mote.Simulation(s, "symplectic_euler")
        sim.advance(1e-4, 2000)  # 0.2 s: the cloth falls 0.2 m, onto the sphere's top
        runs.append(sim.positions)
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])
    assert scene.colliders[0]["shape"] == "sphere" and scene.colliders[0]["radius"] == 0.2
    # A simulation of it pickles mid-run and resumes bit for bit.
    sim = mote.Simulation(scene, "symplectic_euler")
    sim.advance(1e-4, 500)
    resumed = pickle.loads(pickle.dumps(sim))
    sim.advance(1e-4, 500)
    resumed.advance(1e-4, 500)
    np.testing.assert_array_equal(sim.positions, resumed.positions)


def test_a_scene_built_in_python_writes_to_a_file(tmp_path):
    scene = mote.Scene(gravity=(0, -9.8, 0), particle_radius=0.01)
    scene.add_particles([[0, 1, 0], [0.2, 1, 0]], masses=[0.1, 0.3], pinned=[True, False])
    scene.add_springs([[0, 1]], stiffness=50.0, damping=0.1)
    scene.add_collider(mote.Sphere(0.1), position=(0.2, 0.5, 0), material=mote.Material.sticky())
    back = mote.Scene.from_toml(write(tmp_path, scene.to_toml()))
    np.testing.assert_array_equal(back.positions, scene.positions)
    np.testing.assert_array_equal(back.masses, scene.masses)
    np.testing.assert_array_equal(back.pinned, scene.pinned)
    assert back.colliders == scene.colliders
    assert back.colliders[0]["material"] == {"sticky": True, "friction": 0.0}
    # A Python force cannot go into a file.
    scene.add_force(lambda x, v, t: np.zeros_like(x))
    with pytest.raises(mote.SceneFileError, match="user force"):
        scene.to_toml()


def test_a_bad_file_names_its_line_and_key(tmp_path):
    path = write(tmp_path, CHAIN.replace("stiffness = 100", "stifness = 100"))
    with pytest.raises(mote.SceneFileError) as err:
        mote.Scene.from_toml(path)
    e = err.value
    assert (e.line, e.key, e.path) == (10, "chain[0].stifness", str(path))
    assert str(e).startswith(f"{path}:10:1: chain[0].stifness: unknown field")
    assert isinstance(e, mote.SceneError) and isinstance(e, ValueError)
    with pytest.raises(mote.SceneFileError) as err:
        mote.Scene.from_toml(write(tmp_path, CHAIN.replace("mass = 0.02", "mass = -1")))
    assert (err.value.line, err.value.key) == (9, "chain[0].mass")
    with pytest.raises(mote.SceneFileError) as err:
        mote.SceneFile.read(tmp_path / "missing.toml")
    assert err.value.path.endswith("missing.toml") and not hasattr(err.value, "line")
    # The command says so and fails.
    assert main(["run", str(tmp_path / "missing.toml"), "--no-progress"]) == 2
    # So does an output directory it cannot make (a traceback before), for any command.
    blocker = tmp_path / "a file"
    blocker.write_text("")
    assert main(["run", str(write(tmp_path, CHAIN)), "--out", str(blocker / "run"), "--no-progress"]) == 2
    assert main(["report", "stability", "--out", str(blocker / "report"), "--no-progress"]) == 2
    # And a run longer than a run can count (an OverflowError's traceback before; the demo's
    # --seconds 1e300 ran for ever).
    long = ["--duration", "1e300", "--dt", "1e-300", "--out", str(tmp_path / "long"), "--no-progress"]
    assert main(["run", str(write(tmp_path, CHAIN)), *long]) == 2
    assert main(["demo", "--seconds", "1e300", "--out", str(tmp_path / "demo")]) == 2


def expected_frames(integrator, scene, dt, steps, every):
    sim = mote.Simulation(scene, integrator)
    frames = [(sim.time, sim.positions, sim.energy().total())]
    for i in range(steps):
        sim.step(dt)
        if (i + 1) % every == 0:
            frames.append((sim.time, sim.positions, sim.energy().total()))
    return frames


@pytest.mark.parametrize("fmt", ["npz", "hdf5"])
def test_mote_run_writes_the_trajectory_the_simulation_takes(tmp_path, fmt, capsys):
    path = write(tmp_path, CHAIN)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--format", fmt, "--no-progress"]) == 0
    assert "finished: t = 0.5 s after 500 steps, 51 frames" in capsys.readouterr().out
    run = load_run(out)
    assert run["attrs"]["outcome"] == "finished" and run["attrs"]["format"] == fmt
    assert (out / ("trajectory.h5" if fmt == "hdf5" else "trajectory.npz")).exists()
    expected = expected_frames("velocity_verlet", mote.Scene.from_toml(path), 1e-3, 500, 10)
    assert len(run["times"]) == len(expected) == 51
    for k, (t, x, e) in enumerate(expected):
        assert run["times"][k] == t
        np.testing.assert_array_equal(run["positions"][k], x)
        assert run["energy"][k, 3] == e
    # The chain swings down onto the ground at y = -0.3 and is held there.
    assert run["positions"][:, :, 1].min() >= -0.3 - 1e-9
    np.testing.assert_array_equal(run["springs"], np.array([[i, i + 1] for i in range(5)]))
    assert run["pinned"].tolist() == [True] + [False] * 5
    # The tables: one energy row per frame, one stats row per step.
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(energy[:, 0], run["times"])
    np.testing.assert_array_equal(energy[:, 1:], run["energy"])
    stats = np.genfromtxt(out / "stats.csv", delimiter=",", names=True)
    assert len(stats) == 500 and stats["step"][-1] == 500 and stats["force_evaluations"].sum() > 0
    assert (out / "energy.png").stat().st_size > 1000
    assert json.loads((out / "run.json").read_text())["colliders"][0]["shape"] == "half_space"


def test_the_command_overrides_the_file(tmp_path):
    path = write(tmp_path, CHAIN)
    result = run_scene(path, tmp_path / "o", integrator="rk4", dt=2e-3, duration=0.1, record_every=5, progress=False)
    assert (result.steps, result.frames, result.finished) == (50, 11, True)
    assert "Rk4" in load_run(result.out)["attrs"]["integrator"]
    with pytest.raises(mote.InputError, match="whole number of steps"):
        run_scene(path, tmp_path / "p", dt=3e-3, duration=0.1, progress=False)


@pytest.mark.parametrize("fmt", ["npz", "hdf5"])
def test_a_damaged_run_file_is_an_error_naming_it(tmp_path, fmt):
    """A trajectory cut short, or not one at all, raises `InputError` naming the file (it was
    numpy's or zipfile's own error, which named neither the file nor the run); `every` must
    be a whole number >= 1 (0 raised range()'s error, -1 gave no frames and no error)."""
    out = tmp_path / "run"
    sim = mote.Simulation(cloth(4, 1e3), "symplectic_euler")
    run_simulation(sim, out, duration=0.01, dt=1e-3, format=fmt, progress=False)
    with pytest.raises(mote.InputError, match="every: must be a whole number >= 1"):
        frames(out, every=0)
    with pytest.raises(mote.InputError, match="every"):
        frames(out, every=-1)
    assert len(list(frames(out, every=2))) == 6
    # The pictures' counts likewise (each divided by zero, or drew nothing, before).
    from mote import render, viewer

    with pytest.raises(mote.InputError, match="max_frames: must be a whole number >= 1"):
        render.render(out, max_frames=0)
    with pytest.raises(mote.InputError, match="fps"):
        render.render(out, fps=0)
    with pytest.raises(mote.InputError, match="frames: no frame to draw"):
        render.render(out, frames=[])
    with pytest.raises(mote.InputError, match="max_frames"):
        viewer.write_html(out, max_frames=-1)
    path = next(out.glob("trajectory.*"))
    data = path.read_bytes()
    for damaged in (data[: len(data) // 2], b"not a trajectory"):
        path.write_bytes(damaged)
        with pytest.raises(mote.InputError, match="not a readable run trajectory") as info:
            load_run(out)
        assert str(path) in str(info.value)
        with pytest.raises(mote.InputError, match="not a readable run trajectory"):
            list(frames(out))


def test_a_run_stopped_by_ctrl_c_keeps_what_it_ran(tmp_path):
    scene = mote.Scene.from_toml(write(tmp_path, CHAIN))

    def force(x, v, t):
        if t > 0.05:
            raise KeyboardInterrupt
        return np.zeros_like(x)

    scene.add_force(force)
    sim = mote.Simulation(scene, "symplectic_euler")
    result = run_simulation(sim, tmp_path / "o", duration=0.5, dt=1e-3, record_every=10, format="hdf5",
                            progress=False, **scene_arrays(scene))
    assert result.outcome == "interrupted" and "Ctrl-C" in result.message
    run = load_run(result.out)
    # Steps 1..50 ran (the force saw t = 0.05 last), their frames are on disk.
    assert result.steps == 50 and len(run["times"]) == 6
    assert run["times"][-1] == pytest.approx(0.05)
    np.testing.assert_array_equal(run["positions"][-1], sim.positions)


def test_a_diverging_run_says_so_and_keeps_its_frames(tmp_path):
    text = CHAIN.replace("stiffness = 100", "stiffness = 1e7").replace("velocity_verlet", "symplectic_euler")
    out = tmp_path / "o"
    with pytest.warns(mote.StabilityWarning):
        assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--no-progress"]) == 1
    run = load_run(out)
    assert run["attrs"]["outcome"] == "DivergenceError"
    assert np.isfinite(run["positions"]).all() and len(run["times"]) >= 1


def test_render_draws_pictures_and_animations(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    from PIL import Image

    out = tmp_path / "o"
    assert main(["run", str(write(tmp_path, CHAIN)), "--out", str(out), "--no-progress"]) == 0
    assert main(["render", str(out), "--gif", "--mp4", "--frames", "0", "-1"]) == 0
    png = np.asarray(Image.open(out / "frames.png").convert("L"), dtype=float)
    assert png.std() > 5, "the picture is not blank"
    gif = Image.open(out / "animation.gif")
    assert gif.n_frames == 51
    import imageio.v2 as imageio

    with imageio.get_reader(out / "animation.mp4") as video:
        first = video.get_data(0)
    assert first.std() > 5
    with pytest.raises(mote.InputError, match="out of range"):
        mote.render.render(out, frames=[99], gif=False)


def test_the_demo_writes_its_pictures(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--n", "6", "--seconds", "0.5", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cloth-6: 36 particles" in text
    for name in ("frames.png", "animation.gif", "trajectory.npz", "energy.png"):
        assert str(out / name) in text and (out / name).exists()


def test_exports_hold_the_run(tmp_path):
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "o"
    assert main(["run", str(write(tmp_path, CHAIN)), "--out", str(out), "--no-progress", "--vtk", "--ply"]) == 0
    run = load_run(out)
    pvd = (out / "vtk" / "run.pvd").read_text()
    assert pvd.count("<DataSet") == 51 and f'timestep="{float(run["times"][50])!r}"' in pvd
    mesh = meshio.read(out / "vtk" / "frame_00050.vtu")
    np.testing.assert_array_equal(mesh.points, run["positions"][50])
    np.testing.assert_array_equal(mesh.point_data["velocity"], run["velocities"][50])
    np.testing.assert_array_equal(mesh.cells_dict["line"], run["springs"])
    # PLY: the header, then the vertices (x, y, z, vx, vy, vz as doubles), then the edges.
    data = (out / "ply" / "frame_00050.ply").read_bytes()
    header, body = data.split(b"end_header\n", 1)
    assert b"element vertex 6" in header and b"element edge 5" in header
    vertices = np.frombuffer(body[: 6 * 48], dtype="<f8").reshape(6, 6)
    np.testing.assert_array_equal(vertices[:, :3], run["positions"][50])
    edges = np.frombuffer(body[6 * 48:], dtype="<i4").reshape(5, 2)
    np.testing.assert_array_equal(edges, run["springs"])
    assert struct.calcsize("<6d") == 48
    with pytest.raises(SystemExit):
        main(["export", str(out)])  # neither --vtk nor --ply


def test_every_example_scene_runs_a_little(tmp_path):
    for path in sorted(SCENES.glob("*.toml")):
        file = mote.SceneFile.read(path)
        if file.scene.particle_count > 1000:
            continue
        dt = file.run["dt"]
        result = run_scene(file, tmp_path / path.stem, duration=3 * dt, progress=False)
        assert result.finished, (path.name, result.message)


# The dropped KeyboardInterrupt is reported as an unraisable exception: that is the case tested.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_ctrl_c_that_python_drops_still_stops_the_run():
    """Python raises Ctrl-C's KeyboardInterrupt in whatever code runs when it arrives; in a
    weakref callback (a collected object's finaliser) it is printed and dropped. The run loop
    must still stop at its next step."""
    import weakref

    from mote.runs import _Interrupt

    class Thing:
        pass

    with _Interrupt() as interrupt:
        thing = Thing()
        weakref.finalize(thing, interrupt._handle, signal.SIGINT, None)
        del thing  # the handler runs in the finaliser: its KeyboardInterrupt is dropped
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()


def test_ctrl_c_stops_mote_run_and_keeps_what_ran(tmp_path):
    """A real SIGINT to a running `mote run`: it ends with code 130 at a completed step, and
    its trajectory (streamed HDF5) holds the frames up to there, readable."""
    import subprocess
    import sys
    import time

    long_run = CHAIN.replace("duration = 0.5", "duration = 1000.0").replace("record_every = 10", "record_every = 100")
    path = write(tmp_path, long_run)
    out = tmp_path / "o"
    process = subprocess.Popen([sys.executable, "-m", "mote", "run", str(path), "--out", str(out), "--format", "hdf5",
                                "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               # A shell's background job starts with SIGINT ignored, and a child
                               # inherits that: give it the default, as a terminal would.
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    stats = out / "stats.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not stats.exists() or stats.stat().st_size < 100_000):
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, (stdout, stderr)
    assert "interrupted" in stdout and "Ctrl-C" in stdout
    run = load_run(out)
    attrs = run["attrs"]
    assert attrs["outcome"] == "interrupted" and 0 < attrs["steps"] < 1_000_000
    # The last frame is the state at the last completed step.
    assert run["times"][-1] == pytest.approx(attrs["time"], abs=0) and attrs["time"] == pytest.approx(attrs["steps"] * 1e-3)
    assert len(run["times"]) in (attrs["steps"] // 100 + 1, attrs["steps"] // 100 + 2)
    assert np.isfinite(run["positions"]).all()


def test_the_html_viewer_shows_the_particles_in_a_browser(tmp_path):
    """The viewer, loaded in headless Chromium (WebGL by SwiftShader): the screenshot shows
    the particles' colour, so the page is not blank and the 3D scene drew."""
    import shutil
    import subprocess

    pytest.importorskip("plotly")
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium (.ci/run installs Debian's)")
    from PIL import Image

    from mote.viewer import PARTICLE_COLOR

    out = tmp_path / "o"
    assert main(["run", str(write(tmp_path, CHAIN)), "--out", str(out), "--no-progress"]) == 0
    assert main(["render", str(out), "--html"]) == 0
    html = out / "viewer.html"
    assert html.stat().st_size > 1_000_000  # plotly.js inlined: no network needed
    shot = tmp_path / "shot.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                    "--use-angle=swiftshader", "--window-size=900,700", "--virtual-time-budget=8000",
                    f"--screenshot={shot}", html.as_uri()], check=True, capture_output=True, timeout=120)
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    target = np.array([int(PARTICLE_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    near = (np.abs(pixels - target).sum(axis=2) < 60).sum()
    assert near > 50, f"{near} pixels of the particles' colour"


def test_a_scene_pickles_by_its_data_and_with_forces_by_its_calls():
    """A scene built in Python pickles by its data (no copies of the calls kept), own radii,
    rest lengths and colliders included; one with a Python force replays its calls from the
    force on, after the data before it."""
    scene = mote.Scene(gravity=(0, -9.8, 0), drag=0.01, particle_radius=0.02)
    scene.add_particles([[0, 1, 0], [0.1, 1, 0]], masses=[0.1, 0.2], radii=[0.05, 0.0], pinned=[True, False])
    scene.add_particle([0.2, 1, 0], mass=0.3)  # no radius of its own: the scene's 0.02
    scene.add_springs([[0, 1], [1, 2]], stiffness=[1e3, 2e3], damping=0.1, rest_lengths=[0.09, 0.11])
    scene.add_collider(mote.HalfSpace((0, 1, 0), 0.5), material=mote.Material.restitution(0.5))
    copy = pickle.loads(pickle.dumps(scene))
    for name in ("positions", "velocities", "masses", "pinned"):
        np.testing.assert_array_equal(getattr(copy, name), getattr(scene, name))
    for key in ("pairs", "stiffness", "damping", "rest_length"):
        np.testing.assert_array_equal(copy.springs[key], scene.springs[key])
    assert copy.colliders == scene.colliders
    # With a force added midway, and particles after it.
    scene.add_force(_wind)
    scene.add_particles([[0.3, 1, 0]], masses=0.1)
    scene.add_springs([[2, 3]], stiffness=500.0)
    copy = pickle.loads(pickle.dumps(scene))
    assert (copy.particle_count, copy.spring_count, copy.force_count) == (4, 3, 1)
    runs = []
    for s in (scene, copy):
        sim = mote.Simulation(s, "symplectic_euler")
        sim.advance(1e-4, 3000)  # the chain swings down onto the ground at y = 0.5
        runs.append(sim.positions)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0][:, 1].min() >= 0.5 - 1e-9


def _wind(x, v, t):
    f = np.zeros_like(x)
    f[:, 0] = 0.05
    return f


def test_damaged_scene_data_is_refused_not_a_crash():
    scene = mote.Scene.from_toml(SCENES / "bouncing_balls.toml")
    _, (ops,) = scene.__reduce__()
    handle = ops[0][1][0]
    rebuild, (data,) = handle.__reduce__()
    assert rebuild(dict(data)).__reduce__()[1][0]["masses"].shape == data["masses"].shape
    for name, value in (("masses", data["masses"][:3]), ("pairs", np.zeros(3, dtype=np.uint64)),
                        ("positions", np.zeros((2, 2))), ("colliders", "[[collider]]\nshape = 3\n")):
        with pytest.raises(mote.MoteError):
            rebuild({**data, name: value})
    with pytest.raises(mote.InputError, match="missing"):
        rebuild({k: v for k, v in data.items() if k != "drag"})
