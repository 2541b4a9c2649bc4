#include <sutura/collision/mesh_contact.hpp>

#include "contact_cases.hpp"

#include <algorithm>
#include <limits>

namespace sutura::collision {
namespace {

using namespace testing;

// A closed, capped tube with aligned rings (not staggered), so each pair of side
// triangles is one planar quad: the cross-section is a regular N-gon of
// circumradius R, whose facets lie R cos(pi / N) from the axis.
struct Tube {
  Points3 p_WV;
  std::vector<Triangle> triangles;
};
constexpr int kAround = 20;
constexpr int kRings = 31;
constexpr double kR = 3e-3;
constexpr double kLengthZ = 60e-3;

Tube makeTube() {
  Tube t;
  t.p_WV.resize(3, kAround * kRings + 2);
  for (int i = 0; i < kRings; ++i)
    for (int j = 0; j < kAround; ++j) {
      const double th = 2 * kPi * j / kAround;
      t.p_WV.col(i * kAround + j) = Vec3(kR * std::cos(th), kR * std::sin(th), kLengthZ * i / (kRings - 1));
    }
  const int bottom = kAround * kRings, top = bottom + 1;
  t.p_WV.col(bottom) = Vec3(0, 0, 0);
  t.p_WV.col(top) = Vec3(0, 0, kLengthZ);
  auto v = [](int i, int j) { return i * kAround + (j % kAround); };
  for (int i = 0; i + 1 < kRings; ++i)
    for (int j = 0; j < kAround; ++j) {
      t.triangles.push_back({v(i, j), v(i, j + 1), v(i + 1, j + 1)});
      t.triangles.push_back({v(i, j), v(i + 1, j + 1), v(i + 1, j)});
    }
  for (int j = 0; j < kAround; ++j) {
    t.triangles.push_back({bottom, v(0, j + 1), v(0, j)});
    t.triangles.push_back({top, v(kRings - 1, j), v(kRings - 1, j + 1)});
  }
  return t;
}

Tube posed(const Pose& X, const Tube& t) {
  Tube out = t;
  for (int i = 0; i < out.p_WV.cols(); ++i) out.p_WV.col(i) = X.apply(t.p_WV.col(i));
  return out;
}

// Exact distance from a point (x, y) to the N-gon's boundary in the cross-section.
double polygonDistance(double x, double y) {
  double best = std::numeric_limits<double>::infinity();
  for (int j = 0; j < kAround; ++j) {
    const double t0 = 2 * kPi * j / kAround, t1 = 2 * kPi * (j + 1) / kAround;
    const Eigen::Vector2d a(kR * std::cos(t0), kR * std::sin(t0)), b(kR * std::cos(t1), kR * std::sin(t1));
    const Eigen::Vector2d p(x, y);
    const double s = std::clamp((p - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
    best = std::min(best, (p - (a + s * (b - a))).norm());
  }
  return best;
}

const Contact& deepest(const std::vector<Contact>& cs) {
  return *std::max_element(cs.begin(), cs.end(), [](const Contact& a, const Contact& b) { return a.depth < b.depth; });
}

constexpr double kCapR = 0.4e-3;
const double kApothem = kR * std::cos(kPi / kAround);

// Tube orientation check: closed and outward, or every side test below is meaningless.
TEST(MeshContact, TubeIsClosedAndOutward) {
  const Tube t = makeTube();
  double volume = 0;
  for (const Triangle& tri : t.triangles)
    volume += t.p_WV.col(tri[0]).dot(t.p_WV.col(tri[1]).cross(t.p_WV.col(tri[2]))) / 6.0;
  // A prism over the N-gon: (N/2) R^2 sin(2 pi / N) L, plus two cones of height 0 (flat caps).
  EXPECT_NEAR(volume, 0.5 * kAround * kR * kR * std::sin(2 * kPi / kAround) * kLengthZ, 1e-15);
}

// A capsule parallel to the axis, outside, at radial distance rho and angle phi;
// the expected gap is the exact polygon distance minus the radius (not rho - R).
TEST(MeshContact, CapsuleOutsideAtKnownRadialDistances) {
  const Tube t0 = makeTube();
  for (const Pose& X : rigidTransforms(6)) {
    const Tube t = posed(X, t0);
    for (double phi : {kPi / kAround, 0.0, 0.37}) {   // facet centre, vertex line, generic
      for (double gap : {0.3e-3, 0.0, -0.15e-3}) {    // separated, touching, penetrating
        // Place the capsule axis so that its polygon distance is gap + r exactly.
        double lo = kR, hi = kR + 2e-3;
        for (int it = 0; it < 200; ++it) {
          const double mid = 0.5 * (lo + hi);
          (polygonDistance(mid * std::cos(phi), mid * std::sin(phi)) < gap + kCapR ? lo : hi) = mid;
        }
        const double rho = 0.5 * (lo + hi);
        const double expected = polygonDistance(rho * std::cos(phi), rho * std::sin(phi)) - kCapR;
        const Capsule c0{Vec3(rho * std::cos(phi), rho * std::sin(phi), 20e-3),
                         Vec3(rho * std::cos(phi), rho * std::sin(phi), 35e-3), kCapR};
        const std::vector<Contact> cs = findContacts(transformed(X, c0), t.p_WV, t.triangles, {3, 1e-3});
        ASSERT_FALSE(cs.empty());
        const Contact& d = deepest(cs);
        EXPECT_NEAR(-d.depth, expected, kLength) << "phi=" << phi << " gap=" << gap;
        EXPECT_EQ(d.side, Side::kFront);
        EXPECT_EQ(d.tool_feature, 3);
        // Radial in the cross-section, pointing outward.
        const Vec3 n_T = X.inverse().rotate(d.normal_W);
        EXPECT_NEAR(n_T.z(), 0.0, kNormal);
        EXPECT_GT(n_T.dot(Vec3(std::cos(phi), std::sin(phi), 0)), 0.9);
        if (phi == kPi / kAround) {
          EXPECT_TRUE(near(n_T, Vec3(std::cos(phi), std::sin(phi), 0), kNormal));
        }
      }
    }
  }
}

// Inside the lumen: the nearest facet plane is the one whose normal is closest to
// phi; gap = apothem - rho cos(phi - phi_k) - r, seen from the back.
TEST(MeshContact, CapsuleInsideTheLumen) {
  const Tube t0 = makeTube();
  for (const Pose& X : rigidTransforms(6)) {
    const Tube t = posed(X, t0);
    for (double phi : {kPi / kAround, 0.0, 0.37}) {
      for (double rho : {1.5e-3, kApothem - kCapR, kApothem - 0.25e-3}) {
        double expected = std::numeric_limits<double>::infinity();
        for (int k = 0; k < kAround; ++k)
          expected = std::min(expected, kApothem - rho * std::cos(phi - (2 * k + 1) * kPi / kAround) - kCapR);
        const Capsule c0{Vec3(rho * std::cos(phi), rho * std::sin(phi), 25e-3),
                         Vec3(rho * std::cos(phi), rho * std::sin(phi), 30e-3), kCapR};
        const std::vector<Contact> cs = findContacts(transformed(X, c0), t.p_WV, t.triangles, {0, 2e-3});
        ASSERT_FALSE(cs.empty());
        const Contact& d = deepest(cs);
        EXPECT_NEAR(-d.depth, expected, kLength) << "phi=" << phi << " rho=" << rho;
        EXPECT_EQ(d.side, Side::kBack);
        const Vec3 n_T = X.inverse().rotate(d.normal_W);
        EXPECT_LT(n_T.dot(Vec3(std::cos(phi), std::sin(phi), 0)), -0.9);  // toward the axis
      }
    }
  }
}

// A radial needle through the wall at a facet, z placed inside the lower triangle
// of the quad: depth = r + min(inner end below the facet, outer end above it,
// in-plane distance from the crossing point to that triangle's edges).
TEST(MeshContact, CapsuleThroughTheWall) {
  const Tube t0 = makeTube();
  const double phi = kPi / kAround;  // facet centre
  const Vec3 radial(std::cos(phi), std::sin(phi), 0);
  // Ring i = 10 spans z in [20, 22] mm. Facet chord: half width w = R sin(pi / N).
  const double w = kR * std::sin(kPi / kAround), z0 = 20e-3, dz = kLengthZ / (kRings - 1);
  // In facet coordinates (u along the chord from vertex j to j+1, z up), the lower
  // triangle is (0, z0), (2w, z0), (2w, z0 + dz). Crossing point: u = 1.3 w, z = z0 + 0.3 dz.
  const double u = 1.3 * w, z = z0 + 0.3 * dz;
  const double to_bottom = z - z0;
  const double to_right = 2 * w - u;
  // Diagonal from (0, z0) to (2w, z0 + dz): distance of (u, z) to that line.
  const double to_diag = std::abs(dz * u - 2 * w * (z - z0)) / std::hypot(dz, 2 * w);
  const double in_plane = std::min({to_bottom, to_right, to_diag});
  const double inner = 0.2e-3, outer = 0.9e-3;
  const double expected_depth = kCapR + std::min({inner, outer, in_plane});
  // World point at facet coordinate u: vertex j = 0 at angle 0, chord direction.
  const Vec3 v0(kR, 0, 0), v1(kR * std::cos(2 * phi), kR * std::sin(2 * phi), 0);
  const Vec3 chord = (v1 - v0).normalized();
  const Vec3 p(v0.x() + u * chord.x(), v0.y() + u * chord.y(), z);
  for (const Pose& X : rigidTransforms(8)) {
    const Tube t = posed(X, t0);
    const Capsule c0{p - inner * radial, p + outer * radial, kCapR};
    const std::vector<Contact> cs = findContacts(transformed(X, c0), t.p_WV, t.triangles, {});
    ASSERT_FALSE(cs.empty());
    const Contact& d = deepest(cs);
    EXPECT_NEAR(d.depth, expected_depth, kLength);
    EXPECT_EQ(d.triangle, 2 * (10 * kAround + 0));  // lower triangle of quad (ring 10, j = 0)
    EXPECT_TRUE(near(X.inverse().rotate(d.normal_W), radial, kNormal));
    for (const Contact& c : cs) EXPECT_GE(c.depth, -1e-15);  // margin 0: only touching or deeper
  }
}

TEST(MeshContact, MarginSelectsTrianglesAndIdsAreDense) {
  const Tube t = makeTube();
  const Capsule c{Vec3(kApothem + 1e-3, 0.3e-3, 20e-3), Vec3(kApothem + 1e-3, 0.3e-3, 22e-3), 0.2e-3};
  const std::vector<Contact> none = findContacts(c, t.p_WV, t.triangles, {0, 0.5e-3});
  const std::vector<Contact> some = findContacts(c, t.p_WV, t.triangles, {0, 1.5e-3});
  EXPECT_TRUE(none.empty());
  ASSERT_FALSE(some.empty());
  for (int i = 0; i < static_cast<int>(some.size()); ++i) {
    EXPECT_EQ(some[i].id, i);
    EXPECT_LE(-some[i].depth, 1.5e-3);
    if (i > 0) {
      EXPECT_LT(some[i - 1].triangle, some[i].triangle);
    }
  }
}

TEST(MeshContact, BadInputThrowsNamingTheElement) {
  Tube t = makeTube();
  const Sphere s{Vec3(kR, 0, 10e-3), 0.5e-3};
  EXPECT_THROW(findContacts(s, t.p_WV, t.triangles, {0, -1.0}), InputError);
  t.triangles[5] = {0, 1, 99999};
  try {
    findContacts(s, t.p_WV, t.triangles, {});
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "triangle 5");
  }
  t = makeTube();
  t.triangles[0] = {0, 0, 1};  // collapsed, and within the sphere's bounds
  try {
    findContacts(Sphere{Vec3(kR, 0, 0.5e-3), 0.5e-3}, t.p_WV, t.triangles, {0, 1e-3});
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "triangle 0");
  }
  // The box overload runs the same checks.
  Box b;
  b.half_extents = Vec3(-1, 1, 1);
  EXPECT_THROW(findContacts(b, makeTube().p_WV, makeTube().triangles, {}), InputError);
}

}  // namespace
}  // namespace sutura::collision
