# gyrolessd: a thin main over gyroless_daemon (command line, logging, exit codes), which drives
# the pipeline library.
add_library(gyroless_daemon src/gyrolessd.cpp src/sd_notify.cpp src/journal_sink.cpp)
add_library(gyroless::daemon ALIAS gyroless_daemon)
target_include_directories(gyroless_daemon PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_daemon
  PUBLIC gyroless::pipeline
  PRIVATE CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(gyroless_daemon PRIVATE GYROLESS_VERSION="${PROJECT_VERSION}")
gyroless_target_defaults(gyroless_daemon)

add_executable(gyrolessd src/main.cpp)
target_link_libraries(gyrolessd PRIVATE gyroless::daemon)
gyroless_target_defaults(gyrolessd)
install(TARGETS gyrolessd RUNTIME DESTINATION bin)

if(GYROLESS_BUILD_TESTS)
  # Runs the built binary: label "integration".
  gyroless_add_test(gyrolessd_test LABELS integration
    SOURCES tests/gyrolessd_test.cpp
    LIBS gyroless::pipeline)
  target_include_directories(gyrolessd_test PRIVATE ${PROJECT_SOURCE_DIR}/pipeline/tests)
  target_compile_definitions(gyrolessd_test PRIVATE
    GYROLESSD_PATH="$<TARGET_FILE:gyrolessd>" GYROLESS_VERSION="${PROJECT_VERSION}")
  add_dependencies(gyrolessd_test gyrolessd)
  gyroless_add_test(gyrolessd_candump_test LABELS integration
    SOURCES tests/candump_replay_test.cpp
    LIBS gyroless::pipeline)
  target_include_directories(gyrolessd_candump_test PRIVATE ${PROJECT_SOURCE_DIR}/pipeline/tests)
  target_compile_definitions(gyrolessd_candump_test PRIVATE GYROLESSD_PATH="$<TARGET_FILE:gyrolessd>")
  add_dependencies(gyrolessd_candump_test gyrolessd)
endif()

if(GYROLESS_BUILD_TESTS)
  # sd_notify protocol against real AF_UNIX datagram sockets (path and abstract): label "unit".
  gyroless_add_test(notify_test LABELS unit
    SOURCES tests/notify_test.cpp
    LIBS gyroless::daemon gyroless::counting_allocator)
  # The journal-aware log sink (priorities, JOURNAL_STREAM detection): label "unit".
  gyroless_add_test(systemd_journal_sink_test LABELS unit
    SOURCES tests/systemd_journal_sink_test.cpp
    LIBS gyroless::daemon spdlog::spdlog)
  # systemd/example.toml (installed as /etc/gyroless/example.toml) is a valid configuration.
  gyroless_add_test(systemd_example_config_test LABELS unit
    SOURCES tests/systemd_example_config_test.cpp
    LIBS gyroless::config)
  target_compile_definitions(systemd_example_config_test PRIVATE
    GYROLESS_EXAMPLE_TOML="${PROJECT_SOURCE_DIR}/systemd/example.toml")
endif()
