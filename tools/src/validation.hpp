// Private: checks on user input that throw InputError naming the field and value.
#pragma once

#include <sutura/core/types.hpp>

#include <string>

namespace sutura::tools::detail {

// Round-trip text of a double ("-0.001", "nan", "inf").
std::string formatValue(double value);
std::string formatValue(const Vec3& value);

void requireFinite(double value, const std::string& where);
void requireFinite(const Vec3& value, const std::string& where);
void requirePositive(double value, const std::string& where);  // finite and > 0
void requirePositive(const Vec3& value, const std::string& where);
void requireNonNegative(double value, const std::string& where);

}  // namespace sutura::tools::detail
