"""Parameters: Table I defaults, the ROS parameter-file format, and errors that name the value."""

import dataclasses
import math
import os

import pytest

from sea_core.actuator import (ACTUATOR_TABLE, ENVIRONMENT_TABLE, EnvironmentConfig,
                               NonIdealities)
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, ChoiceSpec, ControllerConfig,
                             ParameterSpec, PlantParameters, SeaParameterError, TableConfig,
                             TextSpec, controller_from_mapping, load_parameter_file,
                             match_names, plant_from_mapping)

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, '..', 'config', 'valkyrie_hip.yaml')

TABLE_I = dict(Jm=0.00013, bm=0.0076, JL=0.15, bL=0.0, k=3700.0, kt=0.05, N=120.0)


def test_defaults_are_table_i():
    assert PlantParameters().__dict__ == TABLE_I
    cfg = ControllerConfig()
    assert (cfg.Kpt, cfg.Kdt, cfg.wq) == (1.0, 0.0143, 188.5)
    assert cfg.control_rate_hz == 5000.0 and cfg.derivative_cutoff_hz == 250.0
    assert cfg.feedforward == pytest.approx(1.0 / (120.0 * 0.05))


def test_config_file_gives_table_i_for_both_nodes():
    plant = plant_from_mapping(load_parameter_file(CONFIG, 'sea_plant_sim_node'))
    ctrl = controller_from_mapping(load_parameter_file(CONFIG, '/sea_control_node'))
    assert plant == PlantParameters()
    assert ctrl == ControllerConfig()


def test_parameter_file_wildcard_and_node_override(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    Kpi: 50.0\n    Kdi: 1.0\n'
                    'left_hip/sea_control_node:\n  ros__parameters:\n    Kpi: 60.0\n'
                    '    nominal: {k: 3000.0}\n')
    cfg = controller_from_mapping(load_parameter_file(path, 'left_hip/sea_control_node'))
    assert (cfg.Kpi, cfg.Kdi, cfg.nominal.k) == (60.0, 1.0, 3000.0)


@pytest.mark.parametrize('name, value, match', [
    ('Kpi', -1.0, r'Kpi = -1.0 is out of range \[0, 100000\] N\*m/rad'),
    ('Kdi', math.nan, r'Kdi = nan must be finite, in \[0, 10000\] N\*m\*s/rad'),
    ('Kpt', math.inf, r'Kpt = inf must be finite'),
    ('Kdt', -0.01, r'Kdt = -0.01 is out of range \[0, 100\]'),
    ('wq', 0.0, r'wq = 0.0 is out of range \[0.1, 1e\+06\] rad/s'),
    ('wq', 20000.0, r'wq = 20000 rad/s must be < pi\*control_rate_hz = 15708 rad/s'),
    ('derivative_cutoff_hz', 2600.0, r'derivative_cutoff_hz = 2600 Hz must be < '
                                     r'control_rate_hz/2 = 2500 Hz'),
    ('current_limit', -3.0, r'current_limit = -3.0 is out of range \[0.001, 100000\] A'),
    ('Kpi', 'stiff', r"Kpi = 'stiff' must be a number"),
    ('dob_enabled', 1, r'dob_enabled = 1 must be a bool'),
    ('Kpi', True, r'Kpi = True must be a number'),
])
def test_bad_controller_values_name_parameter_and_range(name, value, match):
    with pytest.raises(SeaParameterError, match=match):
        ControllerConfig(**{name: value})
    with pytest.raises(SeaParameterError, match=match):
        controller_from_mapping({name: value})


@pytest.mark.parametrize('name, value, match', [
    ('Jm', 0.0, r'plant\.Jm = 0.0 is out of range \[1e-07, 1\] kg\*m\^2'),
    ('k', -5.0, r'plant\.k = -5.0 is out of range \[10, 1e\+06\] N\*m/rad'),
    ('N', math.nan, r'plant\.N = nan must be finite'),
    ('bm', -1e-3, r'plant\.bm = -0.001 is out of range \[0, 10\] N\*m\*s/rad'),
])
def test_bad_plant_values_name_parameter_and_range(name, value, match):
    with pytest.raises(SeaParameterError, match=match):
        plant_from_mapping({f'plant.{name}': value})


def test_bad_nominal_value_is_named_with_its_group():
    with pytest.raises(SeaParameterError, match=r'nominal\.kt = -0.05 is out of range'):
        controller_from_mapping({'nominal.kt': -0.05})


def test_unknown_parameter_is_named():
    with pytest.raises(SeaParameterError, match=r'unknown parameter\(s\) Kp;'):
        controller_from_mapping({'Kp': 1.0})


def test_missing_file_is_named(tmp_path):
    missing = tmp_path / 'nope.yaml'
    with pytest.raises(SeaParameterError, match=r"parameter file '.*nope\.yaml' does not exist"):
        load_parameter_file(missing, 'sea_control_node')


@pytest.mark.parametrize('text, match', [
    ('Kpi: [1, 2\n', 'is not valid YAML'),
    ('- 1\n- 2\n', 'must map node names'),
    ('other_node:\n  ros__parameters: {Kpi: 1.0}\n', "no section for node 'sea_control_node'"),
    ('sea_control_node:\n  Kpi: 1.0\n', 'has no "ros__parameters" map'),
])
def test_malformed_files_get_one_line_errors(tmp_path, text, match):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(SeaParameterError, match=match) as info:
        load_parameter_file(path, 'sea_control_node')
    assert '\n' not in str(info.value)


def test_table_is_complete_and_documented():
    for spec in PLANT_TABLE + CONTROLLER_TABLE:
        assert spec.description and spec.unit
        if spec.type is not bool:
            assert spec.validate(spec.default) == spec.default
            assert math.isfinite(spec.low) and math.isfinite(spec.high)
    names = {spec.name for spec in CONTROLLER_TABLE}
    assert names == {f for f in ControllerConfig.__dataclass_fields__ if f != 'nominal'}
    assert {spec.name for spec in PLANT_TABLE} == set(PlantParameters.__dataclass_fields__)


def test_foreign_names_are_refused_or_ignored_as_asked():
    values = {'Kpi': 300.0, 'nominal.kt': 0.05, 'joint_name': 'knee', 'rate_hz': 1000.0}
    with pytest.raises(SeaParameterError, match=r'unknown parameter\(s\) joint_name, rate_hz;'):
        controller_from_mapping(values)
    config = controller_from_mapping(values, others='ignore')
    assert (config.Kpi, config.nominal.kt) == (300.0, 0.05)
    assert ControllerConfig.from_mapping(values, others='ignore') == config
    # Ignoring foreign names never hides a bad controller value.
    with pytest.raises(SeaParameterError, match=r'Kpi = -1.0 is out of range'):
        controller_from_mapping({**values, 'Kpi': -1.0}, others='ignore')
    with pytest.raises(ValueError, match=r"others = 'skip': must be 'refuse' or 'ignore'"):
        controller_from_mapping(values, others='skip')


#: Each frozen config and its table; the fields a config has beyond its rows, and why.
CONFIGS = [
    (PlantParameters, PLANT_TABLE, ()),
    (ControllerConfig, CONTROLLER_TABLE, ('nominal',)),   # a PlantParameters, nominal.<row>
    (NonIdealities, ACTUATOR_TABLE, ()),
    (EnvironmentConfig, ENVIRONMENT_TABLE, ()),
]


@pytest.mark.parametrize('config, table, extra', CONFIGS,
                         ids=[config.__name__ for config, _, _ in CONFIGS])
def test_config_fields_are_the_table_rows(config, table, extra):
    fields = dataclasses.fields(config)
    assert [f.name for f in fields] == [spec.name for spec in table] + list(extra)
    rows = {spec.name: spec for spec in table}
    for f in fields:
        assert f.kw_only
        if f.name in rows:
            assert f.default == rows[f.name].default
            assert type(f.default) is rows[f.name].type
            assert getattr(config(), f.name) == rows[f.name].default
    assert config.TABLE == table


def test_configs_keep_their_public_api():
    cfg = ControllerConfig(Kpi=50.0, nominal=PlantParameters(k=3000.0))
    assert cfg.replace(Kpi=50.0) == cfg and cfg != ControllerConfig()
    assert hash(cfg) == hash(cfg.replace())
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.Kpi = 1.0
    with pytest.raises(SeaParameterError, match=r'^Kpi = -1.0 is out of range \[0, 100000\]'):
        cfg.replace(Kpi=-1.0)
    with pytest.raises(SeaParameterError, match=r'^nonideal.torque_bias = 5000.0 is out of range'):
        NonIdealities(torque_bias=5000.0)
    with pytest.raises(SeaParameterError, match=r"^environment.torque_profile = 'jolt' must be one"):
        EnvironmentConfig().replace(torque_profile='jolt')
    # Keyword construction only: a positional value cannot land in the wrong field.
    with pytest.raises(TypeError, match='positional'):
        PlantParameters(0.0002)


def test_rows_take_keywords_after_name_and_type():
    spec = ParameterSpec('rate', float, default=1.0, unit='Hz', low=0.5, high=2.0, read_only=True)
    assert (spec.default, spec.read_only, spec.description) == (1.0, True, '')
    for kind, extra in ((ParameterSpec, {}), (TextSpec, {}), (ChoiceSpec, {'choices': ('a',)})):
        with pytest.raises(TypeError, match='positional'):
            kind('x', str, 'a', '-', **extra)
    with pytest.raises(TypeError, match='positional'):
        ChoiceSpec('x', str, ('a',), default='a', unit='-')


def test_a_config_cannot_write_a_row_again():
    table = (ParameterSpec('gain', float, default=2.0, unit='-'),)
    config = type('Gain', (TableConfig,), {}, table=table, prefix='gain.')
    assert config().gain == 2.0 and config(gain=3.0).gain == 3.0
    with pytest.raises(SeaParameterError, match=r'^gain.gain = True must be a number'):
        config(gain=True)
    with pytest.raises(TypeError, match=r'Twice: field\(s\) gain are table rows'):
        type('Twice', (TableConfig,), {'__annotations__': {'gain': float}, 'gain': 1.0},
             table=table)


def test_match_names_maps_a_message_to_the_joints():
    joints = ('hip', 'knee', 'ankle')
    for names in ((), joints):      # none: the joints in order, as the names themselves
        match = match_names(names, joints)
        assert match.in_order and match.entry == match.targets == (0, 1, 2)
        assert match.unknown == match.twice == match.missing == ()
    match = match_names(('knee', 'toe', 'hip', 'knee', 'toe'), joints)
    assert not match.in_order
    assert match.entry == (2, -1, -1)          # knee named twice: no valid entry
    assert match.targets == (-1, -1, 0, -1, -1)
    assert match.unknown == ('toe', 'toe') and match.twice == ('knee',)
    assert match.missing == ('ankle',)
    swapped = match_names(('knee', 'hip', 'ankle'), joints)
    assert not swapped.in_order and swapped.entry == (1, 0, 2) and swapped.targets == (1, 0, 2)
