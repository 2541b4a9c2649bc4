#include <sutura/tissue/mesh.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

namespace sutura::tissue {
namespace {

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.vertices.resize(3, 4);
  m.vertices << 0, 1e-3, 0, 0,
                0, 0, 1e-3, 0,
                0, 0, 0, 1e-3;
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  return m;
}

std::string errorWhere(const TriangleMesh& m) {
  try {
    validateMesh(m, "m");
  } catch (const InputError& e) {
    return e.where();
  }
  return "";
}

TEST(Mesh, TetrahedronIsValidWithKnownVolume) {
  const TriangleMesh m = tetrahedron();
  EXPECT_NO_THROW(validateMesh(m));
  EXPECT_NEAR(signedVolume(m), 1e-9 / 6.0, 1e-24);
}

TEST(Mesh, RejectsEachDefectNamingTheElement) {
  TriangleMesh m = tetrahedron();
  m.triangles[2] = {1, 2, 7};
  EXPECT_EQ(errorWhere(m), "m: triangle 2");

  m = tetrahedron();
  m.vertices(1, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(errorWhere(m), "m: vertex 2");

  m = tetrahedron();
  m.triangles.pop_back();  // open
  EXPECT_NE(errorWhere(m).find("edge"), std::string::npos);

  m = tetrahedron();
  std::swap(m.triangles[1][0], m.triangles[1][1]);  // one flipped triangle
  EXPECT_NE(errorWhere(m).find("triangle"), std::string::npos);

  m = tetrahedron();
  for (Triangle& t : m.triangles) std::swap(t[0], t[1]);  // all flipped: inward normals
  EXPECT_EQ(errorWhere(m), "m: triangles");

  m = tetrahedron();
  m.vertices.col(3) = Vec3(0.5e-3, 0.5e-3, 0);  // apex in the base plane: zero-volume sliver
  m.vertices.col(1) = Vec3(1e-3, 0, 0);
  m.vertices.col(2) = Vec3(2e-3, 0, 0);  // base collinear: degenerate
  EXPECT_NE(errorWhere(m).find("triangle"), std::string::npos);

  m = tetrahedron();
  m.triangles[0] = {0, 0, 1};
  EXPECT_EQ(errorWhere(m), "m: triangle 0");
}

TEST(Mesh, RejectsNonManifoldVertex) {
  // Two tetrahedra sharing only vertex 0: closed, oriented, but vertex 0 has two fans.
  TriangleMesh a = tetrahedron();
  TriangleMesh m;
  m.vertices.resize(3, 7);
  m.vertices.leftCols(4) = a.vertices;
  m.vertices.rightCols(3) = -a.vertices.rightCols(3);
  m.triangles = a.triangles;
  // Mirrored copy: mirroring flips orientation, so swap two indices per triangle.
  for (Triangle t : a.triangles) {
    for (int& v : t) v = v == 0 ? 0 : v + 3;
    std::swap(t[1], t[2]);
    m.triangles.push_back(t);
  }
  EXPECT_EQ(errorWhere(m), "m: vertex 0");
}

TEST(Mesh, ObjRoundTripsToRoundOff) {
  const TriangleMesh vessel = makeVessel();
  const std::string path = (std::filesystem::temp_directory_path() / "sutura_test_roundtrip.obj").string();
  saveObj(path, vessel.vertices, vessel.triangles);
  const TriangleMesh back = loadObj(path);
  ASSERT_EQ(back.vertexCount(), vessel.vertexCount());
  ASSERT_EQ(back.triangles, vessel.triangles);
  // We write 17 digits, but tinyobjloader's number parser is not correctly
  // rounded: a few ulps (1e-17 m on millimetre coordinates) come back.
  EXPECT_LT((back.vertices - vessel.vertices).cwiseAbs().maxCoeff(), 1e-16);
  std::filesystem::remove(path);
}

TEST(Mesh, ShippedVesselAssetMatchesTheGenerator) {
  const TriangleMesh asset = loadObj(std::string(SUTURA_SOURCE_DIR) + "/assets/vessel.obj");
  const TriangleMesh generated = makeVessel();
  ASSERT_EQ(asset.triangles, generated.triangles);
  EXPECT_LT((asset.vertices - generated.vertices).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_NO_THROW(validateMesh(asset, "assets/vessel.obj"));
}

TEST(Mesh, ObjErrorsAreClear) {
  EXPECT_THROW(loadObj("/nonexistent/file.obj"), InputError);
  const std::string path = (std::filesystem::temp_directory_path() / "sutura_test_quad.obj").string();
  {
    std::ofstream f(path);
    f << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
  }
  try {
    loadObj(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("corners"), std::string::npos);
  }
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace sutura::tissue
