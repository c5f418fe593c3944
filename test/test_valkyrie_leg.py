"""config/valkyrie_leg.yaml: six leg joints of different plants in one file for both
nodes. Every key is a parameter of the joints it names (a misspelled one would be ignored by
rclpy, not refused), the controller's nominal plants are the simulator's, the hip_pitch joint
is Table I, and every joint's gains pass the stability guard's two checks (continuous eqs.
(14)-(15) with the derivative filters, discrete at control_rate_hz), DOB on and off. The
checks run on mutated copies too, so each is shown to fail."""

import dataclasses
import os

import pytest
import yaml

from sea_core.actuator import environment_from_mapping, nonidealities_from_mapping
from sea_core.model import ClosedLoopModel, discrete_stability
from sea_core.params import (CONTROLLER_TABLE, PLANT_TABLE, PlantParameters, joints_spec,
                             controller_from_mapping, joint_mappings, joint_prefixes,
                             load_parameter_file, plant_from_mapping)
from sea_core.simulator import JOINT_TABLES

HERE = os.path.dirname(os.path.abspath(__file__))
LEG = os.path.join(HERE, '..', 'config', 'valkyrie_leg.yaml')
HIP = os.path.join(HERE, '..', 'config', 'valkyrie_hip.yaml')
CONTROL, SIM = 'sea_control_node', 'sea_plant_sim_node'
JOINTS = ['hip_yaw', 'hip_roll', 'hip_pitch', 'knee', 'ankle_pitch', 'ankle_roll']

JOINTS_SPEC = joints_spec()
# Node-wide rows (the contract: the control rate is common to all joints); the file sets no
# other node-wide row.
CONTROL_NODE_WIDE = {'joints', 'control_rate_hz'}
SIM_NODE_WIDE = {'joints'}
CONTROL_PER_JOINT = ({spec.name for spec in CONTROLLER_TABLE} - CONTROL_NODE_WIDE) | \
    {f'nominal.{spec.name}' for spec in PLANT_TABLE}
SIM_PER_JOINT = {prefix + spec.name for table, prefix in JOINT_TABLES for spec in table}


def unknown_keys(values, node_wide, per_joint):
    """The keys of one node's flat parameters that are neither node-wide nor
    ``<joint>.<per-joint name>`` of a joint the node's ``joints`` names."""
    joints = JOINTS_SPEC.validate(values['joints'])
    known = set(node_wide) | {prefix + name for prefix in joint_prefixes(joints)
                              for name in per_joint}
    return sorted(set(values) - known)


def controller_configs(values):
    """Each joint's ControllerConfig (range-checked, nothing but controller rows allowed)."""
    joints = JOINTS_SPEC.validate(values['joints'])
    rows = {name: value for name, value in values.items() if name != 'joints'}
    return dict(zip(joints, (controller_from_mapping(mapping) for mapping
                             in joint_mappings(rows, joints, CONTROL_PER_JOINT))))


def simulated_joints(values):
    """Each joint's (plant, non-idealities, environment), range-checked."""
    joints = JOINTS_SPEC.validate(values['joints'])
    return {joint: (plant_from_mapping(m), nonidealities_from_mapping(m),
                    environment_from_mapping(m))
            for joint, m in zip(joints, joint_mappings(values, joints, SIM_PER_JOINT))}


def unstable_joints(configs):
    """Joints whose set the node's guard (check_controller_values) would refuse, with the
    verdicts: the continuous closed loop of eqs. (14)-(15) with the derivative filters and
    the discrete loop at control_rate_hz, for the nominal plant, DOB on and DOB off (it is
    switched at runtime, so both must hold)."""
    refused = {}
    for joint, config in configs.items():
        for dob in (True, False):
            cfg = dataclasses.replace(config, dob_enabled=dob)
            continuous, _ = ClosedLoopModel(cfg.nominal, cfg, derivative_filters=True).stability()
            discrete, _ = discrete_stability(cfg.nominal, cfg)
            if (continuous, discrete) != ('stable', 'stable'):
                refused[(joint, dob)] = (continuous, discrete)
    return refused


def _both(path):
    return load_parameter_file(path, CONTROL), load_parameter_file(path, SIM)


def test_both_nodes_name_the_six_leg_joints():
    control, sim = _both(LEG)
    assert control['joints'] == sim['joints'] == JOINTS


def test_every_key_is_a_parameter_of_the_joints_named():
    control, sim = _both(LEG)
    assert unknown_keys(control, CONTROL_NODE_WIDE, CONTROL_PER_JOINT) == []
    assert unknown_keys(sim, SIM_NODE_WIDE, SIM_PER_JOINT) == []
    # and every value is in range, for both nodes' configs
    assert list(controller_configs(control)) == JOINTS
    assert list(simulated_joints(sim)) == JOINTS


def test_every_joint_sets_its_gains_and_nominal_plant():
    control, sim = _both(LEG)
    rows = ['Kpi', 'Kdi', 'Kpt', 'Kdt', 'wq'] + [f'nominal.{spec.name}' for spec in PLANT_TABLE]
    for joint in JOINTS:
        for name in rows:
            assert f'{joint}.{name}' in control, f'{joint}.{name}'
        for spec in PLANT_TABLE:
            assert f'{joint}.plant.{spec.name}' in sim, f'{joint}.plant.{spec.name}'


def test_plants_differ_between_joints():
    plants = {joint: plant for joint, (plant, _, _) in simulated_joints(_both(LEG)[1]).items()}
    assert len({dataclasses.astuple(plant) for plant in plants.values()}) == len(JOINTS), plants


def test_nominal_plants_are_the_simulated_plants():
    control, sim = _both(LEG)
    configs, simulated = controller_configs(control), simulated_joints(sim)
    for joint in JOINTS:
        assert configs[joint].nominal == simulated[joint][0], joint


def test_hip_pitch_is_table_i_as_in_the_hip_file():
    control, sim = _both(LEG)
    hip_pitch = controller_configs(control)['hip_pitch']
    assert simulated_joints(sim)['hip_pitch'][0] == PlantParameters()     # the defaults: Table I
    assert hip_pitch == controller_from_mapping(load_parameter_file(HIP, CONTROL))


def test_every_joint_passes_the_stability_guard():
    configs = controller_configs(_both(LEG)[0])
    assert {config.control_rate_hz for config in configs.values()} == {5000.0}
    assert unstable_joints(configs) == {}


# -- the checks fail where they should: mutated copies of the file --------------------------

def _mutated(tmp_path, edit):
    with open(LEG, encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    edit(document[CONTROL]['ros__parameters'], document[SIM]['ros__parameters'])
    path = tmp_path / 'leg.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize('edit, node, key', [
    (lambda c, s: c['knee'].update(Kpii=c['knee']['Kpi']), CONTROL, 'knee.Kpii'),
    (lambda c, s: c['knee']['nominal'].update(kk=1.0), CONTROL, 'knee.nominal.kk'),
    (lambda c, s: c.update(Kpi=50.0), CONTROL, 'Kpi'),            # plain name with 6 joints
    (lambda c, s: c.update(elbow={'Kpi': 50.0}), CONTROL, 'elbow.Kpi'),   # joint not named
    (lambda c, s: c['knee'].update(control_rate_hz=1000.0), CONTROL, 'knee.control_rate_hz'),
    (lambda c, s: s['ankle_roll']['plant'].update(JLL=0.1), SIM, 'ankle_roll.plant.JLL'),
    (lambda c, s: s['knee'].update(nonideal={'motor_colomb': 0.1}), SIM,
     'knee.nonideal.motor_colomb'),
    (lambda c, s: s['knee'].update(Kpi=1.0), SIM, 'knee.Kpi'),    # a controller row in the sim
])
def test_a_misspelled_or_misplaced_key_is_found(tmp_path, edit, node, key):
    values = load_parameter_file(_mutated(tmp_path, edit), node)
    tables = {CONTROL: (CONTROL_NODE_WIDE, CONTROL_PER_JOINT), SIM: (SIM_NODE_WIDE, SIM_PER_JOINT)}
    assert unknown_keys(values, *tables[node]) == [key]


def test_a_differing_nominal_plant_is_found(tmp_path):
    path = _mutated(tmp_path, lambda c, s: c['knee']['nominal'].update(k=5100.0))
    configs, simulated = controller_configs(load_parameter_file(path, CONTROL)), \
        simulated_joints(load_parameter_file(path, SIM))
    assert [joint for joint in JOINTS if configs[joint].nominal != simulated[joint][0]] == ['knee']


@pytest.mark.parametrize('joint, gain, value, dob_states', [
    ('knee', 'Kpi', 10000.0, {True, False}),    # stiffer than the knee's 5000 N*m/rad spring
    ('ankle_roll', 'Kpt', 200.0, {True, False}),  # the 5 kHz torque loop goes unstable
    ('hip_yaw', 'Kpi', 5000.0, {False}),         # unstable only once the DOB is switched off
])
def test_an_unstable_gain_is_found(tmp_path, joint, gain, value, dob_states):
    path = _mutated(tmp_path, lambda c, s: c[joint].update({gain: value}))
    refused = unstable_joints(controller_configs(load_parameter_file(path, CONTROL)))
    assert set(refused) == {(joint, dob) for dob in dob_states}, refused
