#pragma once
// Reading a member of an IDL sample through its schema (telemetry/schema.hpp): the recorder's
// rows (database.cpp) and the samples as JSON (sample_json.cpp) read members the same way.
#include <cstdint>
#include <cstring>
#include <optional>
#include <string_view>

#include "telemetry/schema.hpp"

namespace lmt::telemetry::detail {

template <class T>
T load(const void* sample, std::size_t offset) {
  T v;
  std::memcpy(&v, static_cast<const char*>(sample) + offset, sizeof v);
  return v;
}

/// Element i of an integer, enum or boolean member (signed for Int and Enum).
inline std::int64_t integer_at(const void* sample, const Field& f, std::size_t i) {
  const std::size_t off = f.offset + i * f.size;
  const bool sgn = f.kind == Kind::Int || f.kind == Kind::Enum;
  switch (f.size) {
    case 1: return sgn ? load<std::int8_t>(sample, off) : load<std::uint8_t>(sample, off);
    case 2: return sgn ? load<std::int16_t>(sample, off) : load<std::uint16_t>(sample, off);
    case 4: return sgn ? load<std::int32_t>(sample, off) : load<std::uint32_t>(sample, off);
    default: return load<std::int64_t>(sample, off);  // uint64 above 2^63 is stored as its bit pattern
  }
}

/// Element i of a real member.
inline double real_at(const void* sample, const Field& f, std::size_t i) {
  return f.size == 4 ? load<float>(sample, f.offset + 4 * i) : load<double>(sample, f.offset + 8 * i);
}

/// A text member's value: a char* (unbounded string; null: none) or, for string<N>, the char
/// array in the sample, read to its NUL and never past its N + 1 bytes.
inline std::optional<std::string_view> text_at(const void* sample, const Field& f) {
  if (f.size == 0) {
    const char* v = load<const char*>(sample, f.offset);
    if (v == nullptr) return std::nullopt;
    return std::string_view(v);
  }
  const char* v = static_cast<const char*>(sample) + f.offset;
  return std::string_view(v, strnlen(v, f.size));
}

}  // namespace lmt::telemetry::detail
