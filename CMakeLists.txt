cmake_minimum_required(VERSION 3.25)
project(gyroless VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Gyro-free angular rate estimation from accelerometer clusters over CAN")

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

include(cmake/GyrolessWarnings.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Ceres 2.1 REQUIRED)

if(GYROLESS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
if(GYROLESS_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# Libraries, bottom up: each folder is one library target with one public header tree.
add_subdirectory(fileio)      # gyroless::fileio     bounded reads, no output over an input, atomic writes
add_subdirectory(core)        # gyroless::core       types, cluster geometry, mounts, sensor uncertainty
add_subdirectory(estimator)   # gyroless::estimator  every estimation method + fusion (no I/O)
add_subdirectory(sim)         # gyroless::sim        rigid-body trajectories, sensor error model, ADC
add_subdirectory(can-protocol) # gyroless::can       CAN frames, CANaerospace, DBC, candump logs
add_subdirectory(socketcan)   # gyroless::socketcan  RAII SocketCAN CAN_RAW sockets (Linux)
add_subdirectory(config)      # gyroless::config     TOML configuration with line-accurate errors
add_subdirectory(calibration) # gyroless::calibration_file (no Ceres), gyroless::calibration (Ceres) + gyroless-cal
add_subdirectory(pipeline)    # gyroless::pipeline   sample files, assembly, estimation, fusion, outputs
# Executables (thin mains)
add_subdirectory(daemon)      # gyrolessd
add_subdirectory(hil)         # gyroless-hil
# Cross-module tests (golden replays) and benchmarks
if(GYROLESS_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(GYROLESS_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# cmake --install layout (binaries, systemd unit, example config, docs) and CPack's .deb.
include(cmake/GyrolessInstall.cmake)
