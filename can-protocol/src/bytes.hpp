// Little- and big-endian field access on byte arrays (internal).
#pragma once

#include <cstdint>
#include <cstring>

namespace gyroless::can::detail {

inline void put_u16le(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_u24le(std::uint8_t* p, std::uint32_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>((v >> 8) & 0xFFu);
  p[2] = static_cast<std::uint8_t>((v >> 16) & 0xFFu);
}
inline void put_u32le(std::uint8_t* p, std::uint32_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>((v >> 8) & 0xFFu);
  p[2] = static_cast<std::uint8_t>((v >> 16) & 0xFFu);
  p[3] = static_cast<std::uint8_t>(v >> 24);
}
inline void put_u32be(std::uint8_t* p, std::uint32_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v >> 24);
  p[1] = static_cast<std::uint8_t>((v >> 16) & 0xFFu);
  p[2] = static_cast<std::uint8_t>((v >> 8) & 0xFFu);
  p[3] = static_cast<std::uint8_t>(v & 0xFFu);
}
inline std::uint16_t get_u16le(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
inline std::uint32_t get_u24le(const std::uint8_t* p) noexcept {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16);
}
inline std::uint32_t get_u32le(const std::uint8_t* p) noexcept {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
inline std::uint32_t get_u32be(const std::uint8_t* p) noexcept {
  return (static_cast<std::uint32_t>(p[0]) << 24) | (static_cast<std::uint32_t>(p[1]) << 16) |
         (static_cast<std::uint32_t>(p[2]) << 8) | static_cast<std::uint32_t>(p[3]);
}
inline void put_i16le(std::uint8_t* p, std::int16_t v) noexcept {
  put_u16le(p, static_cast<std::uint16_t>(v));
}
inline std::int16_t get_i16le(const std::uint8_t* p) noexcept {
  return static_cast<std::int16_t>(get_u16le(p));
}
inline std::uint32_t float_bits(float f) noexcept {
  std::uint32_t u = 0;
  std::memcpy(&u, &f, sizeof u);
  return u;
}
inline float bits_float(std::uint32_t u) noexcept {
  float f = 0.0F;
  std::memcpy(&f, &u, sizeof f);
  return f;
}
inline void put_f32le(std::uint8_t* p, float v) noexcept { put_u32le(p, float_bits(v)); }
inline float get_f32le(const std::uint8_t* p) noexcept { return bits_float(get_u32le(p)); }
inline void put_f64le(std::uint8_t* p, double v) noexcept {
  std::uint64_t u = 0;
  std::memcpy(&u, &v, sizeof u);
  put_u32le(p, static_cast<std::uint32_t>(u & 0xFFFFFFFFu));
  put_u32le(p + 4, static_cast<std::uint32_t>(u >> 32));
}
inline double get_f64le(const std::uint8_t* p) noexcept {
  const std::uint64_t u = static_cast<std::uint64_t>(get_u32le(p)) |
                          (static_cast<std::uint64_t>(get_u32le(p + 4)) << 32);
  double v = 0.0;
  std::memcpy(&v, &u, sizeof v);
  return v;
}

}  // namespace gyroless::can::detail
