"""The options and argument types that ``lidarmap``'s commands share (registered in
:mod:`lidarmap.cli`)."""

from __future__ import annotations

import argparse

from ..config import PRESETS


def _config(args):
    from ..config import MapperConfig

    if getattr(args, "config", None):
        return MapperConfig.from_yaml(args.config)
    return MapperConfig.preset(args.preset)


def _add_mapping_options(p: argparse.ArgumentParser, out_default: str) -> None:
    p.add_argument("--preset", default="default", choices=PRESETS, help="configuration preset (default: %(default)s)")
    p.add_argument("--config", help="a YAML configuration file (overrides --preset; see config.yaml in any output)")
    p.add_argument("--out", default=out_default, help="output directory (default: %(default)s)")
    p.add_argument("--no-window", action="store_true", help="do not open the live matplotlib window")
    p.add_argument(
        "--viewer",
        choices=["matplotlib", "rerun"],
        default="matplotlib",
        help="matplotlib (the default) or rerun: scans, map, trajectories, loop edges and the EKF's "
        "covariance in the Rerun viewer (extra 'viewer')",
    )
    p.add_argument(
        "--save-rrd",
        metavar="FILE",
        help="with --viewer rerun: write a .rrd file (`rerun FILE` opens it) instead of spawning the viewer",
    )
    add_image_options(p)


def _figure_size(text: str):
    """argparse type of ``--size``: WxH in inches, e.g. 12x9."""
    parts = str(text).lower().split("x")
    try:
        w, h = (float(v) for v in parts)
    except ValueError:
        w = h = float("nan")
    if len(parts) != 2 or not (0 < w <= 200 and 0 < h <= 200):
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT in inches, each in (0, 200], such as 12x9, got {text!r}"
        )
    return (w, h)


def _dpi(text: str) -> int:
    if not text.strip().isdigit() or not 10 <= int(text) <= 1200:
        raise argparse.ArgumentTypeError(f"expected a whole number of dots per inch in [10, 1200], got {text!r}")
    return int(text)


def add_image_options(p: argparse.ArgumentParser) -> None:
    """``--size WxH`` (inches) and ``--dpi N`` of the PNG figures a command writes."""
    p.add_argument(
        "--size",
        type=_figure_size,
        metavar="WxH",
        help="size of map.png in inches, e.g. 12x9 (default: one map cell per pixel, at most 4000 pixels)",
    )
    p.add_argument(
        "--dpi", type=_dpi, default=120, help="resolution of the PNG figures, dots per inch (default: %(default)s)"
    )


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def _size(text: str) -> int:
    from ..errors import ArgumentError
    from ..io._stream import parse_size

    try:
        return parse_size(text)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
