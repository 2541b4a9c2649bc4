#include <sutura/tissue/incision.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <stdexcept>

namespace sutura::tissue {
namespace {

using collision::EdgeSegment;

constexpr double kMm = 1e-3;

std::uint64_t key(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
}

double triArea(const Points3& p, const Triangle& t) {
  return 0.5 * (p.col(t[1]) - p.col(t[0])).cross(p.col(t[2]) - p.col(t[0])).norm();
}

double triMinAngleDeg(const Points3& p, const Triangle& t) {
  double m = 180.0;
  for (int c = 0; c < 3; ++c) {
    const Vec3 u = p.col(t[(c + 1) % 3]) - p.col(t[c]), w = p.col(t[(c + 2) % 3]) - p.col(t[c]);
    m = std::min(m, std::atan2(u.cross(w).norm(), u.dot(w)) * 180.0 / std::numbers::pi);
  }
  return m;
}

CutSheet sheet(const Vec3& a0, const Vec3& b0, const Vec3& a1, const Vec3& b1) {
  return {EdgeSegment{a0, b0}, EdgeSegment{a1, b1}};
}

// A vessel with its surface model, a smooth non-uniform deformation (axial
// stretch plus an oval squeeze that fades along z) and the incision state.
struct Tissue {
  TriangleMesh mesh;
  MaterialDef material;
  MaterialMapping mapping;
  MassSpringModel model;
  MassSpringState state;
  IncisionState incision;
  SpringConstants constants;
  IncisionDef def;
  double mass0 = 0.0;
  int triangles0 = 0;
  double radius = 0.0, length = 0.0;

  explicit Tissue(const VesselDef& vd = {}, bool deform = true, bool pin_ends = false) {
    mesh = makeVessel(vd);
    radius = vd.radius;
    length = vd.length;
    std::vector<std::uint8_t> pinned;
    if (pin_ends) {
      pinned.assign(mesh.vertexCount(), 0);
      for (int i = 0; i < mesh.vertexCount(); ++i) {
        const double z = mesh.vertices(2, i);
        pinned[i] = (z < 1e-9 || z > vd.length - 1e-9) ? 1 : 0;
      }
    }
    model = buildSurfaceModel(mesh, material, pinned, Vec3::Zero(), &mapping);
    state = makeState(model);
    if (deform) {
      for (int i = 0; i < mesh.vertexCount(); ++i) {
        const Vec3 r = mesh.vertices.col(i);
        const double theta = std::atan2(r.y(), r.x());
        const double fade = std::exp(-std::pow((r.z() - 0.5 * vd.length) / (0.3 * vd.length), 2));
        const double radial = 0.04 * vd.radius * std::cos(2 * theta) * fade;
        const double rho = std::hypot(r.x(), r.y());
        Vec3 x = r;
        if (rho > 1e-12) {
          x.x() += radial * r.x() / rho;
          x.y() += radial * r.y() / rho;
        }
        x.z() *= 1.02;
        state.x.col(i) = x;
        state.v.col(i) = Vec3(0.0, 0.0, 1e-3 * r.z() / vd.length);
      }
    }
    incision = makeIncisionState(mesh, model, def);
    constants = springConstants(material, mapping);
    mass0 = model.totalMass();
    triangles0 = mesh.triangleCount();
  }

  IncisionResult cut(const CutSheet& s) { return applyIncision(s, constants, def, mesh, model, state, incision); }

  // The deformed image of a rest-frame point is not needed by the tests: the
  // sheets are posed in the deformed frame directly (axial stretch 2%).
  double zWorld(double z_rest) const { return 1.02 * z_rest; }
};

struct BoundaryInfo {
  int loops = 0;
  std::map<int, int> loops_per_component;
};

BoundaryInfo boundaryLoops(const TriangleMesh& mesh, const std::vector<int>& component) {
  std::map<std::uint64_t, int> count;
  for (const Triangle& t : mesh.triangles) {
    for (int c = 0; c < 3; ++c) ++count[key(t[c], t[(c + 1) % 3])];
  }
  std::map<int, int> next;
  for (const Triangle& t : mesh.triangles) {
    for (int c = 0; c < 3; ++c) {
      const int a = t[c], b = t[(c + 1) % 3];
      if (count[key(a, b)] == 1) {
        EXPECT_FALSE(next.contains(a)) << "vertex " << a << " starts two boundary edges";
        next[a] = b;
      }
    }
  }
  BoundaryInfo info;
  std::set<int> seen;
  for (const auto& [start, unused] : next) {
    if (seen.contains(start)) continue;
    int v = start;
    int guard = 0;
    while (!seen.contains(v) && guard++ < 100000) {
      seen.insert(v);
      auto it = next.find(v);
      if (it == next.end()) {
        ADD_FAILURE() << "open boundary at vertex " << v;
        break;
      }
      v = it->second;
    }
    EXPECT_EQ(v, start) << "boundary walk did not close";
    ++info.loops;
    ++info.loops_per_component[component.at(start)];
  }
  return info;
}

// Every invariant an edit must keep; `boundary` receives the boundary loops.
void checkInvariants(const Tissue& t, const IncisionResult& r, int old_vertex_count, BoundaryInfo& boundary) {
  const TriangleMesh& mesh = t.mesh;
  const MassSpringModel& model = t.model;
  const int n = mesh.vertexCount();
  // Manifold, consistently oriented, indices in range, nothing degenerate.
  MeshCheckOptions open;
  open.require_closed = false;
  EXPECT_NO_THROW(validateMesh(mesh, "cut mesh", open));
  EXPECT_EQ(mesh.triangleCount(), t.triangles0);
  EXPECT_EQ(model.nodeCount(), n);
  EXPECT_EQ(model.rest_positions.cols(), n);
  EXPECT_EQ(t.state.x.cols(), n);
  EXPECT_EQ(t.state.v.cols(), n);
  EXPECT_EQ(t.state.f_ext.cols(), n);
  EXPECT_EQ(static_cast<int>(t.incision.on_cut.size()), n);
  EXPECT_TRUE((model.rest_positions - mesh.vertices).isZero(0.0));
  EXPECT_TRUE(t.state.x.allFinite());
  EXPECT_TRUE(t.state.v.allFinite());
  EXPECT_NEAR(model.totalMass(), t.mass0, 1e-12 * t.mass0);
  for (int i = 0; i < n; ++i) ASSERT_GT(model.mass[i], 0.0) << "vertex " << i;

  // Quality floor on the rest mesh, cap-apex triangles excluded.
  double total_area = 0.0;
  for (const Triangle& tri : mesh.triangles) total_area += triArea(mesh.vertices, tri);
  const double mean = total_area / mesh.triangleCount();
  EXPECT_NEAR(t.incision.rest_area, total_area, 1e-9 * total_area);
  for (int k = 0; k < mesh.triangleCount(); ++k) {
    const Triangle& tri = mesh.triangles[k];
    if (t.incision.apex[tri[0]] || t.incision.apex[tri[1]] || t.incision.apex[tri[2]]) continue;
    EXPECT_GE(triMinAngleDeg(mesh.vertices, tri), t.def.min_angle_deg - 1e-9) << "triangle " << k;
    EXPECT_GE(triArea(mesh.vertices, tri), t.def.min_area_fraction * mean * (1 - 1e-9)) << "triangle " << k;
  }

  // One spring per mesh edge with the Van Gelder share of its current triangles.
  std::map<std::uint64_t, std::vector<int>> edge_tris;
  for (int k = 0; k < mesh.triangleCount(); ++k) {
    const Triangle& tri = mesh.triangles[k];
    for (int c = 0; c < 3; ++c) edge_tris[key(tri[c], tri[(c + 1) % 3])].push_back(k);
  }
  const SpringSet& sp = model.springs;
  std::set<std::uint64_t> spring_keys;
  const double et = t.constants.membrane_stiffness;
  for (int s = 0; s < sp.size(); ++s) {
    ASSERT_TRUE(sp.i[s] >= 0 && sp.i[s] < n && sp.j[s] >= 0 && sp.j[s] < n) << "spring " << s;
    const std::uint64_t k = key(sp.i[s], sp.j[s]);
    EXPECT_TRUE(spring_keys.insert(k).second) << "two springs on one edge, spring " << s;
    auto it = edge_tris.find(k);
    ASSERT_NE(it, edge_tris.end()) << "spring " << s << " on no edge";
    double sum_area = 0.0;
    for (int tri : it->second) sum_area += triArea(mesh.vertices, mesh.triangles[tri]);
    const double len = (mesh.vertices.col(sp.i[s]) - mesh.vertices.col(sp.j[s])).norm();
    EXPECT_NEAR(sp.rest_length[s], len, 1e-12 * len) << "spring " << s;
    EXPECT_NEAR(sp.stiffness[s], et * sum_area / (len * len), 1e-9 * sp.stiffness[s]) << "spring " << s;
  }
  EXPECT_EQ(spring_keys.size(), edge_tris.size());

  // One hinge per interior edge, none on a boundary (so none across a cut).
  const BendingSet& bs = model.bending;
  std::set<std::uint64_t> hinge_keys;
  int interior = 0;
  for (const auto& [k, tris] : edge_tris) interior += tris.size() == 2;
  for (int h = 0; h < bs.size(); ++h) {
    const auto& nd = bs.nodes[h];
    for (int q = 0; q < 4; ++q) ASSERT_TRUE(nd[q] >= 0 && nd[q] < n) << "hinge " << h;
    const std::uint64_t k = key(nd[0], nd[1]);
    EXPECT_TRUE(hinge_keys.insert(k).second) << "two hinges on one edge, hinge " << h;
    auto it = edge_tris.find(k);
    ASSERT_NE(it, edge_tris.end());
    ASSERT_EQ(it->second.size(), 2u) << "hinge " << h << " on a boundary edge";
    // First triangle (e0, e1, o0), second (e1, e0, o1), as cyclic orders.
    auto isFace = [&](int tri, int p, int q, int r) {
      const Triangle& f = mesh.triangles[tri];
      for (int c = 0; c < 3; ++c) {
        if (f[c] == p && f[(c + 1) % 3] == q && f[(c + 2) % 3] == r) return true;
      }
      return false;
    };
    const int t0 = it->second[0], t1 = it->second[1];
    EXPECT_TRUE((isFace(t0, nd[0], nd[1], nd[2]) && isFace(t1, nd[1], nd[0], nd[3])) ||
                (isFace(t1, nd[0], nd[1], nd[2]) && isFace(t0, nd[1], nd[0], nd[3])))
        << "hinge " << h;
    const double rest = dihedralAngle(mesh.vertices.col(nd[0]), mesh.vertices.col(nd[1]), mesh.vertices.col(nd[2]),
                                      mesh.vertices.col(nd[3]));
    EXPECT_NEAR(bs.rest_angle[h], rest, 1e-9) << "hinge " << h;
  }
  EXPECT_EQ(static_cast<int>(hinge_keys.size()), interior);
  for (const auto& lip : r.lip_edges) {
    EXPECT_EQ(edge_tris.at(key(lip[0], lip[1])).size(), 1u) << "lip " << lip[0] << "-" << lip[1];
    EXPECT_FALSE(hinge_keys.contains(key(lip[0], lip[1])));
  }

  // Remap contract: the tables come with an edit; a call that changed nothing
  // carries none (and no component labels), so no holder of ids remaps for it.
  if (!r.changed) {
    EXPECT_TRUE(r.remap.vertex_new_of_old.empty());
    EXPECT_TRUE(r.remap.triangle_new_of_old.empty());
    EXPECT_TRUE(r.remap.changed_triangles.empty());
    EXPECT_TRUE(r.component.empty());
    EXPECT_EQ(n, old_vertex_count);
    std::vector<int> label;
    EXPECT_EQ(r.component_count, connectedComponents(n, mesh.triangles, label));
    boundary = boundaryLoops(mesh, label);
    return;
  }
  EXPECT_EQ(static_cast<int>(r.remap.vertex_new_of_old.size()), old_vertex_count);
  for (int v = 0; v < old_vertex_count; ++v) EXPECT_EQ(r.remap.vertex_new_of_old[v], v);
  EXPECT_EQ(static_cast<int>(r.remap.triangle_new_of_old.size()), t.triangles0);
  for (int tri : r.remap.changed_triangles) EXPECT_TRUE(tri >= 0 && tri < mesh.triangleCount());
  EXPECT_TRUE(std::is_sorted(r.remap.changed_triangles.begin(), r.remap.changed_triangles.end()));
  EXPECT_EQ(n, old_vertex_count + static_cast<int>(r.duplicates.size()));
  for (const auto& [copy, original] : r.duplicates) {
    EXPECT_GE(copy, old_vertex_count);
    EXPECT_LT(original, old_vertex_count);
    EXPECT_EQ(model.pinned[copy], model.pinned[original]);
    EXPECT_TRUE((t.state.x.col(copy) - t.state.x.col(original)).isZero(0.0));
  }

  std::vector<int> label;
  const int components = connectedComponents(n, mesh.triangles, label);
  EXPECT_EQ(r.component_count, components);
  EXPECT_EQ(r.component, label);
  boundary = boundaryLoops(mesh, label);
}

// A step checked against the spring-count and energy rules, beside the invariants.
struct Step {
  IncisionResult result;
  BoundaryInfo boundary;
};
Step cutAndCheck(Tissue& t, const CutSheet& s) {
  const int v0 = t.mesh.vertexCount();
  const int springs0 = t.model.springs.size(), hinges0 = t.model.bending.size();
  const double e0 = elasticEnergy(t.model, t.state.x);
  Step step;
  step.result = t.cut(s);
  const IncisionResult& r = step.result;
  EXPECT_EQ(t.model.springs.size(), springs0 + r.split_edges);
  EXPECT_EQ(t.model.bending.size(), hinges0 - r.bending_removed);
  EXPECT_EQ(r.lip_edges.size(), 2u * static_cast<std::size_t>(r.split_edges));
  EXPECT_NEAR(r.elastic_energy_before_snap, e0, 1e-12 * e0);
  EXPECT_NEAR(r.elastic_energy_after_snap - r.elastic_energy_before_snap, r.snap_energy_delta, 1e-9 * e0);
  if (e0 > 0) {
    EXPECT_LT(r.snap_energy_delta, 0.01 * e0);
  } else {
    EXPECT_NEAR(r.snap_energy_delta, 0.0, 1e-18);
  }
  EXPECT_TRUE(std::isfinite(r.min_angle_deg) || r.min_angle_deg == std::numeric_limits<double>::infinity());
  checkInvariants(t, r, v0, step.boundary);
  return step;
}

// Blade edge across the vessel (along x) at axial position z, descending from
// y_from to y_to: the sheet is the plane z = const between those heights.
CutSheet descendingAcross(double z, double half_width, double y_from, double y_to) {
  return sheet(Vec3(-half_width, y_from, z), Vec3(half_width, y_from, z), Vec3(-half_width, y_to, z),
               Vec3(half_width, y_to, z));
}

// Vertical blade edge at x (from y_top to y_bottom) sliding along z.
CutSheet slidingAlong(double x, double y_top, double y_bottom, double z_from, double z_to) {
  return sheet(Vec3(x, y_top, z_from), Vec3(x, y_bottom, z_from), Vec3(x, y_top, z_to), Vec3(x, y_bottom, z_to));
}

double cutLength(const Tissue& t, const IncisionResult& r) {
  double len = 0.0;
  for (const auto& e : r.cut_edges) len += (t.mesh.vertices.col(e[0]) - t.mesh.vertices.col(e[1])).norm();
  return len;
}

// The edge index against std::map over random inserts, overwrites and erases
// on a small key range (long probe runs, wrap-around at the table's end, the
// backward shift after erases), checked entry by entry after every operation
// batch, and through its growth from empty.
TEST(EdgeIndex, AgreesWithAMapUnderRandomInsertsAndErases) {
  EdgeIndex index;
  std::map<std::uint64_t, int> reference;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> vertex(0, 60), op(0, 9), value(0, 1 << 20);
  auto key = [&] {
    int a = vertex(rng), b = vertex(rng);
    if (a > b) std::swap(a, b);
    return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
  };
  for (int round = 0; round < 200; ++round) {
    for (int k = 0; k < 50; ++k) {
      const std::uint64_t e = key();
      if (op(rng) < 6) {
        const int v = value(rng);
        index.set(e, v);
        reference[e] = v;
      } else {
        EXPECT_EQ(index.erase(e), reference.erase(e) == 1);
      }
    }
    ASSERT_EQ(index.size(), reference.size()) << "round " << round;
    for (int a = 0; a <= 60; ++a)
      for (int b = a; b <= 60; ++b) {
        const std::uint64_t e = (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
        const auto it = reference.find(e);
        ASSERT_EQ(index.find(e), it == reference.end() ? -1 : it->second) << "edge " << a << "-" << b << ", round " << round;
        EXPECT_EQ(index.contains(e), it != reference.end());
      }
  }
  EXPECT_THROW(index.at(~std::uint64_t{0} - 1), std::out_of_range);
  EdgeIndex reserved;
  reserved.reserve(1000);
  for (int v = 0; v < 1000; ++v) reserved.set(static_cast<std::uint64_t>(v) << 32 | (v + 1), v);
  for (int v = 0; v < 1000; ++v) EXPECT_EQ(reserved.at(static_cast<std::uint64_t>(v) << 32 | (v + 1)), v);
  EXPECT_EQ(reserved.size(), 1000u);
}

TEST(Incision, SlitAcrossTheTopOfTheVessel) {
  Tissue t;
  const double z = t.zWorld(30.4 * kMm);
  const Step s = cutAndCheck(t, descendingAcross(z, 2.5 * kMm, 4.0 * kMm, 2.0 * kMm));
  const IncisionResult& r = s.result;
  ASSERT_TRUE(r.changed);
  EXPECT_EQ(r.topology_version, 1u);
  EXPECT_GE(r.snapped.size(), 3u);
  EXPECT_GE(r.cut_edges.size(), 3u);
  EXPECT_EQ(r.split_edges, static_cast<int>(r.cut_edges.size()));
  // A slit: its two tips stay single, every vertex between them is duplicated once.
  EXPECT_EQ(r.duplicates.size(), r.cut_edges.size() - 1);
  EXPECT_EQ(t.incision.tips.size(), 2u);
  EXPECT_EQ(s.boundary.loops, 1);
  EXPECT_EQ(r.component_count, 1);
  EXPECT_EQ(r.bending_removed, r.split_edges);
  // The arc of the circle above y = 2 mm is 2 r asin(x_max / r), x_max = sqrt(r^2 - 2^2). Its
  // ends fall inside triangles, which snapping leaves uncut: up to one edge (0.94 mm) per end.
  const double arc = 2.0 * 3.0 * kMm * std::asin(std::sqrt(9.0 - 4.0) / 3.0);
  EXPECT_LE(cutLength(t, r), arc);
  EXPECT_GE(cutLength(t, r), arc - 2 * 0.94 * kMm);
  // Snapped vertices lie on the sheet (z = const) in the deformed frame.
  for (int v : r.snapped) EXPECT_NEAR(t.state.x(2, v), z, 1e-12) << "vertex " << v;
  EXPECT_GE(r.min_angle_deg, t.def.min_angle_deg);
  EXPECT_GE(r.min_area_fraction, t.def.min_area_fraction);
  EXPECT_GT(r.elastic_energy_before_snap, 0.0);
}

// A floor close to the mesh's own worst angle (47 deg): some snaps need flips to
// keep it or are refused; either way every triangle still meets it afterwards.
TEST(Incision, StrictFloorIsKeptByFlipsOrRefusals) {
  Tissue t;
  t.def.min_angle_deg = 40.0;
  t.def.min_area_fraction = 0.3;
  int flips = 0, skipped = 0, snapped = 0;
  for (int k = 0; k < 4; ++k) {
    const double z = t.zWorld((12.3 + 9.1 * k) * kMm);
    const Step s = cutAndCheck(t, descendingAcross(z, 5.0 * kMm, 5.0 * kMm, -1.0 * kMm));
    flips += static_cast<int>(s.result.flips.size());
    skipped += s.result.skipped_crossings;
    snapped += static_cast<int>(s.result.snapped.size());
    for (const EdgeFlip& f : s.result.flips) {
      EXPECT_TRUE(std::binary_search(s.result.remap.changed_triangles.begin(), s.result.remap.changed_triangles.end(),
                                     f.triangles[0]));
    }
  }
  // The sheet's own triangles are never flipped, so most repairs are refusals.
  EXPECT_GT(flips + skipped, 0);
  EXPECT_GT(snapped, 0);
  RecordProperty("flips", flips);
  RecordProperty("skipped", skipped);
}

TEST(Incision, ProgressiveSlitEqualsOneLongSlit) {
  const double x = 0.2 * kMm;
  Tissue once, steps;
  const double z0 = once.zWorld(20.0 * kMm), z1 = once.zWorld(30.0 * kMm);
  const Step whole = cutAndCheck(once, slidingAlong(x, 4.0 * kMm, 2.0 * kMm, z0, z1));
  ASSERT_EQ(whole.boundary.loops, 1);
  int duplicates = 0, split = 0;
  double length = 0.0;
  BoundaryInfo last;
  for (int k = 0; k < 20; ++k) {
    const double za = z0 + (z1 - z0) * k / 20.0, zb = z0 + (z1 - z0) * (k + 1) / 20.0;
    const Step s = cutAndCheck(steps, slidingAlong(x, 4.0 * kMm, 2.0 * kMm, za, zb));
    duplicates += static_cast<int>(s.result.duplicates.size());
    split += s.result.split_edges;
    length += cutLength(steps, s.result);
    if (steps.mesh.vertexCount() > 1142) {
      EXPECT_EQ(s.boundary.loops, 1) << "step " << k;
    }
    last = s.boundary;
  }
  EXPECT_EQ(last.loops, 1);
  EXPECT_EQ(steps.incision.tips.size(), 2u);
  const double whole_length = cutLength(once, whole.result);
  EXPECT_NEAR(whole_length, 10.2 * kMm, 1.5 * kMm);
  EXPECT_NEAR(length, whole_length, 0.2 * whole_length);
  EXPECT_NEAR(split, whole.result.split_edges, 0.25 * whole.result.split_edges + 1);
  EXPECT_NEAR(duplicates, static_cast<int>(whole.result.duplicates.size()),
              0.25 * static_cast<double>(whole.result.duplicates.size()) + 1);
}

TEST(Incision, CompleteTransectionSeparatesTheVessel) {
  Tissue t;
  const Step s = cutAndCheck(t, descendingAcross(t.zWorld(30.4 * kMm), 5.0 * kMm, 5.0 * kMm, -5.0 * kMm));
  const IncisionResult& r = s.result;
  EXPECT_EQ(r.component_count, 2);
  EXPECT_EQ(s.boundary.loops, 2);
  ASSERT_EQ(s.boundary.loops_per_component.size(), 2u);
  for (const auto& [component, loops] : s.boundary.loops_per_component) EXPECT_EQ(loops, 1);
  // A closed cut: every vertex on it is duplicated, no tip is left.
  EXPECT_EQ(r.duplicates.size(), r.cut_edges.size());
  EXPECT_TRUE(t.incision.tips.empty());
  // The two pieces: vertices below and above the cut plane (rest z = 30.4 mm).
  int below = 0;
  for (int v = 0; v < t.mesh.vertexCount(); ++v) below += r.component[v] == r.component[0];
  EXPECT_GT(below, 500);
  EXPECT_LT(below, t.mesh.vertexCount() - 500);
  const double circumference = 2.0 * std::numbers::pi * 3.0 * kMm;
  EXPECT_NEAR(cutLength(t, r), circumference, 0.15 * circumference);
}

TEST(Incision, ProgressiveTransectionSeparatesTheVessel) {
  Tissue t;
  const double z = t.zWorld(30.4 * kMm);
  Step s;
  for (int k = 0; k < 20; ++k) {
    const double ya = (5.0 - 0.5 * k) * kMm, yb = (5.0 - 0.5 * (k + 1)) * kMm;
    s = cutAndCheck(t, descendingAcross(z, 5.0 * kMm, ya, yb));
    // One slit growing both ways until its tips meet at the bottom (y = -3 mm).
    if (s.result.component_count == 1) {
      EXPECT_LE(s.boundary.loops, 1) << "step " << k;
    } else {
      EXPECT_GE(k, 15);
    }
  }
  EXPECT_EQ(s.result.component_count, 2);
  EXPECT_EQ(s.boundary.loops, 2);
  for (const auto& [component, loops] : s.boundary.loops_per_component) EXPECT_EQ(loops, 1);
}

TEST(Incision, PathThatLeavesAndReentersMakesTwoSlits) {
  Tissue t;
  // Descending from y = 1 mm to -1 mm across the whole width: the sheet meets the
  // wall on the left and on the right, not in between.
  const Step s = cutAndCheck(t, descendingAcross(t.zWorld(30.4 * kMm), 5.0 * kMm, 1.0 * kMm, -1.0 * kMm));
  EXPECT_EQ(s.boundary.loops, 2);
  EXPECT_EQ(s.result.component_count, 1);
  EXPECT_EQ(t.incision.tips.size(), 4u);
}

TEST(Incision, CutThroughACap) {
  Tissue t({}, true, true);
  // Vertical edge through the whole vessel sliding in over the z = 0 cap.
  const Step s = cutAndCheck(t, slidingAlong(0.2 * kMm, 4.0 * kMm, -4.0 * kMm, -2.0 * kMm, 5.0 * kMm));
  EXPECT_TRUE(s.result.changed);
  EXPECT_EQ(s.result.component_count, 1);
  EXPECT_GE(s.boundary.loops, 1);
  // Pinned cap vertices never move.
  const TriangleMesh fresh = makeVessel();
  for (int v = 0; v < fresh.vertexCount(); ++v) {
    if (t.model.pinned[v]) {
      EXPECT_TRUE((t.mesh.vertices.col(v) - fresh.vertices.col(v)).isZero(0.0)) << v;
    }
  }
}

TEST(Incision, CutThroughVerticesExactlyOnTheSheet) {
  Tissue t({}, false);
  // z = 30 mm is ring 28 and x = 0 holds a vertex of every even ring: crossings at s = 0.
  const Step across = cutAndCheck(t, descendingAcross(30.0 * kMm, 2.0 * kMm, 4.0 * kMm, 2.5 * kMm));
  EXPECT_EQ(across.boundary.loops, 1);
  EXPECT_TRUE(across.result.snapped.empty());  // every path vertex was already on the sheet
  const Step along = cutAndCheck(t, slidingAlong(0.0, 4.0 * kMm, 2.0 * kMm, 10.0 * kMm, 15.0 * kMm));
  EXPECT_EQ(along.boundary.loops, 2);
}

TEST(Incision, RepeatedSheetAlongTheCutIsANoOp) {
  Tissue t;
  const CutSheet s = slidingAlong(0.2 * kMm, 4.0 * kMm, 2.0 * kMm, t.zWorld(20 * kMm), t.zWorld(26 * kMm));
  const Step first = cutAndCheck(t, s);
  ASSERT_EQ(first.boundary.loops, 1);
  const int vertices = t.mesh.vertexCount();
  const std::uint64_t version = t.incision.topology_version;
  const Step again = cutAndCheck(t, s);
  EXPECT_TRUE(again.result.duplicates.empty());
  EXPECT_TRUE(again.result.snapped.empty());
  EXPECT_EQ(again.result.split_edges, 0);
  EXPECT_EQ(t.mesh.vertexCount(), vertices);
  EXPECT_EQ(t.incision.topology_version, version);
  EXPECT_EQ(again.boundary.loops, 1);
}

TEST(Incision, ZeroLengthAndMissingSheetsAreNoOps) {
  Tissue t;
  const TriangleMesh before = t.mesh;
  const Vec3 p(0.0, 3.0 * kMm, 30.0 * kMm);
  // Zero-length edge, and an edge that does not move.
  for (const CutSheet& s : {sheet(p, p, p, p), sheet(p, p + Vec3(0, 0, 1e-3), p, p + Vec3(0, 0, 1e-3)),
                            slidingAlong(0.2 * kMm, 20 * kMm, 10 * kMm, 0.0, 10 * kMm)}) {
    const Step r = cutAndCheck(t, s);
    EXPECT_FALSE(r.result.changed);
    EXPECT_EQ(r.result.topology_version, 0u);
  }
  EXPECT_TRUE((t.mesh.vertices - before.vertices).isZero(0.0));
  EXPECT_EQ(t.mesh.triangles, before.triangles);
}

// Several sheets in one edit cut as the one sheet they tile: the descending
// cut across the top as two overlapping halves gives the same snaps, cut edges,
// duplicates and mesh (a mesh edge crossing both halves counts once). No sheet is a
// no-op, and a bad sheet among several is named by its index.
TEST(Incision, SeveralSheetsCutAsTheOneTheyTile) {
  Tissue one, two;
  const CutSheet whole = descendingAcross(30.4 * kMm, 2.0 * kMm, 4.0 * kMm, 2.5 * kMm);
  const CutSheet left = sheet(whole.start.p_WA, Vec3(0.3 * kMm, 4.0 * kMm, 30.4 * kMm), whole.end.p_WA,
                              Vec3(0.3 * kMm, 2.5 * kMm, 30.4 * kMm));
  const CutSheet right = sheet(Vec3(-0.3 * kMm, 4.0 * kMm, 30.4 * kMm), whole.start.p_WB,
                               Vec3(-0.3 * kMm, 2.5 * kMm, 30.4 * kMm), whole.end.p_WB);
  const IncisionResult a = one.cut(whole);
  const std::vector<CutSheet> halves = {left, right};
  const IncisionResult b = applyIncision(halves, two.constants, two.def, two.mesh, two.model, two.state, two.incision);
  ASSERT_TRUE(a.changed);
  ASSERT_GE(a.snapped.size(), 2u);
  std::vector<int> sa = a.snapped, sb = b.snapped;
  std::sort(sa.begin(), sa.end());
  std::sort(sb.begin(), sb.end());
  EXPECT_EQ(sa, sb);
  EXPECT_EQ(a.cut_edges, b.cut_edges);
  EXPECT_EQ(a.duplicates, b.duplicates);
  EXPECT_EQ(one.mesh.triangles, two.mesh.triangles);
  ASSERT_EQ(one.state.x.cols(), two.state.x.cols());
  EXPECT_TRUE((one.state.x - two.state.x).isZero(1e-15));
  EXPECT_TRUE((one.mesh.vertices - two.mesh.vertices).isZero(1e-15));

  Tissue t;
  const IncisionResult none = applyIncision(std::span<const CutSheet>(), t.constants, t.def, t.mesh, t.model, t.state,
                                            t.incision);
  EXPECT_FALSE(none.changed);
  std::vector<CutSheet> bad = halves;
  bad[1].end.p_WB.x() = std::numeric_limits<double>::quiet_NaN();
  try {
    applyIncision(bad, t.constants, t.def, t.mesh, t.model, t.state, t.incision);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "CutSheet[1]::end.p_WB");
  }
}

TEST(Incision, BadInputNamesTheField) {
  Tissue t;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CutSheet s = descendingAcross(30.4 * kMm, 2.0 * kMm, 4.0 * kMm, 2.5 * kMm);
  s.end.p_WB.y() = nan;
  try {
    t.cut(s);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "CutSheet::end.p_WB");
  }
  s = descendingAcross(30.4 * kMm, 2.0 * kMm, 4.0 * kMm, 2.5 * kMm);
  t.state.x(1, 17) = nan;
  try {
    t.cut(s);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "MassSpringState::x");
  }
  t.state.x(1, 17) = t.mesh.vertices(1, 17);
  t.state.v(0, 3) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(t.cut(s), InputError);
  t.state.v(0, 3) = 0.0;
  // A state made for another mesh.
  IncisionState other = makeIncisionState(makeVessel({3e-3, 60e-3, 30, 20}), buildSurfaceModel(makeVessel({3e-3, 60e-3, 30, 20}), t.material, {}, Vec3::Zero()));
  try {
    applyIncision(s, t.constants, t.def, t.mesh, t.model, t.state, other);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "IncisionState");
  }
  SpringConstants bad = t.constants;
  bad.membrane_stiffness = -1.0;
  EXPECT_THROW(applyIncision(s, bad, t.def, t.mesh, t.model, t.state, t.incision), InputError);
  IncisionDef bad_def;
  bad_def.min_angle_deg = 70.0;
  try {
    validate(bad_def);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "IncisionDef::min_angle_deg");
  }
  // Nothing was modified by the refused calls.
  EXPECT_EQ(t.mesh.vertexCount(), 1142);
  EXPECT_EQ(t.incision.topology_version, 0u);
  EXPECT_TRUE(t.cut(s).changed);
}

// Random vessels, deformations and sheets: every invariant after every edit.
TEST(Incision, RandomSheetsKeepEveryInvariant) {
  std::mt19937_64 rng(20240611);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * (static_cast<double>(rng() >> 11) * 0x1.0p-53); };
  int edits = 0, changed = 0;
  for (int vessel = 0; vessel < 8; ++vessel) {
    VesselDef vd;
    vd.radius = uniform(2.0, 4.0) * kMm;
    vd.length = uniform(30.0, 60.0) * kMm;
    vd.rings = static_cast<int>(vd.length / (uniform(0.9, 1.3) * 2 * std::numbers::pi * vd.radius / 20)) | 1;
    vd.around = 20;
    Tissue t(vd, true, vessel % 2 == 0);
    for (int k = 0; k < 6; ++k) {
      // An edge of 1-10 mm somewhere around the vessel, moved 0.2-6 mm in a random direction.
      const Vec3 c(uniform(-1.5, 1.5) * vd.radius, uniform(-1.5, 1.5) * vd.radius, uniform(-0.1, 1.1) * vd.length);
      const Vec3 dir = Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)).normalized();
      const Vec3 move = Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)).normalized() * uniform(0.2, 6.0) * kMm;
      const double half = uniform(0.5, 5.0) * kMm;
      const Vec3 a0 = c - half * dir, b0 = c + half * dir;
      // Half of the sheets twist a little (the blade turns during the step).
      const Vec3 twist = (k % 2) ? Vec3(Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)) * 0.3 * kMm) : Vec3(Vec3::Zero());
      const Step s = cutAndCheck(t, sheet(a0, b0, a0 + move - twist, b0 + move + twist));
      ++edits;
      changed += s.result.changed;
      if (::testing::Test::HasFailure()) {
        ADD_FAILURE() << "vessel " << vessel << " cut " << k;
        return;
      }
    }
  }
  EXPECT_EQ(edits, 48);
  EXPECT_GT(changed, 12);
}

}  // namespace
}  // namespace sutura::tissue
