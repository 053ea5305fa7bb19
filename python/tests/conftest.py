"""Shared fixtures: the repository, the `agvuav` CLI binary and a scratch Minari folder."""

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def agvuav_bin() -> Path:
    """The CLI the Python side is compared with: $AGVUAV_BIN, else the debug build in the
    target folder README.md's test command uses (it builds it before these tests run)."""
    if "AGVUAV_BIN" in os.environ:
        path = Path(os.environ["AGVUAV_BIN"])
    else:
        target = Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/agvuav/target"))
        path = target / "debug" / "agvuav"
    if not path.is_file():
        pytest.fail(f"no agvuav binary at {path}: build it (cargo build --no-default-features) or set AGVUAV_BIN")
    return path


@pytest.fixture(scope="session")
def run_cli(agvuav_bin):
    def run(*args: str) -> str:
        done = subprocess.run([str(agvuav_bin), *args], cwd=REPO, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"agvuav {' '.join(args)} failed:\n{done.stderr}"
        return done.stdout

    return run


@pytest.fixture()
def minari_root(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root
