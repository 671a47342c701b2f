"""The UKF's IMU noise from a grade (``ukf.imu_grade``): the datasheet table is the simulator's,
figures changed by the configuration are kept, 'dataset' reads the data set's grade."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.config import RunConfig
from pgnss_graph.errors import PgnssError
from pgnss_graph.estimators.ukf.settings import IMU_GRADE_NOISE, UkfSettings
from pgnss_graph.pipeline.stages import dataset_imu_grade
from pgnss_graph.sim.imu import GRADES
from pgnss_graph.sim.scenario import ImuGrade, Scenario, scenario_to_yaml


def test_the_grades_are_the_simulators():
    # the estimator keeps its own copy (it must not import the simulator): the same figures
    for g in ImuGrade:
        acc_n, gyr_n, acc_b0, gyr_b0, acc_rw, gyr_rw, _, _ = GRADES[g]
        t = IMU_GRADE_NOISE[g.value]
        assert np.allclose([t["accel_noise_m_s2_sqrt_hz"], t["gyro_noise_rad_s_sqrt_hz"],
                            t["init_accel_bias_sigma_m_s2"], t["init_gyro_bias_sigma_rad_s"],
                            t["accel_bias_rw_m_s3_sqrt_hz"], t["gyro_bias_rw_rad_s2_sqrt_hz"]],
                           [acc_n, gyr_n, acc_b0, gyr_b0, acc_rw, gyr_rw], rtol=1e-12)


def test_the_defaults_are_the_consumer_grade():
    s = UkfSettings()
    for k, v in IMU_GRADE_NOISE["consumer"].items():
        if not k.startswith("init_"):
            assert getattr(s, k) == v, k


def test_a_grade_fills_the_figures_left_at_their_defaults():
    s = UkfSettings(gyro_noise_rad_s_sqrt_hz=2e-4).with_imu_grade("automotive")
    assert s.gyro_noise_rad_s_sqrt_hz == 2e-4  # the configuration's own figure wins
    assert s.accel_noise_m_s2_sqrt_hz == 1e-3 and s.gyro_bias_rw_rad_s2_sqrt_hz == 5e-6
    # through a resolved configuration (every key written out) too, as a sweep cell is built
    cfg = RunConfig.model_validate({**RunConfig().model_dump(mode="json"), "ukf": {"imu_grade": "tactical"}})
    t = cfg.ukf.with_imu_grade(cfg.ukf.imu_grade)
    assert t.accel_noise_m_s2_sqrt_hz == 2.5e-4
    with pytest.raises(ValueError):
        UkfSettings().with_imu_grade("navigation")
    with pytest.raises(ValueError):
        UkfSettings(imu_grade="navigation")


def test_dataset_reads_the_simulated_grade(tmp_path):
    sc = Scenario()
    sc.imu.grade = ImuGrade.TACTICAL
    (tmp_path / "scenario.yaml").write_text(scenario_to_yaml(sc))
    assert dataset_imu_grade(tmp_path) == "tactical"
    with pytest.raises(PgnssError, match="needs a simulated data set"):
        dataset_imu_grade(None)
