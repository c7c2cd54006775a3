"""One driver, many observers: the firmware's rule, through the virtual robot.

The first client to send a motion command drives; the others get the stream and their motion
commands are refused ("not_driver"), a stop excepted. Nothing an observer does disturbs the
driver's stream. Bounded waits only: no count of events in a time window."""

import numpy as np

from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.link.drive import KeyDriver
from lidarmap.sim import load_scenario

from _link_helpers import collect, wait_until


def test_one_client_drives_the_others_observe_and_neither_disturbs_the_other():
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0) as server:
        with RobotLink("127.0.0.1", server.port) as driver, RobotLink("127.0.0.1", server.port) as observer:
            assert wait_until(lambda: server.clients == 2, 10.0)
            assert wait_until(lambda: driver.protocol == "framed" and observer.protocol == "framed", 10.0)
            assert driver.command(1)
            assert wait_until(lambda: server.moving, 10.0)
            assert server.driver is not None
            # the observer's commands are refused with a reason, the robot goes on as driven
            keys = KeyDriver(observer)
            keys.press("a")
            assert wait_until(lambda: observer.stats()["acks"]["not_driver"] >= 1, 10.0)
            assert observer.observer and not driver.observer
            assert "refused: another client drives the robot" in keys.last
            assert server.stats()["observer_commands_refused"] >= 1
            assert server.moving and server.call(lambda sim: sim.pose[0]) != 0.0
            # both get the stream, sample for sample: the observer's commands cut nothing
            a = collect(driver, 30.0, until=lambda r: len(r.lidar) > 20000)
            b = collect(observer, 30.0, until=lambda r: len(r.lidar) > 20000)
            for rec in (a, b):
                assert len(rec.lidar) > 20000
                gaps = np.diff(rec.lidar.t)
                assert (gaps > 0).all() and gaps.max() < 0.05  # the X4's stream, 200 us apart, whole
            common = np.intersect1d(np.round(a.lidar.t * 1e6), np.round(b.lidar.t * 1e6))
            assert len(common) > 5000  # the same samples, stamped alike
            # an observer's stop is obeyed: a stop always is
            assert observer.stop()
            assert wait_until(lambda: not server.moving, 10.0)
        # the driver left: the robot is free for the next client that drives
        assert wait_until(lambda: server.clients == 0, 10.0)
        with RobotLink("127.0.0.1", server.port) as third:
            assert third.command(4)
            assert wait_until(lambda: server.moving, 10.0)
            assert not third.observer
