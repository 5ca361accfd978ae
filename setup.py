"""Build hook: stamp the git commit into the package, so that results record it even after a
plain (non-editable) ``pip install .`` (see ``patrolrl.provenance``). All other metadata is in
pyproject.toml."""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

STAMP = "_build_commit.txt"


def _commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty else "") if sha else None


class StampCommit(build_py):
    def run(self) -> None:
        super().run()
        commit = _commit()
        if commit:
            target = Path(self.build_lib) / "patrolrl" / STAMP
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(commit + "\n")


setup(cmdclass={"build_py": StampCommit})
