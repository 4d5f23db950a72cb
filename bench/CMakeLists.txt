# Google Benchmark programs. Run: build/bench/estimator_bench (see README "Performance").
add_executable(estimator_bench estimator_bench.cpp)
gyroless_target_defaults(estimator_bench)
target_link_libraries(estimator_bench PRIVATE gyroless::estimator benchmark::benchmark)

# Spin-table calibration wall time against the recording length (docs/calibration.md).
add_executable(calibration_bench calibration_bench.cpp)
gyroless_target_defaults(calibration_bench)
target_link_libraries(calibration_bench PRIVATE gyroless::calibration benchmark::benchmark)
