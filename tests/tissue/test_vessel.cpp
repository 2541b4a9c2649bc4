#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace sutura::tissue {
namespace {

TEST(Vessel, DefaultHasThePapersCounts) {
  const TriangleMesh mesh = makeVessel();
  EXPECT_EQ(mesh.vertexCount(), 1142);
  EXPECT_EQ(mesh.triangleCount(), 2280);
  // Closed genus-0 surface: V - E + F = 2.
  const auto edges = buildEdges(mesh);
  EXPECT_EQ(mesh.vertexCount() - static_cast<int>(edges.size()) + mesh.triangleCount(), 2);
}

TEST(Vessel, IsClosedManifoldAndOutward) {
  const TriangleMesh mesh = makeVessel();
  EXPECT_NO_THROW(validateMesh(mesh, "vessel"));
  for (const MeshEdge& e : buildEdges(mesh)) {
    ASSERT_GE(e.tri1, 0) << "edge " << e.v0 << "-" << e.v1;
  }
  // The enclosed volume of the faceted tube: a regular 20-gon prism (caps are flat).
  const VesselDef def;
  const double polygon_area = 0.5 * def.around * def.radius * def.radius * std::sin(2 * std::numbers::pi / def.around);
  // Staggered rings make each band an antiprism-like strip whose volume differs
  // slightly from the prism; 1% bounds it for 20 points around.
  EXPECT_NEAR(signedVolume(mesh), polygon_area * def.length, 0.01 * polygon_area * def.length);
  // Every side vertex normal points away from the axis (end rings tilt toward their cap).
  const Points3 normals = vertexNormals(mesh.vertices, mesh.triangles);
  for (int i = 0; i < def.around * def.rings; ++i) {
    Vec3 radial = mesh.vertices.col(i);
    radial.z() = 0;
    EXPECT_GT(normals.col(i).dot(radial.normalized()), 0.3) << "vertex " << i;
  }
}

TEST(Vessel, SideTrianglesAreWellShaped) {
  const TriangleMesh mesh = makeVessel();
  const VesselDef def;
  double min_angle = 180.0;
  for (int t = 0; t < 2 * def.around * (def.rings - 1); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = mesh.vertices.col(tri[(k + 1) % 3]) - mesh.vertices.col(tri[k]);
      const Vec3 b = mesh.vertices.col(tri[(k + 2) % 3]) - mesh.vertices.col(tri[k]);
      min_angle = std::min(min_angle, std::acos(a.normalized().dot(b.normalized())) * 180.0 / std::numbers::pi);
    }
  }
  EXPECT_GT(min_angle, 45.0);
}

TEST(Vessel, BadDefinitionsNameTheField) {
  VesselDef def;
  def.around = 2;
  try {
    makeVessel(def);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("around"), std::string::npos) << e.what();
  }
  def = VesselDef{};
  def.radius = -1e-3;
  EXPECT_THROW(makeVessel(def), InputError);
}

}  // namespace
}  // namespace sutura::tissue
