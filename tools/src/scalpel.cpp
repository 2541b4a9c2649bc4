#include <sutura/tools/scalpel.hpp>
#include <sutura/tools/trajectory.hpp>

#include "validation.hpp"

namespace sutura::tools {
namespace {

// A point of the blade given in T must lie in the blade box; 1 nm of slack
// lets points placed exactly on a face (the edge) pass despite rounding.
void requireInsideBlade(const ScalpelDef& def, const Vec3& p_TQ, const std::string& where) {
  detail::requireFinite(p_TQ, where);
  const Vec3 p_BladeQ = def.X_TBlade.inverse().apply(p_TQ);
  const double slack = 1.0e-9;
  if ((p_BladeQ.cwiseAbs() - def.blade_half_extents).maxCoeff() > slack) {
    throw InputError(where, "must lie inside the blade box (half extents " +
                                detail::formatValue(def.blade_half_extents) + " at X_TBlade), got " +
                                detail::formatValue(p_TQ));
  }
}

}  // namespace

void validate(const ScalpelDef& def) {
  checkedPose(def.X_THandle, "ScalpelDef::X_THandle");
  detail::requirePositive(def.handle_half_extents, "ScalpelDef::handle_half_extents");
  checkedPose(def.X_TBlade, "ScalpelDef::X_TBlade");
  detail::requirePositive(def.blade_half_extents, "ScalpelDef::blade_half_extents");
  requireInsideBlade(def, def.p_TEdgeA, "ScalpelDef::p_TEdgeA");
  requireInsideBlade(def, def.p_TEdgeB, "ScalpelDef::p_TEdgeB");
  // A cutting edge shorter than a micrometre has no direction to cut along.
  if ((def.p_TEdgeB - def.p_TEdgeA).norm() < 1.0e-6) {
    throw InputError("ScalpelDef::p_TEdgeB", "cutting edge must be at least 1 um long, got length " +
                                                 detail::formatValue((def.p_TEdgeB - def.p_TEdgeA).norm()));
  }
  requireInsideBlade(def, def.p_TTip, "ScalpelDef::p_TTip");
  detail::requirePositive(def.mass, "ScalpelDef::mass");
  validate(def.coupling, "ScalpelDef::coupling");
}

}  // namespace sutura::tools
