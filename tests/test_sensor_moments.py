"""Moments at the sensor (docs/simulator.md, "Moments at the sensor"): ``sensor_max_moment_nm`` of a row.

The paper's Tables 4–5 moment maxima are 47–60 mm times its lateral force maxima for every method; fitrl's
moments at O_S show that lever (the sensor ``sensor_lever`` above the peg bottom), its moments at O_P do not.
"""

from __future__ import annotations

from fitrl.envs import FitRange, decompose_fit_range
from fitrl.envs.config import SimConfig
from fitrl.envs.variation import VariationConfig
from fitrl.evaluation.evaluate import evaluate_method


def test_moments_at_the_sensor_are_the_lever_times_the_lateral_force():
    t4 = [t for t in decompose_fit_range(FitRange()) if t.name == "T4"]
    (cell,), _ = evaluate_method("fvfc-cp", t4, 8, 0, VariationConfig.realistic())
    row = cell.row()
    fx, fy, _ = row["max_force_n"]
    ms_x, ms_y, ms_z = row["sensor_max_moment_nm"]
    mp_x, mp_y, mp_z = row["max_moment_nm"]
    lever_mm = SimConfig().cup.sensor_lever * 1e3
    # M_S = M_P + r_SP x F, so per axis max|M_S| lies within lever * max|F| -+ max|M_P| (the maxima of one episode
    # need not fall on one step), and the lever dominates: the ratio at the sensor is near its height
    for m_s, m_p, f in ((ms_y, mp_y, fx), (ms_x, mp_x, fy)):
        s_ratio, p_ratio = 1e3 * m_s / f, 1e3 * m_p / f
        assert lever_mm - p_ratio - 1e-3 <= s_ratio <= lever_mm + p_ratio + 1e-3, row
        assert 0.6 * lever_mm < s_ratio < 1.6 * lever_mm, row
    assert ms_z == mp_z  # the transport along z leaves M_z as it is
