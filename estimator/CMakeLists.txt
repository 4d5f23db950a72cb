add_library(gyroless_estimator
  src/estimate.cpp
  src/fixed_only.cpp
  src/closed_form.cpp
  src/merhav.cpp
  src/ml.cpp
  src/crb.cpp
  src/fdir.cpp
  src/fdir_tests.cpp
  src/fusion.cpp
  src/filter.cpp
  src/smoother.cpp
  src/static_share.cpp
)
add_library(gyroless::estimator ALIAS gyroless_estimator)
target_include_directories(gyroless_estimator PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_estimator PUBLIC gyroless::core)
gyroless_target_defaults(gyroless_estimator)
# The per-sample estimators are the daemon's hot path (issue 2's budget: 1 us per
# cluster-sample for GLS). -O3 unrolls and vectorises their fixed-size loops (about 1.3x fewer
# instructions than -O2, bench/README figures); it stays portable (no -march). Optimised builds
# only: the Debug / sanitizer builds keep their own flags.
target_compile_options(gyroless_estimator PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O3>)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(estimator_test LABELS unit
    SOURCES tests/noise_free_test.cpp tests/statistics_test.cpp tests/fusion_test.cpp
            tests/filter_test.cpp tests/filter_events_test.cpp tests/static_errors_test.cpp
            tests/static_bias_test.cpp
    LIBS gyroless::estimator)
  # Fault detection: its statistics are internal (src/fdir_tests.hpp).
  gyroless_add_test(estimator_fdir_test LABELS unit SOURCES tests/fdir_test.cpp
    LIBS gyroless::estimator)
  target_include_directories(estimator_fdir_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  # Separate binary: it replaces the global allocator.
  gyroless_add_test(estimator_no_alloc_test LABELS unit SOURCES tests/no_alloc_test.cpp
    LIBS gyroless::estimator gyroless::counting_allocator)
endif()
