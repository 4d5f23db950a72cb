# gyroless::can: the CAN protocol (docs/protocol.md). Cluster sample frames in (CAN FD and
# classic CAN), CANaerospace / rate-state / health frames out, candump logs. A pure library:
# no sockets, no allocation per frame, every decode bounds-checked.
#
# Works from the top-level CMakeLists (add_subdirectory(can-protocol)) and standalone, which
# builds core and estimator from the parent tree as well (used by fuzz/run.sh):
#   cmake -S can-protocol -B build/can -G Ninja
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.25)
  project(gyroless_can LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_CXX_EXTENSIONS OFF)
  set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
  if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
  endif()
  option(GYROLESS_WERROR "Treat compiler warnings as errors" OFF)
  option(GYROLESS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
  option(GYROLESS_BUILD_TESTS "Build the GoogleTest suites" ON)
  option(GYROLESS_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
  include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/GyrolessWarnings.cmake)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  if(GYROLESS_BUILD_TESTS)
    enable_testing()
    find_package(GTest REQUIRED)
    include(GoogleTest)
  endif()
  if(GYROLESS_BUILD_BENCHMARKS)
    find_package(benchmark REQUIRED)
  endif()
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../core ${CMAKE_BINARY_DIR}/core)
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../estimator ${CMAKE_BINARY_DIR}/estimator)
endif()

option(GYROLESS_FUZZ "Build the libFuzzer targets of the CAN protocol (clang only)" OFF)

add_library(gyroless_can
  src/frame.cpp
  src/crc.cpp
  src/reject.cpp
  src/sample.cpp
  src/reassembly.cpp
  src/sequence.cpp
  src/intake.cpp
  src/output.cpp
  src/candump.cpp)
add_library(gyroless::can ALIAS gyroless_can)
target_include_directories(gyroless_can PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_can PUBLIC gyroless::estimator gyroless::core)
gyroless_target_defaults(gyroless_can)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(can_test LABELS unit
    SOURCES tests/crc_test.cpp tests/sample_test.cpp tests/intake_test.cpp
            tests/intake_reject_test.cpp tests/intake_sequence_test.cpp
            tests/output_test.cpp tests/candump_test.cpp tests/socketcan_test.cpp
    LIBS gyroless::can)
  # Own binary: it replaces the global operator new to count allocations.
  gyroless_add_test(can_no_alloc_test LABELS unit SOURCES tests/no_alloc_test.cpp
    LIBS gyroless::can gyroless::counting_allocator)

  # Interoperability with third-party tools: the DBC decoded by canmatrix, our candump logs
  # read by python-can and can-utils (and python-can's read by us). Skipped (exit 77) when the
  # Python module is not installed (Debian: python3-canmatrix, python3-can).
  add_executable(can_interop_emit tests/interop_emit.cpp)
  gyroless_target_defaults(can_interop_emit)
  target_link_libraries(can_interop_emit PRIVATE gyroless::can)
  find_program(GYROLESS_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT GYROLESS_SYSTEM_PYTHON)
    find_program(GYROLESS_SYSTEM_PYTHON python3)
  endif()
  if(GYROLESS_SYSTEM_PYTHON)
    add_test(NAME can_dbc_interop
      COMMAND ${GYROLESS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tests/interop_check.py
              --check dbc --emit $<TARGET_FILE:can_interop_emit>
              --dbc ${CMAKE_CURRENT_SOURCE_DIR}/gyroless.dbc
              --workdir ${CMAKE_CURRENT_BINARY_DIR}/interop)
    add_test(NAME can_log_interop
      COMMAND ${GYROLESS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tests/interop_check.py
              --check log --emit $<TARGET_FILE:can_interop_emit>
              --workdir ${CMAKE_CURRENT_BINARY_DIR}/interop)
    add_test(NAME can_dbc_generated
      COMMAND ${GYROLESS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/make_dbc.py
              --check ${CMAKE_CURRENT_SOURCE_DIR}/gyroless.dbc)
  else()
    foreach(t can_dbc_interop can_log_interop can_dbc_generated)
      add_test(NAME ${t} COMMAND sh -c "echo 'SKIP: no python3 found'; exit 77")
    endforeach()
  endif()
  set_tests_properties(can_dbc_interop can_log_interop can_dbc_generated PROPERTIES
    LABELS interop SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

if(GYROLESS_BUILD_BENCHMARKS)
  add_executable(can_bench bench/can_bench.cpp)
  gyroless_target_defaults(can_bench)
  target_link_libraries(can_bench PRIVATE gyroless::can benchmark::benchmark)
endif()

if(GYROLESS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GYROLESS_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  set(_fuzz_flags -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
      -fno-sanitize-recover=all)
  target_compile_options(gyroless_can PRIVATE ${_fuzz_flags})
  foreach(t can_fuzz_frames can_fuzz_candump)
    add_executable(${t} fuzz/${t}.cpp)
    gyroless_target_defaults(${t})
    target_link_libraries(${t} PRIVATE gyroless::can)
    target_compile_options(${t} PRIVATE ${_fuzz_flags})
    target_link_options(${t} PRIVATE -fsanitize=fuzzer,address,undefined)
  endforeach()
endif()
