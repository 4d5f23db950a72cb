# gyrolessd: a thin main over gyroless_daemon (command line, logging, exit codes), which drives
# the pipeline library.
add_library(gyroless_daemon src/gyrolessd.cpp src/sd_notify.cpp src/journal_sink.cpp
  src/engine.cpp src/live.cpp src/live_ports.cpp src/realtime.cpp src/filter_log.cpp)
add_library(gyroless::daemon ALIAS gyroless_daemon)
target_include_directories(gyroless_daemon PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_daemon
  PUBLIC gyroless::pipeline gyroless::socketcan spdlog::spdlog
  PRIVATE CLI11::CLI11)
target_compile_definitions(gyroless_daemon PRIVATE GYROLESS_VERSION="${PROJECT_VERSION}")
gyroless_target_defaults(gyroless_daemon)
# End-to-end benchmark on (v)CAN (docs/daemon.md, "Benchmark"): not a test; run it through
# hil/vm/with-vcan. A short smoke run is registered with label "bench" (not in the default
# label sets the CI runs: ctest -L bench).
add_executable(gyrolessd_e2e_bench bench/e2e_bench.cpp)
gyroless_target_defaults(gyrolessd_e2e_bench)
target_link_libraries(gyrolessd_e2e_bench PRIVATE gyroless::socketcan gyroless::config CLI11::CLI11)
# GCC 12 at -O2 reports a false -Wnull-dereference inside CLI11's header-only code (as for
# gyrolessd.cpp below); silence that one warning for this file.
set_source_files_properties(bench/e2e_bench.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)
add_dependencies(gyrolessd_e2e_bench gyrolessd)
if(GYROLESS_BUILD_TESTS AND NOT GYROLESS_SANITIZE)
  add_test(NAME daemon_e2e_bench_smoke
           COMMAND ${PROJECT_SOURCE_DIR}/hil/vm/with-vcan --timeout 600 --
                   $<TARGET_FILE:gyrolessd_e2e_bench> --daemon $<TARGET_FILE:gyrolessd>
                   --clusters 2 --rates 500 --seconds 1 --work ${CMAKE_CURRENT_BINARY_DIR}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(daemon_e2e_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 900 PROCESSORS 2)
endif()
# GCC 12 at -O2 reports a false -Wnull-dereference inside CLI11's header-only code once it is
# inlined (as for gyroless-hil's main); silence that one warning for this file.
set_source_files_properties(src/gyrolessd.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

add_executable(gyrolessd src/main.cpp)
target_link_libraries(gyrolessd PRIVATE gyroless::daemon)
gyroless_target_defaults(gyrolessd)
install(TARGETS gyrolessd RUNTIME DESTINATION bin COMPONENT daemon)  # package gyroless

if(GYROLESS_BUILD_TESTS)
  # Runs the built binary: label "integration".
  gyroless_add_test(gyrolessd_test LABELS integration
    SOURCES tests/gyrolessd_test.cpp tests/gyrolessd_filter_test.cpp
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
  # The live processing without sockets (assembly, deadline, stale, averaging, health) and
  # its no-allocation steady state: own binary (the counting allocator replaces operator new).
  gyroless_add_test(daemon_engine_test LABELS unit
    SOURCES tests/engine_test.cpp
    LIBS gyroless::daemon gyroless::counting_allocator)
  target_include_directories(daemon_engine_test PRIVATE ${PROJECT_SOURCE_DIR}/pipeline/tests)

  # Live mode on real SocketCAN (label hil, hil/vm/with-vcan): the daemon on vcan0 fed by
  # canplayer / cansend, its output captured with candump and checked by the decoder below.
  # Each script boots the guest once and runs several scenarios (docs/daemon.md, "Tests").
  add_executable(gyrolessd_capture_check tests/capture_check.cpp)
  gyroless_target_defaults(gyrolessd_capture_check)
  target_link_libraries(gyrolessd_capture_check PRIVATE gyroless::can CLI11::CLI11)
  # GCC 12's false -Wnull-dereference inside CLI11's headers (as for gyrolessd.cpp).
  set_source_files_properties(tests/capture_check.cpp
                              PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)
  if(NOT GYROLESS_SANITIZE)  # the daemon's C++ is under ASan in the unit tests already
    foreach(t live_flight live_faults live_signals live_buffer)
      add_test(NAME daemon_${t}
               COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/${t}.sh
                       $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                       $<TARGET_FILE:gyrolessd_capture_check> ${CMAKE_CURRENT_BINARY_DIR}/${t})
      set_tests_properties(daemon_${t} PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2
                           SKIP_RETURN_CODE 77)
    endforeach()
  endif()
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
  # The real daemon on vcan (hil/vm/with-vcan) against a fake systemd notify socket: READY
  # after bind, STATUS, watchdog period, pings stop when the loop stalls. Label "hil".
  add_test(NAME systemd_notify_watchdog
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/notify_watchdog.sh
                   $<TARGET_FILE:gyrolessd> ${CMAKE_CURRENT_BINARY_DIR}/systemd_notify_watchdog)
  set_tests_properties(systemd_notify_watchdog PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2)
  # The real daemon under strace on vcan: every system call inside the unit's
  # SystemCallFilter=, every socket family inside RestrictAddressFamilies=. Label "hil".
  add_test(NAME systemd_syscall_filter
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/syscall_filter.sh
                   $<TARGET_FILE:gyrolessd> $<TARGET_FILE:gyroless-hil>
                   ${CMAKE_CURRENT_BINARY_DIR}/systemd_syscall_filter)
  set_tests_properties(systemd_syscall_filter PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2
                       SKIP_RETURN_CODE 77)
  # A bad config under a journal stream: <N>-prefixed lines, errors at <3> with FILE:LINE, 78.
  add_test(NAME systemd_journal_stream
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/journal_stream.sh $<TARGET_FILE:gyrolessd>)
  set_tests_properties(systemd_journal_stream PROPERTIES LABELS "integration" TIMEOUT 60)
endif()
