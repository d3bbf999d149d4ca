"""The layering of README's "Layout", enforced: import-linter's contracts (.importlinter).

`lint-imports` must keep every contract on the tree as it is, and break the right one on a
copy of the packages with one forbidden import added (so that the check can fail). The
contract on rpr_control's imports of rpr_plant lists rpr_plant's modules outside the model
floor by name: a test checks that list against the modules on disk, so that a new module of
rpr_plant is forbidden to rpr_control until someone decides otherwise. README's layout names
every module of every package, and no test module imports another (helpers: test/support.py).
"""

from __future__ import annotations

import ast
import configparser
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rpr_interfaces", "rpr_mechanism", "rpr_plant", "rpr_control", "rpr_analysis")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
MODEL_FLOOR = {"arrays", "markers", "model", "ranges"}
"""The modules of rpr_plant that rpr_control imports (its own copy of the model uses these)."""


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """`lint-imports` on the packages under ROOT with ROOT's .importlinter, no cache."""
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo", "--config", str(root / ".importlinter")],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root), "COLUMNS": "200"},
        capture_output=True,
        text=True,
        timeout=120,
    )


def contract(name: str) -> configparser.SectionProxy:
    """One contract section of .importlinter."""
    config = configparser.ConfigParser()
    config.read(ROOT / ".importlinter")
    return config[f"importlinter:contract:{name}"]


def modules(package: str) -> set[str]:
    """The module names of one package on disk (without __init__)."""
    return {path.stem for path in (ROOT / package).glob("*.py") if path.stem != "__init__"}


def test_every_contract_is_kept() -> None:
    done = lint_imports(ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert re.search(r"Contracts: 4 kept, 0 broken\.", done.stdout), done.stdout


@pytest.mark.parametrize(
    ("module", "line", "broken"),
    [
        ("rpr_interfaces/contract.py", "import rpr_mechanism.errors", "Layers"),
        ("rpr_mechanism/errors.py", "import rpr_plant.model", "Layers"),
        ("rpr_plant/model.py", "import rpr_control.paths", "Layers"),
        ("rpr_control/guard.py", "import rpr_analysis.metrics", "Layers"),
        ("rpr_control/law.py", "import rpr_plant.dynamics", "model floor"),
        ("rpr_plant/markers.py", "import rpr_plant.stepping", "never reaches"),
        ("rpr_plant/dynamics.py", "import rclpy", "pure core"),
        ("rpr_analysis/metrics.py", "import matplotlib.pyplot", "pure core"),
        ("rpr_mechanism/kernels.py", "import rosbags", "pure core"),
    ],
)
def test_a_forbidden_import_breaks_its_contract(
    tmp_path: Path, module: str, line: str, broken: str
) -> None:
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    shutil.copy(ROOT / ".importlinter", tmp_path)
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # noqa\n")
    done = lint_imports(tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Contracts: 3 kept, 1 broken." in done.stdout, done.stdout
    broken_line = next(text for text in done.stdout.splitlines() if text.endswith("BROKEN"))
    assert broken.lower() in broken_line.lower()


def test_the_model_floor_contract_forbids_every_other_plant_module() -> None:
    forbidden = contract("control-model-floor")["forbidden_modules"].split()
    assert set(forbidden) == {f"rpr_plant.{name}" for name in modules("rpr_plant") - MODEL_FLOOR}
    assert MODEL_FLOOR <= modules("rpr_plant")


def test_the_pure_core_contract_names_existing_modules() -> None:
    for source in contract("pure-core")["source_modules"].split():
        package, _, name = source.partition(".")
        assert name in modules(package) if name else (ROOT / package).is_dir(), source


def test_readme_layout_names_every_module() -> None:
    readme = (ROOT / "README.md").read_text()
    layout = readme.split("## Layout", 1)[1].split("```", 2)[1]
    blocks = re.split(r"^(rpr_\w+)/", layout, flags=re.MULTILINE)
    listed: dict[str, set[str]] = {}
    for package, text in zip(blocks[1::2], blocks[2::2]):
        listed.setdefault(package, set()).update(re.findall(r"\b(\w+)\.py\b", text))
    for package in PACKAGES:
        assert modules(package) - listed.get(package, set()) == set(), package


def test_no_test_module_imports_another() -> None:
    # Shared helpers live in test/support.py (conftest.py holds the fixtures).
    for path in sorted((ROOT / "test").glob("*.py")):
        tree = ast.parse(path.read_text())
        imported = {
            alias.name
            for node in ast.walk(tree)
            if isinstance(node, ast.Import)
            for alias in node.names
        } | {
            node.module
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module
        }
        assert not {name for name in imported if name.split(".")[0].startswith("test_")}, path.name
