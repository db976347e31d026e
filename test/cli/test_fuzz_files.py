"""
Files and command lines beyond reason (issue 10 cases 5, 8, 9, 12): one line, exit 2.

YAML bombs, malformed YAML and oversized files for ``--bearing``, ``--params`` and the
node's ``bearing`` parameter; ``report --out`` on an existing file; the fixed-step bounds
in the CLI, a ROS params file and the node.
"""

import ast
from pathlib import Path
import subprocess
import sys
import time

from bearing_twin import yaml_files
from bearing_twin.cli import main
from bearing_twin.engine.bearings import load_bearing, resolve_bearing
from bearing_twin.engine.settings import check_parameters, split_parameters
from bearing_twin.model import ParameterError
from bearing_twin.model.steppers import DT_LIMIT, DT_MIN
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fixtures'))
from bag_data import rig_messages, write_bag  # noqa: E402, I100
from node_child import run_twin_node as _twin_node  # noqa: E402

PKG = Path(__file__).resolve().parents[2] / 'bearing_twin'


def _bomb(levels=6, width=9, field='m_i'):
    """Return an alias bomb in a known field: width**levels values in a few hundred bytes."""
    lines = ['a0: &a0 [' + ', '.join(['1'] * width) + ']']
    for k in range(1, levels):
        lines.append(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * width) + ']')
    lines.append(f'{field}: *a{levels - 1}')
    return '\n'.join(lines) + '\n'


MALFORMED = 'name: x\nm_i: [1, 2\nR_i: {a: b\n  c: - d\n'


def _one_line_error(err: str, *texts: str) -> str:
    assert 'Traceback' not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err[:2000]
    assert len(lines[0]) < 400, lines[0][:400]
    for text in texts:
        assert text in lines[0]
    return lines[0]


def _cli(*args, timeout=120):
    start = time.monotonic()
    run = subprocess.run([sys.executable, '-m', 'bearing_twin', *args], capture_output=True,
                         text=True, timeout=timeout)
    return run, time.monotonic() - start


def test_case5_alias_bomb_in_a_known_field_refused_in_one_line(tmp_path, capsys):
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(_bomb())
    assert bomb.stat().st_size < 400
    for args in (['--params', str(bomb)], ['--bearing', str(bomb)]):
        start = time.monotonic()
        rc = main(['simulate', '--duration', '0.001', '--quiet', *args])
        assert rc == 2 and time.monotonic() - start < 5.0
        _one_line_error(capsys.readouterr().err, 'alias', str(bomb))
    # the node's bearing parameter goes the same way (what twin_node does at start)
    with pytest.raises(ParameterError, match='alias') as exc:
        split_parameters({'bearing': str(bomb)})
    assert len(str(exc.value)) < 400


def test_yaml_limits_recursion_depth_and_size(tmp_path):
    for text, match in (('a: &a [*a]\n', 'inside itself'),
                        ('m_i: ' + '[' * 200 + ']' * 200 + '\n', 'deeper'),
                        ('m_i: ' + '[' * 5000 + ']' * 5000 + '\n', 'deep')):
        with pytest.raises(yaml_files.YamlFileError, match=match):
            yaml_files.load_yaml_text(text, 'x.yaml')
    big = tmp_path / 'big.yaml'
    big.write_text('notes: "' + 'x' * (yaml_files.MAX_BYTES + 10) + '"\n')
    with pytest.raises(ParameterError, match='larger than'):
        load_bearing(big)
    # what a bearing file may use: anchors within the limits
    ok = tmp_path / 'ok.yaml'
    ok.write_text('preset: "6304"\nm_i: &m 0.05\nname: anchored\n')
    assert load_bearing(ok).m_i == 0.05


def test_case12_malformed_yaml_is_one_line_with_its_place(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(MALFORMED)
    for args in (['--params', str(bad)], ['--bearing', str(bad)]):
        assert main(['simulate', '--duration', '0.001', '--quiet', *args]) == 2
        _one_line_error(capsys.readouterr().err, 'not valid YAML', 'line ')
    with pytest.raises(ParameterError) as exc:
        resolve_bearing(str(bad))
    assert '\n' not in str(exc.value)
    # a huge value in a field: the error quotes it cut short
    huge = tmp_path / 'huge.yaml'
    huge.write_text('preset: "6304"\nm_i: [' + ', '.join(['1'] * 3000) + ']\n')
    with pytest.raises(ParameterError) as exc:
        load_bearing(huge)
    assert len(str(exc.value)) <= yaml_files.MAX_ERROR and 'm_i' in str(exc.value)


def test_case5_node_bearing_parameter_exits_2_in_one_line(tmp_path):
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(_bomb())
    run = _twin_node(['--ros-args', '-p', f'bearing:={bomb}'])
    assert run.returncode == 2, run.stderr[-2000:]
    _one_line_error(run.stderr, 'twin_node: error:', 'alias')


def test_yaml_is_read_in_one_place():
    """Every yaml.load / safe_load of bearing_twin is in yaml_files, with its limits."""
    users = set()
    for path in PKG.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == 'yaml' and 'load' in node.attr:
                users.add(str(path.relative_to(PKG)))
    assert users <= {'yaml_files.py'}, users
    bypass = []
    for layer in ('commands', 'engine', 'ros'):
        for path in (PKG / layer).glob('*.py'):
            if path.name == 'bearings.py':
                continue  # the gateway: engine.bearings turns model's errors into one line
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and (node.module or '').startswith('model'):
                    bypass += [f'{path.name}: {a.name}' for a in node.names
                               if a.name in ('load_yaml', 'resolve_bearing', 'resolve')]
    assert bypass == []


def test_case8_report_out_naming_an_existing_file(tmp_path, capsys):
    bag = write_bag(tmp_path / 'rig', rig_messages(duration=0.05))
    existing = tmp_path / 'summary.txt'
    existing.write_text('keep me\n')
    rc = main(['report', str(bag), '--speed-joint', 'shaft', '--out', str(existing)])
    assert rc == 2
    _one_line_error(capsys.readouterr().err, 'bearing-twin report: error:', str(existing),
                    'existing file')
    assert existing.read_text() == 'keep me\n'
    rc = main(['report', str(bag), '--speed-joint', 'shaft', '--out',
               str(existing / 'sub')])
    assert rc == 2
    _one_line_error(capsys.readouterr().err, 'cannot write the report')


@pytest.mark.parametrize('dt', [1e-12, 0.5 * DT_MIN, 2 * DT_LIMIT, float('nan')])
def test_case9_fixed_step_bounds_alike_in_cli_params_file_and_node(tmp_path, dt):
    run, _ = _cli('simulate', '--dt', repr(dt), '--duration', '0.001', '--quiet')
    assert run.returncode == 2
    _one_line_error(run.stderr, '--dt')
    reason = check_parameters({'dt': dt})
    assert reason and 'dt' in reason
    with pytest.raises(ValueError):
        split_parameters({'dt': dt})
    if dt != dt:
        return  # a NaN cannot be written to a ROS params file
    params = tmp_path / 'params.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    dt: {dt!r}\n')
    node = _twin_node(['--ros-args', '--params-file', str(params)])
    assert node.returncode == 2, node.stderr[-2000:]
    _one_line_error(node.stderr, 'twin_node: error:', 'dt')


@pytest.mark.parametrize('dt', [DT_MIN, DT_LIMIT])
def test_case9_the_bounds_themselves_are_allowed(dt):
    assert check_parameters({'dt': dt}) is None
    split_parameters({'dt': dt})
