# The firmware's portable core (firmware/lib, plain C++11 that avr-g++ also builds) as a host
# library: the Python extension links it for the X4 decoder and the protocol codec, and the
# GoogleTest suite firmware_tests checks it. The sketches themselves build with `make firmware`.
file(GLOB LIDARMAP_FW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/src/*.cpp)
add_library(lidarmap_firmware STATIC ${LIDARMAP_FW_SOURCES})
add_library(lidarmap::firmware ALIAS lidarmap_firmware)
target_include_directories(lidarmap_firmware PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/lib/src)
lidarmap_set_options(lidarmap_firmware)

if(LIDARMAP_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB LIDARMAP_FW_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.cpp)
  add_executable(firmware_tests ${LIDARMAP_FW_TEST_SOURCES})
  target_link_libraries(firmware_tests PRIVATE lidarmap::firmware GTest::gtest GTest::gtest_main)
  lidarmap_set_options(firmware_tests)
  gtest_discover_tests(firmware_tests TEST_PREFIX "firmware." DISCOVERY_TIMEOUT 60)
endif()

# libFuzzer targets (clang only): `make fuzz-quick` / `make fuzz` configure build/fuzz with them.
option(LIDARMAP_BUILD_FUZZERS "Build the libFuzzer targets of the firmware decoders (needs clang)" OFF)
if(LIDARMAP_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LIDARMAP_BUILD_FUZZERS needs clang (CXX=clang++)")
  endif()
  foreach(target fuzz_x4 fuzz_frames)
    add_executable(${target} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/${target}.cpp ${LIDARMAP_FW_SOURCES})
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib/src)
    target_compile_options(${target} PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  endforeach()
endif()
