#include <sutura/tools/needle.hpp>

#include "validation.hpp"

namespace sutura::tools {

void validate(const NeedleDef& def) {
  detail::requirePositive(def.arc_radius, "NeedleDef::arc_radius");
  detail::requirePositive(def.wire_radius, "NeedleDef::wire_radius");
  // A wire as thick as the arc is wide is no longer a curved needle.
  if (!(def.wire_radius < def.arc_radius)) {
    throw InputError("NeedleDef::wire_radius", "must be smaller than arc_radius " +
                                                   detail::formatValue(def.arc_radius) + ", got " +
                                                   detail::formatValue(def.wire_radius));
  }
  detail::requireFinite(def.arc_fraction, "NeedleDef::arc_fraction");
  if (!(def.arc_fraction > 0.0 && def.arc_fraction < 1.0)) {
    throw InputError("NeedleDef::arc_fraction", "must be in (0, 1), got " + detail::formatValue(def.arc_fraction));
  }
  if (def.segments < 1 || def.segments > 1000) {
    throw InputError("NeedleDef::segments", "must be in [1, 1000], got " + std::to_string(def.segments));
  }
  detail::requirePositive(def.mass, "NeedleDef::mass");
  validate(def.coupling, "NeedleDef::coupling");
}

}  // namespace sutura::tools
