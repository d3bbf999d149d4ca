"""The compiled kernels (rpr_mechanism.compiled) against the numpy engine, and their cache.

- Every shipped mechanism: forward dynamics, one RK4 step with the efforts held followed by
  the projection onto the loop closure, the regular law's efforts (Eq. 3.18), the modified
  law's efforts (Eq. 3.41) and the singularity distance, for single states and batches of 1, 7
  (seven models side by side) and 500, at random consistent states, against
  rpr_mechanism.mechanism and rpr_mechanism.kinematics.project_onto_closure.  Tolerance 1e-10
  relative to the reference's magnitude: the same few thousand operations on O(1) values in
  another order (Gaussian elimination for LAPACK's LU, Jacobi rotations for LAPACK's eigh),
  measured agreement about 1e-13.
- The cache: a changed description builds its module again; a module that does not carry its
  key, or machine code that does not load, is built again rather than trusted.

Each mechanism is compiled once per test session, into its cache (test/conftest.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from support import random_consistent_states

import rpr_mechanism.mechanism as engine
from rpr_mechanism import load_mechanism
from rpr_mechanism.compiled import compile_mechanism, compiled_path
from rpr_mechanism.kinematics import project_onto_closure

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"
SHIPPED = ("2rpr", "fivebar", "3rpr")
TOLERANCE = 1e-10
STEP = 1e-3


def reference_step(mechanism: engine.Mechanism, q, qd, efforts):
    """The numpy RK4 step of [q, qd]' = [qd, qdd] with the efforts held, then the projection."""
    m = len(mechanism.joint_names)

    def derivative(y: np.ndarray) -> np.ndarray:
        qdd, _ = engine.forward_dynamics(mechanism, y[..., :m], y[..., m:], efforts)
        return np.concatenate((y[..., m:], qdd), axis=-1)

    y = np.concatenate((q, qd), axis=-1)
    k1 = derivative(y)
    k2 = derivative(y + 0.5 * STEP * k1)
    k3 = derivative(y + 0.5 * STEP * k2)
    k4 = derivative(y + STEP * k3)
    y = y + (STEP / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return project_onto_closure(mechanism, y[..., :m], y[..., m:])


def close(ours, theirs) -> None:
    theirs = np.asarray(theirs)
    np.testing.assert_allclose(
        ours, theirs, rtol=0, atol=TOLERANCE * max(1.0, float(np.max(np.abs(theirs))))
    )


def check_against_the_engine(mechanism: engine.Mechanism, q, qd, seed: int) -> None:
    """Every compiled algorithm of ``mechanism`` at (q, qd) against the numpy engine."""
    compiled = compile_mechanism(mechanism)
    rng = np.random.default_rng(seed)
    n = len(mechanism.task_names)
    efforts = rng.normal(scale=5.0, size=q.shape[:-1] + (n,))
    u, u_dot = rng.normal(size=efforts.shape), rng.normal(size=efforts.shape)
    qdd, lam = compiled.forward_dynamics(q, qd, efforts)
    qdd_ref, lam_ref = engine.forward_dynamics(mechanism, q, qd, efforts)
    assert qdd.shape == qdd_ref.shape and lam.shape == lam_ref.shape
    close(qdd, qdd_ref)
    close(lam, lam_ref)
    for ours, theirs in zip(
        compiled.rk4_step(q, qd, efforts, STEP), reference_step(mechanism, q, qd, efforts)
    ):
        close(ours, theirs)
    close(compiled.regular_law_efforts(q, qd, u), engine.regular_law_efforts(mechanism, q, qd, u))
    check_the_modified_law(
        mechanism, compiled.modified_law_efforts(q, qd, u, u_dot), q, qd, u, u_dot
    )
    close(compiled.singularity_distance(q), engine.singularity_distance(mechanism, q))


def check_the_modified_law(mechanism: engine.Mechanism, ours, q, qd, u, u_dot) -> None:
    """Eq. (3.41) against the engine's (the replaced row chosen by the same rule, ROW_TIE)."""
    reference = engine.modified_law_efforts(mechanism, q, qd, u, u_dot)
    scale = TOLERANCE * max(1.0, float(np.max(np.abs(reference))))
    matches = np.all(np.abs(ours - reference) <= scale, axis=-1)
    assert np.all(matches), f"{np.count_nonzero(~matches)} states differ"


@pytest.mark.parametrize("name", SHIPPED)
def test_the_compiled_kernels_equal_the_numpy_engine(name: str) -> None:
    mechanism = load_mechanism(MECHANISMS / name)
    q, qd = random_consistent_states(mechanism, 500, seed=31)
    for i in range(3):
        check_against_the_engine(mechanism, q[i], qd[i], seed=i)
    check_against_the_engine(mechanism, q[:1], qd[:1], seed=10)
    models = engine.Mechanism.stack([mechanism.scaled(s) for s in np.linspace(0.9, 1.1, 7)])
    check_against_the_engine(models, q[:7], qd[:7], seed=11)
    check_against_the_engine(mechanism, q, qd, seed=12)


def fivebar_copy(directory: Path, mass: str | None = None) -> Path:
    """The shipped five-bar in ``directory``, its first mass replaced by ``mass``."""
    shutil.copytree(MECHANISMS / "fivebar", directory)
    if mass is not None:
        urdf = directory / "robot.urdf"
        text = urdf.read_text(encoding="utf-8")
        start = text.index('<mass value="') + len('<mass value="')
        end = text.index('"', start)
        urdf.write_text(text[:start] + mass + text[end:], encoding="utf-8")
    return directory


def built_again(mechanism: engine.Mechanism, capfd: pytest.CaptureFixture) -> bool:
    """Compile ``mechanism``; whether that built its module (the progress line on stderr)."""
    capfd.readouterr()
    compile_mechanism(mechanism)
    return "compiling the kernels of" in capfd.readouterr().err


def a_cache_copy(source: Path, target: Path) -> None:
    """The compiled five-bar of the cache ``source`` copied to ``target`` (times kept)."""
    shutil.copytree(source / "compiled", target / "compiled")


def test_a_built_cache_is_trusted_and_a_changed_description_builds_again(
    derived_mechanisms: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture,
) -> None:
    """A copy of a built cache loads without building; a heavier five-bar builds anew.

    The heavier five-bar's place in the cache first holds the shipped five-bar's module and
    machine code, under a first line that names another key: had that module been trusted, its
    efforts would be the shipped five-bar's.
    """
    shipped = load_mechanism(MECHANISMS / "fivebar")
    compile_mechanism(shipped)
    a_cache_copy(derived_mechanisms, tmp_path / "cache")
    monkeypatch.setenv("RPR_CACHE_DIR", str(tmp_path / "cache"))
    assert not built_again(shipped, capfd)
    heavier = load_mechanism(fivebar_copy(tmp_path / "fivebar", mass="0.75"))
    assert heavier.description.digest != shipped.description.digest
    old, new = compiled_path(shipped), compiled_path(heavier)
    assert new != old
    new.write_text(old.read_text(encoding="utf-8"), encoding="utf-8")
    for file in (old.parent / "__pycache__").glob(f"{old.stem}.*"):
        shutil.copy(file, file.with_name(file.name.replace(old.stem, new.stem)))
    assert built_again(heavier, capfd)
    q, qd = random_consistent_states(heavier, 7, seed=41)
    check_against_the_engine(heavier, q, qd, seed=42)
    efforts = np.ones((7, 2))
    assert not np.allclose(
        compile_mechanism(heavier).forward_dynamics(q, qd, efforts)[0],
        compile_mechanism(shipped).forward_dynamics(q, qd, efforts)[0],
    )


def test_machine_code_that_does_not_load_is_built_again(
    derived_mechanisms: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture,
) -> None:
    shipped = load_mechanism(MECHANISMS / "fivebar")
    compile_mechanism(shipped)
    a_cache_copy(derived_mechanisms, tmp_path / "cache")
    monkeypatch.setenv("RPR_CACHE_DIR", str(tmp_path / "cache"))
    path = compiled_path(shipped)
    damaged = list((path.parent / "__pycache__").glob(f"{path.stem}.forward_into-*.nbc"))
    assert damaged
    for file in damaged:
        file.write_bytes(b"not numba's")
    assert built_again(shipped, capfd)
    assert all(not file.exists() or file.read_bytes() != b"not numba's" for file in damaged)
    q, qd = random_consistent_states(shipped, 7, seed=51)
    check_against_the_engine(shipped, q, qd, seed=52)
