add_library(gyroless_core src/cluster.cpp src/mount.cpp src/csv.cpp src/split_time.cpp src/chi2.cpp)
add_library(gyroless::core ALIAS gyroless_core)
target_include_directories(gyroless_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_core PUBLIC Eigen3::Eigen)
gyroless_target_defaults(gyroless_core)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(core_test LABELS unit SOURCES tests/core_test.cpp LIBS gyroless::core)
  # The counting global allocator behind every "no allocation per sample/frame" test; link it
  # only into a binary of its own (the replacement is global).
  add_library(gyroless_counting_allocator OBJECT tests/counting_allocator.cpp)
  add_library(gyroless::counting_allocator ALIAS gyroless_counting_allocator)
  target_include_directories(gyroless_counting_allocator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  gyroless_target_defaults(gyroless_counting_allocator)
endif()
