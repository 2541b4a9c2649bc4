// The cutter's phase machine driven directly (tissue::Cutter, no World): a
// fracture made from a synthetic press, then the friction phase's exit rule.
#include <sutura/tissue/cutting.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/surface_tension.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace sutura::tissue {
namespace {

constexpr double kMm = 1e-3;

// A 20 mm vessel (r 3 mm, along z, ends pinned) and a blade across its top at
// z = 10.25 mm, edge along x, 0.1 mm below the top of the wall, spine +y.
struct Bench {
  TriangleMesh mesh = makeVessel({3.0 * kMm, 20.0 * kMm, 19, 20});
  MaterialDef material;
  MaterialMapping mapping;
  MassSpringModel model;
  MassSpringState state;
  BladeInput blade;

  Bench() {
    std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
    for (int v = 0; v < mesh.vertexCount(); ++v)
      pinned[v] = mesh.vertices(2, v) < 1e-9 || mesh.vertices(2, v) > 20.0 * kMm - 1e-9;
    model = buildSurfaceModel(mesh, material, pinned, Vec3::Zero(), &mapping);
    state = makeState(model);
    const double y = 2.9 * kMm, z = 10.25 * kMm;
    blade.edge.start = {Vec3(-8 * kMm, y, z), Vec3(8 * kMm, y, z)};
    blade.edge.end = blade.edge.start;
    blade.edge.normal_W = Vec3::UnitZ();
    blade.spine_W = Vec3::UnitY();
    blade.half_thickness = 0.2 * kMm;
    blade.blade.X_WB.p_WT = Vec3(0.0, y + 2.5 * kMm, z);
    blade.blade.half_extents = Vec3(10 * kMm, 2.5 * kMm, blade.half_thickness);
  }

  // The edge pressing the top of the wall: a contact on each triangle of the
  // top strip the blade plane crosses, 0.4 mm deep.
  std::vector<collision::Contact> press() const {
    std::vector<collision::Contact> out;
    const double z = blade.edge.end.p_WA.z();
    for (int t = 0; t < mesh.triangleCount(); ++t) {
      const Triangle& tri = mesh.triangles[t];
      double lo = 1.0, hi = -1.0, top = 1.0;
      for (int v : tri) {
        lo = std::min(lo, mesh.vertices(2, v));
        hi = std::max(hi, mesh.vertices(2, v));
        top = std::min(top, mesh.vertices(1, v));
      }
      if (!(lo < z && z < hi) || top < 2.8 * kMm) continue;
      collision::Contact c;
      c.triangle = t;
      c.barycentric = Vec3::Constant(1.0 / 3.0);
      c.point_W = (mesh.vertices.col(tri[0]) + mesh.vertices.col(tri[1]) + mesh.vertices.col(tri[2])) / 3.0;
      c.normal_W = Vec3::UnitY();
      c.depth = 0.4 * kMm;
      out.push_back(c);
    }
    return out;
  }
};

std::vector<int> nodesOf(const TriangleMesh& mesh, const std::vector<collision::Contact>& contacts) {
  std::vector<int> nodes;
  for (const collision::Contact& c : contacts)
    for (int v : mesh.triangles[c.triangle]) nodes.push_back(v);
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  return nodes;
}

// Every lip vertex moved to `distance` from the blade's mid-plane, on the side
// of its triangles (the side the cutter gives its side contact).
void placeLips(const Cutter& cutter, const TriangleMesh& mesh, const BladeInput& blade, double distance, Points3& x) {
  const double z = blade.edge.end.p_WA.z();
  const std::vector<std::uint8_t>& on_cut = cutter.incision().on_cut;
  std::vector<double> side(on_cut.size(), 0.0);
  for (int v = 0; v < static_cast<int>(on_cut.size()); ++v) {
    if (!on_cut[v]) continue;
    double centroid = 0.0;
    int count = 0;
    for (int t : cutter.incision().vertex_triangles[v])
      for (int u : mesh.triangles[t]) centroid += x(2, u), ++count;
    side[v] = centroid / count >= z ? 1.0 : -1.0;
  }
  for (int v = 0; v < static_cast<int>(on_cut.size()); ++v)
    if (on_cut[v]) x(2, v) = z + side[v] * distance;
}

// The press of Bench::press with its nodes 20 um down, so the springs leaving
// them carry a tension T, and K = T / 2: the cutter's first afterSolve
// fractures the wall and enters the friction phase.
struct Fractured {
  Cutter cutter;
  CutStep fracture;
  std::vector<Event> events;
};
Fractured fracture(Bench& b) {
  const std::vector<collision::Contact> contacts = b.press();
  EXPECT_GE(contacts.size(), 2u);
  const std::vector<int> pushed = nodesOf(b.mesh, contacts);
  for (int v : pushed) b.state.x(1, v) -= 20e-6;
  const double T = surfaceTension(b.model, b.state.x, b.state.v, pushed).magnitude;
  EXPECT_GT(T, 0.0);
  CuttingDef def;
  def.fracture_threshold = 0.5 * T;
  Fractured f{Cutter(b.mesh, b.model, springConstants(b.material, b.mapping), def), {}, {}};
  EXPECT_TRUE(f.cutter.ownedTriangles(b.mesh.triangles).empty());  // nothing owned before the fracture
  f.fracture = f.cutter.afterSolve(b.blade, contacts, 0.001, b.mesh, b.model, b.state, f.events);
  return f;
}

TEST(Cutter, ALipBesideTheBladeKeepsItInItsCutAGapDoesNot) {
  Bench b;
  Fractured f = fracture(b);
  Cutter& cutter = f.cutter;
  std::vector<Event>& events = f.events;
  ASSERT_EQ(cutter.phase(), CutPhase::kFriction);
  ASSERT_TRUE(f.fracture.edit.has_value());
  ASSERT_GT(f.fracture.edit->duplicates.size(), 0u);

  // Lips 1.5 half thicknesses off the mid-plane: clear of the faces (no side
  // contact pushes), but beside the blade: still in its cut.
  std::vector<ContactSpring> springs;
  placeLips(cutter, b.mesh, b.blade, 1.5 * b.blade.half_thickness, b.state.x);
  EXPECT_EQ(cutter.sideContacts(b.blade, b.mesh.triangles, b.state.x, 3000.0, springs), 0);
  EXPECT_TRUE(springs.empty());
  cutter.afterSolve(b.blade, {}, 0.002, b.mesh, b.model, b.state, events);
  EXPECT_EQ(cutter.phase(), CutPhase::kFriction);

  // Three half thicknesses off: the lips have left the blade, and it exits.
  placeLips(cutter, b.mesh, b.blade, 3.0 * b.blade.half_thickness, b.state.x);
  EXPECT_EQ(cutter.sideContacts(b.blade, b.mesh.triangles, b.state.x, 3000.0, springs), 0);
  cutter.afterSolve(b.blade, {}, 0.003, b.mesh, b.model, b.state, events);
  EXPECT_EQ(cutter.phase(), CutPhase::kExited);
  int exits = 0;
  for (const Event& e : events) exits += e.kind == EventKind::kExit;
  EXPECT_EQ(exits, 1);
}

// A lip pressed onto a face is a side contact: the blade stays in its cut.
TEST(Cutter, ALipOnAFaceIsASideContact) {
  Bench b;
  Fractured f = fracture(b);
  Cutter& cutter = f.cutter;
  std::vector<Event>& events = f.events;
  ASSERT_EQ(cutter.phase(), CutPhase::kFriction);
  placeLips(cutter, b.mesh, b.blade, 0.5 * b.blade.half_thickness, b.state.x);
  std::vector<ContactSpring> springs;
  const int touching = cutter.sideContacts(b.blade, b.mesh.triangles, b.state.x, 3000.0, springs);
  EXPECT_GT(touching, 0);
  ASSERT_EQ(static_cast<int>(springs.size()), touching);
  for (const ContactSpring& s : springs) {
    // Half a half thickness into the face: the gap is the other half.
    EXPECT_NEAR(s.gap(b.state.x), 0.5 * b.blade.half_thickness, 1e-12);
    EXPECT_NEAR(std::abs(s.normal_W.z()), 1.0, 1e-15);
  }
  cutter.afterSolve(b.blade, {}, 0.002, b.mesh, b.model, b.state, events);
  EXPECT_EQ(cutter.phase(), CutPhase::kFriction);
}

// The triangles whose blade contacts the friction phase drops whatever their
// normal: every triangle on a lip, and those around a crack tip; none before
// the fracture. Every contact prepareContacts keeps lies outside them.
TEST(Cutter, OwnedTrianglesAreTheLipsAndTheTipsFans) {
  Bench b;
  Fractured f = fracture(b);
  Cutter& cutter = f.cutter;
  ASSERT_EQ(cutter.phase(), CutPhase::kFriction);
  const std::vector<std::uint8_t> owned = cutter.ownedTriangles(b.mesh.triangles);
  ASSERT_EQ(owned.size(), b.mesh.triangles.size());
  const IncisionState& inc = cutter.incision();
  std::vector<std::uint8_t> near(inc.on_cut.size(), 0);
  for (int tip : inc.tips) {
    near[tip] = 1;
    for (int t : inc.vertex_triangles[tip])
      for (int v : b.mesh.triangles[t]) near[v] = 1;
  }
  int lips = 0, count = 0;
  for (std::size_t t = 0; t < owned.size(); ++t) {
    const Triangle& tri = b.mesh.triangles[t];
    const bool lip = inc.on_cut[tri[0]] || inc.on_cut[tri[1]] || inc.on_cut[tri[2]];
    const bool tip = near[tri[0]] || near[tri[1]] || near[tri[2]];
    EXPECT_EQ(owned[t] != 0, lip || tip) << "triangle " << t;
    lips += lip;
    count += owned[t] != 0;
  }
  EXPECT_GT(lips, 0);
  EXPECT_LT(count, static_cast<int>(owned.size()) / 10);  // the cut's neighbourhood, not the wall
  // Contacts on every triangle: the kept ones are all outside the mask.
  std::vector<collision::Contact> all;
  for (int t = 0; t < b.mesh.triangleCount(); ++t) {
    collision::Contact c;
    c.triangle = t;
    c.normal_W = Vec3::UnitY();  // off the blade normal: not a face contact
    c.depth = 1e-5;
    all.push_back(c);
  }
  cutter.prepareContacts(b.blade, b.mesh.triangles, all);
  EXPECT_EQ(static_cast<int>(all.size()), b.mesh.triangleCount() - count);
  for (const collision::Contact& c : all) EXPECT_EQ(owned[c.triangle], 0) << "triangle " << c.triangle;
}

}  // namespace
}  // namespace sutura::tissue
