// gyroless-cal: spin-table calibration of accelerometer clusters. See gyroless/calibration/cli.hpp.
#include "gyroless/calibration/cli.hpp"
#include "gyroless/core/guarded_main.hpp"

int main(int argc, char** argv) {
  return gyroless::guarded_main("gyroless-cal",
                                [&] { return gyroless::calibration::gyroless_cal_main(argc, argv); });
}
