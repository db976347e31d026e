"""
package.xml declares what the code imports, with rosdep keys that exist, and setup.py's version.

rosdep installs a package's dependencies on a ROS machine from package.xml alone: a ROS
package imported by bearing_twin that is not an ``exec_depend`` is missing there, and so is a
Python library without its rosdep key. The keys below are the ones of ros/rosdistro
(rosdep/python.yaml): ``python3-rosbags-pip`` is rosbags through pip, there is no key for
llvmlite (numba's compiler, which python3-numba brings along).
"""

import ast
from pathlib import Path
import re
import sys
import xml.etree.ElementTree as ET

ROOT = Path(__file__).resolve().parents[2]

ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'numba': 'python3-numba',
    'llvmlite': 'python3-numba',
    'rosbags': 'python3-rosbags-pip',
    'matplotlib': 'python3-matplotlib',
    'yaml': 'python3-yaml',
    'tqdm': 'python3-tqdm',
    'scipy': 'python3-scipy',
    'pyarrow': 'python3-pyarrow',
}
"""Third-party Python imports of the package and the rosdep key that installs each."""

OPTIONAL = {'dask', 'ray'}
"""Imported only for ``--cluster`` sweeps, inside the function that needs them."""


def package_xml():
    return ET.parse(ROOT / 'package.xml').getroot()


def depends(kind):
    return {e.text.strip() for e in package_xml().iter(kind)}


def imported_top_level_names():
    return top_level_imports(sorted((ROOT / 'bearing_twin').rglob('*.py')))


def top_level_imports(paths):
    """{top-level module: the first file (relative to the root) that imports it}."""
    names = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                mods = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods = [node.module]
            else:
                continue
            for mod in mods:
                names.setdefault(mod.split('.')[0], path.relative_to(ROOT))
    return names


def is_ros_package(name):
    return name in ('rclpy', 'ament_index_python') or name.endswith(
        ('_msgs', '_srvs', '_interfaces'))


def test_every_imported_ros_package_is_an_exec_depend():
    declared = depends('exec_depend') | depends('depend')
    imports = imported_top_level_names()
    ros = {name: where for name, where in imports.items() if is_ros_package(name)}
    assert 'rclpy' in ros and 'std_msgs' in ros, 'the import scan found no ROS imports'
    missing = {name: str(where) for name, where in ros.items() if name not in declared}
    assert not missing, f'imported but not declared in package.xml: {missing}'


def test_every_third_party_import_has_its_rosdep_key():
    declared = depends('exec_depend') | depends('depend')
    imports = imported_top_level_names()
    third_party = {name: where for name, where in imports.items()
                   if name not in sys.stdlib_module_names and name != 'bearing_twin'
                   and not is_ros_package(name) and name not in OPTIONAL}
    assert 'numpy' in third_party, 'the import scan found no third-party imports'
    unknown = {name: str(where) for name, where in third_party.items()
               if name not in ROSDEP_KEYS}
    assert not unknown, f'third-party imports without a known rosdep key: {unknown}'
    missing = {name: ROSDEP_KEYS[name] for name in third_party
               if ROSDEP_KEYS[name] not in declared}
    assert not missing, f'rosdep keys missing from package.xml: {missing}'


def test_declared_keys():
    exec_deps = depends('exec_depend')
    for key in ('python3-numba', 'python3-rosbags-pip', 'python3-tqdm', 'visualization_msgs'):
        assert key in exec_deps, key
    for key in ('python3-pytest', 'python3-hypothesis'):
        assert key in depends('test_depend'), key
    assert package_xml().find('export/build_type').text == 'ament_python'


def test_package_xml_and_setup_py_agree_on_name_and_version():
    setup_py = (ROOT / 'setup.py').read_text()
    version = re.search(r"version='([^']+)'", setup_py).group(1)
    assert package_xml().findtext('version') == version
    assert package_xml().findtext('name') == 'bearing_twin'
    assert package_xml().get('format') == '3'


def launch_imports():
    return top_level_imports(sorted((ROOT / 'launch').glob('*.py')))


def test_the_installed_launch_files_imports_are_exec_depends():
    """setup.py installs launch/*.py: what they import must be installed by rosdep too."""
    setup_py = (ROOT / 'setup.py').read_text()
    assert 'launch' in setup_py and '.launch.py' in setup_py, 'launch files not installed?'
    imports = launch_imports()
    assert {'launch', 'launch_ros'} <= set(imports), imports
    declared = depends('exec_depend') | depends('depend')
    missing = {n: str(w) for n, w in imports.items()
               if n not in sys.stdlib_module_names and n != 'bearing_twin'
               and ROSDEP_KEYS.get(n, n) not in declared}
    assert not missing, f'imported by a launch file but not declared in package.xml: {missing}'


def test_description_names_the_integrators_the_model_has():
    text = ' '.join(package_xml().findtext('description').split())
    assert 'fixed-step RK4' not in text
    assert 'automatic step' in text and 'implicit' in text
    # the model really has both: the integrator choices of the node's parameter table
    from bearing_twin.engine.settings import PARAMETER_SPECS
    assert {'rk4', 'implicit'} <= set(PARAMETER_SPECS['integrator'].choices)
