#include <sutura/tissue/localized_body.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>
#include <queue>
#include <span>

namespace sutura::tissue {

namespace {

using Clock = std::chrono::steady_clock;

// Mesh adjacency with rest edge lengths, for geodesic (edge-path) distances.
struct Adjacency {
  // Compressed rows (one counting pass, one fill): an incision rebuilds this for
  // the whole wall, and one small vector per vertex cost ~75 us of that edit.
  std::vector<int> start;                      // per vertex, into `entries`; one past the last at the end
  std::vector<std::pair<int, double>> entries;  // (neighbour, rest length)

  explicit Adjacency(const MassSpringModel& surface) : start(surface.nodeCount() + 1, 0) {
    const SpringSet& s = surface.springs;
    for (int e = 0; e < s.size(); ++e) {
      ++start[s.i[e] + 1];
      ++start[s.j[e] + 1];
    }
    std::partial_sum(start.begin(), start.end(), start.begin());
    entries.resize(static_cast<std::size_t>(start.back()));
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int e = 0; e < s.size(); ++e) {
      entries[fill[s.i[e]]++] = {s.j[e], s.rest_length[e]};
      entries[fill[s.j[e]]++] = {s.i[e], s.rest_length[e]};
    }
  }

  int vertexCount() const { return static_cast<int>(start.size()) - 1; }
  std::span<const std::pair<int, double>> of(int v) const {
    return {entries.data() + start[v], static_cast<std::size_t>(start[v + 1] - start[v])};
  }

  // Dijkstra from every seed at once; vertices farther than `limit` stay at +inf.
  std::vector<double> distances(const std::vector<int>& seeds, double limit) const {
    std::vector<double> d(static_cast<std::size_t>(vertexCount()), std::numeric_limits<double>::infinity());
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    for (int s : seeds) {
      d[s] = 0.0;
      queue.emplace(0.0, s);
    }
    while (!queue.empty()) {
      const auto [dist, v] = queue.top();
      queue.pop();
      if (dist > d[v]) continue;
      for (const auto& [w, len] : of(v)) {
        const double nd = dist + len;
        if (nd < d[w] && nd <= limit) {
          d[w] = nd;
          queue.emplace(nd, w);
        }
      }
    }
    return d;
  }
};

double stiffnessProportionalDamping(const MassSpringModel& surface) {
  for (int e = 0; e < surface.springs.size(); ++e) {
    if (surface.springs.stiffness[e] > 0) return surface.springs.damping[e] / surface.springs.stiffness[e];
  }
  return 0.0;
}

// One region set's coupled system: the vertices it simulates, the sub-model
// over them (region, boundary layer and, for the hybrid, the centerline), its
// state and integrator. The body holds two: the one stepping, and the one a
// region change builds and factors in slices while the other steps.
struct RegionSystem {
  std::vector<std::uint8_t> in_region;  // simulated: the region proper
  std::vector<std::uint8_t> in_sub;     // in the solve: region plus its boundary layer
  std::vector<int> region;              // sorted
  MassSpringModel sub;
  MassSpringState sub_state;
  std::unique_ptr<Integrator> integrator;
  std::vector<int> sub_vertex;  // sub node -> surface vertex (A then B), -1 for centerline
  std::vector<int> sub_of;      // surface vertex -> sub node, -1 when not in the solve
  int region_count = 0, boundary_count = 0, centerline_offset = 0;
  int mode_offset = -1;  // hybrid with ovalisation: the first mode node (one per centerline node), else -1
  std::vector<std::pair<int, int>> radial;  // (linear spring index, surface vertex)
  std::vector<ContactSpring> sub_springs;   // this step's contact springs on sub-system nodes
  std::uint64_t generation = 0;             // which build this is (LocalizedBody::Impl::systems_built)
};

// The elements of a region system that act on a given set of its nodes (a
// sliding clamp's), as a model of the same nodes: a force pass over it gives
// those nodes' forces for the cost of their few elements, not the system's.
// Indices map each kept element back to the system's, whose per-step
// parameters (radial offsets) are copied in before each use.
struct NodeForceModel {
  std::uint64_t generation = 0;
  std::vector<int> nodes;  // sorted sub-system nodes it is for
  MassSpringModel model;
  std::vector<int> linear_of;
  void build(const MassSpringModel& sub, std::uint64_t gen, std::vector<int> for_nodes) {
    generation = gen;
    nodes = std::move(for_nodes);
    std::vector<std::uint8_t> on(sub.nodeCount(), 0);
    for (int k : nodes) on[k] = 1;
    auto touches = [&](auto&& list) {
      for (int k : list)
        if (k >= 0 && on[k]) return true;
      return false;
    };
    model = MassSpringModel{};
    model.mass = sub.mass;
    model.drag = sub.drag;
    model.pinned = sub.pinned;
    model.gravity = sub.gravity;
    model.rest_positions = sub.rest_positions;
    model.allow_massless = sub.allow_massless;
    for (int e = 0; e < sub.supports.size(); ++e)
      if (on[sub.supports.node[e]]) model.supports.add(sub.supports.node[e], sub.supports.stiffness[e]);
    const SpringSet& sp = sub.springs;
    for (int e = 0; e < sp.size(); ++e)
      if (on[sp.i[e]] || on[sp.j[e]]) model.springs.add(sp.i[e], sp.j[e], sp.stiffness[e], sp.rest_length[e], sp.damping[e]);
    const BendingSet& bs = sub.bending;
    for (std::size_t e = 0; e < bs.nodes.size(); ++e) {
      if (!touches(bs.nodes[e])) continue;
      model.bending.nodes.push_back(bs.nodes[e]);
      model.bending.stiffness.push_back(bs.stiffness[e]);
      model.bending.rest_angle.push_back(bs.rest_angle[e]);
      model.bending.damping.push_back(bs.damping[e]);
    }
    const LinearSpringSet& ls = sub.linear;
    linear_of.clear();
    for (std::size_t e = 0; e < ls.nodes.size(); ++e) {
      if (!touches(ls.nodes[e])) continue;
      model.linear.add(ls.nodes[e], ls.coefficients[e], ls.offset[e], ls.stiffness[e], ls.damping[e]);
      linear_of.push_back(static_cast<int>(e));
    }
    const SectionSpringSet& ss = sub.sections;
    for (int e = 0; e < ss.size(); ++e) {
      const auto& n = ss.nodes[e];
      if (!touches(n)) continue;
      model.sections.add({n[0], n[1], n[2]}, ss.weight[e], ss.offset[e], ss.coupling[e], ss.stiffness[e], ss.damping[e],
                         {n[3], n[4]}, ss.mode_shape[e]);
    }
  }
  void refresh(const MassSpringModel& sub) {
    for (std::size_t k = 0; k < linear_of.size(); ++k) model.linear.offset[k] = sub.linear.offset[linear_of[k]];
  }
};

// A region change spread over frames (LocalizationDef::change_budget_us):
// the target is fixed when the change starts; the pending system is built,
// analysed and factored in slices, then swapped in before a solve.
struct RegionChange {
  enum class Stage { kNone, kBuild, kPattern, kPrepare, kReady };
  Stage stage = Stage::kNone;
  std::vector<int> target;  // the region it makes (before held and re-shaping vertices join)
  double wall_us = 0.0;     // wall time of its slices so far (reported, never used to decide)
  int frames = 0;           // frames it has spent work in
  int slices = 0;           // Integrator::prepare calls made
};

}  // namespace

struct LocalizedBody::Impl {
  TriangleMesh mesh;
  MassSpringModel surface;
  LocalizedKind kind;
  Centerline line;
  CenterlineDef cdef;
  LocalizationDef ldef;
  IntegratorDef idef;
  Adjacency adjacency;
  double beta = 0.0;

  Points3 X, V, F;    // full surface state
  Points3 P, PV;      // centerline nodes (with ghosts)
  // Ovalisation amplitudes per centerline node (a, b, 0) and their rates, and
  // each surface vertex's shape (ovalisationShape of its rest offset).
  bool modes = false;
  Points3 Q, QV;
  std::vector<Mat3> mode_shape;
  std::vector<Eigen::Quaterniond> frames;

  // The system stepping, and the one a region change prepares while it steps.
  RegionSystem active, pending;
  RegionChange change;
  bool immediate = false;  // every change at once (static solves)
  double boundary_stiffness = 0.0;      // N/m, hybrid boundary tether
  bool forced = false;
  double radius = 0.0;
  std::vector<int> loaded;  // vertices with a load at the last rebuild
  std::vector<int> held;    // always simulated (holdVertices)
  std::vector<int> reshaping;                  // kept simulated after a cut until settled (applyIncision)
  std::vector<std::uint8_t> is_reshaping;
  int reshapes = 0;
  std::vector<int> probe_vertices;             // the vertices settleReshaped checked last
  Points3 reshape_probe;                       // their positions at that check
  int quiet_checks = 0;                        // checks in a row they stayed put
  Points3 anchor;                              // LR: where a vertex sits when not simulated (rest until a cut)
  std::vector<int> contact_nodes;              // this step's contact-spring nodes: loads for the regions
  std::vector<std::uint8_t> is_held;
  // Surface vertices that share a binding (segment and weight) share its blended
  // frame: on the vessel every ring is one group, so the rebuild from the
  // centerline blends 57 frames instead of one per vertex.
  std::vector<int> binding_group;                  // per surface vertex
  std::vector<int> group_vertex;                   // per group: one vertex bound that way
  // Per group, refreshed in scatter(): the blended frame as a matrix (one
  // matrix product per vertex instead of a quaternion rotation), the blended
  // centerline point and velocity, and the blended ovalisation amplitudes and rates.
  std::vector<Mat3> group_rotation;
  Points3 group_point, group_velocity, group_amplitude, group_rate;
  int frames_since_check = 0;
  RegionReport report;
  bool dirty = false;  // the system stepping is stale (a cut, a new hold, a prestretch): rebuild before the solve
  mutable Points3 pull_x, pull_v, pull_f;  // clampedPull's scratch: read every step a sliding clamp rides the body
  mutable std::vector<NodeForceModel> pull_models;  // clampedPull's, one per clamp seen on the active system
  mutable std::vector<int> pull_nodes;
  mutable std::uint64_t systems_built = 0;


  Impl(const TriangleMesh& m, const MassSpringModel& s, LocalizedKind k, const CenterlineDef& c,
       const LocalizationDef& l, const IntegratorDef& i)
      : mesh(m), surface(s), kind(k), cdef(c), ldef(l), idef(i), adjacency(s) {
    validate(surface);
    if (surface.nodeCount() != mesh.vertexCount()) throw InputError("LocalizedBody", "surface model and mesh differ in vertex count");
    if (!(ldef.initial_radius > 0) || !(ldef.growth_step >= 0) || !(ldef.max_radius >= ldef.initial_radius) ||
        !(ldef.boundary_fraction > 0) || !(ldef.release_tolerance > 0) || ldef.check_interval < 1) {
      throw InputError("localization", "radii must satisfy 0 < initial_radius <= max_radius, growth_step >= 0, "
                                       "boundary_fraction > 0, release_tolerance > 0, check_interval >= 1");
    }
    if (!(ldef.growth_tolerance >= 0) || !std::isfinite(ldef.growth_tolerance)) {
      throw InputError("localization.growth_tolerance", "must be finite and >= 0 m, got " + std::to_string(ldef.growth_tolerance));
    }
    if (!(ldef.change_budget_us >= 0) || !std::isfinite(ldef.change_budget_us)) {
      throw InputError("localization.change_budget_us", "must be finite and >= 0, got " + std::to_string(ldef.change_budget_us));
    }
    beta = stiffnessProportionalDamping(surface);
    X = surface.rest_positions;
    V = Points3::Zero(3, surface.nodeCount());
    F = Points3::Zero(3, surface.nodeCount());
    active.in_region.assign(surface.nodeCount(), 0);
    active.in_sub.assign(surface.nodeCount(), 0);
    is_held.assign(surface.nodeCount(), 0);
    is_reshaping.assign(surface.nodeCount(), 0);
    anchor = surface.rest_positions;
    radius = ldef.initial_radius;
    // Ten times the mean edge spring: stiff against the wall, so the boundary
    // layer follows its centerline point, yet well conditioned in the solve.
    double k_sum = 0.0;
    for (double k : surface.springs.stiffness) k_sum += k;
    boundary_stiffness = 10.0 * k_sum / std::max(1, surface.springs.size());
    if (kind == LocalizedKind::kHybrid) {
      line = buildCenterline(mesh, surface.pinned, cdef.node_count);
      if (!(cdef.stretch_stiffness > 0) || !(cdef.bending_stiffness > 0) || !(cdef.radial_stiffness > 0)) {
        throw InputError("centerline", "stretch, bending and radial stiffness must be > 0 (calibrate them first)");
      }
      // A mesh of several pieces (two vessel ends) gets one centerline cut
      // between them, as a complete cut would leave it: no spring across the gap.
      std::vector<int> piece;
      const int pieces = connectedComponents(mesh.vertexCount(), mesh.triangles, piece);
      if (pieces > 1) cutCenterline(line, piece, pieces, surface.rest_positions, surface.mass);
      P = line.rest;
      PV = Points3::Zero(3, line.nodeCount());
      if (!(cdef.ovalisation_stiffness >= 0) || !std::isfinite(cdef.ovalisation_stiffness) ||
          !(cdef.ovalisation_coupling >= 0) || !std::isfinite(cdef.ovalisation_coupling))
        throw InputError("centerline.ovalisation_stiffness", "ovalisation stiffness and coupling must be finite and >= 0");
      if (cdef.ovalisation_coupling > 0 && !(cdef.ovalisation_stiffness > 0))
        throw InputError("centerline.ovalisation_coupling", "needs ovalisation_stiffness > 0 (the modes are off without it)");
      modes = cdef.ovalisation_stiffness > 0;
      Q = Points3::Zero(3, line.nodeCount());
      QV = Points3::Zero(3, line.nodeCount());
      centerlineFrames(line, P, frames);
      groupBindings();
    }
    std::vector<int> all;
    for (int v = 0; v < surface.nodeCount(); ++v) all.push_back(v);
    if (ldef.simulate_all) {
      forced = true;
      rebuild(all);
      return;
    }
    // First touch of fresh memory costs ~5 us a page on this machine: a large
    // region's first factor (a few MB) paid several ms for it inside its frame,
    // more than the arithmetic. So both systems' storage (pattern, ordering,
    // symbolic factor) is touched once here, sized by the system of every
    // vertex, which holds any region's; then the body starts with the system
    // of no region (the hybrid: its centerline), without reporting a rebuild.
    // (Symplectic Euler factors nothing, and refuses the massless centerline
    // nodes of a system of every vertex.)
    if (idef.kind == IntegratorKind::kSymplecticEuler) return;
    for (RegionSystem* sys : {&pending, &active}) {
      buildSystem(all, *sys);
      sys->integrator = std::make_unique<Integrator>(sys->sub, idef);
      for (int slice = 0; slice < 2; ++slice) sys->integrator->prepare(sys->sub, sys->sub_state, 1e-3, {}, 1);
      buildSystem({}, *sys);
      gather(*sys);
      sys->integrator->reset(sys->sub);
    }
  }

  // Vertices bound alike (same segment and weight) share one rebuild frame.
  // Sorted as contiguous keys and mode shapes made only with ovalisation: an
  // incision regroups the whole wall, and this was ~90 us of that edit.
  void groupBindings() {
    struct Key {
      int segment;
      double weight;
      int vertex;
    };
    const int n = surface.nodeCount();
    std::vector<Key> keys(static_cast<std::size_t>(n));
    for (int v = 0; v < n; ++v) keys[v] = {line.binding[v].segment, line.binding[v].weight, v};
    auto same = [](const Key& a, const Key& b) { return a.segment == b.segment && a.weight == b.weight; };
    std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
      if (a.segment != b.segment) return a.segment < b.segment;
      if (a.weight != b.weight) return a.weight < b.weight;
      return a.vertex < b.vertex;
    });
    binding_group.assign(n, -1);
    group_vertex.clear();
    for (std::size_t k = 0; k < keys.size(); ++k) {
      if (k == 0 || !same(keys[k], keys[k - 1])) group_vertex.push_back(keys[k].vertex);
      binding_group[keys[k].vertex] = static_cast<int>(group_vertex.size()) - 1;
    }
    group_rotation.resize(group_vertex.size());
    const auto groups = static_cast<Eigen::Index>(group_vertex.size());
    group_point.resize(3, groups);
    group_velocity.resize(3, groups);
    group_amplitude.resize(3, groups);
    group_rate.resize(3, groups);
    mode_shape.resize(static_cast<std::size_t>(n));
    if (modes) {
      for (int v = 0; v < n; ++v) mode_shape[v] = ovalisationShape(line.axis, line.binding[v].rest_offset);
    }
  }

  // The ovalisation displacement of vertex v in its section's rest frame.
  Vec3 ovalised(int v, const Points3& amplitudes) const {
    if (!modes) return Vec3::Zero();
    const SurfaceBinding& b = line.binding[v];
    return mode_shape[v] * ((1.0 - b.weight) * amplitudes.col(b.segment) + b.weight * amplitudes.col(b.segment + 1));
  }

  Vec3 unsimulated(int v) const {
    if (kind == LocalizedKind::kLR) return anchor.col(v);
    if (!modes) return rebuildPoint(P, frames, line.binding[v]);
    const SurfaceBinding& b = line.binding[v];
    return (1.0 - b.weight) * P.col(b.segment) + b.weight * P.col(b.segment + 1) +
           blendedFrame(frames, b) * (b.rest_offset + ovalised(v, Q));
  }

  std::vector<int> currentLoads() const {
    std::vector<int> out;
    for (int v = 0; v < F.cols(); ++v) {
      if (F.col(v).squaredNorm() > 0.0 && !surface.pinned[v]) out.push_back(v);
    }
    if (contact_nodes.empty()) return out;
    out.insert(out.end(), contact_nodes.begin(), contact_nodes.end());
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  void setContacts(std::span<const ContactSpring> springs) {
    contact_nodes.clear();
    const int n = surface.nodeCount();
    for (std::size_t k = 0; k < springs.size(); ++k) {
      for (int j = 0; j < ContactSpring::kMaxNodes; ++j) {
        const int v = springs[k].nodes[j];
        if (springs[k].weights[j] == 0.0) continue;
        if (v < 0 || v >= n) {
          throw InputError("contact spring " + std::to_string(k), "node " + std::to_string(v) + " out of range [0, " +
                                                                      std::to_string(n) + ")");
        }
        if (!surface.pinned[v]) contact_nodes.push_back(v);
      }
    }
    std::sort(contact_nodes.begin(), contact_nodes.end());
    contact_nodes.erase(std::unique(contact_nodes.begin(), contact_nodes.end()), contact_nodes.end());
  }

  // The springs on sub-system nodes; a node outside the solve is fixed this
  // step, so its term moves into the gap's offset.
  void mapSprings(std::span<const ContactSpring> springs, RegionSystem& sys) const {
    sys.sub_springs.clear();
    for (const ContactSpring& s : springs) {
      ContactSpring m = s;
      bool any = false;
      for (int j = 0; j < ContactSpring::kMaxNodes; ++j) {
        if (s.weights[j] == 0.0) {
          m.nodes[j] = 0;
          continue;
        }
        const int k = sys.sub_of[s.nodes[j]];
        if (k >= 0) {
          m.nodes[j] = k;
          any = true;
        } else {
          m.offset += s.weights[j] * s.normal_W.dot(X.col(s.nodes[j]));
          m.weights[j] = 0.0;
          m.nodes[j] = 0;
        }
      }
      if (any) sys.sub_springs.push_back(m);
    }
  }

  // The sub-model of the region `vertices` plus the held and re-shaping
  // ones, its maps and a state sized for it (gather fills it).
  void buildSystem(const std::vector<int>& vertices, RegionSystem& sys) const {
    sys.generation = ++systems_built;
    sys.in_region.assign(surface.nodeCount(), 0);
    sys.in_sub.assign(surface.nodeCount(), 0);
    sys.region.clear();
    auto include = [&](int v) {
      if (!surface.pinned[v] && !sys.in_region[v]) {
        sys.in_region[v] = 1;
        sys.region.push_back(v);
      }
    };
    for (int v : vertices) include(v);
    for (int v : held) include(v);
    for (int v : reshaping) include(v);
    std::sort(sys.region.begin(), sys.region.end());
    const int n = surface.nodeCount();
    sys.sub_of.assign(n, -1);
    sys.sub_vertex.clear();
    for (int v : sys.region) {
      sys.sub_of[v] = static_cast<int>(sys.sub_vertex.size());
      sys.sub_vertex.push_back(v);
    }
    sys.region_count = static_cast<int>(sys.region.size());
    auto touch = [&](int v) {
      if (sys.sub_of[v] < 0) {
        sys.sub_of[v] = static_cast<int>(sys.sub_vertex.size());
        sys.sub_vertex.push_back(v);
      }
    };
    const SpringSet& s = surface.springs;
    std::vector<int> springs_used, hinges_used;
    for (int e = 0; e < s.size(); ++e) {
      if (sys.in_region[s.i[e]] || sys.in_region[s.j[e]]) {
        springs_used.push_back(e);
        touch(s.i[e]);
        touch(s.j[e]);
      }
    }
    const BendingSet& b = surface.bending;
    for (int e = 0; e < b.size(); ++e) {
      const auto& nd = b.nodes[e];
      if (sys.in_region[nd[0]] || sys.in_region[nd[1]] || sys.in_region[nd[2]] || sys.in_region[nd[3]]) {
        hinges_used.push_back(e);
        for (int k : nd) touch(k);
      }
    }
    const bool hybrid = kind == LocalizedKind::kHybrid;
    sys.boundary_count = static_cast<int>(sys.sub_vertex.size()) - sys.region_count;
    sys.centerline_offset = static_cast<int>(sys.sub_vertex.size());
    for (int v : sys.sub_vertex) sys.in_sub[v] = 1;
    const int nc = hybrid ? line.nodeCount() : 0;
    sys.mode_offset = hybrid && modes ? sys.centerline_offset + nc : -1;
    const int total = sys.centerline_offset + nc + (sys.mode_offset >= 0 ? nc : 0);

    sys.sub = MassSpringModel{};
    sys.sub.mass.assign(total, 0.0);
    sys.sub.drag.assign(total, 0.0);
    sys.sub.pinned.assign(total, 0);
    sys.sub.gravity = surface.gravity;
    sys.sub.allow_massless = true;
    sys.sub.rest_positions.resize(3, total);
    // LR: the boundary layer stays put (pinned). Hybrid: it is free but tied to
    // its centerline point by a stiff tether, so the region's load reaches the
    // centerline through it instead of vanishing into a pin.
    for (int k = 0; k < sys.centerline_offset; ++k) {
      const int v = sys.sub_vertex[k];
      sys.sub.mass[k] = surface.mass[v];
      sys.sub.drag[k] = surface.drag[v];
      sys.sub.pinned[k] = (k >= sys.region_count && !hybrid) || surface.pinned[v] ? 1 : 0;
      // An LR boundary vertex is held where it sits unsimulated (its anchor).
      sys.sub.rest_positions.col(k) = k >= sys.region_count && !hybrid && !surface.pinned[v] ? anchor.col(v)
                                                                                     : surface.rest_positions.col(v);
    }
    for (int e : springs_used) sys.sub.springs.add(sys.sub_of[s.i[e]], sys.sub_of[s.j[e]], s.stiffness[e], s.rest_length[e], s.damping[e]);
    for (int e : hinges_used) {
      const auto& nd = b.nodes[e];
      sys.sub.bending.nodes.push_back({sys.sub_of[nd[0]], sys.sub_of[nd[1]], sys.sub_of[nd[2]], sys.sub_of[nd[3]]});
      sys.sub.bending.stiffness.push_back(b.stiffness[e]);
      sys.sub.bending.rest_angle.push_back(b.rest_angle[e]);
      sys.sub.bending.damping.push_back(b.damping[e]);
    }
    sys.radial.clear();
    if (hybrid) {
      const int o = sys.centerline_offset;
      for (int c = 0; c < nc; ++c) {
        sys.sub.pinned[o + c] = line.pinned[c];
        sys.sub.rest_positions.col(o + c) = line.rest.col(c);
      }
      // Non-simulated surface mass rides on the centerline: total mass stays the wall mass.
      for (int v = 0; v < n; ++v) {
        if (sys.sub_of[v] >= 0) continue;
        const SurfaceBinding& bind = line.binding[v];
        sys.sub.mass[o + bind.segment] += (1.0 - bind.weight) * surface.mass[v];
        sys.sub.mass[o + bind.segment + 1] += bind.weight * surface.mass[v];
        sys.sub.drag[o + bind.segment] += (1.0 - bind.weight) * surface.drag[v];
        sys.sub.drag[o + bind.segment + 1] += bind.weight * surface.drag[v];
        if (sys.mode_offset >= 0) {
          // The ring's ovalisation inertia: a vertex moves |P a| per unit of
          // amplitude, on average over both shapes 0.625 of it squared.
          const double modal = 0.5 * (mode_shape[v].col(0).squaredNorm() + mode_shape[v].col(1).squaredNorm()) * surface.mass[v];
          sys.sub.mass[sys.mode_offset + bind.segment] += (1.0 - bind.weight) * modal;
          sys.sub.mass[sys.mode_offset + bind.segment + 1] += bind.weight * modal;
        }
      }
      // The centerline stands for the part of the wall that is not simulated:
      // where a region covers a fraction u of the wall bound to a node, the
      // surface there carries that share of the stretch and bending itself, so
      // the centerline keeps (1 - u) of its stiffness. Without this a large
      // region is counted twice (surface and centerline in parallel).
      std::vector<double> bound(nc, 0.0), covered(nc, 0.0);
      for (int v = 0; v < n; ++v) {
        const SurfaceBinding& bind = line.binding[v];
        bound[bind.segment] += (1.0 - bind.weight) * surface.mass[v];
        bound[bind.segment + 1] += bind.weight * surface.mass[v];
        if (sys.in_region[v]) {
          covered[bind.segment] += (1.0 - bind.weight) * surface.mass[v];
          covered[bind.segment + 1] += bind.weight * surface.mass[v];
        }
      }
      auto uncovered = [&](int c) { return c < line.real_count && bound[c] > 0 ? 1.0 - covered[c] / bound[c] : 1.0; };
      const int last = line.real_count - 1;
      for (int c = 0; c < last; ++c) {
        if (line.segmentCut(c)) continue;
        const double k = cdef.stretch_stiffness * 0.5 * (uncovered(c) + uncovered(c + 1));
        sys.sub.springs.add(o + c, o + c + 1, k, line.spacing, beta * k);
      }
      auto addBend = [&](int a, int m, int c) {
        const double k = cdef.bending_stiffness * uncovered(m);
        sys.sub.linear.add({o + a, o + m, o + c}, {1.0, -2.0, 1.0}, Vec3::Zero(), k, beta * k);
      };
      // No bending spring spans a cut; a node cut off on both sides is pinned
      // (nothing else would hold it).
      for (int c = 1; c < last; ++c)
        if (!line.segmentCut(c - 1) && !line.segmentCut(c)) addBend(c - 1, c, c + 1);
      if (line.ghost_start >= 0 && !line.segmentCut(0)) addBend(line.ghost_start, 0, 1);
      if (line.ghost_end >= 0 && !line.segmentCut(last - 1)) addBend(last - 1, last, line.ghost_end);
      for (int c = 0; c <= last; ++c)
        if ((c == 0 || line.segmentCut(c - 1)) && (c == last || line.segmentCut(c)) && last > 0) sys.sub.pinned[o + c] = 1;
      if (sys.mode_offset >= 0) {
        // Ovalisation: amplitude nodes with the unsimulated ring's modal mass
        // (its inertia in changing shape), held where their centerline node
        // is. Like the centerline, a node keeps the share of the stiffness that
        // stands for the wall no region simulates, with a 1% floor so that a
        // ring a region covers whole still has a defined amplitude.
        const int mo = sys.mode_offset;
        for (int c = 0; c < nc; ++c) {
          sys.sub.pinned[mo + c] = sys.sub.pinned[o + c];
          sys.sub.rest_positions.col(mo + c).setZero();
        }
        auto share = [&](int c) { return std::max(0.01, uncovered(c)); };
        for (int c = 0; c <= last; ++c) {
          if (sys.sub.pinned[mo + c]) continue;
          const double k = cdef.ovalisation_stiffness * share(c);
          sys.sub.linear.add({mo + c, -1, -1}, {1.0, 0.0, 0.0}, Vec3::Zero(), k, beta * k);
        }
        if (cdef.ovalisation_coupling > 0) {
          // Neighbouring rings resist a difference in shape (the wall's shear
          // between them); no coupling spans a cut.
          for (int c = 0; c < last; ++c) {
            if (line.segmentCut(c)) continue;
            const double k = cdef.ovalisation_coupling * 0.5 * (share(c) + share(c + 1));
            sys.sub.linear.add({mo + c, mo + c + 1, -1}, {1.0, -1.0, 0.0}, Vec3::Zero(), k, beta * k);
          }
        }
      }
      // Region points: weak radial springs to their centerline point (world-frame
      // offsets). Boundary layer: stiff section springs, whose anchor turns with
      // the segment's cross-section. A world-frame tether there held the section
      // unrotated and passed no moment to the centerline: measured on the default
      // vessel under GF (ten 5 mm regions), the wall bent 0.49x as far as fully
      // simulated, and under the beam case's band of regions 2.2x too far.
      for (int k = 0; k < sys.centerline_offset; ++k) {
        const int v = sys.sub_vertex[k];
        if (surface.pinned[v]) continue;
        const SurfaceBinding& bind = line.binding[v];
        if (k < sys.region_count) {
          const double stiffness = cdef.radial_stiffness;
          sys.radial.emplace_back(sys.sub.linear.size(), v);
          sys.sub.linear.add({k, o + bind.segment, o + bind.segment + 1}, {1.0, -(1.0 - bind.weight), -bind.weight},
                             bind.rest_offset, stiffness, beta * stiffness);
        } else {
          // The section turns with the binding's segment; beside a complete cut
          // (the point bound to the end node of its piece, across a cut segment)
          // with the segment on its own side, and with none if both are cut.
          int a = bind.segment;
          double w = bind.weight;
          Mat3 S = SectionSpringSet::sectionCoupling(line.axis, bind.rest_offset, line.spacing);
          bool whole = true;  // the segment holds the section (not cut on both sides)
          if (line.segmentCut(a)) {
            if (w == 0.0 && a > 0 && !line.segmentCut(a - 1)) {
              a -= 1;
              w = 1.0;
            } else {
              S.setZero();
              whole = false;
            }
          }
          if (sys.mode_offset >= 0 && whole) {
            // Tied to the ovalised section: the boundary layer passes the
            // region's load into the ring's shape as well as its position.
            sys.sub.sections.add({k, o + a, o + a + 1}, w, bind.rest_offset, S, boundary_stiffness,
                                 beta * boundary_stiffness, {sys.mode_offset + a, sys.mode_offset + a + 1}, mode_shape[v]);
          } else {
            sys.sub.sections.add({k, o + a, o + a + 1}, w, bind.rest_offset, S, boundary_stiffness,
                                 beta * boundary_stiffness);
          }
        }
      }
    }
    // A centerline node with no mass left (everything bound to it simulated) and
    // no pin still has stiffness from its springs; the implicit solve handles it.
    sys.sub_state = makeState(sys.sub);
  }

  // The region change at once, in this frame: setRegion, static solves,
  // cuts, holds and anything else that cannot wait.
  void rebuild(const std::vector<int>& vertices) {
    const auto t0 = Clock::now();
    cancelChange();
    makeActive(vertices);
    reportRebuild(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }

  void makeActive(const std::vector<int>& vertices) {
    buildSystem(vertices, active);
    gather(active);
    // The integrator is re-targeted, not rebuilt: its matrix and factors keep
    // their (warm) storage across rebuilds.
    if (active.integrator) {
      active.integrator->reset(active.sub);
    } else {
      active.integrator = std::make_unique<Integrator>(active.sub, idef);
    }
  }

  void reportRebuild(double us, int frames = 1) {
    report.rebuild_frames = frames;
    ++report.rebuilds;
    report.rebuilt_this_step = true;
    report.vertices = active.region_count;
    report.components = countComponents(active);
    report.rebuild_us = us;
    dirty = false;
  }

  int countComponents(const RegionSystem& sys) const {
    std::vector<std::uint8_t> seen(sys.in_region.size(), 0);
    int components = 0;
    for (int v : sys.region) {
      if (seen[v]) continue;
      ++components;
      std::vector<int> stack = {v};
      seen[v] = 1;
      while (!stack.empty()) {
        const int u = stack.back();
        stack.pop_back();
        for (const auto& [w, len] : adjacency.of(u)) {
          if (sys.in_region[w] && !seen[w]) {
            seen[w] = 1;
            stack.push_back(w);
          }
        }
      }
    }
    return components;
  }

  // Full state -> sub state (positions, velocities, boundary positions, radial offsets).
  void gather(RegionSystem& sys) {
    const bool hybrid = kind == LocalizedKind::kHybrid;
    if (hybrid) centerlineFrames(line, P, frames);
    for (int k = 0; k < sys.centerline_offset; ++k) {
      const int v = sys.sub_vertex[k];
      sys.sub_state.x.col(k) = X.col(v);
      // A pinned vertex keeps its velocity on the hybrid: a sliding clamp's
      // (moveClamped), which the solve moves it at; zero otherwise.
      sys.sub_state.v.col(k) = hybrid || (k < sys.region_count && !surface.pinned[v]) ? Vec3(V.col(v)) : Vec3::Zero();
    }
    if (hybrid) {
      for (int c = 0; c < line.nodeCount(); ++c) {
        sys.sub_state.x.col(sys.centerline_offset + c) = P.col(c);
        sys.sub_state.v.col(sys.centerline_offset + c) = PV.col(c);
      }
      if (sys.mode_offset >= 0) {
        for (int c = 0; c < line.nodeCount(); ++c) {
          sys.sub_state.x.col(sys.mode_offset + c) = Q.col(c);
          sys.sub_state.v.col(sys.mode_offset + c) = QV.col(c);
        }
      }
      // Radial springs and boundary tethers keep their rest offsets (world
      // frame). Rotating them with the centerline frames, frozen per step, is
      // not derived from an energy: measured, it settled the GF case on a fixed
      // point 3x too soft, and rotating only the boundary tethers made LF 50 mN
      // unstable. Fixed offsets are linear springs, exact for small rotations;
      // the price is that the tethers resist the cross-section's rotation at the
      // region boundary, which makes large regions stiff (docs/hybrid.md).
      // Outside the regions the rebuild does rotate with the frames.
      for (const auto& [e, v] : sys.radial) sys.sub.linear.offset[e] = line.binding[v].rest_offset;
    }
    sys.sub_state.f_ext.setZero();
    for (int k = 0; k < sys.region_count; ++k) sys.sub_state.f_ext.col(k) = F.col(sys.sub_vertex[k]);
    // Amplitudes are not positions: gravity on their modal mass is taken back out.
    if (sys.mode_offset >= 0)
      for (int c = 0; c < line.nodeCount(); ++c)
        sys.sub_state.f_ext.col(sys.mode_offset + c) = -sys.sub.mass[sys.mode_offset + c] * sys.sub.gravity;
    if (hybrid) {
      // A load on a non-simulated point (only between a load's arrival and the
      // next rebuild) goes straight to its centerline point.
      for (int v = 0; v < F.cols(); ++v) {
        if (sys.in_region[v] || F.col(v).squaredNorm() == 0.0) continue;
        const SurfaceBinding& bind = line.binding[v];
        sys.sub_state.f_ext.col(sys.centerline_offset + bind.segment) += (1.0 - bind.weight) * F.col(v);
        sys.sub_state.f_ext.col(sys.centerline_offset + bind.segment + 1) += bind.weight * F.col(v);
      }
    }
  }

  void scatter() {
    const int simulated = kind == LocalizedKind::kHybrid ? active.centerline_offset : active.region_count;
    for (int k = 0; k < simulated; ++k) {
      X.col(active.sub_vertex[k]) = active.sub_state.x.col(k);
      V.col(active.sub_vertex[k]) = active.sub_state.v.col(k);
    }
    if (kind != LocalizedKind::kHybrid) return;
    for (int c = 0; c < line.nodeCount(); ++c) {
      P.col(c) = active.sub_state.x.col(active.centerline_offset + c);
      PV.col(c) = active.sub_state.v.col(active.centerline_offset + c);
    }
    if (active.mode_offset >= 0) {
      for (int c = 0; c < line.nodeCount(); ++c) {
        Q.col(c) = active.sub_state.x.col(active.mode_offset + c);
        QV.col(c) = active.sub_state.v.col(active.mode_offset + c);
      }
    }
    centerlineFrames(line, P, frames);
    for (std::size_t g = 0; g < group_vertex.size(); ++g) {
      const SurfaceBinding& bind = line.binding[group_vertex[g]];
      const auto k = static_cast<Eigen::Index>(g);
      group_rotation[g] = blendedFrame(frames, bind).toRotationMatrix();
      group_point.col(k) = (1.0 - bind.weight) * P.col(bind.segment) + bind.weight * P.col(bind.segment + 1);
      group_velocity.col(k) = (1.0 - bind.weight) * PV.col(bind.segment) + bind.weight * PV.col(bind.segment + 1);
      if (modes) {
        group_amplitude.col(k) = (1.0 - bind.weight) * Q.col(bind.segment) + bind.weight * Q.col(bind.segment + 1);
        group_rate.col(k) = (1.0 - bind.weight) * QV.col(bind.segment) + bind.weight * QV.col(bind.segment + 1);
      }
    }
    for (int v = 0; v < X.cols(); ++v) {
      if (active.in_sub[v] || surface.pinned[v]) continue;
      // rebuildPoint's expression, with the group's frame (plus the ovalisation).
      const int g = binding_group[v];
      const Mat3& R = group_rotation[g];
      if (modes) {
        const Mat3& shape = mode_shape[v];
        const double a = group_amplitude(0, g), b = group_amplitude(1, g);
        X.col(v) = group_point.col(g) + R * (line.binding[v].rest_offset + a * shape.col(0) + b * shape.col(1));
        V.col(v) = group_velocity.col(g) + R * (group_rate(0, g) * shape.col(0) + group_rate(1, g) * shape.col(1));
      } else {
        X.col(v) = group_point.col(g) + R * line.binding[v].rest_offset;
        V.col(v) = group_velocity.col(g);
      }
    }
  }

  std::vector<int> ballAround(const std::vector<int>& seeds, double r) const {
    std::vector<int> out;
    if (seeds.empty()) return out;
    const std::vector<double> d = adjacency.distances(seeds, r);
    for (int v = 0; v < static_cast<int>(d.size()); ++v) {
      if (d[v] <= r && !surface.pinned[v]) out.push_back(v);
    }
    return out;
  }

  // Before the solve: every load must act on simulated points. The hybrid
  // may take a few frames to bring them in (a region change spread over
  // frames); until then gather() puts their load on the centerline point they
  // are bound to. LR has no such path, so a load outside its region makes the
  // change at once, as does a stale system (a cut, a new hold, a prestretch).
  void followLoads() {
    if (forced || ldef.simulate_all) return;
    const std::vector<int> now = currentLoads();
    bool uncovered = false;
    for (int v : now) uncovered |= !active.in_region[v];
    if (!uncovered && !dirty) return;
    const bool urgent = dirty || immediate || kind == LocalizedKind::kLR;
    // One change at a time: the one under way started from the same rule, so
    // it covers these loads or its successor will (the next frame checks again).
    if (change.stage != RegionChange::Stage::kNone && !urgent) return;
    if (now != loaded && !now.empty()) radius = std::max(radius, ldef.initial_radius);
    loaded = now;
    std::vector<int> target = ballAround(now, radius);
    target.insert(target.end(), active.region.begin(), active.region.end());  // unsettled vertices stay until released
    changeRegion(std::move(target), urgent);
  }

  // A new region: at once when it cannot wait (or the budget is unbounded),
  // else started as a change that advanceChange spreads over frames.
  void changeRegion(std::vector<int> target, bool urgent) {
    if (urgent || immediate || !(ldef.change_budget_us > 0)) {
      rebuild(target);
      return;
    }
    cancelChange();
    change.stage = RegionChange::Stage::kBuild;
    change.target = std::move(target);
  }

  void cancelChange() { change = RegionChange{}; }

  // Estimated cost of a change's slices, µs, from their sizes alone (never the
  // clock, so that which frame a change lands in does not depend on the
  // machine's load and a run stays deterministic). Measured on the vessel's
  // region systems with warm storage (docs/hybrid.md, "Region changes spread
  // over frames"), rounded up.
  static constexpr double kBuildUsPerSurfaceElement = 0.01;  // buildSystem's passes over the wall
  static constexpr double kBuildUsPerVertex = 0.08;           // ... and per target vertex
  static constexpr double kSliceUs = 50.0;                    // fixed part of a pattern or ordering slice
  static constexpr double kPatternUsPerElement = 0.06;        // the matrix pattern and element slots
  static constexpr double kOrderingUsPerElement = 0.055;      // AMD
  static constexpr double kSymbolicUsPerElement = 0.03;       // elimination tree, row patterns
  static constexpr double kAssemblyUsPerElement = 0.05;       // the matrix to factor
  static constexpr double kFactorUsPerOperation = 0.01;       // factorisation, per 3x3 block operation

  // Sub-model elements (nodes and springs of every kind): the size the
  // pattern and analysis costs scale with.
  static double elements(const MassSpringModel& m) {
    return m.nodeCount() + m.springs.size() + 4.0 * m.bending.size() + 2.0 * m.linear.size() + 2.0 * m.sections.size();
  }

  // This frame's share of a change under way: slices (build, pattern,
  // ordering, symbolic factor, factorisation in pieces) until the estimated
  // cost reaches the budget, at least one a frame; once nothing is left, the
  // swap, before this frame's solve. The new system's state is gathered from
  // the full arrays by the solve that follows, as after a rebuild at once, so
  // the state carries over exactly.
  void advanceChange(double dt, std::span<const ContactSpring> springs) {
    using Stage = RegionChange::Stage;
    if (change.stage == Stage::kNone) return;
    const auto t0 = Clock::now();
    const double budget = immediate ? std::numeric_limits<double>::infinity() : ldef.change_budget_us;
    double spent = 0.0;
    ++change.frames;
    auto fits = [&](double cost) { return spent == 0.0 || spent + cost <= budget; };
    while (change.stage != Stage::kReady) {
      if (change.stage == Stage::kBuild) {
        const double cost = kBuildUsPerSurfaceElement * (surface.springs.size() + surface.bending.size() + surface.nodeCount()) +
                            kBuildUsPerVertex * static_cast<double>(change.target.size());
        if (!fits(cost)) break;
        buildSystem(change.target, pending);
        spent += cost;
        change.stage = Stage::kPattern;
        continue;
      }
      if (change.stage == Stage::kPattern) {
        const double cost = kSliceUs + kPatternUsPerElement * elements(pending.sub);
        if (!fits(cost)) break;
        // Each system keeps its own integrator, re-targeted: its storage stays warm.
        if (pending.integrator) {
          pending.integrator->reset(pending.sub);
        } else {
          pending.integrator = std::make_unique<Integrator>(pending.sub, idef);
        }
        spent += cost;
        change.stage = Stage::kPrepare;
        continue;
      }
      // Stage::kPrepare: Integrator::prepare orders, makes the symbolic
      // factor, assembles, then factors in pieces of the operations left in
      // the budget.
      const bool factoring = change.slices >= 3;
      const double e = elements(pending.sub);
      const double cost = factoring ? 0.0
                          : change.slices == 0 ? kSliceUs + kOrderingUsPerElement * e
                          : change.slices == 1 ? kSymbolicUsPerElement * e
                                               : kAssemblyUsPerElement * e;
      const double left = std::max(0.0, budget - spent - cost);
      if (factoring ? (spent > 0.0 && left < 1000 * kFactorUsPerOperation) : !fits(cost)) break;
      gather(pending);
      mapSprings(springs, pending);
      const auto operations = static_cast<std::int64_t>(std::min(1e15, std::max(left, spent == 0.0 ? budget : 0.0) / kFactorUsPerOperation));
      const bool ready = pending.integrator->prepare(pending.sub, pending.sub_state, dt, pending.sub_springs,
                                                     std::max<std::int64_t>(1, operations));
      ++change.slices;
      spent += factoring ? left + 1e-9 : cost;  // a factor piece spends what was left
      if (ready) change.stage = Stage::kReady;
    }
    change.wall_us += std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    if (change.stage != Stage::kReady) return;
    std::swap(active, pending);
    const double us = change.wall_us;
    const int frames = change.frames;
    cancelChange();
    reportRebuild(us, frames);
  }

  // After the solve, every check_interval frames: grow while the boundary still
  // moves, release what has settled away from the loads.
  void checkRegion(bool allow_release = true) {
    if (forced || ldef.simulate_all || ++frames_since_check < ldef.check_interval) return;
    frames_since_check = 0;
    const std::vector<int> now = currentLoads();
    settleReshaped(now);  // first: a re-shaped vertex sits on its unsimulated shape
    double peak = 0.0, boundary = 0.0;
    std::vector<double> offset(X.cols(), 0.0);
    for (int v : active.region) {
      offset[v] = (X.col(v) - unsimulated(v)).norm();
      peak = std::max(peak, offset[v]);
    }
    for (int k = 0; k < active.region_count; ++k) {
      const int v = active.sub_vertex[k];
      bool on_boundary = false;
      for (const auto& [w, len] : adjacency.of(v)) on_boundary |= !active.in_region[w] && !surface.pinned[w];
      if (on_boundary) boundary = std::max(boundary, offset[v]);
    }
    const double floor = std::max(ldef.growth_tolerance, ldef.release_tolerance);
    const bool grow = !now.empty() && boundary > ldef.boundary_fraction * peak && boundary > floor &&
                      ldef.growth_step > 0 && radius + ldef.growth_step <= ldef.max_radius + 1e-12;
    const std::vector<double> d = now.empty() ? std::vector<double>(X.cols(), std::numeric_limits<double>::infinity())
                                              : adjacency.distances(now, radius);
    std::vector<int> keep;
    int released = 0;
    for (int v : active.region) {
      const bool near_load = d[v] <= radius || is_held[v] || is_reshaping[v];
      const bool settled = offset[v] < ldef.release_tolerance && V.col(v).norm() * 1e-3 < ldef.release_tolerance;
      if (near_load || !settled) {
        keep.push_back(v);
      } else {
        ++released;
      }
    }
    // Release in batches (a tenth of the region, or all of it) so rebuilds stay rare.
    const bool release = allow_release && released > 0 && (released * 10 >= static_cast<int>(active.region.size()) || keep.empty());
    if (grow) {
      radius += ldef.growth_step;
      std::vector<int> target = ballAround(now, radius);
      target.insert(target.end(), active.region.begin(), active.region.end());
      // Growth is made at once: it answers the boundary moving now, and made
      // late the boundary tethers hold the wall meanwhile (measured with the
      // default policy, LF 20 mN: settling went from 42 frames to more than 60).
      changeRegion(std::move(target), true);
    } else if (release) {
      if (now.empty()) radius = ldef.initial_radius;
      changeRegion(std::move(keep), false);
    }
  }

  // After a cut: once the vertices near it have settled with no load near
  // them, their settled shape becomes their unsimulated shape (the cut's new
  // rest shape), so that releasing them does not close the lips again.
  void settleReshaped(const std::vector<int>& loads) {
    if (reshaping.empty()) return;
    // What is checked and re-shaped: the vertices near the cut and, when
    // nothing loads the body, the whole region (a prestressed wall redistributes
    // its tension well beyond the cut, and a region in equilibrium under no load
    // is the cut body's new unloaded shape).
    std::vector<int> probe = reshaping;
    if (loads.empty()) {
      probe.insert(probe.end(), active.region.begin(), active.region.end());
      std::sort(probe.begin(), probe.end());
      probe.erase(std::unique(probe.begin(), probe.end()), probe.end());
    }
    // Settled: none of them moved more than a tenth of release_tolerance over
    // a check interval, three checks in a row. (A speed test alone passes during
    // the slow creep that follows a recoil under stiffness-proportional damping,
    // long before the lips stop opening.)
    double moved = std::numeric_limits<double>::infinity();
    if (probe == probe_vertices) {
      moved = 0.0;
      for (std::size_t k = 0; k < probe.size(); ++k)
        moved = std::max(moved, (X.col(probe[k]) - reshape_probe.col(static_cast<Eigen::Index>(k))).norm());
    }
    reshape_probe.resize(3, static_cast<Eigen::Index>(probe.size()));
    for (std::size_t k = 0; k < probe.size(); ++k) reshape_probe.col(static_cast<Eigen::Index>(k)) = X.col(probe[k]);
    probe_vertices = probe;
    quiet_checks = moved < 0.1 * ldef.release_tolerance ? quiet_checks + 1 : 0;
    if (quiet_checks < 3) return;
    if (!loads.empty()) {
      const std::vector<double> d = adjacency.distances(reshaping, ldef.max_radius);
      for (int v : loads)
        if (d[v] <= ldef.max_radius) return;
    }
    for (int v : probe) {
      is_reshaping[v] = 0;
      if (surface.pinned[v]) continue;
      if (kind == LocalizedKind::kLR) {
        anchor.col(v) = X.col(v);
        continue;
      }
      SurfaceBinding& b = line.binding[v];
      const Vec3 on_line = (1.0 - b.weight) * P.col(b.segment) + b.weight * P.col(b.segment + 1);
      // The section's present ovalisation is taken out: the rebuild adds it back.
      b.rest_offset = blendedFrame(frames, b).conjugate() * (X.col(v) - on_line) - ovalised(v, Q);
      if (modes) mode_shape[v] = ovalisationShape(line.axis, b.rest_offset);
    }
    reshaping.clear();
    probe_vertices.clear();
    reshape_probe.resize(3, 0);
    quiet_checks = 0;
    ++reshapes;
  }

  // The pinned centerline nodes a clamp's vertices are bound mostly to, with the
  // ghost beyond an end node.
  std::vector<int> clampedNodes(const std::vector<int>& vertices) const {
    const Impl& b = *this;
    if (b.kind != LocalizedKind::kHybrid) throw InputError("LocalizedBody", "sliding clamps need the hybrid body (LR holds every unsimulated vertex where it is)");
    std::vector<int> nodes;
    for (int v : vertices) {
      if (v < 0 || v >= b.surface.nodeCount()) throw InputError("clamped vertex " + std::to_string(v), "out of range");
      if (!b.surface.pinned[v]) throw InputError("clamped vertex " + std::to_string(v), "is not pinned");
      const SurfaceBinding& bind = b.line.binding[v];
      const int c = bind.weight < 0.5 ? bind.segment : bind.segment + 1;
      if (!b.line.pinned[c]) continue;
      nodes.push_back(c);
      if (c == 0 && b.line.ghost_start >= 0) nodes.push_back(b.line.ghost_start);
      if (c == b.line.real_count - 1 && b.line.ghost_end >= 0) nodes.push_back(b.line.ghost_end);
    }
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    return nodes;
  }

  void applyIncision(const TriangleMesh& m, const MassSpringModel& s, const Points3& x, const Points3& v,
                     const IncisionResult& edit) {
    const int n_old = surface.nodeCount(), n = s.nodeCount();
    if (n < n_old || m.vertexCount() != n || x.cols() != n || v.cols() != n) {
      throw InputError("LocalizedBody::applyIncision", "an incision only appends vertices: had " + std::to_string(n_old) +
                                                           ", got model " + std::to_string(n) + ", mesh " +
                                                           std::to_string(m.vertexCount()) + ", positions " +
                                                           std::to_string(x.cols()) + ", velocities " + std::to_string(v.cols()));
    }
    for (const auto& [copy, original] : edit.duplicates) {
      if (copy < n_old || copy >= n || original < 0 || original >= n_old)
        throw InputError("LocalizedBody::applyIncision", "duplicate (" + std::to_string(copy) + ", " +
                                                             std::to_string(original) + ") is not an appended copy");
    }
    validate(s);
    cancelChange();  // a change under way was built for the uncut wall
    mesh = m;
    surface = s;
    adjacency = Adjacency(surface);
    X = x;
    V = v;
    F.conservativeResize(3, n);
    F.rightCols(n - n_old).setZero();
    anchor.conservativeResize(3, n);
    active.in_region.resize(n, 0);
    active.in_sub.resize(n, 0);
    is_held.resize(n, 0);
    is_reshaping.resize(n, 0);
    if (kind == LocalizedKind::kHybrid) line.binding.resize(n);
    for (const auto& [copy, original] : edit.duplicates) {
      anchor.col(copy) = anchor.col(original);
      if (active.in_region[original]) {
        active.in_region[copy] = 1;
        active.region.push_back(copy);
      }
      if (is_held[original]) {
        is_held[copy] = 1;
        held.push_back(copy);
      }
      if (kind == LocalizedKind::kHybrid) line.binding[copy] = line.binding[original];
    }
    for (int u : edit.snapped) {
      // LR: a snapped vertex sits on the cut now (the edit moved it with its
      // material point); it stays simulated until settled, then is re-anchored.
      anchor.col(u) = X.col(u);
      if (kind == LocalizedKind::kHybrid) line.binding[u] = bindToCenterline(line, surface.rest_positions.col(u));
    }
    if (kind == LocalizedKind::kHybrid && edit.component_count > 1) {
      if (static_cast<int>(edit.component.size()) != n)
        throw InputError("LocalizedBody::applyIncision", "component labels: expected " + std::to_string(n) + ", got " +
                                                             std::to_string(edit.component.size()));
      cutCenterline(line, edit.component, edit.component_count, surface.rest_positions, surface.mass);
    }
    // Everything near the cut stays simulated until it has settled.
    std::vector<int> seeds = edit.snapped;
    for (const auto& [copy, original] : edit.duplicates) {
      seeds.push_back(copy);
      seeds.push_back(original);
    }
    for (const auto& e : edit.lip_edges) seeds.insert(seeds.end(), e.begin(), e.end());
    for (int u : ballAround(seeds, ldef.initial_radius)) {
      if (!is_reshaping[u]) {
        is_reshaping[u] = 1;
        reshaping.push_back(u);
      }
    }
    if (kind == LocalizedKind::kHybrid) {
      centerlineFrames(line, P, frames);
      groupBindings();
    }
    probe_vertices.clear();
    reshape_probe.resize(3, 0);
    quiet_checks = 0;
    dirty = true;
  }
};

LocalizedBody::LocalizedBody(const TriangleMesh& mesh, const MassSpringModel& surface, LocalizedKind kind,
                             const CenterlineDef& centerline, const LocalizationDef& localization,
                             const IntegratorDef& integrator)
    : impl_(std::make_unique<Impl>(mesh, surface, kind, centerline, localization, integrator)) {}
LocalizedBody::~LocalizedBody() = default;
LocalizedBody::LocalizedBody(LocalizedBody&&) noexcept = default;
LocalizedBody& LocalizedBody::operator=(LocalizedBody&&) noexcept = default;

LocalizedKind LocalizedBody::kind() const { return impl_->kind; }
const MassSpringModel& LocalizedBody::surface() const { return impl_->surface; }
const Centerline& LocalizedBody::centerline() const { return impl_->line; }
const CenterlineDef& LocalizedBody::centerlineStiffness() const { return impl_->cdef; }
const Points3& LocalizedBody::positions() const { return impl_->X; }
const Points3& LocalizedBody::velocities() const { return impl_->V; }
Points3& LocalizedBody::externalForces() { return impl_->F; }
const Points3& LocalizedBody::centerlinePositions() const { return impl_->P; }
const Points3& LocalizedBody::ovalisation() const { return impl_->Q; }
const std::vector<int>& LocalizedBody::regionVertices() const { return impl_->active.region; }
const std::vector<int>& LocalizedBody::heldVertices() const { return impl_->held; }

void LocalizedBody::holdVertices(std::vector<int> vertices) {
  Impl& b = *impl_;
  const int n = b.surface.nodeCount();
  for (std::size_t k = 0; k < vertices.size(); ++k) {
    if (vertices[k] < 0 || vertices[k] >= n) {
      throw InputError("holdVertices[" + std::to_string(k) + "]", "vertex " + std::to_string(vertices[k]) +
                                                                      " out of range [0, " + std::to_string(n) + ")");
    }
  }
  std::sort(vertices.begin(), vertices.end());
  vertices.erase(std::unique(vertices.begin(), vertices.end()), vertices.end());
  std::fill(b.is_held.begin(), b.is_held.end(), 0);
  b.held.clear();
  for (int v : vertices) {
    if (b.surface.pinned[v]) continue;
    b.held.push_back(v);
    b.is_held[v] = 1;
    if (!b.active.in_region[v]) b.dirty = true;
  }
}

void LocalizedBody::moveClamped(const std::vector<int>& vertices, const Vec3& delta, const Vec3& velocity) {
  Impl& b = *impl_;
  const std::vector<int> nodes = b.clampedNodes(vertices);
  if (!delta.allFinite() || !velocity.allFinite()) throw InputError("moveClamped", "delta and velocity must be finite");
  for (int v : vertices) {
    b.X.col(v) += delta;
    b.V.col(v) = velocity;
  }
  for (int c : nodes) {
    b.P.col(c) += delta;
    b.PV.col(c) = velocity;
  }
}

Vec3 LocalizedBody::clampedPull(const std::vector<int>& vertices) const {
  const Impl& b = *impl_;
  const std::vector<int> nodes = b.clampedNodes(vertices);
  if (!b.active.integrator || b.active.sub.nodeCount() == 0) return Vec3::Zero();
  // Everything on a clamped node: its elements, its load and weight (the
  // unsimulated vertices' loads and mass ride on the centerline nodes), with
  // the clamped nodes where moveClamped has put them since the solve, and at
  // the clamp's speed: the solve left them with zero velocity, which read the
  // damping of every spring at the clamp as a drag along the slide.
  Points3& x = b.pull_x;
  Points3& v = b.pull_v;
  Points3& f = b.pull_f;
  const RegionSystem& sys = b.active;
  std::vector<int>& on = b.pull_nodes;  // the clamped nodes in the system
  on.clear();
  for (int i : vertices)
    if (sys.sub_of[i] >= 0) on.push_back(sys.sub_of[i]);
  for (int c : nodes) on.push_back(sys.centerline_offset + c);
  std::sort(on.begin(), on.end());
  // Only the clamped nodes' elements: a pass over the whole system for a
  // handful of nodes was 14% of the hybrid suture scene's step (two clamps).
  NodeForceModel* pm = nullptr;
  for (NodeForceModel& m : b.pull_models)
    if (m.generation == sys.generation && m.nodes == on) pm = &m;
  if (!pm) {
    std::erase_if(b.pull_models, [&](const NodeForceModel& m) { return m.generation != sys.generation; });
    pm = &b.pull_models.emplace_back();
    pm->build(sys.sub, sys.generation, on);
  }
  pm->refresh(sys.sub);
  x = sys.sub_state.x;
  v = sys.sub_state.v;
  for (int i : vertices) {
    if (sys.sub_of[i] < 0) continue;
    x.col(sys.sub_of[i]) = b.X.col(i);
    v.col(sys.sub_of[i]) = b.V.col(i);
  }
  for (int c : nodes) {
    x.col(sys.centerline_offset + c) = b.P.col(c);
    v.col(sys.centerline_offset + c) = b.PV.col(c);
  }
  computeForces(pm->model, x, v, sys.sub_state.f_ext, f);
  Vec3 pull = Vec3::Zero();
  for (int k : on) pull += f.col(k);
  return pull;
}

void LocalizedBody::clearHeld() {
  std::fill(impl_->is_held.begin(), impl_->is_held.end(), 0);
  impl_->held.clear();
}
const RegionReport& LocalizedBody::regionReport() const { return impl_->report; }
void LocalizedBody::prestretch(const AxialStretch& stretch) {
  Impl& b = *impl_;
  b.X = stretch.apply(b.X);
  b.anchor = stretch.apply(b.anchor);
  if (b.kind == LocalizedKind::kHybrid) {
    // The rebuilt surface of the stretched centerline is the stretched surface:
    // rest offsets are perpendicular to the axis on a ring-structured vessel.
    b.P = stretch.apply(b.P);
    centerlineFrames(b.line, b.P, b.frames);
  }
  // A system built before (LR: its boundary anchors) is stale; none built yet is not.
  b.cancelChange();
  if (b.active.integrator) b.dirty = true;
}

void LocalizedBody::applyIncision(const TriangleMesh& mesh, const MassSpringModel& surface, const Points3& x,
                                  const Points3& v, const IncisionResult& edit) {
  impl_->applyIncision(mesh, surface, x, v, edit);
}
const std::vector<int>& LocalizedBody::reshapingVertices() const { return impl_->reshaping; }
int LocalizedBody::reshapes() const { return impl_->reshapes; }
Vec3 LocalizedBody::unsimulatedPosition(int vertex) const { return impl_->unsimulated(vertex); }

void LocalizedBody::setRegion(const std::vector<int>& vertices) {
  impl_->forced = true;
  impl_->rebuild(vertices);
}

void LocalizedBody::prepare(double dt) {
  Impl& b = *impl_;
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("dt", "time step must be positive and finite");
  if (!b.active.integrator || b.active.sub.nodeCount() == 0) return;
  b.gather(b.active);
  while (!b.active.integrator->prepare(b.active.sub, b.active.sub_state, dt, {}, std::numeric_limits<std::int64_t>::max())) {
  }
}

StepReport LocalizedBody::step(double dt) { return step(dt, {}); }

StepReport LocalizedBody::step(double dt, std::span<const ContactSpring> springs) {
  Impl& b = *impl_;
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("dt", "time step must be positive and finite");
  b.report.rebuilt_this_step = false;
  b.setContacts(springs);
  b.followLoads();
  if (b.dirty) b.rebuild(b.active.region);
  b.advanceChange(dt, springs);
  // Before the first region is ready the body steps the system of its held and
  // re-shaping vertices alone (the hybrid: the centerline carrying every load).
  if (!b.active.integrator) {
    if (b.change.stage == RegionChange::Stage::kNone) {
      b.rebuild(b.active.region);
    } else {
      b.makeActive(b.active.region);
    }
  }
  // An LR body with nothing to simulate (no loads, no holds, all released) has
  // an empty system; the integrator is not asked to step zero nodes.
  if (b.active.sub.nodeCount() == 0) return StepReport{};
  b.gather(b.active);
  b.mapSprings(springs, b.active);
  const StepReport r = b.active.integrator->step(b.active.sub, b.active.sub_state, dt, b.active.sub_springs);
  if (r.stable) {
    b.scatter();
    // A change under way already follows the last check; the next one waits for it.
    if (b.change.stage == RegionChange::Stage::kNone) b.checkRegion();
  }
  return r;
}

bool LocalizedBody::regionChangePending() const { return impl_->change.stage != RegionChange::Stage::kNone; }

void LocalizedBody::completeRegionChange(double dt, std::span<const ContactSpring> springs) {
  Impl& b = *impl_;
  if (b.change.stage == RegionChange::Stage::kNone) return;
  b.report.rebuilt_this_step = false;
  b.immediate = true;
  b.advanceChange(dt, springs);
  b.immediate = false;
}

double LocalizedBody::solveStatic(double tolerance) {
  Impl& b = *impl_;
  // A static solve makes its region changes at once (a change under way is
  // dropped: the solve's own growth passes redo it).
  b.cancelChange();
  b.immediate = true;
  struct Restore {
    bool& flag;
    ~Restore() { flag = false; }
  } restore{b.immediate};
  b.followLoads();
  if (b.dirty || !b.active.integrator) b.rebuild(b.active.region);
  if (b.active.sub.nodeCount() == 0) return 0.0;
  // The radial offsets follow the centerline frames, which change as it bends:
  // a few outer passes make the frozen offsets consistent. Between passes the
  // region grows by the same boundary criterion as in step().
  double residual = 0.0;
  for (int pass = 0; pass < 40; ++pass) {
    b.gather(b.active);
    residual = tissue::solveStatic(b.active.sub, b.active.sub_state, tolerance);
    const Points3 before = b.X;
    b.scatter();
    const int rebuilds = b.report.rebuilds;
    b.frames_since_check = b.ldef.check_interval;  // check now
    b.checkRegion(/*allow_release=*/false);
    const bool grew = b.report.rebuilds != rebuilds;
    const double change = (b.X - before).cwiseAbs().maxCoeff();
    if (!grew && (b.kind == LocalizedKind::kLR || change <= 1e-12 * std::max(1e-9, (b.X - b.surface.rest_positions).cwiseAbs().maxCoeff()))) break;
  }
  b.V.setZero();
  if (b.kind == LocalizedKind::kHybrid) b.PV.setZero();
  if (b.modes) b.QV.setZero();
  return residual;
}

double LocalizedBody::kineticEnergy() const {
  const Impl& b = *impl_;
  double e = 0.0;
  for (int v : b.active.region) e += 0.5 * b.surface.mass[v] * b.V.col(v).squaredNorm();
  if (b.kind == LocalizedKind::kHybrid && b.active.integrator) {
    for (int c = 0; c < b.line.nodeCount(); ++c) e += 0.5 * b.active.sub.mass[b.active.centerline_offset + c] * b.PV.col(c).squaredNorm();
    if (b.active.mode_offset >= 0)  // the rings' ovalisation, with its modal mass
      for (int c = 0; c < b.line.nodeCount(); ++c) e += 0.5 * b.active.sub.mass[b.active.mode_offset + c] * b.QV.col(c).squaredNorm();
  }
  return e;
}

double LocalizedBody::elasticEnergy() const {
  const Impl& b = *impl_;
  double e = tissue::elasticEnergy(b.surface, b.X);
  if (b.kind != LocalizedKind::kHybrid || !b.active.integrator) return e;
  // Plus the centerline's stretch springs and every linear spring (centerline
  // curvature, radial springs, boundary tethers) of the coupled system.
  const SpringSet& s = b.active.sub.springs;
  for (int k = 0; k < s.size(); ++k) {
    if (s.i[k] < b.active.centerline_offset) continue;  // surface springs are counted above
    const double stretch = (b.active.sub_state.x.col(s.i[k]) - b.active.sub_state.x.col(s.j[k])).norm() - s.rest_length[k];
    e += 0.5 * s.stiffness[k] * stretch * stretch;
  }
  const LinearSpringSet& ls = b.active.sub.linear;
  for (int k = 0; k < ls.size(); ++k) {
    Vec3 stretch = -ls.offset[k];
    for (int m = 0; m < 3; ++m) {
      if (ls.nodes[k][m] >= 0) stretch += ls.coefficients[k][m] * b.active.sub_state.x.col(ls.nodes[k][m]);
    }
    e += 0.5 * ls.stiffness[k] * stretch.squaredNorm();
  }
  const SectionSpringSet& ss = b.active.sub.sections;
  for (int k = 0; k < ss.size(); ++k) e += 0.5 * ss.stiffness[k] * ss.stretch(k, b.active.sub_state.x).squaredNorm();
  return e;
}

}  // namespace sutura::tissue

namespace sutura::tissue {

namespace {

// The free vertices nearest a plane normal to the axis at parameter `s` (m along the axis).
std::vector<int> verticesNearPlane(const MassSpringModel& surface, const Vec3& axis, double s) {
  double best = std::numeric_limits<double>::infinity();
  for (int v = 0; v < surface.nodeCount(); ++v) {
    if (!surface.pinned[v]) best = std::min(best, std::abs(surface.rest_positions.col(v).dot(axis) - s));
  }
  std::vector<int> out;
  for (int v = 0; v < surface.nodeCount(); ++v) {
    if (!surface.pinned[v] && std::abs(surface.rest_positions.col(v).dot(axis) - s) <= best + 1e-9) out.push_back(v);
  }
  return out;
}

// A centerline alone (no surface), for the stretch and bending fits, with
// either end clamped (its node and ghost pinned, the ghost's bending spring on).
MassSpringModel centerlineOnly(const Centerline& line, double k_stretch, double k_bend, bool pin_start, bool pin_end) {
  MassSpringModel m;
  const int n = line.nodeCount(), last = line.real_count - 1;
  m.mass.assign(n, 1e-6);
  m.drag.assign(n, 0.0);
  m.pinned.assign(n, 0);
  m.rest_positions = line.rest;
  if (pin_start) {
    m.pinned[0] = 1;
    if (line.ghost_start >= 0) m.pinned[line.ghost_start] = 1;
  }
  if (pin_end) {
    m.pinned[last] = 1;
    if (line.ghost_end >= 0) m.pinned[line.ghost_end] = 1;
  }
  for (int c = 0; c < last; ++c) m.springs.add(c, c + 1, k_stretch, line.spacing, 0.0);
  auto bend = [&](int a, int b, int c) { m.linear.add({a, b, c}, {1.0, -2.0, 1.0}, Vec3::Zero(), k_bend, 0.0); };
  for (int c = 1; c < last; ++c) bend(c - 1, c, c + 1);
  if (pin_start && line.ghost_start >= 0) bend(line.ghost_start, 0, 1);
  if (pin_end && line.ghost_end >= 0) bend(last - 1, last, line.ghost_end);
  return m;
}

MassSpringModel withoutGravity(const MassSpringModel& surface) {
  MassSpringModel m = surface;
  m.gravity = Vec3::Zero();
  return m;
}

// The indentation target's vertex: on the mid-span ring, furthest along the
// axis's first orthogonal; and its inward normal.
std::pair<int, Vec3> indentationProbe(const TriangleMesh& mesh, const MassSpringModel& surface, const Centerline& line) {
  const int mid = (line.real_count - 1) / 2;
  const Vec3 lateral = line.axis.unitOrthogonal();
  const std::vector<int> ring = verticesNearPlane(surface, line.axis, line.rest.col(mid).dot(line.axis));
  if (ring.empty()) throw InputError("calibration", "no free vertex near the mid-span plane");
  const Points3 normals = vertexNormals(mesh.vertices, mesh.triangles);
  int probe = ring.front();
  for (int v : ring) {
    if (surface.rest_positions.col(v).dot(lateral) > surface.rest_positions.col(probe).dot(lateral)) probe = v;
  }
  return {probe, Vec3(-normals.col(probe))};
}

}  // namespace

CenterlineCalibration calibrateCenterline(const TriangleMesh& mesh, const MassSpringModel& given_surface,
                                          const LocalizationDef& localization, int node_count, double load) {
  CenterlineCalibration out;
  // The targets are stiffnesses: each is a load's deflection from rest, so the
  // fit runs without gravity (a wall's own weight would add its sag to them).
  const MassSpringModel clamped_surface = withoutGravity(given_surface);
  const Centerline line = buildCenterline(mesh, clamped_surface.pinned, node_count);
  const Vec3 axis = line.axis;
  const double s_lo = line.rest.col(0).dot(axis), s_hi = line.rest.col(line.real_count - 1).dot(axis);
  const int mid = (line.real_count - 1) / 2, last = line.real_count - 1;
  // An end is clamped when every vertex bound mostly to its node is pinned
  // (buildCenterline then gives it a ghost node). Both clamped: the targets of
  // a vessel held at both ends. One clamped (a vessel end, a piece of a
  // transection): a cantilever's, loaded at the free end. A short cantilever
  // bends mostly in bending and the clamped-clamped span mostly in shear and
  // ovalisation, which the chain has no springs for, so each fit is only good
  // for its own support (on a 10 mm, r 1.5 mm end the clamped-clamped fit
  // left the hybrid's free end 4.3x too soft: OneClampedEndIsCalibratedAsACantilever).
  const bool clamped_lo = line.ghost_start >= 0, clamped_hi = line.ghost_end >= 0;
  if (!clamped_lo && !clamped_hi) throw InputError("calibration", "the surface needs at least one end clamped");
  out.cantilever = !(clamped_lo && clamped_hi);
  // The end the stretch and (cantilever) bending loads go on, and its node.
  const bool load_hi = clamped_lo;  // both clamped: the high end is freed for the stretch
  const double s_free = load_hi ? s_hi : s_lo;
  const int free_node = load_hi ? last : 0;
  const double away = load_hi ? 1.0 : -1.0;  // along the axis, away from the clamp

  // 1. Stretch: the free end (both clamped: the far end freed) pulled along the axis.
  {
    MassSpringModel free_end = clamped_surface;
    std::vector<int> far;
    if (out.cantilever) {
      far = verticesNearPlane(free_end, axis, s_free);
    } else {
      for (int v = 0; v < free_end.nodeCount(); ++v) {
        if (free_end.pinned[v] && free_end.rest_positions.col(v).dot(axis) > 0.5 * (s_lo + s_hi)) {
          free_end.pinned[v] = 0;
          far.push_back(v);
        }
      }
    }
    if (far.empty()) throw InputError("calibration", "no vertex at the end to pull");
    MassSpringState st = makeState(free_end);
    for (int v : far) st.f_ext.col(v) = (away * load / far.size()) * axis;
    tissue::solveStatic(free_end, st, 1e-11);
    double elongation = 0.0;
    for (int v : far) elongation += away * (st.x.col(v) - free_end.rest_positions.col(v)).dot(axis) / far.size();
    out.full_stretch = elongation;
    out.fitted.stretch_stiffness = load * (line.real_count - 1) / elongation;
    MassSpringModel chain = centerlineOnly(line, out.fitted.stretch_stiffness, 1.0, clamped_lo, clamped_hi && out.cantilever);
    MassSpringState cs = makeState(chain);
    cs.f_ext.col(free_node) = away * load * axis;
    tissue::solveStatic(chain, cs, 1e-12);
    const double chain_elongation = away * (cs.x.col(free_node) - chain.rest_positions.col(free_node)).dot(axis);
    out.stretch_residual = chain_elongation / elongation - 1.0;
  }

  // 2. Bending, a lateral load: both ends clamped, across the mid-span ring;
  // a cantilever, across the free end's ring.
  const Vec3 lateral = axis.unitOrthogonal();
  const int bend_node = out.cantilever ? free_node : mid;
  const std::vector<int> ring = verticesNearPlane(clamped_surface, axis, out.cantilever ? s_free : line.rest.col(mid).dot(axis));
  {
    MassSpringState st = makeState(clamped_surface);
    for (int v : ring) st.f_ext.col(v) = (-load / ring.size()) * lateral;
    tissue::solveStatic(clamped_surface, st, 1e-11);
    double deflection = 0.0;
    for (int v : ring) deflection -= (st.x.col(v) - clamped_surface.rest_positions.col(v)).dot(lateral) / ring.size();
    out.full_bending = deflection;
    // Start from the thin tube's EI = EA r^2 / 2 (EA = k_s * spacing) and correct:
    // deflection scales as 1/k in the linear range, so two or three passes fit it.
    double radius = 0.0;
    for (const SurfaceBinding& b : line.binding) radius += b.rest_offset.norm() / line.binding.size();
    double k = out.fitted.stretch_stiffness * radius * radius / (2.0 * line.spacing * line.spacing);
    for (int pass = 0; pass < 4; ++pass) {
      MassSpringModel chain = centerlineOnly(line, out.fitted.stretch_stiffness, k, clamped_lo, clamped_hi);
      MassSpringState cs = makeState(chain);
      cs.f_ext.col(bend_node) = -load * lateral;
      tissue::solveStatic(chain, cs, 1e-12);
      const double chain_deflection = -(cs.x.col(bend_node) - chain.rest_positions.col(bend_node)).dot(lateral);
      k *= chain_deflection / deflection;
    }
    out.fitted.bending_stiffness = k;
  }

  // 3. Indentation: a point load at mid-span along the inward normal.
  const auto [probe, inward] = indentationProbe(mesh, clamped_surface, line);
  {
    MassSpringState st = makeState(clamped_surface);
    st.f_ext.col(probe) = load * inward;
    tissue::solveStatic(clamped_surface, st, 1e-11);
    out.full_indentation = (st.x.col(probe) - clamped_surface.rest_positions.col(probe)).dot(inward);
  }
  IntegratorDef idef;
  auto hybridIndentation = [&](double k_radial) {
    CenterlineDef def = out.fitted;
    def.node_count = line.real_count;
    def.radial_stiffness = k_radial;
    LocalizedBody body(mesh, clamped_surface, LocalizedKind::kHybrid, def, localization, idef);
    body.externalForces().col(probe) = load * inward;
    body.solveStatic(1e-11);
    return (body.positions().col(probe) - clamped_surface.rest_positions.col(probe)).dot(inward);
  };
  // Stiffer radial springs indent less: bisect log(k) over [1e-4, 10] mean edge
  // stiffnesses to a 2% bracket. If even the softest is too stiff (the region
  // cannot hold the long-range ovalisation), the softest is the fit and the
  // residual says by how much.
  double k_edge = 0.0;
  for (double k : clamped_surface.springs.stiffness) k_edge += k / clamped_surface.springs.size();
  double lo = 1e-4 * k_edge, hi = 10.0 * k_edge;
  while (hi / lo > 1.02) {
    const double k = std::sqrt(lo * hi);
    (hybridIndentation(k) > out.full_indentation ? lo : hi) = k;
  }
  out.fitted.radial_stiffness = std::sqrt(lo * hi);
  out.fitted.node_count = line.real_count;
  out.indentation_residual = hybridIndentation(out.fitted.radial_stiffness) / out.full_indentation - 1.0;

  // Bending cross-check with the whole hybrid: its regions around the ring load.
  {
    LocalizedBody body(mesh, clamped_surface, LocalizedKind::kHybrid, out.fitted, localization, idef);
    for (int v : ring) body.externalForces().col(v) = (-load / ring.size()) * lateral;
    body.solveStatic(1e-11);
    double deflection = 0.0;
    for (int v : ring) deflection -= (body.positions().col(v) - clamped_surface.rest_positions.col(v)).dot(lateral) / ring.size();
    out.bending_residual = deflection / out.full_bending - 1.0;
  }
  return out;
}

OvalisationFit fitOvalisation(const TriangleMesh& mesh, const MassSpringModel& given_surface, int node_count,
                              double load) {
  if (!(load > 0) || !std::isfinite(load)) throw InputError("fitOvalisation.load", "must be finite and > 0");
  const MassSpringModel clamped_surface = withoutGravity(given_surface);  // as calibrateCenterline
  const Centerline line = buildCenterline(mesh, clamped_surface.pinned, node_count);
  const int nc = line.real_count;
  const auto [probe, inward] = indentationProbe(mesh, clamped_surface, line);
  MassSpringState st = makeState(clamped_surface);
  st.f_ext.col(probe) = load * inward;
  tissue::solveStatic(clamped_surface, st, 1e-11);

  OvalisationFit out;
  out.load_vertex = probe;
  const SurfaceBinding& pb = line.binding[probe];
  out.load_node = pb.weight < 0.5 ? pb.segment : pb.segment + 1;
  // The surface's amplitudes, node by node.
  std::vector<std::vector<int>> bound(nc);
  for (int v = 0; v < clamped_surface.nodeCount(); ++v) {
    if (clamped_surface.pinned[v]) continue;
    const SurfaceBinding& b = line.binding[v];
    bound[b.weight < 0.5 ? b.segment : b.segment + 1].push_back(v);
  }
  out.surface_amplitude.assign(nc, 0.0);
  for (int c = 0; c < nc; ++c) {
    if (bound[c].size() < 3) continue;
    Vec3 mean = Vec3::Zero();
    for (int v : bound[c]) mean += st.x.col(v) - clamped_surface.rest_positions.col(v);
    mean /= static_cast<double>(bound[c].size());
    Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (int v : bound[c]) {
      const Eigen::Matrix<double, 3, 2> shape = ovalisationShape(line.axis, line.binding[v].rest_offset).leftCols<2>();
      A += shape.transpose() * shape;
      rhs += shape.transpose() * (st.x.col(v) - clamped_surface.rest_positions.col(v) - mean);
    }
    if (A.determinant() > 0) out.surface_amplitude[c] = A.ldlt().solve(rhs).norm();
  }

  // The chain: (k_o I + k_s L) a = g on the free nodes (tridiagonal, two right-hand sides).
  const Vec3 g = ovalisationShape(line.axis, pb.rest_offset).transpose() * (load * inward);
  std::vector<std::uint8_t> held(nc, 0);
  for (int c = 0; c < nc; ++c) held[c] = line.pinned[c];
  auto chain = [&](double ko, double ks, std::vector<double>& amplitude) {
    std::vector<double> diag(nc), upper(nc, 0.0);
    std::vector<Eigen::Vector2d> rhs(nc, Eigen::Vector2d::Zero());
    rhs[pb.segment] += (1.0 - pb.weight) * g.head<2>();
    rhs[pb.segment + 1] += pb.weight * g.head<2>();
    for (int c = 0; c < nc; ++c) diag[c] = ko + ks * ((c > 0) + (c + 1 < nc));
    for (int c = 0; c + 1 < nc; ++c) upper[c] = -ks;
    for (int c = 0; c < nc; ++c) {
      if (!held[c]) continue;  // a held node: a = 0, its couplings move to nothing
      diag[c] = 1.0;
      rhs[c].setZero();
      if (c > 0) upper[c - 1] = 0.0;
      if (c + 1 < nc) upper[c] = 0.0;
    }
    // Thomas algorithm (the matrix is symmetric: lower = upper).
    std::vector<double> d = diag;
    std::vector<Eigen::Vector2d> y = rhs;
    for (int c = 1; c < nc; ++c) {
      const double m = upper[c - 1] / d[c - 1];
      d[c] -= m * upper[c - 1];
      y[c] -= m * y[c - 1];
    }
    std::vector<Eigen::Vector2d> a(nc);
    a[nc - 1] = y[nc - 1] / d[nc - 1];
    for (int c = nc - 2; c >= 0; --c) a[c] = (y[c] - upper[c] * a[c + 1]) / d[c];
    amplitude.resize(nc);
    for (int c = 0; c < nc; ++c) amplitude[c] = a[c].norm();
  };
  const double peak = out.surface_amplitude[out.load_node];
  if (!(peak > 0)) throw InputError("fitOvalisation", "the surface shows no ovalisation at the loaded node");
  std::vector<int> fitted;
  for (int c = 0; c < nc; ++c)
    if (c != out.load_node && out.surface_amplitude[c] >= 0.03 * peak) fitted.push_back(c);
  if (fitted.size() < 2) throw InputError("fitOvalisation", "fewer than two nodes show the ovalisation");
  std::vector<double> trial;
  auto cost = [&](double log_ko, double log_ks) {
    chain(std::exp(log_ko), std::exp(log_ks), trial);
    double e = 0.0;
    for (int c : fitted) e += std::pow(std::log(trial[c] / out.surface_amplitude[c]), 2);
    return e;
  };
  // Scales from the load and the surface's peak amplitude: a single node
  // holding the whole load would need k = F / a.
  const double k0 = std::log(load / peak);
  double best_o = k0, best_s = k0, best = std::numeric_limits<double>::infinity();
  for (const auto& [span, step] : {std::pair{9.0, 0.1}, std::pair{0.15, 0.01}, std::pair{0.015, 0.001}}) {
    const double o0 = best_o, s0 = best_s;
    for (double lo = o0 - span; lo <= o0 + span + 1e-12; lo += step)
      for (double ls = s0 - span; ls <= s0 + span + 1e-12; ls += step) {
        const double c = cost(lo, ls);
        if (c < best) {
          best = c;
          best_o = lo;
          best_s = ls;
        }
      }
  }
  out.stiffness = std::exp(best_o);
  out.coupling = std::exp(best_s);
  out.residual = std::sqrt(best / static_cast<double>(fitted.size()));
  chain(out.stiffness, out.coupling, out.chain_amplitude);
  return out;
}

}  // namespace sutura::tissue
