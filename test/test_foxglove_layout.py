"""The shipped Foxglove layout (config/foxglove/sea_tuning.json): what tools/foxglove_layout.py
writes for the one-joint params file, a tab per joint for several, and every message path it
plots resolves in the messages of the topic it names (sea_msgs/msg/*.msg of this repository,
the installed definitions of sensor_msgs, rcl_interfaces, ...) to a number or a bool."""

from __future__ import annotations

import importlib.util
import json
import os
import re

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
SHIPPED = os.path.join(ROOT, 'config', 'foxglove', 'sea_tuning.json')
LEG = os.path.join(ROOT, 'config', 'valkyrie_leg.yaml')


def _tool():
    spec = importlib.util.spec_from_file_location(
        'foxglove_layout', os.path.join(ROOT, 'tools', 'foxglove_layout.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# -- message definitions and message paths ----------------------------------------------------

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
PLOTTABLE = PRIMITIVES - {'string', 'wstring'}
_SEPARATOR = re.compile(r'^={10,}\s*$', re.MULTILINE)


def _fields(text: str, package: str) -> dict[str, tuple[str, bool]]:
    """Field name -> (type, is_array) of one .msg text (constants and comments left out)."""
    fields = {}
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line or line.startswith('MSG:'):
            continue
        kind, rest = line.split(None, 1)
        name = rest.split()[0]
        if '=' in name or '=' in rest.split(None, 1)[-1][:1]:
            continue                                   # a constant
        array = '[' in kind
        kind = re.sub(r'<=\d+$', '', kind.split('[', 1)[0])
        if kind not in PRIMITIVES:
            if kind == 'Header':
                kind = 'std_msgs/Header'
            elif '/' not in kind:
                kind = f'{package}/{kind}'
            kind = kind.replace('/msg/', '/')
        fields[name] = (kind, array)
    return fields


def definitions(type_name: str) -> dict[str, dict]:
    """Every type of ``type_name``'s definition (``pkg/Type`` -> fields); sea_msgs from this
    repository's .msg files."""
    from sea_bagfile.definitions import message_definition
    text = message_definition(type_name).text
    sections = _SEPARATOR.split(text)
    main = type_name.replace('/msg/', '/')
    types = {}
    for number, section in enumerate(sections):
        header = re.search(r'^MSG: (\S+)', section, re.MULTILINE)
        name = main if number == 0 else header.group(1)
        types[name] = _fields(section, name.split('/')[0])
    for name in list(types):
        package, short = name.split('/')
        if package == 'sea_msgs':
            with open(os.path.join(ROOT, 'sea_msgs', 'msg', f'{short}.msg'),
                      encoding='utf-8') as stream:
                types[name] = _fields(stream.read(), package)
    return types


_TOPIC = re.compile(r'/[A-Za-z0-9_/]*[A-Za-z0-9_]')
_TOKEN = re.compile(r'\.(?P<field>[A-Za-z_]\w*)|\[(?P<index>\d+|:)\]'
                    r'|\{(?P<key>[A-Za-z_]\w*)==(?P<value>"[^"]*"|-?\d+(?:\.\d+)?)\}')


def resolve(path: str, topic_types: dict[str, str]) -> tuple[str, str, list]:
    """The topic, the leaf type and the filters of a Foxglove message path; AssertionError
    naming the path when a step does not exist in the message."""
    head = _TOPIC.match(path)
    assert head and head.group(0) in topic_types, f'{path}: no such topic'
    topic = head.group(0)
    types = definitions(topic_types[topic])
    kind, array, position, filters = topic_types[topic].replace('/msg/', '/'), False, \
        head.end(), []
    while position < len(path):
        token = _TOKEN.match(path, position)
        assert token, f'{path}: cannot parse from {path[position:]!r}'
        position = token.end()
        if token.group('field'):
            assert not array and kind in types, f'{path}: .{token.group("field")} of {kind}'
            assert token.group('field') in types[kind], \
                f'{path}: {kind} has no field {token.group("field")!r}'
            kind, array = types[kind][token.group('field')]
        elif token.group('index'):
            assert array, f'{path}: [{token.group("index")}] of a field that is no array'
            array = False
        else:
            assert not array and kind in types and token.group('key') in types[kind], \
                f'{path}: filter on {token.group("key")!r}, not a field of {kind}'
            filters.append((token.group('key'), json.loads(token.group('value'))))
    assert not array, f'{path}: ends on an array'
    return topic, kind, filters


def _topic_types() -> dict[str, str]:
    from sea_bringup.foxglove_bridge import STACK_TOPICS
    return {('' if spec.topic.startswith('/') else '/') + spec.topic: spec.type_name
            for spec in STACK_TOPICS}


def _paths(layout: dict):
    for panel_id, config in layout['configById'].items():
        for series in config.get('paths', []):
            yield panel_id, series['value']


def _tree_ids(node):
    if isinstance(node, str):
        yield node
    else:
        assert set(node) == {'first', 'second', 'direction', 'splitPercentage'}, node
        assert node['direction'] in ('row', 'column') and 0 < node['splitPercentage'] < 100
        yield from _tree_ids(node['first'])
        yield from _tree_ids(node['second'])


def _placed(layout: dict) -> list[str]:
    ids = list(_tree_ids(layout['layout']))
    for panel_id in list(ids):
        if panel_id.startswith('Tab!'):
            for tab in layout['configById'][panel_id]['tabs']:
                ids.extend(_tree_ids(tab['layout']))
    return ids


# -- the tests ----------------------------------------------------------------------------------

def test_shipped_layout_is_the_generators_one_joint_output():
    tool = _tool()
    with open(SHIPPED, encoding='utf-8') as stream:
        shipped = stream.read()
    assert shipped == tool.render(tool.joints_of(tool.DEFAULT_PARAMS)), \
        'config/foxglove/sea_tuning.json differs: run tools/foxglove_layout.py ' \
        'config/valkyrie_hip.yaml -o config/foxglove/sea_tuning.json'
    layout = json.loads(shipped)
    assert set(layout) == {'configById', 'globalVariables', 'userNodes', 'playbackConfig',
                           'layout'}
    assert [tab['title'] for tab in layout['configById']['Tab!joints']['tabs']] == ['sea_joint']


@pytest.mark.parametrize('source', ['shipped', 'leg'])
def test_every_panel_is_placed_once_and_every_path_resolves(source):
    tool = _tool()
    if source == 'shipped':
        with open(SHIPPED, encoding='utf-8') as stream:
            layout = json.load(stream)
    else:
        layout = tool.layout(tool.joints_of(LEG))
    placed = _placed(layout)
    assert sorted(placed) == sorted(layout['configById']), 'panels placed != panels configured'
    assert len(placed) == len(set(placed))
    for panel_id in layout['configById']:
        assert re.fullmatch(r'(Plot|StateTransitions|Tab|Parameters|DiagnosticSummary)!\w+',
                            panel_id), panel_id
    topic_types = _topic_types()
    from sea_core.params import CONTROLLER_TABLE
    controller_names = {spec.name for spec in CONTROLLER_TABLE}
    paths = list(_paths(layout))
    assert len(paths) >= 11
    for panel_id, path in paths:
        topic, leaf, filters = resolve(path, topic_types)
        assert leaf in PLOTTABLE, f'{panel_id}: {path} ends on {leaf}, not a number'
        for key, value in filters:
            if key == 'name':                 # a parameter the controller declares
                assert value.rsplit('.', 1)[-1] in controller_names, (path, value)
            if key == 'node':
                assert value == '/sea_control_node', path
    diagnostics = layout['configById']['DiagnosticSummary!nodes']['topicToRender']
    assert diagnostics in topic_types


def test_several_joints_get_a_tab_each_on_their_array_element():
    tool = _tool()
    joints = tool.joints_of(LEG)
    layout = tool.layout(joints)
    tabs = layout['configById']['Tab!joints']['tabs']
    assert [tab['title'] for tab in tabs] == joints and len(joints) == 6
    for index, (joint, tab) in enumerate(zip(joints, tabs)):
        for panel_id in _tree_ids(tab['layout']):
            for series in layout['configById'][panel_id]['paths']:
                value = series['value']
                if value.startswith('/controller_state'):
                    assert value.endswith(f'[{index}]'), (joint, value)
                else:                          # the limit: this joint's parameter
                    assert f'name=="{joint}.current_limit"' in value, (joint, value)
    one = tool.layout(['sea_joint'])
    limit_paths = [s['value'] for s in one['configById']['Plot!current_sea_joint']['paths']
                   if 'current_limit' in s['value']]
    assert limit_paths and all('name=="current_limit"' in p for p in limit_paths)


def test_path_resolution_catches_a_wrong_field():
    topic_types = _topic_types()
    assert resolve('/joint_states.position[0]', topic_types)[1] == 'float64'
    assert resolve('/controller_state.header.stamp.sec', topic_types)[1] == 'int32'
    for bad, reason in [('/controller_state.kp[0]', 'no field'),
                        ('/controller_state.position', 'ends on an array'),
                        ('/controller_state.time_step[0]', 'no array'),
                        ('/no_topic.x', 'no such topic'),
                        ('/parameter_events.new_parameters[:]{nam=="x"}.value.double_value',
                         'not a field')]:
        with pytest.raises(AssertionError, match=reason):
            resolve(bad, topic_types)
