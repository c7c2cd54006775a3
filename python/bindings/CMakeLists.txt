# The private extension lidarmap._core: array conversion, GIL release and docstrings only.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
file(GLOB LIDARMAP_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_core ${LIDARMAP_BINDING_SOURCES})
target_link_libraries(_core PRIVATE lidarmap::core lidarmap::firmware)
lidarmap_set_options(_core)
install(TARGETS _core LIBRARY DESTINATION lidarmap COMPONENT python)
