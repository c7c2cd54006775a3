# Find nanoflann (header only). Newer releases install a CMake package config, which is
# tried first; Debian's libnanoflann-dev ships only the header, which is found here.
# Defines the imported target nanoflann::nanoflann.
find_package(nanoflann CONFIG QUIET)
if(TARGET nanoflann::nanoflann)
  set(nanoflann_FOUND TRUE)
  return()
endif()

find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp)
if(NANOFLANN_INCLUDE_DIR)
  file(STRINGS "${NANOFLANN_INCLUDE_DIR}/nanoflann.hpp" _nf_ver REGEX "#define NANOFLANN_VERSION")
  string(REGEX MATCH "0x[0-9A-Fa-f]+" nanoflann_VERSION_HEX "${_nf_ver}")
endif()

include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(nanoflann REQUIRED_VARS NANOFLANN_INCLUDE_DIR)

if(nanoflann_FOUND AND NOT TARGET nanoflann::nanoflann)
  add_library(nanoflann::nanoflann INTERFACE IMPORTED)
  set_target_properties(nanoflann::nanoflann PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${NANOFLANN_INCLUDE_DIR}")
endif()
