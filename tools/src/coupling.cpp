#include <sutura/tools/coupling.hpp>

#include "validation.hpp"

namespace sutura::tools {

void validate(const CouplingDef& def, const std::string& where) {
  detail::requirePositive(def.linear_stiffness, where + ".linear_stiffness");
  detail::requirePositive(def.angular_stiffness, where + ".angular_stiffness");
  detail::requireNonNegative(def.damping_ratio, where + ".damping_ratio");
}

}  // namespace sutura::tools
