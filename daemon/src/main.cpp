// gyrolessd: gyro-free angular rate estimation. See gyroless/daemon/gyrolessd.hpp.
#include "gyroless/core/guarded_main.hpp"
#include "gyroless/daemon/gyrolessd.hpp"

int main(int argc, char** argv) {
  return gyroless::guarded_main("gyrolessd", [&] { return gyroless::gyrolessd_main(argc, argv); });
}
