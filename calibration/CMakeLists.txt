# gyroless::calibration: spin-table calibration with Ceres (docs/calibration.md), and the
# gyroless-cal tool (a thin main over cli.cpp).
# Sanitizer builds: see cmake/GyrolessWarnings.cmake for Eigen's allocator convention,
# which must match Debian's (non-sanitized) libceres across every binary.
# gyroless::calibration_file: the calibration file alone (read, check, write, correct), without
# Ceres. The daemon links this and never the fit: which archive members a static link pulls in
# depends on the optimisation level (a weak inline symbol at -O1 can pull solver.o, and Ceres
# with it), so only a link line without Ceres keeps the daemon package free of it in every build.
add_library(gyroless_calibration_file src/calibration_file.cpp)
add_library(gyroless::calibration_file ALIAS gyroless_calibration_file)
target_include_directories(gyroless_calibration_file PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
# Its header takes a fit's result (calibration.hpp: the plan's and recording's types), hence
# can and sim; neither brings Ceres.
target_link_libraries(gyroless_calibration_file
  PUBLIC gyroless::core gyroless::fileio gyroless::can gyroless::sim
  PRIVATE spdlog::spdlog tomlplusplus::tomlplusplus)
gyroless_target_defaults(gyroless_calibration_file)

add_library(gyroless_calibration
  src/plan.cpp
  src/recording.cpp
  src/sha256.cpp
  src/solver.cpp          # every Ceres AutoDiff residual (slow to compile): keep them here
  src/fit_blocks.cpp      # the fit's parts (fit_pass.hpp): whitened blocks, start values,
  src/fit_start.cpp       # parameter names, observability and results
  src/fit_columns.cpp
  src/fit_observability.cpp
  src/fit_results.cpp
  src/model_check.cpp     # the fit's residual structure against each channel's noise
  src/report.cpp
  src/simulate.cpp)
add_library(gyroless::calibration ALIAS gyroless_calibration)
target_include_directories(gyroless_calibration PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_calibration
  PUBLIC gyroless::calibration_file gyroless::core gyroless::sim gyroless::can gyroless::fileio
  PRIVATE Ceres::ceres spdlog::spdlog tomlplusplus::tomlplusplus)
gyroless_target_defaults(gyroless_calibration)
# Ceres' and glog's headers trip our stricter warnings: include them as system headers.
get_target_property(_ceres_inc Ceres::ceres INTERFACE_INCLUDE_DIRECTORIES)
if(_ceres_inc)
  target_include_directories(gyroless_calibration SYSTEM PRIVATE ${_ceres_inc})
endif()

add_library(gyroless_calibration_cli STATIC src/cli.cpp)
target_link_libraries(gyroless_calibration_cli
  PUBLIC gyroless::calibration PRIVATE CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(gyroless_calibration_cli PRIVATE GYROLESS_VERSION="${PROJECT_VERSION}")
gyroless_target_defaults(gyroless_calibration_cli)
# GCC 12 at -O2 reports a false -Wnull-dereference inside CLI11's header-only parser (as in hil/).
set_source_files_properties(src/cli.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

add_executable(gyroless-cal src/main.cpp)
target_link_libraries(gyroless-cal PRIVATE gyroless_calibration_cli)
gyroless_target_defaults(gyroless-cal)
install(TARGETS gyroless-cal RUNTIME DESTINATION bin COMPONENT tools)  # package gyroless-tools

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(calibration_io_test LABELS unit
    SOURCES tests/io_test.cpp tests/recording_io_test.cpp
    LIBS gyroless::calibration)
  # Own binary: it replaces the global operator new to count allocations.
  gyroless_add_test(calibration_no_alloc_test LABELS unit
    SOURCES tests/no_alloc_test.cpp
    LIBS gyroless::calibration gyroless::counting_allocator)
  gyroless_add_test(calibration_fit_test LABELS calibration
    SOURCES tests/fit_test.cpp tests/real_table_test.cpp
    LIBS gyroless::calibration gyroless::estimator)
  if(GYROLESS_SANITIZE)
    # Under ASan+UBSan (-O1) the multi-seed statistics and the rocket check are the heaviest;
    # one full-length calibration still runs there.
    target_compile_definitions(calibration_fit_test PRIVATE GYROLESS_CAL_LIGHT=1)
  endif()
  gyroless_add_test(calibration_cli_test LABELS calibration
    SOURCES tests/cli_test.cpp
    LIBS gyroless::calibration)
  target_compile_definitions(calibration_cli_test PRIVATE
    GYROLESS_CAL_PATH="$<TARGET_FILE:gyroless-cal>")
  add_dependencies(calibration_cli_test gyroless-cal)
endif()
