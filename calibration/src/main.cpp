// gyroless-cal: spin-table calibration of accelerometer clusters. See gyroless/calibration/cli.hpp.
#include "gyroless/calibration/cli.hpp"

int main(int argc, char** argv) { return gyroless::calibration::gyroless_cal_main(argc, argv); }
