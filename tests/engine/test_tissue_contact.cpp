// Tissue-tissue contact in the engine (scene block "tissue_contact"): two closed
// boxes of one mesh, 0.08 mm apart, the lower one clamped at its bottom face, the
// upper one at its top face; loads pull the upper box's bottom face down onto the
// lower box's top face.
#include <sutura/engine/world.hpp>

#include "support/box_surface.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

namespace sutura {
namespace {

constexpr double kHalf = 1e-3;   // m, half extent of each box
constexpr double kGap = 0.08e-3;  // m, between the boxes at rest
constexpr int kDiv = 4;           // quads per box edge

struct TwoBoxes {
  std::string obj_path;
  int lower_count = 0;
  std::vector<int> lower_top, upper_bottom;  // the facing faces' inner vertices, in matching order
};

// The vertices strictly inside the face z = `z` of a box (of `count` vertices
// numbered from `offset`), ordered by (x, y) so two facing faces pair up.
std::vector<int> faceInterior(const Points3& x, int offset, double z) {
  std::vector<int> out;
  const double edge = kHalf - 1e-9 * kHalf;
  for (int i = 0; i < x.cols(); ++i) {
    const Vec3 p = x.col(i);
    if (std::abs(p.z() - z) < 1e-9 * kHalf && std::abs(p.x()) < edge && std::abs(p.y()) < edge) out.push_back(i);
  }
  std::sort(out.begin(), out.end(), [&](int a, int b) {
    return std::make_pair(x(0, a), x(1, a)) < std::make_pair(x(0, b), x(1, b));
  });
  for (int& v : out) v += offset;
  return out;
}

TwoBoxes writeTwoBoxes() {
  const Vec3 h = Vec3::Constant(kHalf);
  const test::BoxSurface lower = test::boxSurface(Vec3::Zero(), h, kDiv);
  const test::BoxSurface upper = test::boxSurface(Vec3(0, 0, 2 * kHalf + kGap), h, kDiv);
  TwoBoxes out;
  // One file per test: ctest runs this file's tests in parallel processes, and a
  // shared path let one test read the file while another was rewriting it.
  out.obj_path = std::string(SUTURA_BINARY_DIR) + "/tissue_contact_two_boxes_" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".obj";
  out.lower_count = static_cast<int>(lower.x.cols());
  out.lower_top = faceInterior(lower.x, 0, kHalf);
  out.upper_bottom = faceInterior(upper.x, out.lower_count, kHalf + kGap);
  std::ofstream f(out.obj_path);
  f.precision(17);
  for (const test::BoxSurface* b : {&lower, &upper})
    for (Eigen::Index i = 0; i < b->x.cols(); ++i) f << "v " << b->x(0, i) << ' ' << b->x(1, i) << ' ' << b->x(2, i) << '\n';
  int offset = 0;
  for (const test::BoxSurface* b : {&lower, &upper}) {
    for (const Triangle& t : b->triangles) f << "f " << t[0] + offset + 1 << ' ' << t[1] + offset + 1 << ' ' << t[2] + offset + 1 << '\n';
    offset += static_cast<int>(b->x.cols());
  }
  return out;
}

constexpr double kStiffness = 500.0;  // N/m
constexpr double kLoadEach = 0.02;    // N per loaded vertex

std::string sceneJson(const TwoBoxes& boxes, const std::string& tissue_contact) {
  std::string loads;
  // A negative vertex_normal load pulls outward: the bottom face sags toward the lower box.
  for (int v : boxes.upper_bottom) {
    if (!loads.empty()) loads += ",";
    loads += R"({"vertex": )" + std::to_string(v) + R"(, "force": )" + std::to_string(-kLoadEach) + R"(, "profile": "ramp", "ramp_time": 0.05})";
  }
  return R"({"tissue": {"mesh": {"asset": ")" + boxes.obj_path +
         R"("}, "material": {"youngs_modulus": 1.0e6, "thickness": 0.0005},
             "pins": [{"kind": "box", "box_min": [-1, -1, -1], "box_max": [1, 1, -0.0009]},
                      {"kind": "box", "box_min": [-1, -1, 0.00298], "box_max": [1, 1, 1]}]},
           "time_step": 0.001, "loads": [)" + loads + "]" + tissue_contact + "}";
}

// Deepest overlap of the two facing faces: each inner vertex of the upper box's
// bottom face against the lower top face's vertex under it at rest (the grids
// match, and the loads move them along z only, up to the faces' small in-plane sag).
double worstOverlap(const World& world, const TwoBoxes& boxes) {
  const Points3& x = *world.renderData().positions;
  double worst = -INFINITY;
  for (std::size_t k = 0; k < boxes.lower_top.size(); ++k)
    worst = std::max(worst, x(2, boxes.lower_top[k]) - x(2, boxes.upper_bottom[k]));
  return worst;
}

TEST(TissueContactScene, OffByDefaultThePartsPassThrough) {
  const TwoBoxes boxes = writeTwoBoxes();
  World world = World::fromSceneJson(sceneJson(boxes, ""));
  for (int k = 0; k < 300; ++k) ASSERT_TRUE(world.step());
  EXPECT_FALSE(world.tissueContact().active);
  // Nothing holds the faces apart: the upper one sags through the lower one.
  EXPECT_GT(worstOverlap(world, boxes), 0.1e-3);
}

TEST(TissueContactScene, PressedBlocksStopAtThePenaltyDepthAndBalance) {
  const TwoBoxes boxes = writeTwoBoxes();
  World world = World::fromSceneJson(
      sceneJson(boxes, R"(, "tissue_contact": {"stiffness": )" + std::to_string(kStiffness) + R"(, "margin": 0.0002})"));
  const double load = kLoadEach * static_cast<double>(boxes.upper_bottom.size());
  // The whole load on a single spring would sink it by load / k; sharing it over
  // the face's vertices, the parts never get that deep.
  const double penalty_depth = load / kStiffness;
  double worst_overlap = 0.0, worst_defect = 0.0;  // defect: |net contact force| / contact force
  std::vector<double> solve_us;  // the solve stage of the steps with pushing pairs (printed, not asserted)
  for (int k = 0; k < 600; ++k) {
    ASSERT_TRUE(world.step()) << "step " << k;
    if (world.tissueContact().pushing > 0)
      for (const Profile::Stage& s : world.lastProfile().stages)
        if (std::string(s.name) == "solve") solve_us.push_back(s.microseconds);
    const TissueContactReadout c = world.tissueContact();
    if (c.normal_force > 0.0) worst_defect = std::max(worst_defect, (c.on_vertices_W + c.on_triangles_W).norm() / c.normal_force);
    worst_overlap = std::max(worst_overlap, worstOverlap(world, boxes));
    EXPECT_LE(world.tissueContact().max_depth, penalty_depth) << "step " << k;
  }
  EXPECT_LT(worst_overlap, penalty_depth);
  const TissueContactReadout r = world.tissueContact();
  ASSERT_TRUE(r.active);
  EXPECT_GT(r.pushing, 10);
  EXPECT_GT(r.max_depth, 0.0);
  // Settled: the contact carries part of the pull (the upper box's own wall and
  // clamp hold the rest), pushing the faces apart.
  const Vec3 up = r.on_vertices_W + r.on_triangles_W;
  std::sort(solve_us.begin(), solve_us.end());
  std::printf("pushing %d, max depth %.3e m, overlap %.3e m, normal %.9e N, net %.3e N (worst over the steps %.2e of the contact force), load %.3e N\n",
              r.pushing, r.max_depth, worst_overlap, r.normal_force, up.norm(), worst_defect, load);
  if (!solve_us.empty())
    std::printf("solve with contact: %zu steps, median %.1f us\n", solve_us.size(), solve_us[solve_us.size() / 2]);
  EXPECT_GT(r.normal_force, 0.1 * load);
  EXPECT_LT(r.normal_force, load);
  // ... and Newton's third law to round-off, within every step: each pair is one
  // 4-node spring, weights (b0, b1, b2, -1) summing to zero
  // (engine/src/tissue_contact_stage.hpp). (Split into a vertex and a triangle
  // spring against each other's start-of-step position, the defect was 1.5e-4 of
  // the contact force.)
  EXPECT_LT(up.norm(), 1e-12 * r.normal_force);
  EXPECT_LT(worst_defect, 1e-12);
  EXPECT_EQ(world.takeEvents().size(), 0u);
  // The facing faces' rims (cube edges, sharp) come within the margin edge to edge
  // too; the load pulls the faces' insides, so the rims stay apart and do not push.
  EXPECT_GT(r.edge_contacts, 0);
  EXPECT_EQ(r.edge_pushing, 0);
}

// With edge contact off the rims carry nothing and the vertex pairs take it all.
TEST(TissueContactScene, EdgeContactCanBeTurnedOff) {
  const TwoBoxes boxes = writeTwoBoxes();
  World world = World::fromSceneJson(sceneJson(
      boxes, R"(, "tissue_contact": {"stiffness": )" + std::to_string(kStiffness) + R"(, "margin": 0.0002, "edge_contact": false})"));
  for (int k = 0; k < 300; ++k) ASSERT_TRUE(world.step()) << "step " << k;
  const TissueContactReadout r = world.tissueContact();
  EXPECT_GT(r.pushing, 10);
  EXPECT_EQ(r.edge_contacts, 0);
  EXPECT_EQ(r.edge_normal_force, 0.0);
}

// The same press on the LR and hybrid bodies: the pairs' vertices count as
// loads (the region forms around them), the 4-node springs map onto the region
// system, and the balance holds to round-off there too.
TEST(TissueContactScene, OnLocalizedBodiesTheBlocksStopAndBalanceToo) {
  const TwoBoxes boxes = writeTwoBoxes();
  const double load = kLoadEach * static_cast<double>(boxes.upper_bottom.size());
  const double penalty_depth = load / kStiffness;
  for (const std::string model : {"lr", "hybrid"}) {
    SCOPED_TRACE(model);
    std::string json = sceneJson(boxes, R"(, "tissue_contact": {"stiffness": )" + std::to_string(kStiffness) +
                                             R"(, "margin": 0.0002})");
    json.replace(json.find(R"("pins")"), 0, R"("model": ")" + model + R"(", )");
    // Boxes are not vessels: a piece of them has no clamped end along its
    // centerline to calibrate against, so the hybrid's centerline is given.
    if (model == "hybrid")
      json.replace(json.find(R"("pins")"), 0,
                   R"("centerline": {"stretch_stiffness": 1.0e4, "bending_stiffness": 3.0e4, "radial_stiffness": 0.05}, )");
    World world = World::fromSceneJson(json);
    double worst_overlap = 0.0, worst_defect = 0.0;
    for (int k = 0; k < 600; ++k) {
      ASSERT_TRUE(world.step()) << "step " << k;
      const TissueContactReadout c = world.tissueContact();
      if (c.normal_force > 0.0) worst_defect = std::max(worst_defect, (c.on_vertices_W + c.on_triangles_W).norm() / c.normal_force);
      worst_overlap = std::max(worst_overlap, worstOverlap(world, boxes));
    }
    const TissueContactReadout r = world.tissueContact();
    std::printf("%s: pushing %d, max depth %.3e m, overlap %.3e m, normal %.6e N, worst net %.2e of the contact force, "
                "%zu vertices simulated\n",
                model.c_str(), r.pushing, r.max_depth, worst_overlap, r.normal_force, worst_defect,
                world.regionVertices().size());
    EXPECT_GT(r.pushing, 10);
    EXPECT_LT(worst_overlap, penalty_depth);
    EXPECT_GT(r.normal_force, 0.1 * load);
    EXPECT_LT(worst_defect, 1e-12);
  }
}

TEST(TissueContactScene, BadInputNamesTheField) {
  const TwoBoxes boxes = writeTwoBoxes();
  auto errorAt = [&](const std::string& block, const std::string& model = "") {
    std::string json = sceneJson(boxes, block);
    if (!model.empty()) json.replace(json.find(R"("pins")"), 0, R"("model": ")" + model + R"(", )");
    try {
      (void)parseScene(json, "/");
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("no error");
  };
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"stiffness": 0})"), "/tissue_contact/stiffness");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"stiffness": -5})"), "/tissue_contact/stiffness");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"margin": -1e-4})"), "/tissue_contact/margin");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"max_depth": -1e-4})"), "/tissue_contact/max_depth");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"exclusion_rings": 0})"), "/tissue_contact/exclusion_rings");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"same_component": 1})"), "/tissue_contact/same_component");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"feature_angle": 4})"), "/tissue_contact/feature_angle");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"edge_contact": "yes"})"), "/tissue_contact/edge_contact");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {"stifness": 5})"), "/tissue_contact/stifness");
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {})", "lr"), "no error");  // allowed on LR and hybrid since d8f5fc7
  EXPECT_EQ(errorAt(R"(, "tissue_contact": {})"), "no error");
}

}  // namespace
}  // namespace sutura
