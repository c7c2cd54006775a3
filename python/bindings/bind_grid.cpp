#include "lidarmap/grid.hpp"
#include "lidarmap/grid_reference.hpp"

#include <chrono>
#include <cstdlib>
#include <memory>
#include <optional>
#include <stdexcept>
#include <utility>

#include "common.hpp"

namespace lidarmap_py {
using namespace lidarmap;

namespace {

GridOptions make_options(double p_occ, double p_free, double clamp, bool growable, double max_size, double band,
                         double band_per_m, bool hits_win) {
  GridOptions o;
  o.band = band;
  o.band_per_m = band_per_m;
  o.hits_win = hits_win;
  o.p_occ = p_occ;
  o.p_free = p_free;
  o.clamp = clamp;
  o.growable = growable;
  o.max_size = max_size;
  return o;
}

// A fixed grid's log-odds as a writable NumPy view of the C++ buffer, no copy. Its base is a
// capsule holding a reference to the buffer: the view stays valid as long as it lives. A
// growable grid is tiled: its log-odds come out as a read-only copy of the view (writes raise
// instead of being lost; set_window writes).
py::array log_odds_view(const OccupancyGrid& g) {
  if (g.tiled()) {
    LogOddsMatrix copy;
    {
      py::gil_scoped_release release;
      copy = g.dense();
    }
    py::array out = py::cast(std::move(copy));
    out.attr("flags").attr("writeable") = false;
    return out;
  }
  auto holder = std::make_unique<std::shared_ptr<LogOddsMatrix>>(g.buffer());
  LogOddsMatrix& m = **holder;
  py::capsule base(holder.get(), [](void* p) { delete static_cast<std::shared_ptr<LogOddsMatrix>*>(p); });
  holder.release();
  const auto item = static_cast<py::ssize_t>(sizeof(double));
  return py::array_t<double>({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())},
                             {static_cast<py::ssize_t>(m.cols()) * item, item}, m.data(), base);
}

py::array_t<std::int64_t> line_cells(std::int64_t i0, std::int64_t j0, std::int64_t i1, std::int64_t j1) {
  constexpr std::int64_t kMax = std::int64_t(1) << 28;
  if (std::llabs(i1 - i0) >= kMax || std::llabs(j1 - j0) >= kMax)
    throw std::invalid_argument("bresenham_line: the line must span fewer than 2^28 cells");
  const auto cells = bresenham_line({i0, j0}, {i1, j1});
  py::array_t<std::int64_t> out({static_cast<py::ssize_t>(cells.size()), py::ssize_t(2)});
  auto o = out.mutable_unchecked<2>();
  for (std::size_t k = 0; k < cells.size(); ++k) {
    o(static_cast<py::ssize_t>(k), 0) = cells[k].i;
    o(static_cast<py::ssize_t>(k), 1) = cells[k].j;
  }
  return out;
}

}  // namespace

void define_grid(py::module_& m) {
  m.def(
      "insert_plain",
      [](py::array_t<double, py::array::c_style> buffer, double origin_x, double origin_y, double resolution,
         Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> poses,
         const py::list& scan_list, double l_occ, double l_free, double clamp) {
        std::vector<Points2> scans;
        for (const auto& item : scan_list) scans.push_back(item.cast<Points2>());
        if (buffer.ndim() != 2) throw std::invalid_argument("buffer must be 2-D (rows, cols)");
        if (static_cast<std::size_t>(poses.rows()) != scans.size())
          throw std::invalid_argument("one pose per scan");
        Eigen::Map<LogOddsMatrix> view(buffer.mutable_data(), buffer.shape(0), buffer.shape(1));
        LogOddsMatrix grid = view;
        double seconds;
        {
          py::gil_scoped_release release;
          const auto t0 = std::chrono::steady_clock::now();
          for (std::size_t k = 0; k < scans.size(); ++k)
            insert_plain(grid, origin_x, origin_y, resolution, Pose2(poses(k, 0), poses(k, 1), poses(k, 2)), scans[k],
                         l_occ, l_free, clamp);
          seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
        view = grid;
        return seconds;
      },
      py::arg("buffer"), py::arg("origin_x"), py::arg("origin_y"), py::arg("resolution"), py::arg("poses"),
      py::arg("scans"), py::arg("l_occ"), py::arg("l_free"), py::arg("clamp"),
      "The plain Bresenham loop the grid's insert is measured against (bench/bench_grid.py): every scan (K lists of\n"
      "(N, 2) hits, sensor frame, m) at its pose (K, 3) into `buffer` (rows, cols; float64, updated in place).\n"
      "Returns the seconds the loop took, timed in C++ without the Python call.");
  m.def("bresenham_line", &line_cells, py::arg("i0"), py::arg("j0"), py::arg("i1"), py::arg("j1"),
        "Cells (N, 2) of the line from (i0, j0) to (i1, j1), both included, as the PyPI package "
        "bresenham 0.2.1 yields them for bresenham(i0, j0, i1, j1).");

  py::class_<OccupancyGrid>(m, "OccupancyGrid",
                            "Log-odds occupancy grid (thesis Algorithm 1). Not safe for concurrent use from "
                            "several threads: the lidarmap wrapper serialises calls.")
      .def(py::init([](double size, double resolution, double p_occ, double p_free, double clamp, bool growable,
                       double max_size, double band, double band_per_m, bool hits_win) {
             return OccupancyGrid(size, resolution,
                                  make_options(p_occ, p_free, clamp, growable, max_size, band, band_per_m, hits_win));
           }),
           py::arg("size"), py::arg("resolution"), py::arg("p_occ"), py::arg("p_free"), py::arg("clamp"),
           py::arg("growable"), py::arg("max_size"), py::arg("band") = 0.0, py::arg("band_per_m") = 0.0,
           py::arg("hits_win") = false, "Square grid of side size m centred on the origin (eq. 31/32).")
      .def(py::init([](std::int64_t rows, std::int64_t cols, double resolution, double origin_x, double origin_y,
                       double p_occ, double p_free, double clamp, bool growable, double max_size, double band,
                       double band_per_m, bool hits_win) {
             return OccupancyGrid(GridGeometry{rows, cols, resolution, origin_x, origin_y},
                                  make_options(p_occ, p_free, clamp, growable, max_size, band, band_per_m, hits_win));
           }),
           py::arg("rows"), py::arg("cols"), py::arg("resolution"), py::arg("origin_x"), py::arg("origin_y"),
           py::arg("p_occ"), py::arg("p_free"), py::arg("clamp"), py::arg("growable"), py::arg("max_size"),
           py::arg("band") = 0.0, py::arg("band_per_m") = 0.0, py::arg("hits_win") = false,
           "rows x cols grid whose cell (0, 0) has its lower-left corner at (origin_x, origin_y) m.")
      .def(
          "insert", [](OccupancyGrid& g, const Vec3& pose, PointsIn points) { g.insert(Pose2(pose), points); },
          py::arg("pose"), py::arg("points").noconvert(), py::call_guard<py::gil_scoped_release>(),
          "Algorithm 1 for hits (N, 2) in the sensor frame, m, the sensor at pose (x, y, theta).")
      .def(
          "insert_ranges",
          [](OccupancyGrid& g, const Vec3& pose, VectorIn ranges, VectorIn angles, double max_range) {
            g.insert_ranges(Pose2(pose), ranges, angles, max_range);
          },
          py::arg("pose"), py::arg("ranges").noconvert(), py::arg("angles").noconvert(), py::arg("max_range"),
          py::call_guard<py::gil_scoped_release>(),
          "Beams (m, rad): valid returns are hits; no-return (0, NaN, inf) or >= max_range beams clear free space.")
      .def("decay", &OccupancyGrid::decay, py::arg("amount"), py::call_guard<py::gil_scoped_release>(),
           "Move every cell amount towards 0 (the thesis's attenuation).")
      .def(
          "probability",
          [](const OccupancyGrid& g) {
            LogOddsMatrix p;
            {
              py::gil_scoped_release release;
              p = g.probability();
            }
            return p;
          },
          "Occupancy probability p = 1 - 1 / (1 + e^l) (eq. 16), a new (rows, cols) array.")
      .def(
          "cell",
          [](const OccupancyGrid& g, double x, double y) -> py::object {
            const auto c = g.cell(x, y);
            if (!c) return py::none();
            return py::make_tuple(c->i, c->j);
          },
          py::arg("x"), py::arg("y"), "(i, j) of the cell holding (x, y) m, or None outside the grid.")
      .def(
          "window",
          [](const OccupancyGrid& g, std::int64_t i0, std::int64_t j0, std::int64_t rows, std::int64_t cols) {
            LogOddsMatrix w;
            {
              py::gil_scoped_release release;
              w = g.window(i0, j0, rows, cols);
            }
            return w;
          },
          py::arg("i0"), py::arg("j0"), py::arg("rows"), py::arg("cols"),
          "Copy of the log-odds of rows x cols cells from cell (i0, j0); cells outside or never written are 0.")
      .def(
          "probability_window",
          [](const OccupancyGrid& g, std::int64_t i0, std::int64_t j0, std::int64_t rows, std::int64_t cols) {
            LogOddsMatrix w;
            {
              py::gil_scoped_release release;
              w = g.probability_window(i0, j0, rows, cols);
            }
            return w;
          },
          py::arg("i0"), py::arg("j0"), py::arg("rows"), py::arg("cols"), "window() as probabilities (eq. 16).")
      .def(
          "set_window",
          [](OccupancyGrid& g, std::int64_t i0, std::int64_t j0, const LogOddsMatrix& values) {
            py::gil_scoped_release release;
            g.set_window(i0, j0, values);
          },
          py::arg("i0"), py::arg("j0"), py::arg("values"),
          "Overwrite the cells from (i0, j0) with values (finite log-odds) lying inside the grid.")
      .def(
          "observed_box",
          [](const OccupancyGrid& g) -> py::object {
            std::optional<std::pair<Cell, Cell>> box;
            {
              py::gil_scoped_release release;
              box = g.observed_box();
            }
            if (!box) return py::none();
            return py::make_tuple(box->first.i, box->second.i + 1, box->first.j, box->second.j + 1);
          },
          "(i0, i1, j0, j1), ends excluded: the smallest block holding every cell != 0, or None.")
      .def_property_readonly("log_odds", &log_odds_view,
                             "Fixed grid: writable view (rows, cols) of the buffer. Growable: a read-only copy.")
      .def_property_readonly("tiled", &OccupancyGrid::tiled)
      .def_property_readonly("tile_count", &OccupancyGrid::tile_count)
      .def_property_readonly("memory_bytes", &OccupancyGrid::memory_bytes)
      .def_property_readonly_static("tile_side", [](py::object) { return OccupancyGrid::kTileSide; })
      .def_property_readonly_static("tile_bytes", [](py::object) { return OccupancyGrid::kTileBytes; })
      .def_property_readonly("rows", &OccupancyGrid::rows)
      .def_property_readonly("cols", &OccupancyGrid::cols)
      .def_property_readonly("resolution", &OccupancyGrid::resolution)
      .def_property_readonly("origin_x", &OccupancyGrid::origin_x)
      .def_property_readonly("origin_y", &OccupancyGrid::origin_y)
      .def_property_readonly("p_occ", [](const OccupancyGrid& g) { return g.options().p_occ; })
      .def_property_readonly("p_free", [](const OccupancyGrid& g) { return g.options().p_free; })
      .def_property_readonly("clamp", [](const OccupancyGrid& g) { return g.options().clamp; })
      .def_property_readonly("growable", [](const OccupancyGrid& g) { return g.options().growable; })
      .def_property_readonly("max_size", [](const OccupancyGrid& g) { return g.options().max_size; })
      .def_property_readonly("band", [](const OccupancyGrid& g) { return g.options().band; })
      .def_property_readonly("band_per_m", [](const OccupancyGrid& g) { return g.options().band_per_m; })
      .def_property_readonly("hits_win", [](const OccupancyGrid& g) { return g.options().hits_win; })
      .def_property_readonly("hit_log_odds", &OccupancyGrid::hit_log_odds)
      .def_property_readonly("miss_log_odds", &OccupancyGrid::miss_log_odds);
}

}  // namespace lidarmap_py
