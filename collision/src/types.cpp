#include <sutura/core/types.hpp>

namespace sutura {

const char* toString(EventKind kind) {
  switch (kind) {
    case EventKind::kInstability: return "instability";
    case EventKind::kSolverNotConverged: return "solver_not_converged";
    case EventKind::kRegionCreated: return "region_created";
    case EventKind::kRegionReleased: return "region_released";
    case EventKind::kRegionRebuilt: return "region_rebuilt";
    case EventKind::kSurfaceTension: return "surface_tension";
    case EventKind::kFracture: return "fracture";
    case EventKind::kFriction: return "friction";
    case EventKind::kExit: return "exit";
    case EventKind::kPiercing: return "piercing";
    case EventKind::kSliding: return "sliding";
    case EventKind::kConstraintHandover: return "constraint_handover";
    case EventKind::kKnotSeated: return "knot_seated";
    case EventKind::kToolReleased: return "tool_released";
    case EventKind::kToolGrasped: return "tool_grasped";
    case EventKind::kPeriodTwo: return "period_two";
    case EventKind::kTopologyChanged: return "topology_changed";
  }
  return "unknown";
}

}  // namespace sutura
