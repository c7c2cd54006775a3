# Eigen and nanoflann (header only) come from the system (Debian: libeigen3-dev,
# libnanoflann-dev). When one is missing the configure step stops and says what to install;
# with -DLIDARMAP_FETCH_DEPS=ON (and network) FetchContent downloads the missing one instead,
# as the wheel builds (cibuildwheel) do.
include(FetchContent)

set(_lidarmap_install_hint
  "  Debian/Ubuntu:  sudo apt-get install libeigen3-dev libnanoflann-dev\n"
  "  Fedora:         sudo dnf install eigen3-devel nanoflann-devel\n"
  "  macOS:          brew install eigen nanoflann\n"
  "  Windows:        vcpkg install eigen3 nanoflann   (or: conda install -c conda-forge eigen nanoflann)\n"
  "  or configure with -DLIDARMAP_FETCH_DEPS=ON to download them\n"
  "  (pip: pip install . --config-settings=cmake.define.LIDARMAP_FETCH_DEPS=ON)")

find_package(Eigen3 3.3 QUIET NO_MODULE)
if(NOT TARGET Eigen3::Eigen)
  if(LIDARMAP_FETCH_DEPS)
    message(STATUS "Eigen 3 not found: downloading Eigen 3.4.0 (LIDARMAP_FETCH_DEPS=ON)")
    FetchContent_Declare(eigen
      URL https://gitlab.com/libeigen/eigen/-/archive/3.4.0/eigen-3.4.0.tar.gz)
    FetchContent_GetProperties(eigen)
    if(NOT eigen_POPULATED)
      FetchContent_Populate(eigen)  # headers only: Eigen's own CMake project is not built
    endif()
    add_library(Eigen3::Eigen INTERFACE IMPORTED)
    set_target_properties(Eigen3::Eigen PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${eigen_SOURCE_DIR}")
  else()
    message(FATAL_ERROR "lidarmap needs the Eigen 3.3+ headers, and CMake found none. Install them:\n"
                        ${_lidarmap_install_hint})
  endif()
endif()

find_package(nanoflann QUIET)
if(NOT TARGET nanoflann::nanoflann)
  if(LIDARMAP_FETCH_DEPS)
    message(STATUS "nanoflann not found: downloading nanoflann 1.5.5 (LIDARMAP_FETCH_DEPS=ON)")
    FetchContent_Declare(nanoflann
      URL https://github.com/jlblancoc/nanoflann/archive/refs/tags/v1.5.5.tar.gz)
    FetchContent_GetProperties(nanoflann)
    if(NOT nanoflann_POPULATED)
      FetchContent_Populate(nanoflann)
    endif()
    add_library(nanoflann::nanoflann INTERFACE IMPORTED)
    set_target_properties(nanoflann::nanoflann PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${nanoflann_SOURCE_DIR}/include")
  else()
    message(FATAL_ERROR "lidarmap needs the nanoflann header (nanoflann.hpp), and CMake found none. Install it:\n"
                        ${_lidarmap_install_hint})
  endif()
endif()
