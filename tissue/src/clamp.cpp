#include <sutura/tissue/clamp.hpp>

#include <cmath>
#include <cstdio>
#include <string>

namespace sutura::tissue {

namespace {

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace

void validate(const SlidingClampDef& def, const std::string& where) {
  if (!def.axis.allFinite() || !(def.axis.stableNorm() > 0.0))
    throw InputError(where + "/axis", "must be a finite, non-zero direction");
  if (!std::isfinite(def.mass) || !(def.mass > 0.0))
    throw InputError(where + "/mass", "must be finite and > 0 kg, got " + number(def.mass) + " kg");
  if (!std::isfinite(def.damping) || def.damping < 0.0)
    throw InputError(where + "/damping", "must be finite and >= 0 N s/m, got " + number(def.damping) + " N s/m");
  if (!std::isfinite(def.stiffness) || def.stiffness < 0.0)
    throw InputError(where + "/stiffness", "must be finite and >= 0 N/m, got " + number(def.stiffness) + " N/m");
  if (!std::isfinite(def.friction) || def.friction < 0.0)
    throw InputError(where + "/friction", "must be finite and >= 0 N, got " + number(def.friction) + " N");
}

SlidingClamp makeSlidingClamp(const SlidingClampDef& def, std::vector<int> nodes) {
  SlidingClamp c;
  c.def = def;
  c.def.axis = def.axis.normalized();
  c.nodes = std::move(nodes);
  return c;
}

Vec3 stepSlidingClamp(SlidingClamp& clamp, const Vec3& tissue_force_W, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("stepSlidingClamp.dt", "must be positive and finite");
  if (!tissue_force_W.allFinite()) throw InputError("stepSlidingClamp.tissue_force_W", "non-finite tissue force");
  const SlidingClampDef& d = clamp.def;
  const double f = d.axis.dot(tissue_force_W);
  // Backward Euler on m u'' = f - c u' - k u - F_f sign(u') with f held over the step:
  //   (m + h c + h^2 k) u'_{n+1} = g - h F_f sign(u'_{n+1}),  g = m u'_n + h (f - k u_n),
  //   u_{n+1} = u_n + h u'_{n+1}.
  // The friction is a set-valued sign, so the step has one exact solution: at rest
  // if |g| <= h F_f (the momentum the step brings cannot overcome it), else moving
  // along g with h F_f taken off. No regularisation speed, no chatter at rest.
  const double g = d.mass * clamp.speed + dt * (f - d.stiffness * clamp.travel);
  const double grip = dt * d.friction;
  const double speed = std::abs(g) <= grip ? 0.0
                                           : (g - std::copysign(grip, g)) / (d.mass + dt * d.damping + dt * dt * d.stiffness);
  clamp.speed = speed;
  clamp.travel += dt * speed;
  return (dt * speed) * d.axis;
}

}  // namespace sutura::tissue
