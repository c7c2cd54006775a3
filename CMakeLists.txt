cmake_minimum_required(VERSION 3.18)
project(lidarmap VERSION 0.1.0 LANGUAGES CXX)

option(LIDARMAP_BUILD_PYTHON "Build the pybind11 extension lidarmap._core" OFF)
option(LIDARMAP_BUILD_TESTS "Build the C++ GoogleTest suite (ctest)" OFF)
option(LIDARMAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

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
