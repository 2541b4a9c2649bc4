// Private to the engine: tissue-tissue contact (scene block "tissue_contact"),
// wired into World::step around the solve. Built only when the scene asks for it.
//
//   add():    before the solve. Vertex-triangle proximity between parts of the
//             surface on the start-of-step positions (collision::TissueProximity);
//             every penetrating pair becomes two contact springs in the solve.
//   finish(): after the solve. The springs' forces at the end of the step are read
//             back, and the springs are taken out of World::Impl::contact_springs,
//             so the tools' readouts never see them.
//
// Why two springs per pair. The pair's gap g = n . (p_V - sum_j b_j p_j) couples the
// vertex with the triangle's three nodes, a 4-node spring, and its tangent
// k n n^T (x) w w^T (w = (1, -b0, -b1, -b2)) has blocks between the two parts, which
// the integrator's sparse pattern does not hold (tissue::ContactSpring has three
// nodes and the pattern only the mesh's own couplings). A rank-one term with full
// support cannot be split into non-negative springs of smaller support, so the pair
// is split by freezing the other side for the step: the vertex against the triangle
// point where it was at the start of the step, and the triangle against the
// vertex's start position. Each side's stiffness is in the solve, so the split is
// stable at any stiffness (across steps it is a Jacobi iteration in which a side
// follows the other's change by k / (k + K_side) < 1; extrapolating the reference
// with x + dt v instead made it chatter). The two forces differ by
// k n . (dx_V + dx_T), the two sides' motion along n within the step, which
// vanishes at rest; it is measured and reported
// (TissueContactReadout::on_vertices_W + on_triangles_W).
#pragma once

#include <sutura/collision/tissue_contact.hpp>
#include <sutura/engine/world.hpp>
#include <sutura/tissue/integrator.hpp>

#include <cstdint>
#include <optional>
#include <vector>

namespace sutura {

class TissueContactStage {
 public:
  // @pre the scene was validated (tissue_contact present, surface model).
  explicit TissueContactStage(World::Impl& w);

  void add(World::Impl& w, double dt);
  void finish(World::Impl& w, bool stable);

  TissueContactReadout readout() const { return out_; }

 private:
  TissueContactDef def_;
  std::optional<collision::TissueProximity> finder_;
  std::uint64_t topology_version_ = 0;
  std::vector<collision::TissueContact> contacts_, previous_;
  std::vector<int> pushing_;   // index into contacts_ of each spring pair
  std::size_t first_spring_ = 0;  // where this stage's springs start in contact_springs
  TissueContactReadout out_;
};

}  // namespace sutura
