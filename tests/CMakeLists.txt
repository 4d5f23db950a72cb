# Cross-module tests: golden replays through the real binaries.
gyroless_add_test(golden_replay_test LABELS golden SOURCES golden_replay_test.cpp LIBS)
target_compile_definitions(golden_replay_test PRIVATE
  GYROLESSD_PATH="$<TARGET_FILE:gyrolessd>" GYROLESS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(golden_replay_test gyrolessd)

# Docs: no Markdown heading twice in one file of docs/ or README.md (colliding anchors, a
# section pasted twice).
add_test(NAME docs_headings
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/docs/check_headings.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(docs_headings PROPERTIES LABELS "unit" TIMEOUT 60)
