#include <sutura/tissue/cutting.hpp>

#include <sutura/tissue/surface_tension.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace sutura::tissue {

namespace {

void checkPositive(double value, const std::string& where, const char* unit) {
  if (!std::isfinite(value) || !(value > 0))
    throw InputError(where, "must be finite and > 0, got " + std::to_string(value) + (*unit ? std::string(" ") + unit : ""));
}

Vec3 midpoint(const collision::EdgeSegment& e) { return 0.5 * (e.p_WA + e.p_WB); }

collision::EdgeSegment shifted(const collision::EdgeSegment& e, const Vec3& by) { return {e.p_WA + by, e.p_WB + by}; }

Event makeEvent(double time, EventKind kind, int where, const Vec3& force, std::string detail) {
  Event e;
  e.time = time;
  e.kind = kind;
  e.where = where;
  e.force_W = force;
  e.detail = std::move(detail);
  return e;
}

}  // namespace

void validate(const CuttingDef& def, const std::string& where) {
  checkPositive(def.fracture_threshold, where + ".fracture_threshold", "N");
  if (!std::isfinite(def.friction) || def.friction < 0)
    throw InputError(where + ".friction", "must be finite and >= 0, got " + std::to_string(def.friction) + " N");
  checkPositive(def.friction_speed, where + ".friction_speed", "m/s");
  checkPositive(def.fracture_sheet_height, where + ".fracture_sheet_height", "m");
  validate(def.incision);
}

const char* toString(CutPhase phase) {
  switch (phase) {
    case CutPhase::kNone: return "none";
    case CutPhase::kSurfaceTension: return "surface_tension";
    case CutPhase::kFriction: return "friction";
    case CutPhase::kExited: return "exited";
  }
  return "?";
}

Cutter::Cutter(const TriangleMesh& mesh, const MassSpringModel& model, const SpringConstants& constants,
               const CuttingDef& def)
    : def_((validate(def), def)), constants_(constants), incision_(makeIncisionState(mesh, model, def.incision)) {
  validate(constants);
}

void Cutter::prepareContacts(const BladeInput& blade, const std::vector<Triangle>& triangles,
                             std::vector<collision::Contact>& contacts) {
  if (phase_ != CutPhase::kFriction) return;
  for (const collision::Contact& c : contacts) {
    if (c.triangle < 0 || c.triangle >= static_cast<int>(triangles.size()))
      throw InputError("contacts.triangle", "out of range: " + std::to_string(c.triangle));
  }
  // Face contacts (normal near the blade normal) on the wall ahead of a crack
  // tip would shove that wall out of the blade plane, and the edge would then
  // slide past it instead of cutting it: while the blade is in its cut only the
  // edge pushes uncut wall.
  //
  // Near a crack tip (two rings of triangles around it) the edge is cutting,
  // not pressing: the crack runs ahead of the edge there, which the node
  // snapping can only follow one vertex at a time. Letting the edge push that
  // wall would make it stick and slip, with peaks over K between snaps.
  const std::vector<std::uint8_t>& owned = ownedTriangles(triangles);
  const Vec3 n = blade.edge.normal_W.normalized();
  std::erase_if(contacts, [&](const collision::Contact& c) {
    return owned[c.triangle] || std::abs(c.normal_W.dot(n)) > 0.5;
  });
}

void Cutter::markOwnerVertices(const std::vector<Triangle>& triangles) {
  std::vector<std::uint8_t>& owner = owner_vertex_;
  owner = incision_.on_cut;
  const int n = static_cast<int>(owner.size());
  for (int tip : incision_.tips) {
    if (tip < 0 || tip >= n) continue;
    for (int t : incision_.vertex_triangles[tip])
      for (int v : triangles[t]) owner[v] = 1;
  }
}

const std::vector<std::uint8_t>& Cutter::ownedTriangles(const std::vector<Triangle>& triangles) {
  if (phase_ != CutPhase::kFriction) {
    owned_.clear();
    return owned_;
  }
  // Made once a step, by whichever of the engine (before collision) and
  // prepareContacts (after it) asks first; afterSolve drops it.
  if (!owned_.empty() && owned_.size() == triangles.size()) return owned_;
  const auto n = static_cast<unsigned>(incision_.on_cut.size());
  // One pass per triangle: the range check and the three vertex flags (the
  // per-triangle lip and tip tests it replaces were 5% of a cut scene's run).
  bool in_range = true;
  for (const Triangle& t : triangles)
    in_range &= static_cast<unsigned>(t[0]) < n && static_cast<unsigned>(t[1]) < n && static_cast<unsigned>(t[2]) < n;
  if (!in_range) {
    for (std::size_t t = 0; t < triangles.size(); ++t)
      for (int v : triangles[t])
        if (static_cast<unsigned>(v) >= n) throw InputError("triangle " + std::to_string(t), "vertex index out of range");
  }
  markOwnerVertices(triangles);
  const std::uint8_t* owner = owner_vertex_.data();
  owned_.resize(triangles.size());
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const Triangle& tri = triangles[t];
    owned_[t] = owner[tri[0]] | owner[tri[1]] | owner[tri[2]];
  }
  return owned_;
}

int Cutter::sideContacts(const BladeInput& blade, const std::vector<Triangle>& triangles, const Points3& x,
                         double stiffness, std::vector<ContactSpring>& out) {
  touching_lips_.clear();
  last_side_contacts_ = 0;
  lips_beside_ = 0;
  if (phase_ != CutPhase::kFriction) return 0;
  const Vec3 n = blade.edge.normal_W.normalized();
  const Vec3 plane_point = blade.edge.end.p_WA;
  const Mat3 R = blade.blade.X_WB.R_WT.toRotationMatrix();
  // The box axis along the blade normal; the other two span its outline.
  Eigen::Index normal_axis = 0;
  (R.transpose() * n).cwiseAbs().maxCoeff(&normal_axis);
  const std::vector<std::uint8_t>& on_cut = incision_.on_cut;
  // Slivers a few triangles big, cut loose between two nearby incisions, lie in
  // the blade plane: their side is ill-defined and the faces would drive them
  // (measured: a 3-vertex piece pushed past the 10 m/s speed guard). They get
  // no side contact and no friction; they drift with their own momentum.
  constexpr int kSliverVertices = 12;
  std::vector<int>& piece_size = piece_size_;
  piece_size.assign(incision_.component_count, 0);
  for (int c : incision_.component)
    if (c >= 0 && c < incision_.component_count) ++piece_size[c];
  for (int v = 0; v < static_cast<int>(on_cut.size()) && v < x.cols(); ++v) {
    if (v < static_cast<int>(incision_.component.size()) && piece_size[incision_.component[v]] < kSliverVertices) continue;
    // A crack tip is not split: its triangles lie on both sides of the blade,
    // and the edge, not a face, is what meets it.
    if (!on_cut[v] || std::find(incision_.tips.begin(), incision_.tips.end(), v) != incision_.tips.end()) continue;
    const Vec3 q = R.transpose() * (x.col(v) - blade.blade.X_WB.p_WT);
    bool inside = true;
    for (int k = 0; k < 3; ++k)
      if (k != normal_axis && std::abs(q[k]) > blade.blade.half_extents[k]) inside = false;
    if (!inside) continue;
    if (std::abs(n.dot(x.col(v) - plane_point)) <= 2.0 * blade.half_thickness) ++lips_beside_;
    Vec3 centroid = Vec3::Zero();
    int count = 0;
    for (int t : incision_.vertex_triangles[v]) {
      const Triangle& tri = triangles[t];
      centroid += (x.col(tri[0]) + x.col(tri[1]) + x.col(tri[2])) / 3.0;
      ++count;
    }
    if (count == 0) continue;
    const double side = n.dot(centroid / count - plane_point) >= 0 ? 1.0 : -1.0;
    ContactSpring sp;
    sp.nodes = {v, v, v};
    sp.weights = {1.0, 0.0, 0.0};
    sp.normal_W = -side * n;
    sp.offset = blade.half_thickness + side * n.dot(plane_point);
    sp.stiffness = stiffness;
    if (!(sp.gap(x) > 0.0)) continue;  // clear of the face (springs are active for the whole step)
    out.push_back(sp);
    ++last_side_contacts_;
    touching_lips_.push_back(v);
  }
  return static_cast<int>(touching_lips_.size());
}

Vec3 Cutter::applyFriction(const BladeInput& blade, Points3& f_ext) {
  last_friction_W_.setZero();
  if (phase_ != CutPhase::kFriction || def_.friction == 0.0 || touching_lips_.empty()) return last_friction_W_;
  // The blade's own velocity sets the direction: the lips move far slower than
  // the blade while it cuts, and a law on the tissue's velocity would be an
  // explicit damper of gain F / v0 per node, ~1e3 times the m / h a 1 ms step
  // tolerates on 0.5 mg nodes.
  const Vec3 n = blade.edge.normal_W.normalized();
  Vec3 v = (midpoint(blade.edge.end) - midpoint(blade.edge.start)) / blade.dt;
  v -= n.dot(v) * n;
  const Vec3 total = def_.friction * v / std::max(v.norm(), def_.friction_speed);
  const Vec3 share = total / static_cast<double>(touching_lips_.size());
  for (int vtx : touching_lips_) f_ext.col(vtx) += share;
  last_friction_W_ = total;
  return total;
}

CutStep Cutter::afterSolve(const BladeInput& blade, std::span<const collision::Contact> contacts, double time,
                           TriangleMesh& mesh, MassSpringModel& model, MassSpringState& state,
                           std::vector<Event>& events) {
  CutStep out;
  owned_.clear();  // the step's owned triangles; this call may cut and change them
  out.friction_on_tissue_W = last_friction_W_;
  out.side_contacts = last_side_contacts_;
  // The nodes the blade pushes (side contacts excluded) and how deep it is.
  std::vector<int> pushed;
  double deepest = 0.0;
  int touching = 0;
  Vec3 place = Vec3::Zero();
  touching = static_cast<int>(touching_lips_.size());
  for (const collision::Contact& c : contacts) {
    if (!(c.depth > 0.0)) continue;
    ++touching;
    const Triangle& t = mesh.triangles[c.triangle];
    deepest = std::max(deepest, c.depth);
    place += c.point_W;
    for (int j = 0; j < 3; ++j)
      if (c.barycentric[j] > 0.0) pushed.push_back(t[j]);
  }
  std::sort(pushed.begin(), pushed.end());
  pushed.erase(std::unique(pushed.begin(), pushed.end()), pushed.end());
  const Vec3 spine = blade.spine_W.normalized();
  // Just past the edge: the wall it pushes sits a contact depth beyond it.
  const Vec3 past_edge = -(deepest + 1e-6) * spine;

  auto cut = [&](std::span<const CutSheet> sheets) {
    const auto t0 = std::chrono::steady_clock::now();
    IncisionResult r = applyIncision(sheets, constants_, def_.incision, mesh, model, state, incision_);
    out.edit_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    if (r.changed) {
      events.push_back(makeEvent(time, EventKind::kTopologyChanged, static_cast<int>(r.topology_version), Vec3::Zero(),
                                 std::to_string(r.snapped.size()) + " snapped, " + std::to_string(r.duplicates.size()) +
                                     " duplicated, " + std::to_string(r.flips.size()) + " flips, " +
                                     std::to_string(r.component_count) + " component(s)"));
    }
    return r;
  };

  if ((phase_ == CutPhase::kNone || phase_ == CutPhase::kExited) && !pushed.empty()) {
    phase_ = CutPhase::kSurfaceTension;
    events.push_back(makeEvent(time, EventKind::kSurfaceTension, pushed.front(), Vec3::Zero(),
                               "blade pressing " + std::to_string(pushed.size()) + " nodes"));
  }

  if (phase_ == CutPhase::kSurfaceTension) {
    if (pushed.empty()) {
      phase_ = CutPhase::kNone;  // lifted off before fracture: nothing was cut
    } else {
      const SurfaceTension t = surfaceTension(model, state.x, state.v, pushed);
      out.surface_tension = t.magnitude;
      if (t.magnitude >= def_.fracture_threshold) {
        const CutSheet sheet{shifted(blade.edge.end, def_.fracture_sheet_height * spine), shifted(blade.edge.end, past_edge)};
        IncisionResult r = cut(std::span<const CutSheet>(&sheet, 1));
        if (r.changed) {
          phase_ = CutPhase::kFriction;
          ++fractures_;
          place /= std::max(1, static_cast<int>(pushed.size()));
          Event e = makeEvent(time, EventKind::kFracture, pushed.front(), t.force_W,
                              "surface tension " + std::to_string(t.magnitude) + " N >= K " +
                                  std::to_string(def_.fracture_threshold) + " N; " + std::to_string(r.snapped.size()) +
                                  " nodes snapped, " + std::to_string(r.lip_edges.size()) + " lip edges");
          events.push_back(std::move(e));
          events.push_back(makeEvent(time, EventKind::kFriction, pushed.front(), Vec3::Zero(), "blade in its cut"));
          out.edit = std::move(r);
        }
      }
    }
  } else if (phase_ == CutPhase::kFriction) {
    // The band the edge swept this step (from where it started the step to just
    // past where it ends), plus, at each crack tip, the blade face (from just past
    // the edge to the spine) over a window of the edge around the tip. The wall the
    // edge goes through crosses the band; the wall that springs back up around the
    // blade once the fracture releases it, carrying side-wall crossings above the
    // edge, rises beside the slit's tips, and the windows there catch it. Wall
    // crossing the blade face elsewhere was crossed by an earlier step's band (and
    // cut then, or refused by the quality floor), so re-examining the whole face
    // every step found nothing new at several times the cost.
    const Mat3 R = blade.blade.X_WB.R_WT.toRotationMatrix();
    const double height = 2.0 * (R.transpose() * spine).cwiseAbs().dot(blade.blade.half_extents);
    std::vector<CutSheet>& sheets = sheets_;
    sheets.clear();
    const Vec3 a = blade.edge.end.p_WA, b = blade.edge.end.p_WB;
    const double len = (b - a).norm();
    const Vec3 n = blade.edge.normal_W.normalized();
    for (int tip : incision_.tips) {
      if (tip < 0 || tip >= state.x.cols() || len == 0.0) continue;
      const Vec3 p = state.x.col(tip);
      // Window half-width: twice the tip's longest edge, so the window holds the
      // triangles ahead of it and the ring beyond.
      double reach = 0.0;
      for (int t : incision_.vertex_triangles[tip])
        for (int v : mesh.triangles[t]) reach = std::max(reach, (state.x.col(v) - p).norm());
      reach *= 2.0;
      if (std::abs(n.dot(p - a)) > reach) continue;  // far off the blade plane: nothing there to cut
      const double u = (p - a).dot(b - a) / (len * len);
      const double u0 = std::max(0.0, u - reach / len), u1 = std::min(1.0, u + reach / len);
      if (!(u1 > u0)) continue;
      const collision::EdgeSegment window{a + u0 * (b - a), a + u1 * (b - a)};
      sheets.push_back({shifted(window, height * spine), shifted(window, past_edge)});
    }
    // Last: the first sheet's frame orders the crossings (incision.hpp), and a tip
    // window's, spine to edge, is the whole face's.
    sheets.push_back({blade.edge.start, shifted(blade.edge.end, past_edge)});
    IncisionResult r = cut(sheets);
    const bool changed = r.changed;
    if (changed) out.edit = std::move(r);
    if (touching == 0 && lips_beside_ == 0 && !changed) {
      phase_ = CutPhase::kExited;
      events.push_back(makeEvent(time, EventKind::kExit, -1, Vec3::Zero(), "blade left the tissue"));
    }
  }
  out.phase = phase_;
  return out;
}

}  // namespace sutura::tissue
