// Private to the engine: tissue-tissue contact (scene block "tissue_contact"),
// wired into World::step around the solve. Built only when the scene asks for it.
//
//   add():    before the solve. Proximity between parts of the surface on the
//             start-of-step positions (collision::TissueProximity::findAll: vertex
//             against triangle, feature edge against edge, rim vertex against cut
//             face); every penetrating pair becomes one contact spring in the solve
//             (4 nodes, 4 nodes, 3 nodes), its weights summing to zero.
//   finish(): after the solve. The springs' forces at the end of the step are read
//             back, and the springs are taken out of World::Impl::contact_springs,
//             so the tools' readouts never see them.
//
// A pair that keeps pushing keeps its normal from step to step (within 25 degrees of
// the triangle's present one; past that, or once it stops pushing, it takes the new
// one): the normal is not in the solve's tangent, so one re-taken every step from the
// start-of-step triangle fed its tilt back a step late, and two caps pressed together
// chattered sideways with period 2 (0.4 um on suture.json; on the hybrid body the
// chatter grew until the caps slid past each other).
//
// One spring per pair, on both sides at once: gap g = n . (sum_j b_j p_j - p_V), nodes
// (t0, t1, t2, V), weights w = (b0, b1, b2, -1). The weights sum to zero, so the force
// on V and the forces on the triangle's nodes are equal and opposite to round-off
// (TissueContactReadout::on_vertices_W + on_triangles_W), within the step as at rest.
// Its tangent k n n^T (x) w w^T couples the two parts; tissue::Integrator adds those
// blocks to its pattern and keeps them while the pairs persist. (It replaced a split
// into a vertex spring and a triangle spring, each against the other side's
// start-of-step position: stable, but the two forces differed by k n . (dx_V + dx_T),
// 1.6e-4 of the contact force on the two-box test.)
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
  collision::TissueContactSet found_, previous_;  // this step's pairs and the last step's
  std::vector<int> pushing_;       // index into found_.contacts of each spring
  std::vector<int> edge_pushing_;  // index into found_.edges of each edge spring (after the vertex ones)
  std::vector<int> rim_pushing_;   // index into found_.rims of each rim spring (after the edge ones)
  // The normals the pushing springs had last step, one per (vertex, part),
  // sorted: kept while the pair persists (see add()). As many as pushed, not
  // one per vertex, so the stage's cost stays with its contacts.
  struct HeldNormal {
    int vertex = -1;
    int part = -1;  // the triangle's component
    Vec3 normal_W = Vec3::Zero();
    bool operator<(const HeldNormal& o) const { return vertex != o.vertex ? vertex < o.vertex : part < o.part; }
  };
  std::vector<HeldNormal> held_normal_, held_next_;
  static constexpr double kHoldNormalCos = 0.906;  // cos 25 degrees
  std::size_t first_spring_ = 0;  // where this stage's springs start in contact_springs
  TissueContactReadout out_;
};

}  // namespace sutura
