"""The reports on a reduced sweep (what CI runs): files written, measured orders, stability of
the implicit methods in every stiff cell, typed divergence of forward Euler, no NaN."""

import csv
import json

import pytest

from mote import report
from mote.__main__ import main

EXPECTED_ORDERS = {"forward_euler": 1, "backward_euler": 1, "velocity_verlet": 2, "implicit_midpoint": 2, "rk4": 4}


@pytest.fixture(scope="module")
def accuracy(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    return out, report.accuracy(["harmonic", "projectile", "stiff_chain"], out=out, quick=True, progress=False)


def test_accuracy_orders_on_the_harmonic_oscillator(accuracy):
    _, result = accuracy
    for integrator, order in EXPECTED_ORDERS.items():
        measured = result["orders"]["harmonic"][integrator]
        assert measured is not None and abs(measured - order) < 0.2, f"{integrator}: {measured}"


def test_the_adaptive_ratio_comes_from_interleaved_times(accuracy):
    # The harmonic problem reaches 1e-3 with a fixed step and with an adaptive method in the
    # quick sweep: both are timed again, alternately, and the ratio is of those times.
    _, result = accuracy
    cell = result["adaptive_against_fixed"]["harmonic"]["0.001"]
    duel = cell["duel"]
    assert duel is not None and duel["rounds"] == report.QUICK_DUEL_ROUNDS
    assert duel["fixed"] > 0 and duel["adaptive"] > 0
    assert cell["speedup"] == duel["fixed"] / duel["adaptive"]
    # The sweep's ratio is of the sweep's cheapest runs of each kind; the re-timed ones named
    # are each the cheapest run of their method.
    runs = [r for r in result["runs"] if r["problem"] == "harmonic"]
    fixed = report.cheapest([r for r in runs if r["integrator"] not in report.ADAPTIVE], 1e-3)
    adaptive = report.cheapest([r for r in runs if r["integrator"] in report.ADAPTIVE], 1e-3)
    assert cell["sweep_speedup"] == fixed["wall"] / adaptive["wall"]
    for side in ("fixed", "adaptive"):
        named = cell[side]
        own = report.cheapest([r for r in runs if r["integrator"] == named["integrator"]], 1e-3)
        assert (named["dt"], named["rtol"]) == (own["dt"], own.get("rtol"))
    # A cell where one kind never got there has no ratio and no re-timing.
    assert report._duel("harmonic", [], [adaptive], 2, 1) is None


def test_accuracy_files_and_failures(accuracy):
    out, result = accuracy
    for name in ["accuracy.csv", "accuracy.json", "accuracy.md", "accuracy_harmonic.png"]:
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "accuracy.csv").open()))
    assert len(rows) == len(result["runs"])
    json.loads((out / "accuracy.json").read_text())
    # The stiff chain at these steps diverges under every explicit method: recorded with the
    # step it diverged at, never dropped.
    diverged = [r for r in result["runs"] if r["problem"] == "stiff_chain" and r["integrator"] == "forward_euler"]
    assert diverged and all(r["failure"] and r["failed_at"] for r in diverged)
    assert "diverged at step" in (out / "accuracy.md").read_text()


@pytest.fixture(scope="module")
def stability(tmp_path_factory):
    out = tmp_path_factory.mktemp("stability")
    return out, report.stability(out=out, quick=True, progress=False)


def test_stability_matrix(stability):
    out, result = stability
    for c in result["cells"] + result["extreme"]:
        assert c["finite"], c  # never NaN in the state
    # Stiff cells: k >= 1e6, where the chain's explicit stable step is below 1e-5 s, under every
    # step of the matrix.
    stiff = [c for c in result["cells"] if c["stiffness"] >= 1e6]
    assert stiff
    for c in stiff:
        if c["integrator"] in ("backward_euler", "implicit_midpoint"):
            assert c["outcome"] == "stable", c
        if c["integrator"] == "forward_euler":
            assert c["outcome"] == "diverged" and c["step"] >= 1, c
    for name in ["stability.csv", "stability.json", "stability.md", "stability_stiff_chain.png"]:
        assert (out / name).stat().st_size > 0, name


def test_command_line(tmp_path, capsys):
    assert main(["report", "accuracy", "--problems", "projectile", "--integrators", "rk4", "--quick",
                 "--no-progress", "--out", str(tmp_path)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (tmp_path / "accuracy.md").exists()
