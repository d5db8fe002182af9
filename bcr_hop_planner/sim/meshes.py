"""Mesh files of a URDF for MuJoCo: ``package://`` and relative names made absolute paths.

MuJoCo's URDF import neither resolves ``package://`` nor keeps directories (``strippath``);
:func:`resolve_mesh_files` rewrites every mesh ``filename`` to an existing absolute path and
turns ``strippath`` off, so a robot's own meshes (e.g. G1's in example-robot-data) load.
"""

from __future__ import annotations

import os
from typing import Optional

from bcr_hop_planner.exceptions import ModelError


def _package_dirs(urdf_path: Optional[str], package: str) -> list[str]:
    found = []
    if urdf_path:
        folder = os.path.dirname(os.path.abspath(urdf_path))
        while True:
            if os.path.basename(folder) == package:
                found.append(folder)
            candidate = os.path.join(folder, 'share', package)
            if os.path.isdir(candidate):
                found.append(candidate)
            parent = os.path.dirname(folder)
            if parent == folder:
                break
            folder = parent
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, 'share', package)
        if prefix and os.path.isdir(candidate):
            found.append(candidate)
    return found


def resolve_mesh_files(urdf_xml: str, urdf_path: Optional[str] = None) -> str:
    """Return the URDF text with every mesh ``filename`` an absolute path to an existing file.

    ``package://PKG/REST`` is looked up as ``D/REST`` for each directory ``D`` named ``PKG``
    above the URDF file, each ``share/PKG`` above it, and each ``share/PKG`` of
    ``AMENT_PREFIX_PATH``; a relative name is relative to the URDF file's directory.

    Raises:
        ModelError: A mesh that none of these places holds (the message lists where it
            looked).
    """
    import xml.etree.ElementTree as ElementTree

    root = ElementTree.fromstring(urdf_xml.encode('utf-8'))
    meshes = list(root.iter('mesh'))
    if not meshes:
        return urdf_xml
    base = os.path.dirname(os.path.abspath(urdf_path)) if urdf_path else os.getcwd()
    for mesh in meshes:
        name = mesh.get('filename', '')
        if name.startswith('package://'):
            package, _, rest = name[len('package://'):].partition('/')
            tried = [os.path.join(folder, rest) for folder in _package_dirs(urdf_path, package)]
        elif name.startswith('file://'):
            tried = [name[len('file://'):]]
        else:
            tried = [name if os.path.isabs(name) else os.path.join(base, name)]
        path = next((candidate for candidate in tried if os.path.isfile(candidate)), None)
        if path is None:
            raise ModelError(f'mesh {name!r} of the URDF not found (looked at {tried}); give '
                             'the URDF as a file inside its package, or set AMENT_PREFIX_PATH')
        mesh.set('filename', os.path.abspath(path))
    extension = root.find('mujoco')
    if extension is None:
        extension = ElementTree.SubElement(root, 'mujoco')
    compiler = extension.find('compiler')
    if compiler is None:
        compiler = ElementTree.SubElement(extension, 'compiler')
    compiler.set('strippath', 'false')
    return ElementTree.tostring(root, encoding='unicode')
