"""The package's layout by layer, and the earlier flat module names that keep working."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import lidarmap
from lidarmap.accuracy import metrics
from lidarmap.core import se2
from lidarmap.link import wire
from lidarmap.mapping.mapper import Mapper

OLD_TO_NEW = {
    "se2": "core.se2",
    "icp": "core.icp",
    "ekf": "core.ekf",
    "grid": "core.grid",
    "posegraph": "core.posegraph",
    "_validate": "core._validate",
    "_poses": "core._poses",
    "mapper": "mapping.mapper",
    "loops": "mapping.loops",
    "odometry": "mapping.odometry",
    "pipeline": "mapping.pipeline",
    "log": "io.lmlog",
    "recording": "io.recording",
    "protocol": "link.wire",
    "x4": "link.x4",
    "evaluation": "accuracy.metrics",
    "obstacles": "accuracy.obstacles",
    "figures": "thesis.figures",
    "tuning": "thesis.tuning",
    "synthetic": "sim.synthetic",
    "correlative": "core.correlative",
}

COMMANDS = ["demo", "replay", "localize", "eval", "export-bag", "run", "teleop", "sim-robot", "figures", "tune"]


def test_the_alias_table_is_the_one_tested_here():
    assert lidarmap._MOVED == OLD_TO_NEW


@pytest.mark.parametrize("old", sorted(OLD_TO_NEW))
def test_every_old_name_is_the_moved_module(old):
    new = importlib.import_module(f"lidarmap.{OLD_TO_NEW[old]}")
    assert importlib.import_module(f"lidarmap.{old}") is new
    assert sys.modules[f"lidarmap.{old}"] is new
    assert new.__name__ == new.__spec__.name == f"lidarmap.{OLD_TO_NEW[old]}"  # its own spec, not the alias's
    assert importlib.util.find_spec(f"lidarmap.{old}") is not None
    if old != "icp":  # lidarmap.icp is the function, as it always was
        assert getattr(lidarmap, old) is new


def test_import_forms_of_an_old_name():
    import lidarmap.protocol as p
    from lidarmap.protocol import CommandGuard, FrameDecoder
    from lidarmap import evaluation

    assert p is wire and lidarmap.protocol is lidarmap.link.wire
    assert FrameDecoder is wire.FrameDecoder and CommandGuard is lidarmap.CommandGuard
    assert evaluation is metrics and evaluation.ate is metrics.ate


def test_import_of_the_old_icp_module_keeps_the_function():
    import lidarmap.icp  # noqa: F401

    assert lidarmap.icp is lidarmap.core.icp.icp and callable(lidarmap.icp)


def test_public_names_are_as_before():
    for name in lidarmap.__all__:
        assert getattr(lidarmap, name) is not None, name
    assert lidarmap.Mapper is Mapper and lidarmap.compose is se2.compose
    ns = {}
    exec("from lidarmap import *", ns)
    assert ns["Recording"] is lidarmap.io.recording.Recording and ns["X4Decoder"] is lidarmap.link.x4.X4Decoder
    assert {"Mapper", "protocol", "evaluation", "sim"} <= set(dir(lidarmap))


def test_old_names_in_a_fresh_interpreter():
    code = (
        "import sys, lidarmap\n"
        "assert 'lidarmap.link' not in sys.modules and 'lidarmap.mapping' not in sys.modules\n"
        "import lidarmap.protocol as p, lidarmap.link.wire as w\n"
        "assert p is w and p.__spec__.name == 'lidarmap.link.wire'\n"
        "from lidarmap.evaluation import ate\n"
        "from lidarmap.accuracy.metrics import ate as ate2\n"
        "assert ate is ate2\n"
        "import lidarmap.mapper, lidarmap.mapping.mapper\n"
        "assert lidarmap.mapper is lidarmap.mapping.mapper\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("name", ["lidarmap.figures", "lidarmap.thesis.figures"])
def test_python_m_figures_runs(name):
    proc = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", name, "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "--out" in proc.stdout and "--tune-budget" in proc.stdout


def test_cli_registers_every_command():
    import argparse

    from lidarmap.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == COMMANDS
    proc = subprocess.run([sys.executable, "-m", "lidarmap", "--help"], capture_output=True, text=True, check=True)
    listed = [line.split()[0] for line in proc.stdout.splitlines() if line[:4] == "    " and line[4:5].strip()]
    assert listed == COMMANDS
