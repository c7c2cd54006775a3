"""Mapper.nis records the NIS of every filter update, as the filter computed it."""

from __future__ import annotations

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.mapper import Mapper
from lidarmap.sim import load_scenario


@pytest.fixture(scope="module")
def recording():
    return load_scenario("thesis-b").run(seed=3).between(0.0, 3.0)


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_each_update_s_nis_is_the_filter_s_own(recording, preset):
    """Fed in short chunks, the mapper's last NIS row after each chunk equals
    y^T S^-1 y of the filter's last innovation, with dof = len(y)."""
    m = Mapper(MapperConfig.preset(preset))
    seen = 0
    for t0 in np.arange(0.0, 3.0, 0.05):
        m.feed(recording.between(t0, t0 + 0.05))
        nis = m.nis
        if len(nis) > seen:
            y, S = m.ekf.innovation, m.ekf.innovation_covariance
            assert nis[-1, 1] == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-9)
            assert nis[-1, 2] == len(y)
            assert nis[-1, 0] <= t0 + 0.05
            seen = len(nis)
    nis = m.nis
    assert seen > 10
    assert np.count_nonzero(nis[:, 2] == 3) == m.stats.aligned  # one pose update per trusted alignment
    assert np.count_nonzero(nis[:, 2] == 1) == m.stats.gyro_updates
    assert np.all(np.diff(nis[:, 0]) >= 0)
    assert m.stats.gyro_updates == (0 if preset == "thesis" else m.stats.aligned)


def test_no_update_no_nis():
    m = Mapper()
    assert m.nis.shape == (0, 3)
