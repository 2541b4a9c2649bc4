// The collision pipeline against brute force: the same contacts (triangles,
// barycentrics, points, normals, depths, sides) as findContacts over the whole mesh,
// on the vessel, for spheres, capsules and boxes at known radial distances from
// outside and from the lumen, on a deforming mesh, and after cuts applied as remap
// tables; and bad input.
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/mesh_contact.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <vector>

namespace sutura::collision {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kLength = 1e-12;  // m; the pipeline runs the same kernels, so errors are 0 in practice
constexpr double kR = 3e-3;

std::vector<Contact> bruteForce(const Shape& shape, int feature, const Points3& p, const std::vector<Triangle>& tris,
                                double margin) {
  return std::visit([&](const auto& s) { return findContacts(s, p, tris, {feature, margin}); }, shape);
}

// The pipeline's contacts for tool k, in order.
std::vector<Contact> ofTool(const std::vector<Contact>& cs, int feature) {
  std::vector<Contact> out;
  for (const Contact& c : cs)
    if (c.tool_feature == feature) out.push_back(c);
  return out;
}

void expectSame(const std::vector<Contact>& got, const std::vector<Contact>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].triangle, want[i].triangle) << what;
    EXPECT_EQ(got[i].tool_feature, want[i].tool_feature) << what;
    EXPECT_NEAR(got[i].depth, want[i].depth, kLength) << what;
    EXPECT_LE((got[i].point_W - want[i].point_W).norm(), kLength) << what;
    EXPECT_LE((got[i].point_shape_W - want[i].point_shape_W).norm(), kLength) << what;
    EXPECT_LE((got[i].barycentric - want[i].barycentric).norm(), 1e-12) << what;
    EXPECT_LE((got[i].normal_W - want[i].normal_W).norm(), 1e-10) << what;
    EXPECT_EQ(got[i].region, want[i].region) << what;
    EXPECT_EQ(got[i].side, want[i].side) << what;
  }
}

// Every tool's contacts equal brute force; ids are positions in the output.
void expectPipelineEqualsBruteForce(const CollisionOutput& out, const std::vector<ToolShape>& tools,
                                    const Points3& p, const std::vector<Triangle>& tris, double margin,
                                    const std::string& what) {
  std::size_t total = 0;
  for (const ToolShape& t : tools) {
    const std::vector<Contact> want = bruteForce(t.shape_W, t.tool_feature, p, tris, margin);
    expectSame(ofTool(out.contacts, t.tool_feature), want, what + " feature " + std::to_string(t.tool_feature));
    total += want.size();
  }
  ASSERT_EQ(out.contacts.size(), total) << what;
  for (std::size_t i = 0; i < out.contacts.size(); ++i) EXPECT_EQ(out.contacts[i].id, static_cast<int>(i));
}

ToolShape still(int feature, const Shape& s) { return linearSweep(feature, s, s); }

Box blade(const Vec3& centre, const Vec3& long_axis, const Vec3& normal) {
  Box b;
  Mat3 R;
  R.col(0) = long_axis.normalized();
  R.col(2) = normal.normalized();
  R.col(1) = R.col(2).cross(R.col(0));
  b.X_WB.R_WT = Eigen::Quaterniond(R).normalized();
  b.X_WB.p_WT = centre;
  b.half_extents = Vec3(5e-3, 1.5e-3, 0.15e-3);
  return b;
}

// The faceted wall lies between the inscribed and circumscribed cylinders: the
// rings have 20 points, so the facets sit down to R cos(pi / 20) from the axis.
const double kSagitta = kR * (1 - std::cos(kPi / 20));

// Shapes at known radial distances, outside (front) and in the lumen (back), at
// several angles and heights; the pipeline equals brute force, and the deepest
// contact's gap is the intended one up to the faceting.
TEST(CollisionWorld, ContactsEqualBruteForceAtKnownRadialDistances) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.3e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  int checked = 0;
  for (const bool inside : {false, true}) {
    for (double phi : {0.0, 0.41, 1.9, 4.0}) {
      for (double z : {7e-3, 30.2e-3, 52e-3}) {
        for (double gap : {0.2e-3, 0.0, -0.1e-3}) {
          const Vec3 radial(std::cos(phi), std::sin(phi), 0);
          const Vec3 tangent(-std::sin(phi), std::cos(phi), 0);
          const double r = 0.4e-3;
          // Centre at the wall's mean radius -/+ (gap + r): in the lumen the shape sits
          // inside, touching the wall from the back.
          const double rho = inside ? kR - gap - r : kR + gap + r;
          const Vec3 c = rho * radial + Vec3(0, 0, z);
          std::vector<ToolShape> tools;
          tools.push_back(still(0, Sphere{c, r}));
          tools.push_back(still(1, Capsule{c - Vec3(0, 0, 1.5e-3), c + Vec3(0, 0, 1.5e-3), r}));
          tools.push_back(still(2, Capsule{c - 1e-3 * tangent, c + 1e-3 * tangent, r}));
          // A blade with its flat face toward the wall, a box of half thickness 0.15 mm.
          const double bh = 0.15e-3;
          const double brho = inside ? kR - gap - bh : kR + gap + bh;
          tools.push_back(still(3, blade(brho * radial + Vec3(0, 0, z), Vec3(0, 0, 1), radial)));
          CollisionOutput out;
          world.step(mesh.vertices, tools, out);
          const std::string what = (inside ? "inside" : "outside") + std::string(" phi ") + std::to_string(phi) +
                                   " z " + std::to_string(z) + " gap " + std::to_string(gap);
          expectPipelineEqualsBruteForce(out, tools, mesh.vertices, mesh.triangles, def.margin, what);
          // A straight capsule across the lumen comes nearer the wall at its ends
          // (a chord), so the tangential capsule's gap is only checked outside.
          for (int f : {0, 1, 2}) {
            if (inside && f == 2) continue;
            const std::vector<Contact> cs = ofTool(out.contacts, f);
            ASSERT_FALSE(cs.empty()) << what;
            const Contact& d = *std::max_element(cs.begin(), cs.end(),
                                                 [](const Contact& a, const Contact& b) { return a.depth < b.depth; });
            // Outside, the facets are nearer the axis than R, so the gap is larger by up
            // to the sagitta; inside, the shape is nearer the facet by up to the sagitta.
            const double g = -d.depth;
            EXPECT_GE(g, (inside ? gap - kSagitta : gap) - kLength) << what;
            EXPECT_LE(g, (inside ? gap : gap + kSagitta) + kLength) << what;
            EXPECT_EQ(d.side, inside ? Side::kBack : Side::kFront) << what;
          }
          ++checked;
        }
      }
    }
  }
  EXPECT_EQ(checked, 72);
}

// A shape's skipped triangles: exactly brute force's contacts less those, for that
// shape only; another shape over the same triangles still meets them. A mask of
// the wrong size is refused, naming the field.
TEST(CollisionWorld, SkippedTrianglesAreLeftOutForThatShapeOnly) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.3e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  const Vec3 radial(0, 1, 0);
  const double bh = 0.15e-3;
  const Box b = blade((kR - 0.05e-3 + bh) * radial + Vec3(0, 0, 30.2e-3), Vec3(0, 0, 1), radial);
  const std::vector<Contact> all = bruteForce(b, 0, mesh.vertices, mesh.triangles, def.margin);
  ASSERT_GE(all.size(), 8u);
  // Every other contact triangle skipped.
  std::vector<std::uint8_t> skip(mesh.triangles.size(), 0);
  std::vector<Contact> kept;
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (i % 2 == 0) {
      skip[all[i].triangle] = 1;
    } else {
      kept.push_back(all[i]);
      kept.back().tool_feature = 0;
    }
  }
  std::vector<ToolShape> tools = {still(0, b), still(1, b)};
  tools[0].skip_triangles = skip;
  CollisionOutput out;
  world.step(mesh.vertices, tools, out);
  expectSame(ofTool(out.contacts, 0), kept, "skipping shape");
  expectSame(ofTool(out.contacts, 1), bruteForce(b, 1, mesh.vertices, mesh.triangles, def.margin), "other shape");
  for (const Contact& c : ofTool(out.contacts, 0)) EXPECT_EQ(skip[c.triangle], 0);

  std::vector<std::uint8_t> short_mask(mesh.triangles.size() - 1, 0);
  tools[0].skip_triangles = short_mask;
  try {
    world.step(mesh.vertices, tools, out);
    ADD_FAILURE() << "a short mask was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "ToolShape[0].skip_triangles");
  }
}

// A deforming wall (breathing plus noise) and moving tools over many steps: the
// patch boxes and FCL trees are refit and the results stay equal to brute force.
TEST(CollisionWorld, DeformingMeshStaysEqualToBruteForce) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, 15e-6);
  Points3 p = mesh.vertices;
  int contacts = 0;
  for (int step = 0; step < 60; ++step) {
    const double breathe = 0.15e-3 * std::sin(0.3 * step);
    for (int v = 0; v < p.cols(); ++v) {
      const Vec3 x0 = mesh.vertices.col(v);
      Vec3 radial(x0.x(), x0.y(), 0);
      if (radial.norm() > 1e-9) radial.normalize();
      p.col(v) = x0 + breathe * radial + Vec3(noise(rng), noise(rng), noise(rng));
    }
    const double z = 20e-3 + 0.2e-3 * step;
    const Vec3 c(kR + 0.3e-3, 0, z);
    std::vector<ToolShape> tools = {
        linearSweep(0, Shape{Capsule{c, c + Vec3(0, 0, 2e-3), 0.2e-3}},
                    Shape{Capsule{c + Vec3(0, 0, 0.2e-3), c + Vec3(0, 0, 2.2e-3), 0.2e-3}}),
        still(1, Sphere{Vec3(0, kR - 0.35e-3, 60e-3 - z), 0.3e-3}),
        still(2, blade(Vec3(-kR - 0.1e-3, 0, z), Vec3(0, 0, 1), Vec3(-1, 0, 0)))};
    CollisionOutput out;
    world.step(p, tools, out);
    // The shapes are at the end pose of the step, which is what brute force sees.
    expectPipelineEqualsBruteForce(out, tools, p, mesh.triangles, def.margin, "step " + std::to_string(step));
    contacts += static_cast<int>(out.contacts.size());
    EXPECT_EQ(out.profile.contacts, static_cast<int>(out.contacts.size()));
    EXPECT_LE(out.profile.kernel_calls, out.profile.cull_candidates);
    EXPECT_LE(out.profile.cull_candidates, out.profile.pair_triangles);
  }
  EXPECT_GT(contacts, 500);
  // The breathing (0.15 mm) drifts past the 0.5 mm slack bound now and then, so the
  // rebase path (every patch's reference box recomputed) is exercised too.
  EXPECT_GT(world.rebases(), 0);
  EXPECT_LT(world.rebases(), 60);
}

// Patches partition the triangles and respect the size bound.
TEST(CollisionWorld, PatchesPartitionTheMesh) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  for (int size : {32, 48, 64}) {
    CollisionWorldDef def;
    def.triangles_per_patch = size;
    CollisionWorld world(mesh.vertices, mesh.triangles, def);
    std::vector<int> seen(mesh.triangles.size(), 0);
    for (int p = 0; p < world.patchCount(); ++p) {
      const std::vector<int>& ts = world.patchTriangles(p);
      EXPECT_LE(static_cast<int>(ts.size()), size);
      EXPECT_GE(static_cast<int>(ts.size()), size / 2 - 1);
      EXPECT_TRUE(std::is_sorted(ts.begin(), ts.end()));
      for (int t : ts) {
        ++seen[t];
        EXPECT_EQ(world.patchOf(t), p);
      }
    }
    for (int s : seen) EXPECT_EQ(s, 1);
  }
}

// Same inputs, same outputs, bit for bit.
TEST(CollisionWorld, Deterministic) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld a(mesh.vertices, mesh.triangles, def), b(mesh.vertices, mesh.triangles, def);
  const std::vector<ToolShape> tools = {still(0, Capsule{Vec3(kR, 0, 10e-3), Vec3(kR, 0, 14e-3), 0.2e-3}),
                                        still(1, blade(Vec3(0, kR, 30e-3), Vec3(0, 0, 1), Vec3(0, 1, 0)))};
  CollisionOutput oa, ob;
  a.step(mesh.vertices, tools, oa);
  b.step(mesh.vertices, tools, ob);
  ASSERT_EQ(oa.contacts.size(), ob.contacts.size());
  ASSERT_GT(oa.contacts.size(), 0u);
  for (std::size_t i = 0; i < oa.contacts.size(); ++i) {
    EXPECT_EQ(oa.contacts[i].triangle, ob.contacts[i].triangle);
    EXPECT_EQ(oa.contacts[i].depth, ob.contacts[i].depth);
    EXPECT_EQ(oa.contacts[i].point_W, ob.contacts[i].point_W);
    EXPECT_EQ(oa.contacts[i].normal_W, ob.contacts[i].normal_W);
  }
  EXPECT_EQ(oa.pairs, ob.pairs);
}

// ------------------------------------------------------------ cuts

// A synthetic cut near (R, 0, z0): triangles whose centroid is within `radius` of the
// point are affected. One is removed, one is split into three about its centroid (a
// new vertex), and the vertex nearest the point is duplicated (the copy pushed 50 um
// outward), with the affected triangles on one side (centroid y > 0) moved onto the
// copy. Removing a triangle renumbers all later triangles, and the vertex ids are
// reversed, so unaffected patches see real renumbering.
struct Cut {
  Points3 p_WV;
  std::vector<Triangle> triangles;
  TopologyRemap remap;
  std::set<int> touched_old;  // old triangles removed or changed
};

Cut makeCut(const Points3& p, const std::vector<Triangle>& tris, const Vec3& at, double radius, bool reverse_ids) {
  const int nv = static_cast<int>(p.cols()), nt = static_cast<int>(tris.size());
  auto centroid = [&](const Triangle& t) { return (p.col(t[0]) + p.col(t[1]) + p.col(t[2])) / 3.0; };
  std::vector<int> near;
  for (int t = 0; t < nt; ++t)
    if ((centroid(tris[t]) - at).norm() < radius) near.push_back(t);
  std::sort(near.begin(), near.end(), [&](int a, int b) {
    return (centroid(tris[a]) - at).norm() < (centroid(tris[b]) - at).norm();
  });
  EXPECT_GE(near.size(), 4u);
  int pivot = 0;
  for (int v = 1; v < nv; ++v)
    if ((p.col(v) - at).norm() < (p.col(pivot) - at).norm()) pivot = v;

  Cut cut;
  const int removed = near[0], split = near[1];
  // Vertices: old ones (optionally reversed), then the duplicate, then the split centre.
  std::vector<int> vmap(nv);
  for (int v = 0; v < nv; ++v) vmap[v] = reverse_ids ? nv - 1 - v : v;
  const int dup = nv, centre = nv + 1;
  cut.p_WV.resize(3, nv + 2);
  for (int v = 0; v < nv; ++v) cut.p_WV.col(vmap[v]) = p.col(v);
  Vec3 out_dir(at.x(), at.y(), 0);
  out_dir.normalize();
  cut.p_WV.col(dup) = p.col(pivot) + 50e-6 * out_dir;
  cut.p_WV.col(centre) = centroid(tris[split]);

  std::vector<int> tmap(nt, -1);
  std::vector<char> is_changed;
  for (int t = 0; t < nt; ++t) {
    if (t == removed) {
      cut.touched_old.insert(t);
      continue;
    }
    Triangle n = {vmap[tris[t][0]], vmap[tris[t][1]], vmap[tris[t][2]]};
    bool changed = false;
    const bool affected = std::find(near.begin(), near.end(), t) != near.end();
    if (affected && centroid(tris[t]).y() > at.y()) {
      for (int& v : n)
        if (v == vmap[pivot]) v = dup, changed = true;
    }
    if (t == split) {
      n[2] = centre;
      changed = true;
    }
    tmap[t] = static_cast<int>(cut.triangles.size());
    cut.triangles.push_back(n);
    is_changed.push_back(changed);
    if (changed) cut.touched_old.insert(t);
  }
  // The other two thirds of the split triangle, appended.
  const Triangle& s = tris[split];
  Triangle sm = {vmap[s[0]], vmap[s[1]], vmap[s[2]]};
  for (int& v : sm)
    if (v == vmap[pivot] && centroid(s).y() > at.y()) v = dup;
  cut.triangles.push_back({sm[1], sm[2], centre});
  cut.triangles.push_back({sm[2], sm[0], centre});
  is_changed.push_back(true);
  is_changed.push_back(true);
  cut.triangles[tmap[split]] = {sm[0], sm[1], centre};

  cut.remap.vertex_new_of_old = vmap;
  cut.remap.triangle_new_of_old = tmap;
  for (int t = 0; t < static_cast<int>(is_changed.size()); ++t)
    if (is_changed[t]) cut.remap.changed_triangles.push_back(t);
  return cut;
}

std::vector<ToolShape> probesNear(const Vec3& at) {
  const Vec3 out = Vec3(at.x(), at.y(), 0).normalized();
  return {still(0, Sphere{at + 0.35e-3 * out, 0.4e-3}),
          still(1, Capsule{at + 0.1e-3 * out - Vec3(0, 0, 2e-3), at + 0.1e-3 * out + Vec3(0, 0, 2e-3), 0.2e-3}),
          still(2, blade(at + 0.12e-3 * out, Vec3(0, 0, 1), out)),
          // Far from the cut: its patches must not be rebuilt, yet stay correct.
          still(3, Capsule{Vec3(-kR - 0.1e-3, 0, 5e-3), Vec3(-kR - 0.1e-3, 0, 9e-3), 0.2e-3})};
}

TEST(CollisionWorld, RemapRebuildsOnlyAffectedPatchesAndStaysEqualToBruteForce) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  for (const bool reverse : {false, true}) {
    CollisionWorld world(mesh.vertices, mesh.triangles, def);
    const Vec3 at(kR * std::cos(0.3), kR * std::sin(0.3), 31e-3);
    CollisionOutput out;
    std::vector<ToolShape> tools = probesNear(at);
    world.step(mesh.vertices, tools, out);
    expectPipelineEqualsBruteForce(out, tools, mesh.vertices, mesh.triangles, def.margin, "before the cut");

    const Cut cut = makeCut(mesh.vertices, mesh.triangles, at, 1.2e-3, reverse);
    std::set<int> expected_rebuilt;
    for (int t : cut.touched_old) expected_rebuilt.insert(world.patchOf(t));
    std::vector<std::uint64_t> rev_before(world.patchCount());
    std::vector<std::vector<int>> tris_before(world.patchCount());
    for (int p = 0; p < world.patchCount(); ++p) {
      rev_before[p] = world.patchRevision(p);
      tris_before[p] = world.patchTriangles(p);
    }

    const RemapResult r = world.applyRemap(cut.remap, cut.p_WV, cut.triangles);
    // New triangles go to an affected patch, so the rebuilt set is exactly the
    // patches that held a removed or changed triangle.
    EXPECT_EQ(std::set<int>(r.rebuilt_patches.begin(), r.rebuilt_patches.end()), expected_rebuilt);
    EXPECT_TRUE(r.created_patches.empty());
    EXPECT_TRUE(r.emptied_patches.empty());
    EXPECT_LT(expected_rebuilt.size(), 5u);
    for (int p = 0; p < static_cast<int>(rev_before.size()); ++p) {
      if (expected_rebuilt.count(p)) {
        EXPECT_GT(world.patchRevision(p), rev_before[p]);
        continue;
      }
      EXPECT_EQ(world.patchRevision(p), rev_before[p]) << "patch " << p;
      // Unaffected patches hold the same triangles, renumbered.
      std::vector<int> mapped;
      for (int t : tris_before[p]) mapped.push_back(cut.remap.triangle_new_of_old[t]);
      std::sort(mapped.begin(), mapped.end());
      EXPECT_EQ(world.patchTriangles(p), mapped) << "patch " << p;
    }
    std::vector<int> seen(cut.triangles.size(), 0);
    for (int p = 0; p < world.patchCount(); ++p)
      for (int t : world.patchTriangles(p)) ++seen[t];
    for (int s : seen) EXPECT_EQ(s, 1);

    world.step(cut.p_WV, tools, out);
    expectPipelineEqualsBruteForce(out, tools, cut.p_WV, cut.triangles, def.margin,
                                   std::string("after the cut") + (reverse ? " (reversed ids)" : ""));
    // The duplicated vertex and split triangles are in contact with the probes.
    bool hits_new = false;
    for (const Contact& c : out.contacts) hits_new = hits_new || c.triangle >= static_cast<int>(mesh.triangles.size()) - 1;
    EXPECT_TRUE(hits_new);
    // Later steps on the cut mesh with motion stay right.
    Points3 moved = cut.p_WV;
    moved.row(0).array() += 30e-6;
    world.step(moved, tools, out);
    expectPipelineEqualsBruteForce(out, tools, moved, cut.triangles, def.margin, "after the cut, moved");
  }
}

// The incision's table (tissue/incision.hpp): every id kept, a duplicate appended,
// the triangles on one side moved onto it, and vertices moved without a new vertex
// list (snapped). Only the changed triangles' patches are rebuilt; the others keep
// their trees and proxies (no rebase), and contacts equal brute force right after
// the cut, with small motion and with motion past the broad phase's slack.
TEST(CollisionWorld, AppendOnlyRemapRebuildsOnlyChangedPatches) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  const Vec3 at(kR * std::cos(1.1), kR * std::sin(1.1), 25e-3);
  std::vector<ToolShape> tools = probesNear(at);
  CollisionOutput out;
  world.step(mesh.vertices, tools, out);
  const int nv = mesh.vertexCount();
  int pivot = 0;
  for (int v = 1; v < nv; ++v)
    if ((mesh.vertices.col(v) - at).norm() < (mesh.vertices.col(pivot) - at).norm()) pivot = v;
  Points3 p(3, nv + 1);
  p.leftCols(nv) = mesh.vertices;
  const Vec3 out_dir = Vec3(at.x(), at.y(), 0).normalized();
  p.col(nv) = mesh.vertices.col(pivot) + 60e-6 * out_dir;
  std::vector<Triangle> tris = mesh.triangles;
  TopologyRemap remap;
  for (int v = 0; v < nv; ++v) remap.vertex_new_of_old.push_back(v);
  for (int t = 0; t < mesh.triangleCount(); ++t) remap.triangle_new_of_old.push_back(t);
  std::set<int> moved_vertices;
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    Triangle& tri = tris[t];
    const Vec3 c = (p.col(tri[0]) + p.col(tri[1]) + p.col(tri[2])) / 3.0;
    const bool has_pivot = tri[0] == pivot || tri[1] == pivot || tri[2] == pivot;
    if (!has_pivot) continue;
    for (int v : tri)
      if (v != pivot) moved_vertices.insert(v);
    if (c.z() <= mesh.vertices(2, pivot)) continue;
    for (int& v : tri)
      if (v == pivot) v = nv;
    remap.changed_triangles.push_back(t);
  }
  ASSERT_GE(remap.changed_triangles.size(), 2u);
  // Snapped: the pivot's neighbours move 0.2 mm inward (their triangles keep their lists).
  for (int v : moved_vertices) p.col(v) -= 0.2e-3 * out_dir;
  std::set<int> expected;
  for (int t : remap.changed_triangles) expected.insert(world.patchOf(t));
  std::vector<std::uint64_t> rev_before(world.patchCount());
  for (int q = 0; q < world.patchCount(); ++q) rev_before[q] = world.patchRevision(q);
  const std::int64_t rebases_before = world.rebases();

  // Refused first: a non-finite appended vertex, then a re-wired triangle not listed.
  Points3 bad = p;
  bad(1, nv) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(world.applyRemap(remap, bad, tris), InputError);
  TopologyRemap unlisted = remap;
  unlisted.changed_triangles.pop_back();
  EXPECT_THROW(world.applyRemap(unlisted, p, tris), InputError);
  EXPECT_EQ(world.vertexCount(), nv);
  world.step(mesh.vertices, tools, out);
  expectPipelineEqualsBruteForce(out, tools, mesh.vertices, mesh.triangles, def.margin, "after refused remaps");

  const RemapResult r = world.applyRemap(remap, p, tris);
  EXPECT_EQ(std::set<int>(r.rebuilt_patches.begin(), r.rebuilt_patches.end()), expected);
  EXPECT_TRUE(r.created_patches.empty());
  EXPECT_TRUE(r.emptied_patches.empty());
  EXPECT_EQ(world.rebases(), rebases_before);
  for (int q = 0; q < world.patchCount(); ++q) {
    if (expected.count(q)) {
      EXPECT_GT(world.patchRevision(q), rev_before[q]);
    } else {
      EXPECT_EQ(world.patchRevision(q), rev_before[q]) << "patch " << q;
    }
  }
  EXPECT_EQ(world.vertexCount(), nv + 1);
  world.step(p, tools, out);
  expectPipelineEqualsBruteForce(out, tools, p, tris, def.margin, "after the cut");
  bool hits_copy = false;
  for (const Contact& c : out.contacts) {
    const Triangle& t = tris[c.triangle];
    hits_copy = hits_copy || t[0] == nv || t[1] == nv || t[2] == nv;
  }
  EXPECT_TRUE(hits_copy);
  // The copy moves away on its own, the rest drifts: small steps, then one past the
  // slack (a rebase), each equal to brute force.
  Points3 moved = p;
  for (int k = 1; k <= 8; ++k) {
    moved.col(nv) += 40e-6 * out_dir;
    moved.row(2).array() += (k == 8 ? 1.5e-3 : 20e-6);
    world.step(moved, tools, out);
    expectPipelineEqualsBruteForce(out, tools, moved, tris, def.margin, "after the cut, step " + std::to_string(k));
  }
  EXPECT_GT(world.rebases(), rebases_before);

  // More new vertices in one patch than it has spare tree vertices: that patch is
  // rebuilt instead, and stays right as its copies move off.
  const int target = world.patchOf(remap.changed_triangles.front());
  TopologyRemap again;
  const int nv1 = static_cast<int>(moved.cols());
  for (int v = 0; v < nv1; ++v) again.vertex_new_of_old.push_back(v);
  for (int t = 0; t < static_cast<int>(tris.size()); ++t) again.triangle_new_of_old.push_back(t);
  std::map<int, int> copy_of;
  for (int t : world.patchTriangles(target)) {
    for (int& v : tris[t]) {
      if (!copy_of.count(v)) copy_of[v] = nv1 + static_cast<int>(copy_of.size());
      v = copy_of[v];
    }
    again.changed_triangles.push_back(t);
  }
  ASSERT_GT(copy_of.size(), 4u);
  Points3 p2(3, nv1 + static_cast<int>(copy_of.size()));
  p2.leftCols(nv1) = moved;
  for (const auto& [v, c] : copy_of) p2.col(c) = moved.col(v);
  const std::uint64_t rev = world.patchRevision(target);
  const RemapResult r2 = world.applyRemap(again, p2, tris);
  EXPECT_EQ(r2.rebuilt_patches, std::vector<int>{target});
  EXPECT_GT(world.patchRevision(target), rev);
  for (int k = 0; k < 3; ++k) {
    for (const auto& [v, c] : copy_of) p2.col(c) += 70e-6 * out_dir;
    world.step(p2, tools, out);
    expectPipelineEqualsBruteForce(out, tools, p2, tris, def.margin, "after the rebuilt patch, step " + std::to_string(k));
  }
}

// A pure renumbering (every id reversed, nothing changed) rebuilds no patch.
// The mesh with vertex and triangle ids reversed: a cut's remap that moves
// nothing and re-wires no triangle.
struct Renumbering {
  TopologyRemap remap;
  Points3 p;
  std::vector<Triangle> tris;
};
Renumbering reversedNumbering(const tissue::TriangleMesh& mesh) {
  const int nv = mesh.vertexCount(), nt = mesh.triangleCount();
  Renumbering r{{}, Points3(3, nv), std::vector<Triangle>(nt)};
  for (int v = 0; v < nv; ++v) {
    r.remap.vertex_new_of_old.push_back(nv - 1 - v);
    r.p.col(nv - 1 - v) = mesh.vertices.col(v);
  }
  for (int t = 0; t < nt; ++t) {
    r.remap.triangle_new_of_old.push_back(nt - 1 - t);
    for (int c = 0; c < 3; ++c) r.tris[nt - 1 - t][c] = nv - 1 - mesh.triangles[t][c];
  }
  return r;
}

TEST(CollisionWorld, PureRenumberingRebuildsNothing) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles, {48, 0.2e-3, 0.5e-3});
  const Renumbering n = reversedNumbering(mesh);
  const TopologyRemap& remap = n.remap;
  const Points3& p = n.p;
  const std::vector<Triangle>& tris = n.tris;
  const RemapResult r = world.applyRemap(remap, p, tris);
  EXPECT_TRUE(r.rebuilt_patches.empty());
  const std::vector<ToolShape> tools = probesNear(Vec3(0, kR, 12e-3));
  CollisionOutput out;
  world.step(p, tools, out);
  EXPECT_FALSE(out.contacts.empty());
  expectPipelineEqualsBruteForce(out, tools, p, tris, 0.2e-3, "renumbered");
}

// Persistent ids: a contact keeps its id while its (tool feature, triangle) pair
// stays within the margin, gets a new one when it starts again, and keeps it
// through a cut's remap of its triangle.
TEST(CollisionWorld, ContactIdsPersistWhileTheContactLasts) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  const Vec3 c(0, kR + 0.3e-3, 30.2e-3);
  auto contactsAt = [&](const Vec3& centre, int feature) {
    const std::vector<ToolShape> tools = {still(feature, Sphere{centre, 0.4e-3})};
    CollisionOutput out;
    world.step(mesh.vertices, tools, out);
    std::map<int, std::int64_t> ids;  // triangle -> persistent id
    for (const Contact& k : out.contacts) ids[k.triangle] = k.persistent_id;
    return ids;
  };
  const std::map<int, std::int64_t> first = contactsAt(c, 0);
  ASSERT_FALSE(first.empty());
  std::int64_t largest = -1;
  for (const auto& [t, id] : first) {
    EXPECT_GE(id, 0);
    largest = std::max(largest, id);
  }
  for (int k = 0; k < 3; ++k) EXPECT_EQ(contactsAt(c, 0), first);  // held: same ids
  // A slight move keeps the triangles that stay in contact on their ids.
  const std::map<int, std::int64_t> moved = contactsAt(c + Vec3(0.05e-3, 0, 0), 0);
  int kept = 0;
  for (const auto& [t, id] : moved) {
    if (first.count(t)) {
      EXPECT_EQ(id, first.at(t));
      ++kept;
    } else {
      EXPECT_GT(id, largest);
    }
  }
  EXPECT_GT(kept, 0);
  // Lifted off, then back: every contact starts anew.
  EXPECT_TRUE(contactsAt(c + Vec3(0, 5e-3, 0), 0).empty());
  for (const auto& [t, id] : contactsAt(c, 0)) EXPECT_GT(id, largest) << "triangle " << t;
  // A pure renumbering of the mesh keeps the live contacts' ids on their new triangles.
  const std::map<int, std::int64_t> before = contactsAt(c, 0);
  const int nt = mesh.triangleCount();
  const Renumbering n = reversedNumbering(mesh);
  const TopologyRemap& remap = n.remap;
  const Points3& p = n.p;
  const std::vector<Triangle>& tris = n.tris;
  world.applyRemap(remap, p, tris);
  const std::vector<ToolShape> tools = {still(0, Sphere{c, 0.4e-3})};
  CollisionOutput out;
  world.step(p, tools, out);
  ASSERT_EQ(out.contacts.size(), before.size());
  for (const Contact& k : out.contacts) EXPECT_EQ(k.persistent_id, before.at(nt - 1 - k.triangle));
}

// Subdividing many triangles of one patch (1 -> 4) overfills it: it is re-clustered
// into new patches, each within the size bound, and results stay equal to brute force.
TEST(CollisionWorld, OverfullPatchIsSplit) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  const int target = world.patchOf(1000);
  const std::vector<int> victims = world.patchTriangles(target);
  Points3 p = mesh.vertices;
  std::vector<Triangle> tris = mesh.triangles;
  TopologyRemap remap;
  for (int v = 0; v < mesh.vertexCount(); ++v) remap.vertex_new_of_old.push_back(v);
  for (int t = 0; t < mesh.triangleCount(); ++t) remap.triangle_new_of_old.push_back(t);
  // Midpoint subdivision, with edge midpoints shared between neighbours.
  std::map<std::pair<int, int>, int> mid;
  auto midpoint = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    const int id = static_cast<int>(p.cols());
    p.conservativeResize(3, id + 1);
    p.col(id) = 0.5 * (p.col(a) + p.col(b));
    mid[key] = id;
    return id;
  };
  for (int t : victims) {
    const Triangle o = tris[t];
    const int ab = midpoint(o[0], o[1]), bc = midpoint(o[1], o[2]), ca = midpoint(o[2], o[0]);
    tris[t] = {ab, bc, ca};
    remap.changed_triangles.push_back(t);
    for (const Triangle& n : {Triangle{o[0], ab, ca}, Triangle{ab, o[1], bc}, Triangle{ca, bc, o[2]}}) {
      remap.changed_triangles.push_back(static_cast<int>(tris.size()));
      tris.push_back(n);
    }
  }
  // Neighbours sharing a split edge now have a T-junction; for collision that is
  // legal (triangles are independent plates), so the mesh is left so.
  const RemapResult r = world.applyRemap(remap, p, tris);
  EXPECT_FALSE(r.created_patches.empty());
  for (int q : r.rebuilt_patches) EXPECT_LE(static_cast<int>(world.patchTriangles(q).size()), def.triangles_per_patch);
  const Vec3 c = (mesh.vertices.col(mesh.triangles[1000][0]) + mesh.vertices.col(mesh.triangles[1000][1]) +
                  mesh.vertices.col(mesh.triangles[1000][2])) / 3.0;
  const std::vector<ToolShape> tools = probesNear(Vec3(c.x(), c.y(), c.z()));
  CollisionOutput out;
  world.step(p, tools, out);
  EXPECT_GT(out.contacts.size(), 10u);
  expectPipelineEqualsBruteForce(out, tools, p, tris, def.margin, "after subdivision");
}

// A bad table is refused and leaves the world as it was.
TEST(CollisionWorld, BadRemapThrowsAndLeavesTheWorldIntact) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles, {48, 0.2e-3, 0.5e-3});
  TopologyRemap id;
  for (int v = 0; v < mesh.vertexCount(); ++v) id.vertex_new_of_old.push_back(v);
  for (int t = 0; t < mesh.triangleCount(); ++t) id.triangle_new_of_old.push_back(t);

  TopologyRemap short_table = id;
  short_table.vertex_new_of_old.pop_back();
  EXPECT_THROW(world.applyRemap(short_table, mesh.vertices, mesh.triangles), InputError);
  // A triangle re-indexed without being listed as changed.
  std::vector<Triangle> edited = mesh.triangles;
  std::swap(edited[5][0], edited[5][1]);
  EXPECT_THROW(world.applyRemap(id, mesh.vertices, edited), InputError);
  // Two old triangles onto one new.
  TopologyRemap twice = id;
  twice.triangle_new_of_old[7] = 8;
  EXPECT_THROW(world.applyRemap(twice, mesh.vertices, mesh.triangles), InputError);
  TopologyRemap out_of_range = id;
  out_of_range.changed_triangles.push_back(mesh.triangleCount());
  EXPECT_THROW(world.applyRemap(out_of_range, mesh.vertices, mesh.triangles), InputError);

  const std::vector<ToolShape> tools = probesNear(Vec3(0, -kR, 40e-3));
  CollisionOutput out;
  world.step(mesh.vertices, tools, out);
  expectPipelineEqualsBruteForce(out, tools, mesh.vertices, mesh.triangles, 0.2e-3, "after refused remaps");
}

// ------------------------------------------------------------ bad input

TEST(CollisionWorld, DegenerateInputThrows) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const tissue::TriangleMesh mesh = tissue::makeVessel();

  // Empty mesh.
  EXPECT_THROW(CollisionWorld(Points3(3, 0), {}), InputError);
  EXPECT_THROW(CollisionWorld(mesh.vertices, {}), InputError);
  // Out-of-range index, non-finite vertex, bad def.
  EXPECT_THROW(CollisionWorld(mesh.vertices, {Triangle{0, 1, mesh.vertexCount()}}), InputError);
  Points3 bad = mesh.vertices;
  bad(1, 17) = nan;
  EXPECT_THROW(CollisionWorld(bad, mesh.triangles), InputError);
  EXPECT_THROW(CollisionWorld(mesh.vertices, mesh.triangles, {0, 0.0, 0.5e-3}), InputError);
  EXPECT_THROW(CollisionWorld(mesh.vertices, mesh.triangles, {48, -1e-3, 0.5e-3}), InputError);
  EXPECT_THROW(CollisionWorld(mesh.vertices, mesh.triangles, {48, nan, 0.5e-3}), InputError);

  CollisionWorld world(mesh.vertices, mesh.triangles);
  CollisionOutput out;
  // Non-finite positions in a step, wrong vertex count.
  try {
    world.step(bad, {}, out);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "vertex 17");
  }
  // A refused refit leaves the world as it was: boxes finite, still holding the mesh.
  for (int p = 0; p < world.patchCount(); ++p) {
    ASSERT_TRUE(world.patchBounds(p).isFinite());
    for (int t : world.patchTriangles(p))
      for (int c = 0; c < 3; ++c) {
        const Vec3 v = mesh.vertices.col(mesh.triangles[t][c]);
        ASSERT_TRUE(world.patchBounds(p).contains({v, v}));
      }
  }
  EXPECT_THROW(world.step(Points3(3, 5), {}, out), InputError);

  // Non-finite tool poses, even far from the mesh.
  Box b = blade(Vec3(0, 0, 100e-3), Vec3(0, 0, 1), Vec3(1, 0, 0));
  b.X_WB.p_WT.x() = inf;
  std::vector<ToolShape> tools = {{0, Shape{b}, Aabb{Vec3::Zero(), Vec3::Ones()}, {}}};
  try {
    world.step(mesh.vertices, tools, out);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "ToolShape[0].Box::X_WB");
  }
  tools = {{0, Shape{Sphere{Vec3(nan, 0, 0), 1e-3}}, Aabb{Vec3::Zero(), Vec3::Ones()}, {}}};
  EXPECT_THROW(world.step(mesh.vertices, tools, out), InputError);
  tools = {{0, Shape{Sphere{Vec3::Zero(), 1e-3}}, Aabb{Vec3::Zero(), Vec3(nan, 0, 0)}, {}}};
  EXPECT_THROW(world.step(mesh.vertices, tools, out), InputError);
  tools = {{0, Shape{Capsule{Vec3::Zero(), Vec3::Ones(), -1e-3}}, Aabb{Vec3::Zero(), Vec3::Ones()}, {}}};
  EXPECT_THROW(world.step(mesh.vertices, tools, out), InputError);
  Pose nan_pose;
  nan_pose.R_WT.coeffs()(0) = nan;
  EXPECT_THROW(rigidSweep(0, Shape{Sphere{Vec3::Zero(), 1e-3}}, Pose{}, nan_pose), InputError);

  // A degenerate triangle that reaches a kernel is named by its index.
  std::vector<Triangle> tris = mesh.triangles;
  Points3 p = mesh.vertices;
  p.col(tris[100][1]) = p.col(tris[100][0]);  // collapses triangle 100 (and its neighbours)
  CollisionWorld w2(p, tris);
  const Vec3 c = p.col(tris[100][0]);
  tools = {still(0, Sphere{c, 0.3e-3})};
  try {
    w2.step(p, tools, out);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where().rfind("triangle ", 0), 0u) << e.where();
  }
  // After all that, a good step still works.
  tools = probesNear(Vec3(kR, 0, 30e-3));
  world.step(mesh.vertices, tools, out);
  expectPipelineEqualsBruteForce(out, tools, mesh.vertices, mesh.triangles, 0.0, "after bad input");
}

}  // namespace
}  // namespace sutura::collision
