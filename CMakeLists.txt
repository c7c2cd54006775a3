cmake_minimum_required(VERSION 3.18)
# The version is written once, in python/lidarmap/_version.py.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/python/lidarmap/_version.py" _lidarmap_version REGEX "^__version__")
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" LIDARMAP_VERSION "${_lidarmap_version}")
project(lidarmap VERSION ${LIDARMAP_VERSION} LANGUAGES CXX)

option(LIDARMAP_BUILD_PYTHON "Build the pybind11 extension lidarmap._core" OFF)
option(LIDARMAP_BUILD_TESTS "Build the C++ GoogleTest suite (ctest)" OFF)
option(LIDARMAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LIDARMAP_FETCH_DEPS "Download Eigen and nanoflann (FetchContent) when they are not installed" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(CompilerOptions)
include(Dependencies)

if(LIDARMAP_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(cpp)
add_subdirectory(firmware)

if(LIDARMAP_BUILD_PYTHON)
  add_subdirectory(python/bindings)
endif()

if(LIDARMAP_BUILD_TESTS)
  add_subdirectory(cpp/tests)
endif()
