"""The tree is lint-clean under the project's ruff configuration (ruff.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_is_clean() -> None:
    ruff = Path(sys.executable).parent / "ruff"
    done = subprocess.run(
        [str(ruff), "check", "."], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_ruff_configuration_is_the_projects() -> None:
    config = (ROOT / "ruff.toml").read_text()
    assert "line-length = 100" in config
    for rule in ('"F"', '"E"', '"W"', '"I"', '"D"', '"UP"'):
        assert rule in config, rule
    assert 'convention = "numpy"' in config
