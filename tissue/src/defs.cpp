// Validation of the tissue def structs (material, vessel, integrator) and the
// integrator-kind names. Every check throws InputError naming the field and
// its value; the scene loader reuses these with JSON-pointer prefixes.
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/material.hpp>
#include <sutura/tissue/vessel.hpp>

#include <charconv>
#include <cmath>
#include <string>
#include <string_view>

namespace sutura::tissue {
namespace {

// Shortest text that reads back as the same double ("0.001", "1e+06", "inf").
std::string formatNumber(double value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

// A prefix that starts with '/' is a JSON pointer (the scene loader passes
// "/tissue/material"); anything else is a def path joined with '.'.
std::string join(const std::string& where, std::string_view field) {
  if (where.empty()) return std::string(field);
  const char separator = where.front() == '/' ? '/' : '.';
  std::string path = where;
  path += separator;
  path += field;
  return path;
}

std::string withUnit(double value, std::string_view unit) {
  std::string text = formatNumber(value);
  if (!unit.empty()) {
    text += ' ';
    text += unit;
  }
  return text;
}

void requireFinite(double value, const std::string& where, std::string_view unit) {
  if (!std::isfinite(value))
    throw InputError(where, "must be a finite number, got " + withUnit(value, unit));
}

void requirePositive(double value, const std::string& where, std::string_view unit) {
  requireFinite(value, where, unit);
  if (!(value > 0.0))
    throw InputError(where, "must be > 0, got " + withUnit(value, unit));
}

void requireNonNegative(double value, const std::string& where, std::string_view unit) {
  requireFinite(value, where, unit);
  if (!(value >= 0.0))
    throw InputError(where, "must be >= 0, got " + withUnit(value, unit));
}

void requireIntInRange(int value, int min, int max, const std::string& where) {
  if (value < min || value > max)
    throw InputError(where, "must be in [" + std::to_string(min) + ", " + std::to_string(max) +
                                "], got " + std::to_string(value));
}

// Iteration and substep counts above this are typos (or a hang in waiting),
// not settings: 10^4 substeps of a 1 ms frame is a 0.1 us step.
constexpr int kMaxIterationCount = 10000;

// makeVessel allocates rings x around vertices; past this it is a typo that
// would exhaust memory, not a finer mesh (the paper's vessel has 1142).
constexpr long long kMaxVesselVertices = 10'000'000;

}  // namespace

void validate(const MaterialDef& def, const std::string& where) {
  requirePositive(def.youngs_modulus, join(where, "youngs_modulus"), "Pa");
  const std::string nu = join(where, "poisson_ratio");
  requireFinite(def.poisson_ratio, nu, "");
  // nu = 0.5 makes the bending rigidity's (1 - nu^2) fine but is the
  // incompressible limit no membrane model here can represent; negative
  // (auxetic) ratios are not tissue.
  if (!(def.poisson_ratio >= 0.0 && def.poisson_ratio < 0.5))
    throw InputError(nu, "must be in [0, 0.5), got " + formatNumber(def.poisson_ratio));
  requirePositive(def.thickness, join(where, "thickness"), "m");
  requirePositive(def.density, join(where, "density"), "kg/m^3");
  requireNonNegative(def.damping_ratio, join(where, "damping_ratio"), "");
  requireNonNegative(def.nodal_drag, join(where, "nodal_drag"), "N s/m");
}

void validate(const VesselDef& def) {
  const std::string where = "vessel";
  requirePositive(def.radius, join(where, "radius"), "m");
  requirePositive(def.length, join(where, "length"), "m");
  if (def.rings < 2)
    throw InputError(join(where, "rings"),
                     "must be >= 2 (two end rings at least), got " + std::to_string(def.rings));
  if (def.around < 3)
    throw InputError(join(where, "around"),
                     "must be >= 3 (a ring needs three points), got " + std::to_string(def.around));
  const long long vertices = static_cast<long long>(def.rings) * def.around + 2;
  if (vertices > kMaxVesselVertices)
    throw InputError(join(where, "rings"),
                     "rings x around = " + std::to_string(def.rings) + " x " +
                         std::to_string(def.around) + " gives " + std::to_string(vertices) +
                         " vertices, more than the limit of " + std::to_string(kMaxVesselVertices));
}

const char* toString(IntegratorKind kind) {
  switch (kind) {
    case IntegratorKind::kSymplecticEuler: return "symplectic_euler";
    case IntegratorKind::kImplicitEuler: return "implicit_euler";
    case IntegratorKind::kFastImplicit: return "fast_implicit";
    case IntegratorKind::kLinearlyImplicit: return "linearly_implicit";
  }
  return "unknown";
}

IntegratorKind integratorKindFromString(const std::string& name, const std::string& where) {
  for (const IntegratorKind kind : {IntegratorKind::kSymplecticEuler, IntegratorKind::kImplicitEuler,
                                    IntegratorKind::kFastImplicit, IntegratorKind::kLinearlyImplicit}) {
    if (name == toString(kind)) return kind;
  }
  throw InputError(where, "unknown integrator kind \"" + name +
                              "\"; valid: symplectic_euler, implicit_euler, fast_implicit, linearly_implicit");
}

void validate(const IntegratorDef& def, const std::string& where) {
  switch (def.kind) {
    case IntegratorKind::kSymplecticEuler:
    case IntegratorKind::kImplicitEuler:
    case IntegratorKind::kFastImplicit:
    case IntegratorKind::kLinearlyImplicit: break;
    default:
      throw InputError(join(where, "kind"),
                       "invalid IntegratorKind value " + std::to_string(static_cast<int>(def.kind)));
  }
  requireIntInRange(def.substeps, 1, kMaxIterationCount, join(where, "substeps"));
  requirePositive(def.newton_tolerance, join(where, "newton_tolerance"), "");
  requireIntInRange(def.max_newton_iterations, 1, kMaxIterationCount,
                    join(where, "max_newton_iterations"));
  requireIntInRange(def.chord_iterations, 1, kMaxIterationCount, join(where, "chord_iterations"));
  requirePositive(def.max_speed, join(where, "max_speed"), "m/s");
  if (def.linearize_free_motion && def.kind != IntegratorKind::kImplicitEuler) {
    throw InputError(join(where, "linearize_free_motion"),
                     std::string("applies to implicit_euler only (the other kinds do not iterate a free step); kind is ") +
                         toString(def.kind));
  }
}

}  // namespace sutura::tissue
