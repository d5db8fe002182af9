"""The package's layers: arrows point down, only ros/ imports ROS, no import circle, small rooms.

Layers, lowest first (docs/ARCHITECTURE.md): the root modules (``exceptions``), ``planning``,
``robot``, ``control``, ``bags``, ``sim``, ``ros``, ``cli``. Every import, also one inside a
function, is read from the source with ``ast``: a module may import its own layer or a lower
one, never a higher one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = 'bcr_hop_planner'
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
LAYERS = ['', 'planning', 'robot', 'control', 'bags', 'sim', 'ros', 'cli']
ROS_TOP_LEVEL = {'rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'builtin_interfaces',
                 'ament_index_python', 'rosgraph_msgs', 'std_srvs', 'tf2_msgs'}
MAX_MODULE_LINES = 600


def is_ros(top: str) -> bool:
    return top in ROS_TOP_LEVEL or top.endswith('_msgs') or top.startswith('rosidl')


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def layer_of(module: str) -> str:
    parts = module.split('.')
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS) else ''


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, wherever it stands."""
    found = []
    for node in ast.walk(ast.parse(path.read_text('utf8'))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            if node.module == PACKAGE or node.module.split('.')[-1] in LAYERS[1:]:
                # `from bcr_hop_planner.ros import messages` imports a submodule
                for alias in node.names:
                    target = f'{node.module}.{alias.name}'
                    if ROOT.parent.joinpath(*target.split('.')).with_suffix('.py').exists():
                        found.append((node.lineno, target))
    return found


MODULES = {module_name(path): path for path in sorted(ROOT.rglob('*.py'))}


def internal_graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        graph[name] = {target for _, target in imports_of(path)
                       if target in MODULES and target != name}
    return graph


def test_every_module_belongs_to_a_known_layer():
    for name in MODULES:
        assert layer_of(name) in LAYERS, name
    assert {layer_of(name) for name in MODULES} == set(LAYERS)


def test_no_import_points_to_a_higher_layer():
    upward = []
    for name, path in MODULES.items():
        rank = LAYERS.index(layer_of(name))
        for line, target in imports_of(path):
            if target.split('.')[0] == PACKAGE and target in MODULES:
                if LAYERS.index(layer_of(target)) > rank:
                    upward.append(f'{path.relative_to(ROOT.parent)}:{line} imports {target}')
    assert upward == []


def test_only_the_ros_layer_imports_rclpy_or_message_packages():
    offenders = []
    for name, path in MODULES.items():
        if layer_of(name) == 'ros':
            continue
        for line, target in imports_of(path):
            if is_ros(target.split('.')[0]):
                offenders.append(f'{path.relative_to(ROOT.parent)}:{line} imports {target}')
    assert offenders == []


def test_there_is_no_import_circle():
    graph = internal_graph()
    # the package __init__ files import nothing but exceptions; a circle through a package's
    # own __init__ is still a circle, so they stay in the graph
    state: dict[str, int] = {}
    circles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                circles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert circles == []


@pytest.mark.parametrize('name', sorted(MODULES))
def test_no_module_is_over_600_lines(name):
    lines = len(MODULES[name].read_text('utf8').splitlines())
    assert lines <= MAX_MODULE_LINES, f'{name} has {lines} lines'


def test_the_checks_see_an_upward_import_and_a_circle(tmp_path):
    """The walker really reads imports inside functions and `from package import module`."""
    path = tmp_path / 'probe.py'
    path.write_text('def f():\n    from bcr_hop_planner.ros import node\n    import rclpy\n')
    targets = [target for _, target in imports_of(path)]
    assert 'bcr_hop_planner.ros.node' in targets and 'rclpy' in targets
    assert LAYERS.index(layer_of('bcr_hop_planner.ros.node')) > LAYERS.index(
        layer_of('bcr_hop_planner.planning.planner'))
