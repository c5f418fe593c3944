"""The map section: gain sets per second of the stability and passivity map."""

from __future__ import annotations

import time

import numpy as np

from sea_core.params import controller_from_mapping, load_parameter_file

__all__ = ['map_speed']


def map_speed(params_file: str, gain_sets: int) -> tuple[list[str], dict]:
    """Gain sets per second of each part of the stability and passivity map, per DOB case.

    The gains are log-uniform over the default map ranges (Kpi 1 to 1e4 N*m/rad, Kdi 0.1 to
    1e3 N*m*s/rad); the continuous verdict runs on ``gain_sets`` of them, the slower parts on
    a tenth (poles, passivity) or a twentieth (discrete).
    """
    from sea_core import stability_map as sm
    from sea_core.model import ClosedLoopModel

    config = controller_from_mapping(load_parameter_file(params_file, 'sea_control_node'),
                                     others='ignore')
    rng = np.random.default_rng(10)
    kpi = 10.0 ** rng.uniform(0.0, 4.0, gain_sets)
    kdi = 10.0 ** rng.uniform(-1.0, 3.0, gain_sets)
    lines, results = [], {}

    def rate(function, count):
        function(kpi[:min(count, 100)], kdi[:min(count, 100)])     # warm-up
        start = time.perf_counter()
        function(kpi[:count], kdi[:count])
        return count / (time.perf_counter() - start)
    for dob in (True, False):
        model = sm.GainMapModel.build(config, dob)
        case = {
            'continuous_verdict': rate(lambda p, d: sm.continuous_verdicts(model, p, d),
                                       gain_sets),
            'continuous_poles': rate(lambda p, d: sm.continuous_poles(model, p, d),
                                     max(gain_sets // 10, 1)),
            'discrete_verdict': rate(lambda p, d: sm.discrete_verdicts(model, p, d),
                                     max(gain_sets // 20, 1)),
            'passivity': rate(lambda p, d: sm.passivity(model, p, d),
                              max(gain_sets // 10, 1)),
        }

        def per_point(p, d):
            for a, b in zip(p, d):
                ClosedLoopModel(config.nominal, config.replace(Kpi=a, Kdi=b), dob=dob,
                                derivative_filters=True).stability()
        case['per_point_model'] = rate(per_point, 200)
        results[f'dob_{"on" if dob else "off"}'] = case
        lines.append(f'map, DOB {"on " if dob else "off"}: continuous verdict '
                     f'{case["continuous_verdict"]:9.0f} gain sets/s ({gain_sets}), poles '
                     f'{case["continuous_poles"]:8.0f}/s, discrete verdict '
                     f'{case["discrete_verdict"]:7.0f}/s, passivity (1000 frequencies) '
                     f'{case["passivity"]:7.0f}/s; per point with ClosedLoopModel '
                     f'{case["per_point_model"]:5.0f}/s')
    results['gain_sets'] = gain_sets
    return lines, results
