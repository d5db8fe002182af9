"""The code base passes the project's lint rules (ruff.toml: ament_flake8 + google pep257)."""

import os
import shutil
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_ruff_reports_no_violation():
    ruff = shutil.which('ruff') or os.path.join(os.path.dirname(sys.executable), 'ruff')
    result = subprocess.run(
        [ruff, 'check', '--no-cache', 'bcr_hop_planner', 'test', 'benchmarks', 'setup.py'],
        cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
