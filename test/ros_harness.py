"""Test helpers: the repository's paths; the rest lives in sea_bringup (used by the demo too)."""

import os

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CONFIG = os.path.join(ROOT, 'config', 'valkyrie_hip.yaml')
