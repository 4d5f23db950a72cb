# gyroless::config: the TOML configuration file (docs/configuration.md) -> gyroless::Config.
add_library(gyroless_config src/config.cpp src/can.cpp src/cluster.cpp src/fdir.cpp src/filter.cpp)
add_library(gyroless::config ALIAS gyroless_config)
target_include_directories(gyroless_config PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
# Only the estimator's option/enum types are used (header level); names are parsed here.
# gyroless::can for the [can] table's target types (ChannelScale, IntakeOptions, ...).
target_link_libraries(gyroless_config
  PUBLIC gyroless::core gyroless::estimator gyroless::can
  PRIVATE tomlplusplus::tomlplusplus gyroless::fileio)
gyroless_target_defaults(gyroless_config)

if(GYROLESS_BUILD_TESTS)
  gyroless_add_test(config_test LABELS unit
    SOURCES tests/config_test.cpp tests/config_can_test.cpp tests/config_live_test.cpp
            tests/config_filter_fdir_test.cpp
    LIBS gyroless::config)
  target_compile_definitions(config_test PRIVATE
    GYROLESS_EXAMPLE_CONFIG="${CMAKE_CURRENT_SOURCE_DIR}/examples/gyroless.toml")
endif()
