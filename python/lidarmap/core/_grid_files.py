"""The ROS map_server file pair (YAML + 8-bit trinary PGM) of an :class:`~lidarmap.OccupancyGrid`:
the body of :meth:`OccupancyGrid.save` and :meth:`OccupancyGrid.load`, whose docstrings give the
format. The map goes through NumPy in blocks of whole rows of at most ``block_cells`` cells, so
that a large growable map never needs a dense copy of itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._validate import positive

# ROS map_server conventions (trinary mode, negate 0): a pixel v means occupancy (255 - v) / 255;
# above OCCUPIED_THRESH it is occupied, below FREE_THRESH free, unknown in between.
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
PIXEL_OCCUPIED, PIXEL_FREE, PIXEL_UNKNOWN = 0, 254, 205


def save_map(grid, path, block_cells: int) -> Path:
    """``grid.save(path)`` (:meth:`OccupancyGrid.save`); returns the YAML's path."""
    import yaml

    base = Path(path)
    if base.suffix.lower() in (".yaml", ".yml", ".pgm"):
        base = base.with_suffix("")
    pgm, yml = base.with_name(base.name + ".pgm"), base.with_name(base.name + ".yaml")
    with grid._lock:
        rows, cols = grid._g.rows, grid._g.cols
        x0, y0 = grid._g.origin_x, grid._g.origin_y
        step = max(1, block_cells // cols)
        with open(pgm, "wb") as f:
            f.write(b"P5\n%d %d\n255\n" % (cols, rows))
            for top in range(rows, 0, -step):  # the top of the map first
                lo = max(0, top - step)
                p = grid._g.probability_window(lo, 0, top - lo, cols)
                pixels = np.full(p.shape, PIXEL_UNKNOWN, dtype=np.uint8)
                pixels[p > OCCUPIED_THRESH] = PIXEL_OCCUPIED
                pixels[p < FREE_THRESH] = PIXEL_FREE
                f.write(np.ascontiguousarray(pixels[::-1]).tobytes())
    meta = {
        "image": pgm.name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(x0), float(y0), 0.0],
        "negate": 0,
        "occupied_thresh": OCCUPIED_THRESH,
        "free_thresh": FREE_THRESH,
    }
    with open(yml, "w", encoding="utf-8") as f:
        yaml.safe_dump(meta, f, sort_keys=False, default_flow_style=None)
    return yml


def load_map(cls, path_yaml, block_cells: int, **options):
    """``OccupancyGrid.load(path_yaml, **options)`` (:meth:`OccupancyGrid.load`)."""
    import yaml
    from PIL import Image

    from ..errors import Error, MapFileError
    from ..io._stream import open_regular

    yml = Path(path_yaml)
    with open_regular(yml, "map YAML") as f:  # missing, a directory, a FIFO: OSError, no hang
        raw = f.read((1 << 20) + 1)
    if len(raw) > 1 << 20:
        raise MapFileError(f"{yml}: larger than 1 MiB: not a map YAML")
    try:
        meta = yaml.safe_load(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise MapFileError(f"{yml}: not a YAML file: {exc}") from None
    if not isinstance(meta, dict) or not {"image", "resolution", "origin"} <= meta.keys():
        raise MapFileError(f"{yml}: a map YAML needs image, resolution and origin")
    mode = meta.get("mode", "trinary")
    if mode != "trinary":
        raise MapFileError(f"{yml}: only mode 'trinary' maps can be loaded, got {mode!r}")
    try:
        origin = [float(v) for v in meta["origin"]]
        resolution = positive(meta["resolution"], "resolution", "m")
        negate = int(meta.get("negate", 0))
        occupied_thresh = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
        free_thresh = float(meta.get("free_thresh", FREE_THRESH))
    except (TypeError, ValueError, OverflowError) as exc:
        raise MapFileError(f"{yml}: bad value: {exc}") from None
    if len(origin) != 3 or origin[2] != 0.0 or not np.isfinite(origin).all():
        raise MapFileError(
            f"{yml}: origin must be a finite [x, y, 0] (rotated maps are not supported), got {meta['origin']}"
        )
    if not isinstance(meta["image"], str):
        raise MapFileError(f"{yml}: image must be a file name, got {meta['image']!r}")
    image = Path(meta["image"])
    image_path = image if image.is_absolute() else yml.parent / image
    with open_regular(image_path, "map image") as fh:
        try:
            with Image.open(fh) as img:
                if img.mode not in ("L", "1"):
                    raise MapFileError(f"{image_path}: expected an 8-bit greyscale image, got mode {img.mode}")
                pixels = np.asarray(img.convert("L"), dtype=np.uint8)[::-1]
        except Error:
            raise
        except Exception as exc:  # PIL's UnidentifiedImageError, OSError, DecompressionBombError, ...
            raise MapFileError(f"{image_path}: not a readable image: {exc}") from None
    if pixels.ndim != 2 or pixels.size == 0:
        raise MapFileError(f"{image_path}: an empty image")
    rows, cols = pixels.shape
    grid = cls._from_geometry(rows, cols, resolution, (origin[0], origin[1]), **options)
    step = max(1, block_cells // cols)
    for i in range(0, rows, step):  # in blocks of rows: no float copy of the whole image
        block = pixels[i : i + step].astype(np.float64)
        occ = block / 255.0 if negate else (255.0 - block) / 255.0
        values = np.zeros(block.shape)
        values[occ > occupied_thresh] = grid.clamp
        values[occ < free_thresh] = -grid.clamp
        if values.any() or not grid.growable:
            grid._g.set_window(i, 0, values)
    return grid
