"""The README is the user's door: its two commands come first and its tables match the code."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')


def _readme():
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        return stream.read()


def test_two_commands_come_first():
    text = _readme()
    first_block = text.split('```bash', 1)[1].split('```', 1)[0]
    commands = [line.split('#')[0].strip() for line in first_block.strip().splitlines()]
    assert commands == ['make demo', 'make test']
    assert text.index('```bash') < text.index('## Layout')


@pytest.mark.process
def test_parameter_tables_are_generated_from_the_code():
    out = subprocess.run([sys.executable, os.path.join(ROOT, 'tools', 'param_table.py')],
                         check=True, capture_output=True, text=True).stdout
    assert out.strip() in _readme(), 'README parameter tables differ: run tools/param_table.py'
