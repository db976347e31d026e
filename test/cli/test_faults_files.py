"""
Files and command lines of the adversarial pass (issue 29 cases 2, 9, 10, 11, 13, 14).

Every YAML file (a bearing or ``--params`` file, the node's ``bearing``, a gearbox file, a
bag's metadata.yaml) goes through one loader: a control character is one line, YAML 1.2
numbers (``1e3``, ``1e-2``) are numbers, a key given twice is refused. The files are written
here as plain text, the bags by rosbags. ``simulate --csv DIR`` and ``play --rate inf`` are
one line, exit 2; a fixed ``dt`` the model cannot run is refused at the warm-up in one line.
"""

from pathlib import Path
import sys

from bearing_twin.cli import main
from bearing_twin.engine.gearbox import GearboxError, Inputs, load_gearbox
from bearing_twin.engine.runner import runner_from_parameters
from bearing_twin.engine.settings import complete_parameters, split_parameters
from bearing_twin.model import ParameterError
from bearing_twin.yaml_files import load_yaml_text
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fixtures'))
from bag_data import rig_messages, write_bag  # noqa: E402, I100
from node_child import run_twin_node  # noqa: E402

INPUTS = Inputs(topics=('shaft_speed', 'radial_load', 'joint_states', 'radial_load_wrench'),
                load='radial_load')


def _one_line(err, *texts):
    assert 'Traceback' not in err, err[-2000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1, err[:2000]
    for text in texts:
        assert text in lines[0], lines[0]
    return lines[0]


def _gearbox(text):
    return ('twins:\n  - namespace: /g/a\n    parameters: {bearing: "6304"}\n' + text)


@pytest.mark.parametrize('char', ['\x07', '\x00', '\x1b'])
def test_control_character_in_any_yaml_file_is_one_line(tmp_path, capsys, char):
    bearing = tmp_path / 'bearing.yaml'
    bearing.write_text(f'preset: "6304"\nname: "odd {char} name"\n')
    for args in (['--params', str(bearing)], ['--bearing', str(bearing)]):
        assert main(['simulate', '--duration', '0.001', '--quiet', *args]) == 2
        _one_line(capsys.readouterr().err, 'control character', 'line 2', str(bearing))
    with pytest.raises(ParameterError, match='control character') as exc:
        split_parameters({'bearing': str(bearing)})  # the node's bearing parameter
    assert '\n' not in str(exc.value)
    gearbox = tmp_path / 'gearbox.yaml'
    gearbox.write_text(_gearbox(f'# a comment with {char} in it\n'))
    with pytest.raises(GearboxError, match='control character') as exc:
        load_gearbox(gearbox, INPUTS)
    assert '\n' not in str(exc.value) and 'line 4' in str(exc.value)
    # a bag written by rosbags, its metadata.yaml then given a control character
    bag = write_bag(tmp_path / 'bag', rig_messages(duration=0.05))
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text() + f'# {char}\n')
    for command in (['replay', str(bag)], ['report', str(bag), '--out', str(tmp_path / 'r')]):
        assert main(command) == 2
        _one_line(capsys.readouterr().err, 'control character', 'metadata.yaml')


def test_yaml_1_2_numbers_are_numbers_in_every_file(tmp_path):
    gearbox = tmp_path / 'gearbox.yaml'
    gearbox.write_text('parameters: {chunk_period: 1e-2, alarm: {min_speed: 2E1}}\n'
                       'constant_load_rate: 1e1\n'
                       'twins:\n  - namespace: /g/a\n    parameters: {bearing: "6304"}\n'
                       '    constant_load: 5e3\n  - namespace: /g/b\n'
                       '    parameters: {bearing: "6304"}\n    constant_load: 1.0e3\n')
    g = load_gearbox(gearbox, INPUTS)
    assert g.constant_load_rate == 10.0
    assert [t.constant_load for t in g.twins] == [5000.0, 1000.0]
    assert g.twins[0].parameters['chunk_period'] == 0.01
    assert g.twins[0].parameters['alarm.min_speed'] == 20.0
    # a bearing file with the same notation, read as the twin reads it, and by PyYAML 1.1
    bearing = tmp_path / 'b.yaml'
    bearing.write_text('preset: "6304"\nm_i: 5e-2\n')
    assert isinstance(yaml.safe_load(bearing.read_text())['m_i'], str)  # YAML 1.1's reading
    assert split_parameters({'bearing': str(bearing)})[0].m_i == 0.05
    # strings stay strings; quoted numbers too
    assert load_gearbox(gearbox, INPUTS).twins[0].parameters['bearing'] == '6304'


def test_duplicate_key_is_refused_in_one_line(tmp_path, capsys):
    params = tmp_path / 'p.yaml'
    params.write_text('preset: "6304"\nm_i: 0.05\nN_b: 8\nm_i: 0.5\n')
    assert main(['simulate', '--duration', '0.001', '--quiet', '--params', str(params)]) == 2
    _one_line(capsys.readouterr().err, "'m_i' given twice", 'line 4', 'line 2')
    gearbox = tmp_path / 'gearbox.yaml'
    gearbox.write_text('constant_load_rate: 10\n' + _gearbox('constant_load_rate: 20\n'))
    with pytest.raises(GearboxError, match='given twice'):
        load_gearbox(gearbox, INPUTS)
    # a merge key is not a duplicate: the mapping's own key overrides the merged one
    text = 'base: &b {m_i: 0.05, N_b: 8}\nbearing:\n  <<: *b\n  m_i: 0.5\n'
    assert load_yaml_text(text) == {'base': {'m_i': 0.05, 'N_b': 8},
                                    'bearing': {'m_i': 0.5, 'N_b': 8}}


def test_simulate_csv_to_a_directory_is_one_line(tmp_path, capsys):
    assert main(['simulate', '--duration', '0.001', '--quiet', '--csv', str(tmp_path)]) == 2
    _one_line(capsys.readouterr().err, '--csv', 'is a directory')
    below_a_file = tmp_path / 'file.txt'
    below_a_file.write_text('x')
    assert main(['simulate', '--duration', '0.001', '--quiet', '--csv',
                 str(below_a_file / 'out.csv')]) == 2
    _one_line(capsys.readouterr().err, '--csv', 'not a directory')
    out = tmp_path / 'new' / 'out.csv'
    assert main(['simulate', '--duration', '0.001', '--quiet', '--csv', str(out)]) == 0
    assert out.read_text().startswith('t')


@pytest.mark.parametrize('option,value', [('--rate', 'inf'), ('--rate', 'nan'),
                                          ('--rate', '-inf'), ('--clock-rate', 'inf'),
                                          ('--wait', 'inf'), ('--delay', 'nan')])
def test_play_accepts_finite_rates_only(tmp_path, capsys, option, value):
    bag = write_bag(tmp_path / 'bag', rig_messages(duration=0.05))
    assert main(['play', str(bag), '--quiet', f'{option}={value}']) == 2
    _one_line(capsys.readouterr().err, option, 'finite')


@pytest.mark.parametrize('dt', [1e-3, 5e-4, 2e-4, 1e-4, 5e-5])
def test_a_fixed_dt_the_model_cannot_run_is_one_line_at_the_warm_up(dt):
    runner = runner_from_parameters(complete_parameters({'dt': dt}))
    with pytest.raises(ParameterError) as exc:
        runner.warm_up()
    text = str(exc.value)
    assert '\n' not in text and f'dt = {dt:g} s' in text and 'automatic' in text
    # the stable step it names does run
    stable = float(text.split('stable below about ')[1].split(' s')[0])
    assert 1e-6 < stable < dt
    runner_from_parameters(complete_parameters({'dt': 0.9 * stable})).warm_up()


def test_node_start_with_a_fixed_dt_it_cannot_run_exits_2_in_one_line():
    run = run_twin_node(['--ros-args', '-p', 'dt:=1e-3'], timeout=180)
    assert run.returncode == 2, run.stderr[-2000:]
    _one_line(run.stderr, 'twin_node: error:', 'dt = 0.001 s')
