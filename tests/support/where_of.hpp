// Where an InputError points (its where()), or "accepted" when the call throws
// nothing: the bad-input tests compare that with the field they broke.
#pragma once

#include <sutura/core/types.hpp>

#include <functional>
#include <string>

namespace sutura::test {

inline std::string whereOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.where();
  }
  return "accepted";
}

}  // namespace sutura::test
