"""Every CLI error is one line naming the argument and what was expected: no usage dump,
no traceback, no parser dump, no API wording."""

from __future__ import annotations

import socket
import time

import pytest

from lidarmap import cli


def one_error_line(capsys, argv, status=2) -> str:
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    out = capsys.readouterr()
    lines = [ln for ln in out.err.splitlines() if ln.strip()]
    assert rc == status, out.err
    assert len(lines) == 1, out.err
    assert "Traceback" not in out.err
    return lines[0]


def test_tune_seeds_must_be_whole_numbers(capsys, tmp_path):
    line = one_error_line(capsys, ["tune", "thesis-a", "--seeds", "a,b", "--out", str(tmp_path / "t.yaml")])
    assert line.startswith("lidarmap tune: error: argument --seeds: expected comma-separated whole numbers")
    assert "'a,b'" in line and "invalid literal" not in line


@pytest.mark.parametrize(
    "option, value, expected",
    [
        ("--budget", "-1", "argument --budget: expected a positive number of seconds"),
        ("--max-evals", "1", "argument --max-evals: expected a whole number >= 2"),
        ("--preset", "fast", "argument --preset: invalid choice: 'fast'"),
    ],
)
def test_tune_options(capsys, tmp_path, option, value, expected):
    line = one_error_line(capsys, ["tune", "thesis-a", option, value, "--out", str(tmp_path / "t.yaml")])
    assert expected in line


def test_broken_yaml_is_one_line_with_its_position(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("ekf: {Q: [1, 2\n  bad: : x\n")
    line = one_error_line(capsys, ["demo", "--config", str(bad), "--no-window", "--out", str(tmp_path)])
    assert line == f"lidarmap demo: error: {bad}: not valid YAML at line 2, column 6: expected ',' or ']', but got ':'"


def test_replay_speaks_of_the_command_line(capsys, tmp_path):
    log = tmp_path / "x.log"
    log.write_text("hello\n")
    line = one_error_line(capsys, ["replay", str(log), "--no-window", "--out", str(tmp_path)])
    assert "--format" in line and "pass format=" not in line


def test_run_preset_has_choices_and_out_a_default(capsys):
    line = one_error_line(capsys, ["run", "--connect", "127.0.0.1:1", "--preset", "fast"])
    assert "argument --preset: invalid choice: 'fast' (choose from 'default', 'thesis')" in line
    args = cli.build_parser().parse_args(["run", "--connect", "127.0.0.1:1"])
    assert str(args.out) == "out/run"


def test_a_port_in_use_names_the_port(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        line = one_error_line(
            capsys, ["sim-robot", "--scenario", "thesis-a", "--port", str(port), "--duration", "1"], status=1
        )
    assert line.startswith(f"lidarmap sim-robot: error: cannot listen on 127.0.0.1:{port}: ")
    assert "Errno" not in line


def test_unknown_command_and_missing_argument_are_one_line(capsys):
    assert "invalid choice: 'bogus'" in one_error_line(capsys, ["bogus"])
    assert "required: --out" in one_error_line(capsys, ["tune", "thesis-a"])


def test_tune_keeps_its_budget_and_prints_every_change(capsys, tmp_path):
    out = tmp_path / "tuned.yaml"
    t0 = time.perf_counter()
    rc = cli.main(
        [
            "tune",
            "thesis-a",
            "--duration",
            "3",
            "--budget",
            "6",
            "--max-evals",
            "200",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    took = time.perf_counter() - t0
    text = capsys.readouterr().out
    assert rc == 0
    # An evaluation of 3 s of scenario A takes well under a second: the search stops before
    # an evaluation that would overrun. A generous bound, for a loaded machine.
    assert took < 6 * 1.05 + 3.0, text
    assert "(budget)" in text or "(converged)" in text
    assert "the tuned configuration changes:" in text or "is the base configuration" in text
    from lidarmap.config import MapperConfig
    from lidarmap.thesis.tuning import config_changes

    changes = config_changes(MapperConfig.preset("default"), MapperConfig.from_yaml(out))
    for key, _, _ in changes:
        assert f"  {key}: " in text  # nothing changes silently
    assert all(key != "ekf.r_from_icp" for key, _, _ in changes)  # R from ICP stays on
