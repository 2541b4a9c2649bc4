#include "validation.hpp"

#include <cmath>
#include <charconv>

namespace sutura::tools::detail {

std::string formatValue(double value) {
  // Shortest text that reads back as the same double: -0.00015, not -0.00014999999999999999.
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

std::string formatValue(const Vec3& value) {
  // Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on "(" + string&&.
  std::string text(1, '(');
  text += formatValue(value.x());
  text += ", ";
  text += formatValue(value.y());
  text += ", ";
  text += formatValue(value.z());
  text += ')';
  return text;
}

void requireFinite(double value, const std::string& where) {
  if (!std::isfinite(value)) throw InputError(where, "must be finite, got " + formatValue(value));
}

void requireFinite(const Vec3& value, const std::string& where) {
  if (!value.allFinite()) throw InputError(where, "must be finite, got " + formatValue(value));
}

void requirePositive(double value, const std::string& where) {
  // !(value > 0) also catches NaN.
  if (!std::isfinite(value) || !(value > 0.0)) {
    throw InputError(where, "must be finite and > 0, got " + formatValue(value));
  }
}

void requirePositive(const Vec3& value, const std::string& where) {
  if (!value.allFinite() || !(value.minCoeff() > 0.0)) {
    throw InputError(where, "must be finite and > 0 in every component, got " + formatValue(value));
  }
}

void requireNonNegative(double value, const std::string& where) {
  if (!std::isfinite(value) || value < 0.0) {
    throw InputError(where, "must be finite and >= 0, got " + formatValue(value));
  }
}

}  // namespace sutura::tools::detail
