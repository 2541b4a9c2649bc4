#include "tissue_contact_stage.hpp"

#include "world_impl.hpp"

#include <algorithm>

namespace sutura {

TissueContactStage::TissueContactStage(World::Impl& w) : def_(*w.scene.tissue_contact) { out_.active = true; }

void TissueContactStage::add(World::Impl& w, double dt) {
  const auto t0 = Clock::now();
  // A cut renumbers vertices and triangles: the topology and the side history restart.
  if (!finder_ || topology_version_ != w.topology_version) {
    finder_.emplace(w.mesh.triangles, w.model.nodeCount(), def_.proximity);
    topology_version_ = w.topology_version;
    previous_.clear();
  }
  finder_->find(w.state.x, previous_, contacts_);
  previous_ = contacts_;

  (void)dt;
  // The other side's reference is its start-of-step position (see the header).
  const Points3& x0 = w.state.x;
  first_spring_ = w.contact_springs.size();
  pushing_.clear();
  for (std::size_t k = 0; k < contacts_.size(); ++k) {
    const collision::TissueContact& c = contacts_[k];
    // Only pairs that push at the start of the step: a spring is two-sided within
    // its step, and one inside the margin would pull the parts together.
    if (!(c.depth > 0.0)) continue;
    const Triangle& t = w.mesh.triangles[c.triangle];
    const Vec3 q0 = c.barycentric[0] * x0.col(t[0]) + c.barycentric[1] * x0.col(t[1]) + c.barycentric[2] * x0.col(t[2]);
    const Vec3& n = c.normal_W;
    // Vertex against the triangle's start-of-step point: gap n . (q - x_V); the tissue
    // receives -k g normal_W, so normal_W = -n pushes the vertex along +n.
    tissue::ContactSpring on_vertex;
    on_vertex.nodes = {c.vertex, c.vertex, c.vertex};
    on_vertex.weights = {1.0, 0.0, 0.0};
    on_vertex.normal_W = -n;
    on_vertex.offset = n.dot(q0);
    on_vertex.stiffness = def_.stiffness;
    // Triangle against the vertex's start-of-step position: gap n . (q(x) - x_V0),
    // pushing its nodes along -n.
    tissue::ContactSpring on_triangle;
    on_triangle.nodes = {t[0], t[1], t[2]};
    on_triangle.weights = {c.barycentric[0], c.barycentric[1], c.barycentric[2]};
    on_triangle.normal_W = n;
    on_triangle.offset = -n.dot(x0.col(c.vertex));
    on_triangle.stiffness = def_.stiffness;
    w.contact_springs.push_back(on_vertex);
    w.contact_springs.push_back(on_triangle);
    pushing_.push_back(static_cast<int>(k));
  }
  out_.contacts = static_cast<int>(contacts_.size());
  out_.pushing = static_cast<int>(pushing_.size());
  out_.us = microsecondsSince(t0);
}

void TissueContactStage::finish(World::Impl& w, bool stable) {
  out_.on_vertices_W.setZero();
  out_.on_triangles_W.setZero();
  out_.normal_force = 0.0;
  out_.max_depth = 0.0;
  if (stable) {
    for (std::size_t p = 0; p < pushing_.size(); ++p) {
      const tissue::ContactSpring& sv = w.contact_springs[first_spring_ + 2 * p];
      const tissue::ContactSpring& st = w.contact_springs[first_spring_ + 2 * p + 1];
      const Vec3 f_vertex = -sv.force(w.state.x) * sv.normal_W;
      const Vec3 f_triangle = -st.force(w.state.x) * st.normal_W;
      out_.on_vertices_W += f_vertex;
      out_.on_triangles_W += f_triangle;
      out_.normal_force += f_vertex.norm();
      // The pair's own depth at the end of the step, both sides where they are now.
      const collision::TissueContact& c = contacts_[pushing_[p]];
      const Triangle& t = w.mesh.triangles[c.triangle];
      const Vec3 q = c.barycentric[0] * w.state.x.col(t[0]) + c.barycentric[1] * w.state.x.col(t[1]) +
                     c.barycentric[2] * w.state.x.col(t[2]);
      out_.max_depth = std::max(out_.max_depth, c.normal_W.dot(q - w.state.x.col(c.vertex)));
    }
  }
  w.contact_springs.resize(first_spring_);
}

TissueContactReadout World::tissueContact() const {
  return impl_->tissue_contact ? impl_->tissue_contact->readout() : TissueContactReadout{};
}

}  // namespace sutura
