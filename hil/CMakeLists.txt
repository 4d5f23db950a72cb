# gyroless-hil: thin main over gyroless_hil (scenario building, output files, subcommands).
add_library(gyroless_hil src/scenario.cpp src/output.cpp src/simulate_command.cpp
  src/csv_table.cpp src/compare.cpp src/compare_format.cpp src/compare_command.cpp src/capture.cpp
  src/plot.cpp src/process.cpp src/progress.cpp src/pacing.cpp src/replay_command.cpp
  src/can_sink.cpp src/study_command.cpp src/fault.cpp src/fault_bound.cpp src/run_command.cpp src/run_live.cpp
  src/run_checks.cpp)
target_compile_definitions(gyroless_hil PRIVATE GYROLESS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_library(gyroless::hil ALIAS gyroless_hil)
target_include_directories(gyroless_hil PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_hil PUBLIC gyroless::sim gyroless::estimator gyroless::can gyroless::fileio PRIVATE CLI11::CLI11 spdlog::spdlog
  tomlplusplus::tomlplusplus)
gyroless_target_defaults(gyroless_hil)
# replay sends through gyroless::socketcan; OFF falls back to a minimal CAN_RAW socket of our own.
option(GYROLESS_HIL_USE_SOCKETCAN "gyroless-hil replay sends through gyroless::socketcan" ON)
if(GYROLESS_HIL_USE_SOCKETCAN AND TARGET gyroless::socketcan)
  target_link_libraries(gyroless_hil PRIVATE gyroless::socketcan)
  target_compile_definitions(gyroless_hil PRIVATE GYROLESS_HIL_HAVE_SOCKETCAN=1)
endif()

add_executable(gyroless-hil src/main.cpp)
target_link_libraries(gyroless-hil PRIVATE gyroless::hil CLI11::CLI11 spdlog::spdlog)
gyroless_target_defaults(gyroless-hil)
# GCC 12 at -O2 reports a false -Wnull-dereference inside CLI11's header-only
# CLI::detail::split() once it is inlined into main(); silence that one warning for this file.
set_source_files_properties(src/main.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

if(GYROLESS_BUILD_TESTS)
  # Real-vcan facility (boots QEMU when the host kernel has no CAN); see docs/vcan.md.
  if(NOT GYROLESS_SANITIZE)   # no C++ under test: once per CI run is enough
    add_test(NAME hil_vm_selftest COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/vm/selftest)
    set_tests_properties(hil_vm_selftest PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2)
    add_test(NAME hil_canplayer_roundtrip
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/canplayer_roundtrip.sh
                     $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                     ${CMAKE_CURRENT_BINARY_DIR}/canplayer_roundtrip)
    set_tests_properties(hil_canplayer_roundtrip PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2)
    # Every fault scenario and the golden HIL case through the live daemon on vcan, in ONE
    # with-vcan boot (docs/hil.md).
    add_test(NAME hil_faults_live
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/faults.sh live
                     $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                     ${CMAKE_CURRENT_BINARY_DIR}/faults_live)
    set_tests_properties(hil_faults_live PROPERTIES LABELS "hil" TIMEOUT 1800 PROCESSORS 2)
  endif()
  # The same scenarios and the golden case offline (gyrolessd --replay): no bus needed.
  add_test(NAME hil_faults_offline
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/faults.sh offline
                   $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                   ${CMAKE_CURRENT_BINARY_DIR}/faults_offline)
  add_test(NAME hil_golden_offline
           COMMAND ${PROJECT_SOURCE_DIR}/tests/hil_golden/check.sh offline
                   $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                   ${CMAKE_CURRENT_BINARY_DIR}/golden_offline)
  # The paper's qualitative results (gyroless-hil study, offline).
  add_test(NAME hil_paper_qualitative
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/paper_qualitative.sh
                   $<TARGET_FILE:gyroless-hil> $<TARGET_FILE:gyrolessd>
                   ${CMAKE_CURRENT_BINARY_DIR}/paper_qualitative)
  set_tests_properties(hil_faults_offline hil_golden_offline hil_paper_qualitative
                       PROPERTIES LABELS "integration" TIMEOUT 300)
  gyroless_add_test(hil_test LABELS unit SOURCES tests/hil_test.cpp
    LIBS gyroless::hil tomlplusplus::tomlplusplus)
  gyroless_add_test(hil_compare_test LABELS unit
    SOURCES tests/compare_test.cpp tests/compare_input_test.cpp tests/compare_command_test.cpp
    LIBS gyroless::hil)
  gyroless_add_test(hil_pacing_test LABELS unit SOURCES tests/pacing_test.cpp
    LIBS gyroless::hil)
  gyroless_add_test(hil_fault_test LABELS unit SOURCES tests/fault_test.cpp
    LIBS gyroless::hil)
  gyroless_add_test(hil_simulate_test LABELS unit SOURCES tests/simulate_e2e_test.cpp
    LIBS gyroless::core tomlplusplus::tomlplusplus)
  target_compile_definitions(hil_simulate_test PRIVATE
    GYROLESS_HIL_EXE="$<TARGET_FILE:gyroless-hil>")
  add_dependencies(hil_simulate_test gyroless-hil)
  # Runs the built gyroless-hil (and gyrolessd for the simulate -> replay -> compare chain).
  gyroless_add_test(hil_compare_e2e_test LABELS integration SOURCES tests/compare_e2e_test.cpp)
  target_compile_definitions(hil_compare_e2e_test PRIVATE
    GYROLESS_HIL_EXE="$<TARGET_FILE:gyroless-hil>" GYROLESSD_EXE="$<TARGET_FILE:gyrolessd>")
  add_dependencies(hil_compare_e2e_test gyroless-hil gyrolessd)
endif()
