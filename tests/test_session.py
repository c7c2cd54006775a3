"""Sessions: a run saved, loaded again and continued; two halves of a run mapped as two
sessions come out as the run mapped in one go."""

import doctest

import numpy as np
import pytest

import lidarmap.mapping.session as session_module
from lidarmap.accuracy.metrics import trajectory_ate
from lidarmap.cli import main
from lidarmap.errors import LogFormatError
from lidarmap.io.lmlog import write_log
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping.pipeline import feed_recording
from lidarmap.mapping.session import SESSION_FILE, ContinuedMapper, load_session, save_session
from lidarmap.sim import load_scenario


@pytest.fixture(scope="module")
def office():
    sc = load_scenario("office-loop")
    return sc, sc.run(seed=0)


def _halves(rec):
    t_half = rec.start_time + rec.duration / 2
    return rec.between(rec.start_time, t_half), rec.between(t_half, rec.start_time + rec.duration + 1.0)


def test_two_halves_as_two_sessions_map_as_one_go(office, tmp_path):
    sc, rec = office
    one = Mapper(start=sc.start)
    feed_recording(one, rec)
    one.close_loops()
    first_half, second_half = _halves(rec)
    first = Mapper(start=sc.start)
    feed_recording(first, first_half)
    first.close_loops()
    path = save_session(first, tmp_path)
    assert path == tmp_path / SESSION_FILE
    later = Mapper.load_session(tmp_path)
    assert isinstance(later, ContinuedMapper)
    feed_recording(later, second_half)
    later.close_loops()
    assert len(later.corrected) >= len(one.corrected) - 2
    ate = trajectory_ate(later.optimized, one.optimized).translation.rmse
    assert ate <= 0.02, f"two sessions are {ate:.4f} m (ATE) from one go"  # the target: 2 cm
    truth = trajectory_ate(later.optimized, rec.truth.trajectory).translation.rmse
    assert truth <= trajectory_ate(one.optimized, rec.truth.trajectory).translation.rmse + 0.01
    # the two maps agree cell by cell (occupied, free, unknown) over the one-go map's box
    g, h = one.grid, later.grid
    assert g.resolution == h.resolution
    di, dj = (round((g.origin[k] - h.origin[k]) / g.resolution) for k in (1, 0))
    rows, cols = g.shape
    pa, pb = g.probability(), h.probability_window(di, di + rows, dj, dj + cols)

    def classes(p):
        return np.where(p > 0.65, 2, np.where(p < 0.35, 0, 1))

    known = (classes(pa) != 1) | (classes(pb) != 1)
    agree = (classes(pa) == classes(pb))[known].mean()
    print(f"two sessions vs one go: ATE {ate:.4f} m, {100 * agree:.1f} % of the known cells agree")
    assert agree >= 0.9


def test_a_loaded_session_holds_what_was_saved(office, tmp_path):
    sc, rec = office
    first = Mapper(start=sc.start)
    feed_recording(first, _halves(rec)[0])
    first.close_loops()
    save_session(first, tmp_path / "s.lmsession")
    back = load_session(tmp_path / "s.lmsession")
    np.testing.assert_array_equal(back.corrected, first.optimized)
    np.testing.assert_array_equal(back.predicted, first.predicted)
    assert len(back.keyframes) == len(first.keyframes) > 3
    np.testing.assert_allclose(back.pose, first.optimized[-1, 1:])
    assert back.config.to_yaml() == first.config.to_yaml()
    assert not back.local_map.empty


def test_a_file_that_is_not_a_session_is_refused(tmp_path):
    (tmp_path / SESSION_FILE).write_bytes(b"not a zip")
    with pytest.raises(LogFormatError, match="not a lidarmap session"):
        load_session(tmp_path)
    with pytest.raises(FileNotFoundError, match="no session file"):
        load_session(tmp_path / "nothing")


def test_replay_saves_a_session_and_continue_extends_it(office, tmp_path, capsys):
    sc, rec = office
    first_half, second_half = _halves(rec)
    a, b = write_log(tmp_path / "a.lmlog", first_half), write_log(tmp_path / "b.lmlog", second_half)
    assert main(["replay", str(a), "--out", str(tmp_path / "one"), "--no-window"]) == 0
    assert (tmp_path / "one" / SESSION_FILE).is_file()
    assert (
        main(["replay", str(b), "--continue", str(tmp_path / "one"), "--out", str(tmp_path / "two"), "--no-window"])
        == 0
    )
    n1 = len(np.loadtxt(tmp_path / "one" / "trajectory_corrected.tum"))
    n2 = len(np.loadtxt(tmp_path / "two" / "trajectory_corrected.tum"))
    assert n2 > 1.5 * n1  # the second output holds both parts
    assert (
        main(["replay", str(b), "--continue", str(tmp_path / "missing"), "--out", str(tmp_path / "x"), "--no-window"])
        == 2
    )
    assert "no session file" in capsys.readouterr().err


def test_the_module_example_runs():
    assert doctest.testmod(session_module).failed == 0


def test_the_localizer_finds_itself_in_a_saved_map_without_a_start(office, tmp_path):
    from lidarmap.mapping.localize import Localizer

    sc, rec = office
    m = Mapper(start=sc.start)
    feed_recording(m, rec)
    m.close_loops()
    save_session(m, tmp_path)
    second = sc.run(seed=1)
    t0 = second.start_time + 40.0  # the second run joined anywhere: its start is not given
    loc = Localizer(tmp_path)
    grid_before = loc.grid.log_odds.copy()
    feed_recording(loc, second.between(t0, t0 + 6.0))
    assert loc.located and loc.global_searches >= 1
    np.testing.assert_array_equal(loc.grid.log_odds, grid_before)  # the map is not updated
    assert len(loc.keyframes) == 0
    t, x, y, th = loc.corrected[-1]
    i = np.searchsorted(second.truth.t, t)
    err = np.hypot(x - second.truth.x[i], y - second.truth.y[i])
    assert err < 0.15, f"{err:.3f} m from the truth"  # the map's own frame is off by about 5 cm
    assert abs(np.angle(np.exp(1j * (th - second.truth.theta[i])))) < np.radians(3.0)
    assert main(["localize", "--map", str(tmp_path), "--out", str(tmp_path / "loc")]) == 2  # no log
