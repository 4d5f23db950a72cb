// SHA-256 (FIPS 180-4) of a byte string, as 64 lower-case hex digits: the calibration file and
// the fit report name the recording they came from by it.
#pragma once

#include <string>
#include <string_view>

namespace gyroless::calibration {

std::string sha256_hex(std::string_view data);

}  // namespace gyroless::calibration
