#include "tissue_contact_stage.hpp"

#include "world_impl.hpp"

#include <algorithm>

namespace sutura {

TissueContactStage::TissueContactStage(World::Impl& w) : def_(*w.scene.tissue_contact) {
  // An open rim is as thick as the wall unless the scene says otherwise.
  def_.proximity.rim_thickness = def_.rim_thickness.value_or(w.scene.tissue.material.thickness);
  out_.active = true;
}

void TissueContactStage::add(World::Impl& w, double dt) {
  const auto t0 = Clock::now();
  // A cut renumbers vertices and triangles: the topology and the side history restart.
  if (!finder_ || topology_version_ != w.topology_version) {
    // The rest positions pick the sharp (feature) edges for edge-edge contact.
    finder_.emplace(w.mesh.triangles, w.model.rest_positions, def_.proximity);
    topology_version_ = w.topology_version;
    previous_ = {};
    held_normal_.clear();
  }
  finder_->findAll(w.state.x, previous_, found_);
  previous_ = found_;
  const std::vector<collision::TissueContact>& contacts = found_.contacts;
  const std::vector<collision::TissueEdgeContact>& edges = found_.edges;
  const std::vector<collision::TissueRimContact>& rims = found_.rims;

  (void)dt;
  first_spring_ = w.contact_springs.size();
  pushing_.clear();
  held_next_.clear();
  for (std::size_t k = 0; k < contacts.size(); ++k) {
    const collision::TissueContact& c = contacts[k];
    Vec3 normal = c.normal_W;
    double depth = c.depth;
    const HeldNormal key{c.vertex, c.triangle_component};
    const auto held = std::lower_bound(held_normal_.begin(), held_normal_.end(), key);
    if (held != held_normal_.end() && held->vertex == key.vertex && held->part == key.part &&
        held->normal_W.dot(normal) > kHoldNormalCos) {
      normal = held->normal_W;
      depth = normal.dot(c.point_W - w.state.x.col(c.vertex));
    }
    // Only pairs that push at the start of the step: a spring is two-sided within
    // its step, and one inside the margin would pull the parts together.
    if (!(depth > 0.0)) continue;
    held_next_.push_back({c.vertex, c.triangle_component, normal});
    const Triangle& t = w.mesh.triangles[c.triangle];
    // Gap n . (p_T(x) - x_V), the depth at the start of the step (the
    // barycentric point is the closest one then). The tissue receives
    // -k g w_j n: +k g n on V (w = -1), -k g b_j n on the triangle's nodes.
    tissue::ContactSpring spring;
    spring.nodes = {t[0], t[1], t[2], c.vertex};
    spring.weights = {c.barycentric[0], c.barycentric[1], c.barycentric[2], -1.0};
    spring.normal_W = normal;
    spring.offset = 0.0;
    spring.stiffness = def_.stiffness;
    w.contact_springs.push_back(spring);
    pushing_.push_back(static_cast<int>(k));
  }
  std::sort(held_next_.begin(), held_next_.end());
  std::swap(held_normal_, held_next_);
  // Edge against edge, where rims meet: the springs on the four nodes at the closest
  // points, gap n . (p_a(x) - p_b(x)) + reach = the depth at the start of the step,
  // edge b pushed along +n and edge a along -n. Pushing pairs only, as above.
  edge_pushing_.clear();
  for (std::size_t k = 0; k < edges.size(); ++k) {
    const collision::TissueEdgeContact& c = edges[k];
    if (!(c.depth > 0.0)) continue;
    tissue::ContactSpring spring;
    spring.nodes = {c.nodes_a[0], c.nodes_a[1], c.nodes_b[0], c.nodes_b[1]};
    spring.weights = {1.0 - c.s, c.s, -(1.0 - c.t), -c.t};
    spring.normal_W = c.normal_W;
    spring.offset = c.reach;  // gap n . (p_a - p_b) + reach = the depth
    spring.stiffness = def_.stiffness;
    w.contact_springs.push_back(spring);
    edge_pushing_.push_back(static_cast<int>(k));
  }
  // A rim vertex against another part's cut face: gap n . (p_e(x) - x_V) = the
  // depth at the start of the step, the vertex pushed along +n, the edge along -n.
  rim_pushing_.clear();
  for (std::size_t k = 0; k < rims.size(); ++k) {
    const collision::TissueRimContact& c = rims[k];
    if (!(c.depth > 0.0)) continue;
    tissue::ContactSpring spring;
    spring.nodes = {c.nodes[0], c.nodes[1], c.vertex, -1};
    spring.weights = {1.0 - c.s, c.s, -1.0, 0.0};
    spring.normal_W = c.normal_W;
    spring.offset = 0.0;
    spring.stiffness = def_.stiffness;
    w.contact_springs.push_back(spring);
    rim_pushing_.push_back(static_cast<int>(k));
  }
  out_.contacts = static_cast<int>(contacts.size());
  out_.pushing = static_cast<int>(pushing_.size());
  out_.edge_contacts = static_cast<int>(edges.size());
  out_.edge_pushing = static_cast<int>(edge_pushing_.size());
  out_.rim_contacts = static_cast<int>(rims.size());
  out_.rim_pushing = static_cast<int>(rim_pushing_.size());
  out_.us = microsecondsSince(t0);
}

namespace {

// One spring's forces as the solve applied them, -(k g w_j) n on each node, summed
// over the slots before `first_vertex_slot` (the triangle, or edge a, or the rim
// face's edge) and from it on (the vertex, or edge b).
std::pair<Vec3, Vec3> sideForces(const tissue::ContactSpring& sp, const Points3& x, int first_vertex_slot) {
  const double magnitude = sp.force(x);
  Vec3 on_triangle = Vec3::Zero(), on_vertex = Vec3::Zero();
  for (int j = 0; j < tissue::ContactSpring::kMaxNodes; ++j)
    (j < first_vertex_slot ? on_triangle : on_vertex) -= (magnitude * sp.weights[j]) * sp.normal_W;
  return {on_triangle, on_vertex};
}

}  // namespace

void TissueContactStage::finish(World::Impl& w, bool stable) {
  out_.edge_normal_force = 0.0;
  out_.rim_normal_force = 0.0;
  out_.on_vertices_W.setZero();
  out_.on_triangles_W.setZero();
  out_.normal_force = 0.0;
  out_.max_depth = 0.0;
  if (stable) {
    // The springs in add()'s order: vertex pairs (slot 3 the vertex), edge pairs
    // (slots 2-3 edge b, with the vertices), rim pairs (slot 2 the vertex).
    std::size_t next = first_spring_;
    auto take = [&](std::size_t count, int first_vertex_slot, double* kind_force) {
      for (std::size_t p = 0; p < count; ++p) {
        const tissue::ContactSpring& sp = w.contact_springs[next++];
        const auto [on_triangle, on_vertex] = sideForces(sp, w.state.x, first_vertex_slot);
        out_.on_vertices_W += on_vertex;
        out_.on_triangles_W += on_triangle;
        out_.normal_force += on_vertex.norm();
        if (kind_force) *kind_force += on_vertex.norm();
        // The pair's own depth at the end of the step, both sides where they are now.
        out_.max_depth = std::max(out_.max_depth, sp.gap(w.state.x));
      }
    };
    take(pushing_.size(), 3, nullptr);
    take(edge_pushing_.size(), 2, &out_.edge_normal_force);
    take(rim_pushing_.size(), 2, &out_.rim_normal_force);
  }
  w.contact_springs.resize(first_spring_);
}

TissueContactReadout World::tissueContact() const {
  return impl_->tissue_contact ? impl_->tissue_contact->readout() : TissueContactReadout{};
}

}  // namespace sutura
