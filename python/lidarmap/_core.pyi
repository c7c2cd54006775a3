# Type stubs of the private extension lidarmap._core (one section per binding file).
from typing import Tuple

import numpy as np
import numpy.typing as npt

# --- bind_sim.cpp: ray casting against a world of segments ------------------------------
class RayCaster:
    """Segments (N, 4: x0, y0, x1, y1 in m) indexed in a uniform grid for ray casting."""

    def __init__(self, segments: npt.NDArray[np.float64], cell_size: float = 0.0) -> None: ...
    def cast(
        self, origins: npt.NDArray[np.float64], angles: npt.NDArray[np.float64], max_range: float
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]: ...
    @property
    def segments(self) -> npt.NDArray[np.float64]: ...
    @property
    def cell_size(self) -> float: ...
    @property
    def shape(self) -> Tuple[int, int]: ...

def cast_brute_force(
    segments: npt.NDArray[np.float64],
    origins: npt.NDArray[np.float64],
    angles: npt.NDArray[np.float64],
    max_range: float,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]: ...
