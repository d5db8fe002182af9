"""README.md is assembled from docs/readme_*.md and names the commands that really exist."""

import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_readme_is_up_to_date_with_its_parts():
    result = subprocess.run([sys.executable, os.path.join(ROOT, 'tools', 'build_readme.py'),
                             '--check'], cwd=ROOT, timeout=60)
    assert result.returncode == 0, 'README.md is stale: run python tools/build_readme.py'


def test_readme_test_command_is_what_ci_runs():
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        readme = stream.read()
    with open(os.path.join(ROOT, '.ci', 'run'), encoding='utf-8') as stream:
        ci = stream.read()
    assert 'make test' in readme and 'make demo' in readme
    assert re.search(r'^make test$', ci, re.MULTILINE)


def test_every_image_the_readme_shows_exists():
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        readme = stream.read()
    images = re.findall(r'!\[[^\]]*\]\(([^)\s]+)\)', readme)
    assert images
    for image in images:
        assert os.path.isfile(os.path.join(ROOT, image)), image
