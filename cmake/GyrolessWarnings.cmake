# gyroless_target_defaults(<target>): warnings, -Werror in CI, sanitizers when asked.
set(GYROLESS_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual -Wnull-dereference
    -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)

if(GYROLESS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
  # Debian's libceres is built without ASan, so its Eigen code trusts glibc's 16-byte aligned
  # malloc; Eigen compiled with -fsanitize=address switches to its own aligned allocator, and
  # memory from one would be freed by the other. Eigen's allocator functions are inline, so
  # one convention must hold in every translation unit of a binary (the daemon and the tests
  # link the calibration code too): the library's, everywhere.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

function(gyroless_target_defaults target)
  target_compile_options(${target} PRIVATE ${GYROLESS_WARNINGS})
  if(GYROLESS_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# gyroless_add_test(<name> LABELS <labels...> SOURCES <files...> LIBS <targets...>)
function(gyroless_add_test name)
  cmake_parse_arguments(T "" "" "LABELS;SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  gyroless_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  gtest_discover_tests(${name} PROPERTIES LABELS "${T_LABELS}" DISCOVERY_TIMEOUT 60)
endfunction()
