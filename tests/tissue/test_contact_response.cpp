// Contact response: penalty forces from plain Contact records.
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/mesh_contact.hpp>
#include <sutura/tissue/contact_response.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

namespace sutura::tissue {
namespace {

using collision::Contact;

// A flat square grid of n x n cells in the z = 0 plane, two triangles per cell,
// counter-clockwise seen from +z.
void makeGrid(int n, double h, Points3& p, std::vector<Triangle>& tris) {
  p.resize(3, (n + 1) * (n + 1));
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) p.col(j * (n + 1) + i) = Vec3(i * h, j * h, 0.0);
  tris.clear();
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      tris.push_back({a, b, d});
      tris.push_back({a, d, c});
    }
}

TEST(ContactResponse, ForcesSumToTheReactionAndFollowTheNormal) {
  Points3 p;
  std::vector<Triangle> tris;
  makeGrid(4, 1e-3, p, tris);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Contact> contacts;
  for (int k = 0; k < 20; ++k) {
    Contact c;
    c.tool_feature = k % 3;
    c.triangle = static_cast<int>(rng() % tris.size());
    Vec3 b(u(rng), u(rng), u(rng));
    c.barycentric = b / b.sum();
    c.normal_W = Vec3(u(rng) - 0.5, u(rng) - 0.5, 1.0).normalized();
    c.depth = (k % 5 == 0) ? -1e-5 : 1e-4 * u(rng);  // some gaps within a margin
    contacts.push_back(c);
  }
  ContactResponseDef def;
  def.stiffness = 37.0;
  Points3 f = Points3::Zero(3, p.cols());
  const ContactResponse r = applyContacts(def, contacts, tris, Points3(), f);
  Vec3 sum_vertices = f.rowwise().sum();
  Vec3 sum_records = Vec3::Zero();
  for (const ContactForce& cf : r.forces) {
    sum_records += cf.force_W;
    const Contact& c = contacts[cf.contact];
    EXPECT_GT(c.depth, 0.0);
    // Along -normal: the triangle is pushed away from the shape.
    EXPECT_NEAR(cf.force_W.normalized().dot(-c.normal_W), 1.0, 1e-14);
  }
  EXPECT_EQ(r.forces.size(), 16u);  // the 4 gaps push nothing
  EXPECT_LT((sum_vertices - r.reaction_W).norm(), 1e-15 * std::max(1.0, r.reaction_W.norm()) + 1e-18);
  EXPECT_LT((sum_records - r.reaction_W).norm(), 1e-18);
  // Per feature, the total normal magnitude is k_c times the deepest depth.
  for (int g = 0; g < 3; ++g) {
    double deepest = 0.0, magnitude = 0.0;
    for (const Contact& c : contacts)
      if (c.tool_feature == g) deepest = std::max(deepest, c.depth);
    for (const ContactForce& cf : r.forces)
      if (cf.tool_feature == g) magnitude += cf.force_W.norm();
    EXPECT_NEAR(magnitude, def.stiffness * deepest, 1e-15);
  }
}

TEST(ContactResponse, BarycentricSplitAndSharedPointCountedOnce) {
  Points3 p;
  std::vector<Triangle> tris;
  makeGrid(1, 1e-3, p, tris);
  // A point on the shared diagonal seen by both triangles at the same depth.
  Contact a, b;
  a.tool_feature = b.tool_feature = 0;
  a.triangle = 0;
  a.barycentric = Vec3(0.5, 0.0, 0.5);
  b.triangle = 1;
  b.barycentric = Vec3(0.5, 0.5, 0.0);
  a.normal_W = b.normal_W = Vec3::UnitZ();
  a.depth = b.depth = 2e-4;
  ContactResponseDef def;
  Points3 f = Points3::Zero(3, p.cols());
  const std::vector<Contact> contacts = {a, b};
  const ContactResponse r = applyContacts(def, contacts, tris, Points3(), f);
  EXPECT_NEAR(r.reaction_W.z(), -def.stiffness * 2e-4, 1e-18);
  // Both halves land on the diagonal's vertices 0 and 3, none on 1 and 2.
  EXPECT_NEAR(f(2, 0), -0.5 * def.stiffness * 2e-4, 1e-18);
  EXPECT_NEAR(f(2, 3), -0.5 * def.stiffness * 2e-4, 1e-18);
  EXPECT_EQ(f.col(1).norm(), 0.0);
  EXPECT_EQ(f.col(2).norm(), 0.0);
  // The tool load's stiffness is k_c w n n^T: summed, k_c n n^T.
  EXPECT_NEAR((r.forces[0].stiffness_W + r.forces[1].stiffness_W)(2, 2), def.stiffness, 1e-12);
}

TEST(ContactResponse, DampingOpposesApproachAndNeverPulls) {
  Points3 p;
  std::vector<Triangle> tris;
  makeGrid(1, 1e-3, p, tris);
  Contact c;
  c.tool_feature = 0;
  c.triangle = 0;
  c.barycentric = Vec3(1.0 / 3, 1.0 / 3, 1.0 / 3);
  c.normal_W = Vec3::UnitZ();
  c.depth = 1e-4;
  ContactResponseDef def;
  def.stiffness = 10.0;
  def.damping = 0.5;
  Points3 v = Points3::Zero(3, p.cols());
  v.row(2).setConstant(0.002);  // moving toward the shape at 2 mm/s
  Points3 f = Points3::Zero(3, p.cols());
  const std::vector<Contact> one = {c};
  EXPECT_NEAR(applyContacts(def, one, tris, v, f).reaction_W.z(), -(10.0 * 1e-4 + 0.5 * 0.002), 1e-15);
  v.row(2).setConstant(-1.0);  // leaving fast: the damped penalty would pull, so it is zero
  f.setZero();
  const ContactResponse r = applyContacts(def, one, tris, v, f);
  EXPECT_TRUE(r.forces.empty());
  EXPECT_EQ(r.reaction_W.norm(), 0.0);
}

TEST(ContactResponse, RejectsBadInput) {
  Points3 p;
  std::vector<Triangle> tris;
  makeGrid(1, 1e-3, p, tris);
  Contact c;
  c.triangle = 5;
  c.depth = 1e-4;
  Points3 f = Points3::Zero(3, p.cols());
  const std::vector<Contact> one = {c};
  EXPECT_THROW(applyContacts({}, one, tris, Points3(), f), InputError);
  ContactResponseDef bad;
  bad.stiffness = 0.0;
  EXPECT_THROW(validate(bad), InputError);
  bad.stiffness = 1.0;
  bad.damping = -1.0;
  EXPECT_THROW(validate(bad), InputError);
  EXPECT_NO_THROW(validate(ContactResponseDef{}));
}

// Total penalty force on a sphere slid at constant depth over a fixed mesh,
// sampled densely so that it crosses triangle faces, edges and vertices.
struct Ripple {
  double min = 1e300, max = 0.0, mean = 0.0;
  double depth_min = 1e300, depth_max = 0.0;  // the deepest contact's depth, m
  double law_error = 0.0;                     // max |F - k_c d_deepest|, N
  double relative() const { return (max - min) / mean; }
};
Ripple slide(const Points3& p, const std::vector<Triangle>& tris, const std::vector<collision::Sphere>& path,
             const ContactResponseDef& def, bool naive_sum) {
  collision::CollisionWorld world(p, tris);
  collision::CollisionOutput out;
  Ripple r;
  for (const collision::Sphere& s : path) {
    const std::vector<collision::ToolShape> shapes = {collision::linearSweep(0, s, s)};
    world.step(p, shapes, out);
    double magnitude = 0.0, deepest = 0.0;
    for (const Contact& c : out.contacts) deepest = std::max(deepest, c.depth);
    r.depth_min = std::min(r.depth_min, deepest);
    r.depth_max = std::max(r.depth_max, deepest);
    if (naive_sum) {
      for (const Contact& c : out.contacts) magnitude += def.stiffness * std::max(0.0, c.depth);
    } else {
      Points3 f = Points3::Zero(3, p.cols());
      const ContactResponse cr = applyContacts(def, out.contacts, tris, Points3(), f);
      for (const ContactForce& cf : cr.forces) magnitude += cf.force_W.norm();
    }
    r.law_error = std::max(r.law_error, std::abs(magnitude - def.stiffness * deepest));
    r.min = std::min(r.min, magnitude);
    r.max = std::max(r.max, magnitude);
    r.mean += magnitude / static_cast<double>(path.size());
  }
  return r;
}

TEST(ContactResponse, ForceContinuousAcrossEdgesAndVerticesOfAFlatWall) {
  Points3 p;
  std::vector<Triangle> tris;
  makeGrid(8, 1e-3, p, tris);
  const double radius = 0.5e-3, depth = 0.1e-3;
  std::vector<collision::Sphere> path;
  // A diagonal-ish line crossing cell edges, diagonals and passing near grid vertices.
  for (int k = 0; k <= 2000; ++k) {
    const double s = k / 2000.0;
    path.push_back({Vec3(2e-3 + 4e-3 * s, 2e-3 + 3e-3 * s + 0.0, radius - depth), radius});
  }
  // Straight through grid vertices (along y = 3 mm) too.
  for (int k = 0; k <= 1000; ++k) path.push_back({Vec3(2e-3 + 4e-3 * k / 1000.0, 3e-3, radius - depth), radius});
  const ContactResponseDef def;
  const Ripple ours = slide(p, tris, path, def, false);
  const Ripple naive = slide(p, tris, path, def, true);
  std::printf("flat wall: ripple %.3g%% (mean %.6g N); summing every contact instead: %.3g%%\n",
              100 * ours.relative(), ours.mean, 100 * naive.relative());
  EXPECT_NEAR(ours.mean, def.stiffness * depth, 1e-9 * def.stiffness * depth);
  EXPECT_LE(ours.relative(), 0.05);
  EXPECT_GT(naive.relative(), 0.5);  // what the per-feature law removes
}

TEST(ContactResponse, ForceRippleAlongTheVesselWall) {
  // The vessel is faceted: at a fixed distance from the axis the depth under
  // a sliding sphere itself varies (the wall dips by r (1 - cos 9 deg) = 37 um
  // between staggered vertex lines). The law's own ripple is measured as the
  // departure from F = k_c d_deepest; the raw force ripple is reported.
  const TriangleMesh mesh = makeVessel();
  const double radius = 0.5e-3, depth = 0.1e-3;
  const ContactResponseDef def;
  for (const double angle : {std::numbers::pi / 2, std::numbers::pi / 2 + std::numbers::pi / 40}) {
    std::vector<collision::Sphere> path;
    const double rc = 3.0e-3 + radius - depth;
    for (int k = 0; k <= 2000; ++k) {
      const double z = 25e-3 + 10e-3 * k / 2000.0;
      path.push_back({Vec3(rc * std::cos(angle), rc * std::sin(angle), z), radius});
    }
    const Ripple r = slide(mesh.vertices, mesh.triangles, path, def, false);
    const Ripple naive = slide(mesh.vertices, mesh.triangles, path, def, true);
    std::printf("vessel wall, angle %.4f rad: force ripple %.3g%% (min %.4g N, max %.4g N), depth %.4g..%.4g m, "
                "law error %.3g N; summing every contact: %.3g%%\n",
                angle, 100 * r.relative(), r.min, r.max, r.depth_min, r.depth_max, r.law_error, 100 * naive.relative());
    EXPECT_LT(r.law_error, 1e-12 * def.stiffness * depth);
    EXPECT_GT(r.min, 0.0);
  }
}

// The sphere's centre on the radial line through (angle, z), placed so that its
// deepest penetration into the faceted wall (the mesh the simulation has) is
// exactly `depth`: bisection on the distance from the axis, deepest depth being
// monotone in it along a radial line.
Vec3 atMeshDepth(const TriangleMesh& mesh, double angle, double z, double radius, double depth) {
  const auto deepest = [&](double rc) {
    const collision::Sphere s{Vec3(rc * std::cos(angle), rc * std::sin(angle), z), radius};
    double d = -1.0;
    for (const Contact& c : collision::findContacts(s, mesh.vertices, mesh.triangles, {}))
      d = std::max(d, c.depth);
    return d;
  };
  double lo = 3.0e-3 + radius - 2 * depth, hi = 3.0e-3 + radius;  // deeper at lo, shallower at hi
  EXPECT_GT(deepest(lo), depth);
  EXPECT_LT(deepest(hi), depth);
  for (int it = 0; it < 80 && hi - lo > 1e-16; ++it) {
    const double mid = 0.5 * (lo + hi);
    (deepest(mid) > depth ? lo : hi) = mid;
  }
  const double rc = 0.5 * (lo + hi);
  return Vec3(rc * std::cos(angle), rc * std::sin(angle), z);
}

TEST(ContactResponse, ForceRippleAtConstantDepthIntoTheVesselWall) {
  // The acceptance case: a sphere slid along the faceted vessel at constant
  // depth into the wall the simulation has (its triangles), over faces, the
  // edges between them and the vertex lines, along the axis and along a helix.
  // The per-feature law makes the force follow the depth, so the ripple left is
  // the bisection's; summing every touched triangle instead overshoots at edges
  // and vertices (what the law removes).
  const TriangleMesh mesh = makeVessel();
  const double radius = 0.5e-3, depth = 0.1e-3;
  const ContactResponseDef def;
  struct Line { double angle0, turn; };
  for (const Line line : {Line{std::numbers::pi / 2, 0.0}, Line{std::numbers::pi / 2 + std::numbers::pi / 40, 0.0},
                          Line{0.3, std::numbers::pi / 6}}) {
    std::vector<collision::Sphere> path;
    for (int k = 0; k <= 400; ++k) {
      const double s = k / 400.0;
      path.push_back({atMeshDepth(mesh, line.angle0 + line.turn * s, 25e-3 + 10e-3 * s, radius, depth), radius});
    }
    const Ripple r = slide(mesh.vertices, mesh.triangles, path, def, false);
    const Ripple naive = slide(mesh.vertices, mesh.triangles, path, def, true);
    std::printf("vessel wall at %.0f um into its triangles, start %.4f rad, turn %.4f rad: ripple %.3g%% "
                "(mean %.6g N); summing every contact: %.3g%%\n",
                depth * 1e6, line.angle0, line.turn, 100 * r.relative(), r.mean, 100 * naive.relative());
    EXPECT_LE(r.relative(), 0.05);
    EXPECT_LE(r.relative(), 1e-9);  // what it is: the bisection's residual
    EXPECT_NEAR(r.mean, def.stiffness * depth, 1e-9 * def.stiffness * depth);
    EXPECT_GT(naive.relative(), 0.05);
  }
}

}  // namespace
}  // namespace sutura::tissue
