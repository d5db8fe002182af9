"""The README and docs/ cannot lie: their code runs, their commands exist, their numbers are
what the commands print, and they speak to users (no internal words, no paths outside)."""

from __future__ import annotations

import functools
import importlib.util
import os
from pathlib import Path
import re
import shlex
import subprocess
import sys
import time

from nodeproc import node_environment, stop_process
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
DOCS = sorted((ROOT / 'docs').glob('*.md'))
PAGES = [README, *DOCS]
NEEDS_NODE = '<!-- needs: planner_node -->'
# A page linked before it exists (the real-time machinery): drop it from here once it does.
PENDING_PAGES = {ROOT / 'docs' / 'realtime.md'}
# Pages that exist but that the README does not link yet (link them there, then empty this set).
PENDING_README_LINKS: set[str] = set()
PENDING_COMMANDS: set[str] = set()
INTERNAL_WORDS = re.compile(r'issue \d|\bmine\b|criteria of|\bsessions?\b|helper engineer',
                            re.IGNORECASE)
FENCE = re.compile(r'^```(\w*)\n(.*?)^```$', re.MULTILINE | re.DOTALL)


def read(path: Path) -> str:
    return path.read_text(encoding='utf-8')


def fenced_blocks(path: Path, language: str) -> list[tuple[int, bool, str]]:
    """(line number, needs a running node, code) of every ```language block of ``path``."""
    text = read(path)
    blocks = []
    for match in FENCE.finditer(text):
        if match.group(1) != language:
            continue
        before = text[:match.start()].rstrip('\n').rsplit('\n', 1)[-1].strip()
        blocks.append((text.count('\n', 0, match.start()) + 1, before == NEEDS_NODE,
                       match.group(2)))
    return blocks


def environment() -> dict[str, str]:
    env = node_environment(ament_prefix=sys.prefix)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')])
    env['MUJOCO_GL'] = 'egl'
    return env


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """``bcr-hop ARGS`` of this repository, with this interpreter."""
    return subprocess.run([sys.executable, '-m', 'bcr_hop_planner.cli.main', *args], cwd=ROOT,
                          env=environment(), capture_output=True, text=True, timeout=timeout)


PYTHON_BLOCKS = [(path, line, needs_node, code) for path in PAGES
                 for line, needs_node, code in fenced_blocks(path, 'python')]


def test_the_readme_is_a_user_guide_of_at_most_300_lines():
    text = read(README)
    assert len(text.splitlines()) <= 300
    headings = [line for line in text.splitlines() if line.startswith('## ')]
    order = ['## Set up', '## Quick start as a ROS user', '## Quick start as a Python user',
             '## In a ROS 2 workspace', '## Topics', '## Parameters', '## Use your own robot',
             '## Measured', '## Limits']
    positions = [next(i for i, heading in enumerate(headings) if heading.startswith(wanted))
                 for wanted in order]
    assert positions == sorted(positions), headings
    assert text.count('## In a ROS 2 workspace') == 1
    assert 'make test' in text and 'make demo' in text


def test_the_readme_test_command_is_what_ci_runs():
    assert re.search(r'^make test$', read(ROOT / '.ci' / 'run'), re.MULTILINE)


@pytest.mark.parametrize('path, line, needs_node, code', PYTHON_BLOCKS,
                         ids=[f'{path.name}:{line}' for path, line, _, _ in PYTHON_BLOCKS])
def test_every_python_block_runs_as_written(path, line, needs_node, code, tmp_path):
    node = None
    if needs_node:
        node = subprocess.Popen(
            [sys.executable, '-m', 'bcr_hop_planner.ros.node', '--ros-args', '--params-file',
             str(ROOT / 'config' / 'planner.yaml')],
            cwd=tmp_path, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True)
    block = subprocess.Popen([sys.executable, '-c', code], cwd=tmp_path, env=environment(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180.0
        while block.poll() is None and time.monotonic() < deadline:
            if node is not None and node.poll() is not None:  # the node died: fail at once
                block.kill()
                block.communicate()
                pytest.fail(f'{path.name}:{line}: planner_node exited with {node.returncode} '
                            f'while the block ran:\n{node.stdout.read()[-3000:]}')
            time.sleep(0.1)
        if block.poll() is None:
            block.kill()
        _, stderr = block.communicate()
    finally:
        if node is not None:
            stop_process(node)
    assert block.returncode == 0, (f'{path.name}:{line} fails:\n{stderr[-3000:]}')


def test_the_ros_blocks_are_marked_and_the_others_need_no_node():
    for path, line, needs_node, code in PYTHON_BLOCKS:
        uses_ros = 'rclpy' in code
        assert uses_ros == needs_node, f'{path.name}:{line}: mark it {NEEDS_NODE} iff it uses ROS'
    assert any(needs_node for path, _, needs_node, _ in PYTHON_BLOCKS if path == README)


@functools.lru_cache(maxsize=None)
def command_help(command: str) -> str:
    result = run_cli(command, '--help', timeout=60)
    assert result.returncode == 0, f'bcr-hop {command} --help: {result.stderr}'
    return result.stdout


def makefile_targets() -> set[str]:
    return set(re.findall(r'^([\w-]+):', read(ROOT / 'Makefile'), re.MULTILINE))


def console_scripts() -> set[str]:
    return set(re.findall(r"'([\w-]+) = bcr_hop_planner", read(ROOT / 'setup.py')))


def check_command(words: list[str], where: str) -> None:
    """Fail unless the command ``words`` names exists, with every --flag it passes."""
    if words[:3] == ['ros2', 'run', 'bcr_hop_planner']:
        assert words[3] in console_scripts(), where
        words = words[3:]
    if words[0] == 'bcr-hop' and words[1] in PENDING_COMMANDS:
        return
    if words[0] == 'bcr-hop':
        command = words[1]
        helptext = command_help(command)   # exits 2 for an unknown command
        for flag in (word.split('=')[0] for word in words[2:] if word.startswith('--')):
            assert flag in helptext, f'{where}: bcr-hop {command} has no {flag}'
    elif words[0] == 'make':
        for target in (word for word in words[1:] if '=' not in word):
            assert target in makefile_targets(), f'{where}: no make target {target}'
    elif words[0] in ('python', 'python3') and len(words) > 1:
        if words[1] == '-m' and words[2].startswith('bcr_hop_planner'):
            assert importlib.util.find_spec(words[2]) is not None, where
        elif words[1].endswith('.py'):
            assert (ROOT / words[1]).is_file(), f'{where}: no {words[1]}'


def shell_commands(code: str) -> list[list[str]]:
    """The simple commands of a shell snippet (continuations joined, comments dropped)."""
    commands = []
    for line in code.replace('\\\n', ' ').splitlines():
        line = re.sub(r'\$\([^)]*\)', 'SUBSTITUTED', line)
        lexer = shlex.shlex(line, posix=True, punctuation_chars=';&|<>')
        lexer.commenters = '#'
        words: list[str] = []
        for token in [*lexer, ';']:
            if token and set(token) <= set(';&|<>'):
                if words:
                    commands.append(words)
                words = []
            else:
                words.append(token)
    return commands


def test_the_shell_commands_of_the_readme_and_docs_exist_with_their_flags():
    checked = 0
    for path in PAGES:
        for line, _, code in fenced_blocks(path, 'bash'):
            for words in shell_commands(code):
                check_command(words, f'{path.name}:{line}: {" ".join(words)}')
                checked += 1
        for span in re.findall(r'`((?:bcr-hop|make) [^`]+)`', read(path)):
            words = [word for word in shlex.split(span.replace('[', ' ').replace(']', ' '))
                     if word not in ('/', '|')]
            if words[0] == 'bcr-hop' and words[1].startswith('<'):
                continue
            check_command(words, f'{path.name}: `{span}`')
            checked += 1
    assert checked > 20


def test_the_measured_rows_are_what_their_commands_print():
    result = subprocess.run([sys.executable, str(ROOT / 'tools' / 'build_readme.py'), '--check'],
                            cwd=ROOT, env=environment(), capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]


def load_build_readme():
    spec = importlib.util.spec_from_file_location('build_readme',
                                                  ROOT / 'tools' / 'build_readme.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_table_builder_fails_on_a_missing_part_instead_of_skipping_it(tmp_path):
    build = load_build_readme()
    with pytest.raises(build.BuildError):
        build.splice('# no markers here\n', '| a |\n')
    with pytest.raises(build.BuildError):
        build.splice(f'{build.BEGIN}\n{build.END}\n{build.BEGIN}\n', '| a |\n')
    with pytest.raises(build.BuildError):
        build.sim_row({'passed': True}, 'x', 'cmd')   # no hops
    assert build.splice(f'a\n{build.BEGIN}\nold\n{build.END}\nb\n', 'new\n') == \
        f'a\n{build.BEGIN}\nnew\n{build.END}\nb\n'


def test_the_sim_row_comes_from_the_stored_sim_json():
    build = load_build_readme()
    import json
    report = json.loads(read(Path(build.SIM_JSON)))
    assert report['mode'] == 'ros' and len(report['hops']) == 6 and report['pushes']
    assert build.sim_row(report, 'the ROS node in the loop',
                         '`bcr-hop sim --push --json` (stored: `docs/data/sim_push.json`)') \
        in read(README)


def test_docs_parameters_md_is_generated_from_the_specs():
    result = subprocess.run([sys.executable, '-m', 'bcr_hop_planner.ros.params', '--markdown'],
                            cwd=ROOT, env=environment(), capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert read(ROOT / 'docs' / 'parameters.md') == result.stdout, (
        'regenerate: python -m bcr_hop_planner.ros.params --markdown > docs/parameters.md')


def test_the_plan_output_in_docs_planner_md_is_what_the_command_prints():
    text = read(ROOT / 'docs' / 'planner.md')
    after = text[text.index('## `bcr-hop plan --example paper`'):]
    block = FENCE.search(after).group(2)
    result = run_cli('plan', '--example', 'paper', timeout=120)
    assert result.returncode == 0, result.stderr
    assert block.strip() == result.stdout.strip()


def test_no_internal_words_in_the_readme_and_docs():
    for path in PAGES:
        for number, line in enumerate(read(path).splitlines(), 1):
            assert not INTERNAL_WORDS.search(line), f'{path.name}:{number}: {line}'


def test_no_path_points_outside_the_repository():
    assert '../' not in read(README)
    for path in DOCS:
        for target in re.findall(r'(?:\.\./)+[\w.\-/]*', read(path)):
            resolved = (path.parent / target).resolve()
            assert resolved.is_relative_to(ROOT) and resolved.exists(), f'{path.name}: {target}'


def test_every_relative_link_and_image_resolves():
    links = 0
    for path in PAGES:
        for target in re.findall(r'\]\(([^)\s#]+)(?:#[^)]*)?\)', read(path)):
            if re.match(r'https?:', target):
                continue
            resolved = (path.parent / target).resolve()
            links += 1
            assert resolved.exists() or resolved in PENDING_PAGES, f'{path.name}: {target}'
    assert links > 20
    assert re.search(r'!\[[^\]]*\]\(docs/img/\w+\.gif\)', read(README))


def test_every_docs_page_is_linked_from_the_readme():
    readme = read(README)
    for path in [*DOCS, *PENDING_PAGES]:
        if path.name in PENDING_README_LINKS:
            assert f'](docs/{path.name})' not in readme, f'{path.name}: linked, drop it from ' \
                'PENDING_README_LINKS'
            continue
        assert f'](docs/{path.name})' in readme, path.name


def test_a_python_block_that_fails_makes_the_block_test_fail(tmp_path):
    page = tmp_path / 'page.md'
    page.write_text('text\n```python\nimport numpy as np\nnp.undefined_name\n```\n')
    (line, needs_node, code), = fenced_blocks(page, 'python')
    assert (line, needs_node) == (2, False)
    start = time.monotonic()
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, timeout=60)
    assert result.returncode != 0 and time.monotonic() - start < 60


def test_every_test_the_docs_name_exists():
    named = 0
    for path in PAGES:
        for module, function, elided in re.findall(r'(test_\w+\.py)::(test_\w+)(\.\.\.)?',
                                                   read(path)):
            source = read(ROOT / 'test' / module)   # 'test_name_...' abbreviates a name
            rest = r'\w*' if elided else ''
            assert re.search(rf'^def {function}{rest}\(', source, re.MULTILINE), \
                f'{path.name}: {module}::{function}'
            named += 1
    assert named > 10
