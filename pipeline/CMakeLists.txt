# gyroless::pipeline: SAMPLES.csv reader, sample assembly + estimation + fusion (Pipeline),
# RATES.csv writer, and the offline replay that ties them together.
add_library(gyroless_pipeline
  src/samples_csv.cpp
  src/rates_csv.cpp
  src/pipeline.cpp
  src/replay.cpp
  src/can_log.cpp
  src/health.cpp
  src/decimate.cpp
  src/calibrations.cpp)
add_library(gyroless::pipeline ALIAS gyroless_pipeline)
target_include_directories(gyroless_pipeline PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_pipeline
  PUBLIC gyroless::config gyroless::can gyroless::estimator gyroless::core gyroless::fileio
  # Only the calibration-file reader, never the fit: no Ceres on the daemon's link line.
  PRIVATE gyroless::calibration_file)
gyroless_target_defaults(gyroless_pipeline)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(pipeline_test LABELS unit
    SOURCES tests/samples_csv_test.cpp tests/rates_csv_test.cpp tests/replay_test.cpp
            tests/live_support_test.cpp tests/calibrations_test.cpp
    LIBS gyroless::pipeline gyroless::calibration)
  # Own binary: it replaces the global operator new to count allocations.
  gyroless_add_test(pipeline_alloc_test LABELS unit
    SOURCES tests/pipeline_test.cpp
    LIBS gyroless::pipeline gyroless::counting_allocator)
endif()
