# gyroless::fileio: the files every tool reads and writes, handled the same way everywhere:
# bounded non-blocking reads of regular files (configuration, calibration, plans), the rule
# that no output may replace an input or a special file, and atomic replacement of outputs.
add_library(gyroless_fileio src/read.cpp src/guard.cpp src/atomic_file.cpp)
add_library(gyroless::fileio ALIAS gyroless_fileio)
target_include_directories(gyroless_fileio PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
gyroless_target_defaults(gyroless_fileio)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(fileio_test LABELS unit SOURCES tests/fileio_test.cpp LIBS gyroless::fileio)
endif()
