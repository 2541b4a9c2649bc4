// Scene loading: a full scene parses into the expected defs, omitted fields
// take the struct defaults, and every class of bad input is an InputError whose
// where() is the exact JSON pointer of the offending field.
#include <sutura/engine/scene.hpp>
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <string>

namespace sutura {
namespace {

InputError expectInputError(const std::function<void()>& call) {
  try {
    call();
  } catch (const InputError& error) {
    return error;
  }
  ADD_FAILURE() << "expected an InputError";
  return InputError("<none>", "no error thrown");
}

InputError parseError(const std::string& json_text) {
  return expectInputError([&] { parseScene(json_text, "/scenes"); });
}

// where() of the error a scene raises.
std::string errorAt(const std::string& json_text) { return parseError(json_text).where(); }

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// Every field set to a non-default value.
constexpr const char* kFullScene = R"({
  "name": "full",
  "tissue": {
    "mesh": {"asset": "meshes/vessel.obj"},
    "material": {"youngs_modulus": 2.5e6, "poisson_ratio": 0.3, "thickness": 0.8e-3,
                 "density": 1100, "damping_ratio": 0.1, "nodal_drag": 1e-4},
    "model": "hybrid",
    "integrator": {"kind": "fast_implicit", "substeps": 4, "newton_tolerance": 1e-7,
                   "max_newton_iterations": 10, "chord_iterations": 3, "max_speed": 5.0},
    "pins": [
      {"kind": "ends", "end_extent": 0.002},
      {"kind": "vertices", "vertices": [0, 5, 1141]},
      {"kind": "box", "box_min": [-0.01, -0.01, 0], "box_max": [0.01, 0.01, 0.003]}
    ]
  },
  "time_step": 5e-4,
  "duration": 2.0,
  "gravity": [0, -9.81, 0],
  "loads": [
    {"target": "vertex_normal", "vertex": 570, "force": 0.2, "profile": "ramp",
     "start": 0.1, "ramp_time": 0.5, "end": 1.5},
    {"target": "random_vertices", "count": 7, "seed": 18446744073709551615,
     "direction": [0, 0, -2], "force": -0.03, "start": 0.25}
  ],
  "outputs": {"trace": false, "summary": true, "final_mesh": false}
})";

TEST(SceneParseTest, FullSceneFillsEveryField) {
  const SceneDef scene = parseScene(kFullScene, "/data/scenes");
  EXPECT_EQ(scene.name, "full");
  EXPECT_EQ(scene.base_dir, "/data/scenes");
  EXPECT_EQ(scene.tissue.mesh_asset, "/data/scenes/meshes/vessel.obj");

  const tissue::MaterialDef& m = scene.tissue.material;
  EXPECT_EQ(m.youngs_modulus, 2.5e6);
  EXPECT_EQ(m.poisson_ratio, 0.3);
  EXPECT_EQ(m.thickness, 0.8e-3);
  EXPECT_EQ(m.density, 1100.0);
  EXPECT_EQ(m.damping_ratio, 0.1);
  EXPECT_EQ(m.nodal_drag, 1e-4);
  EXPECT_EQ(scene.tissue.model, ModelKind::kHybrid);

  const tissue::IntegratorDef& integrator = scene.tissue.integrator;
  EXPECT_EQ(integrator.kind, tissue::IntegratorKind::kFastImplicit);
  EXPECT_EQ(integrator.substeps, 4);
  EXPECT_EQ(integrator.newton_tolerance, 1e-7);
  EXPECT_EQ(integrator.max_newton_iterations, 10);
  EXPECT_EQ(integrator.chord_iterations, 3);
  EXPECT_EQ(integrator.max_speed, 5.0);

  ASSERT_EQ(scene.tissue.pins.size(), 3u);
  EXPECT_EQ(scene.tissue.pins[0].kind, PinDef::Kind::kEnds);
  EXPECT_EQ(scene.tissue.pins[0].end_extent, 0.002);
  EXPECT_EQ(scene.tissue.pins[1].kind, PinDef::Kind::kVertices);
  EXPECT_EQ(scene.tissue.pins[1].vertices, (std::vector<int>{0, 5, 1141}));
  EXPECT_EQ(scene.tissue.pins[2].kind, PinDef::Kind::kBox);
  EXPECT_EQ(scene.tissue.pins[2].box_min, Vec3(-0.01, -0.01, 0));
  EXPECT_EQ(scene.tissue.pins[2].box_max, Vec3(0.01, 0.01, 0.003));

  EXPECT_EQ(scene.time_step, 5e-4);
  EXPECT_EQ(scene.duration, 2.0);
  EXPECT_EQ(scene.gravity, Vec3(0, -9.81, 0));

  ASSERT_EQ(scene.loads.size(), 2u);
  const LoadDef& poke = scene.loads[0];
  EXPECT_EQ(poke.target, LoadDef::Target::kVertexNormal);
  EXPECT_EQ(poke.vertex, 570);
  EXPECT_EQ(poke.force, 0.2);
  EXPECT_EQ(poke.profile, LoadDef::Profile::kRamp);
  EXPECT_EQ(poke.start, 0.1);
  EXPECT_EQ(poke.ramp_time, 0.5);
  EXPECT_EQ(poke.end, 1.5);
  const LoadDef& random = scene.loads[1];
  EXPECT_EQ(random.target, LoadDef::Target::kRandomVertices);
  EXPECT_EQ(random.count, 7);
  EXPECT_EQ(random.seed, 18446744073709551615ull);
  EXPECT_EQ(random.direction, Vec3(0, 0, -1));  // normalised on load
  EXPECT_EQ(random.force, -0.03);
  EXPECT_EQ(random.profile, LoadDef::Profile::kStep);
  EXPECT_EQ(random.start, 0.25);
  EXPECT_TRUE(std::isinf(random.end));

  EXPECT_FALSE(scene.outputs.trace);
  EXPECT_TRUE(scene.outputs.summary);
  EXPECT_FALSE(scene.outputs.final_mesh);

  EXPECT_NO_THROW(validate(scene));
}

TEST(SceneParseTest, OmittedFieldsTakeStructDefaults) {
  const SceneDef scene = parseScene(R"({"tissue": {}})");
  const SceneDef defaults;
  EXPECT_EQ(scene.name, defaults.name);
  EXPECT_EQ(scene.base_dir, ".");
  EXPECT_TRUE(scene.tissue.mesh_asset.empty());
  EXPECT_EQ(scene.tissue.vessel.radius, tissue::VesselDef{}.radius);
  EXPECT_EQ(scene.tissue.vessel.length, tissue::VesselDef{}.length);
  EXPECT_EQ(scene.tissue.vessel.rings, tissue::VesselDef{}.rings);
  EXPECT_EQ(scene.tissue.vessel.around, tissue::VesselDef{}.around);
  EXPECT_EQ(scene.tissue.material.youngs_modulus, tissue::MaterialDef{}.youngs_modulus);
  EXPECT_EQ(scene.tissue.material.poisson_ratio, tissue::MaterialDef{}.poisson_ratio);
  EXPECT_EQ(scene.tissue.material.thickness, tissue::MaterialDef{}.thickness);
  EXPECT_EQ(scene.tissue.material.density, tissue::MaterialDef{}.density);
  EXPECT_EQ(scene.tissue.material.damping_ratio, tissue::MaterialDef{}.damping_ratio);
  EXPECT_EQ(scene.tissue.material.nodal_drag, tissue::MaterialDef{}.nodal_drag);
  EXPECT_EQ(scene.tissue.model, ModelKind::kSurface);
  EXPECT_EQ(scene.tissue.integrator.kind, tissue::IntegratorKind::kImplicitEuler);
  EXPECT_EQ(scene.tissue.integrator.substeps, 1);
  EXPECT_TRUE(scene.tissue.pins.empty());
  EXPECT_EQ(scene.time_step, defaults.time_step);
  EXPECT_EQ(scene.duration, defaults.duration);
  EXPECT_EQ(scene.gravity, Vec3::Zero());
  EXPECT_TRUE(scene.loads.empty());
  EXPECT_TRUE(scene.outputs.trace);
  EXPECT_TRUE(scene.outputs.summary);
  EXPECT_TRUE(scene.outputs.final_mesh);
}

TEST(SceneParseTest, PartialObjectsKeepDefaultsForTheRest) {
  const SceneDef scene = parseScene(R"({
    "tissue": {"mesh": {"vessel": {"rings": 10}}, "material": {"youngs_modulus": 3e6},
               "pins": [{}]},
    "loads": [{}, {"target": "random_vertices"}]
  })");
  EXPECT_EQ(scene.tissue.vessel.rings, 10);
  EXPECT_EQ(scene.tissue.vessel.around, 20);
  EXPECT_EQ(scene.tissue.vessel.radius, 3.0e-3);
  EXPECT_EQ(scene.tissue.material.youngs_modulus, 3e6);
  EXPECT_EQ(scene.tissue.material.density, 1060.0);
  ASSERT_EQ(scene.tissue.pins.size(), 1u);
  EXPECT_EQ(scene.tissue.pins[0].kind, PinDef::Kind::kEnds);
  EXPECT_EQ(scene.tissue.pins[0].end_extent, 0.0);
  ASSERT_EQ(scene.loads.size(), 2u);
  EXPECT_EQ(scene.loads[0].target, LoadDef::Target::kVertexNormal);
  EXPECT_EQ(scene.loads[0].vertex, 0);
  EXPECT_EQ(scene.loads[0].force, 0.05);
  EXPECT_EQ(scene.loads[1].count, 10);
  EXPECT_EQ(scene.loads[1].seed, 1u);
  EXPECT_EQ(scene.loads[1].direction, Vec3(0, -1, 0));
}

TEST(SceneParseTest, EnumNamesMapToEveryValue) {
  EXPECT_EQ(parseScene(R"({"tissue": {"model": "surface"}})").tissue.model, ModelKind::kSurface);
  EXPECT_EQ(parseScene(R"({"tissue": {"model": "lr"}})").tissue.model, ModelKind::kLocalized);
  EXPECT_EQ(parseScene(R"({"tissue": {"model": "hybrid"}})").tissue.model, ModelKind::kHybrid);
  EXPECT_EQ(parseScene(R"({"tissue": {"integrator": {"kind": "symplectic_euler"}}})").tissue.integrator.kind,
            tissue::IntegratorKind::kSymplecticEuler);
  EXPECT_EQ(parseScene(R"({"tissue": {"integrator": {"kind": "linearly_implicit"}}})").tissue.integrator.kind,
            tissue::IntegratorKind::kLinearlyImplicit);
  EXPECT_STREQ(toString(ModelKind::kSurface), "surface");
  EXPECT_STREQ(toString(ModelKind::kLocalized), "lr");
  EXPECT_STREQ(toString(ModelKind::kHybrid), "hybrid");
}

TEST(SceneParseTest, AssetPathsResolveAgainstBaseDir) {
  EXPECT_EQ(parseScene(R"({"tissue": {"mesh": {"asset": "../meshes/a.obj"}}})", "/data/scenes").tissue.mesh_asset,
            "/data/meshes/a.obj");
  EXPECT_EQ(parseScene(R"({"tissue": {"mesh": {"asset": "/abs/b.obj"}}})", "/data/scenes").tissue.mesh_asset,
            "/abs/b.obj");
  EXPECT_EQ(parseScene(R"({"tissue": {"mesh": {"asset": "c.obj"}}})", "rel").tissue.mesh_asset, "rel/c.obj");
}

TEST(SceneParseTest, IntegralFloatsAreIntegers) {
  const SceneDef scene = parseScene(R"({"tissue": {"mesh": {"vessel": {"rings": 1e1, "around": 8.0}}}})");
  EXPECT_EQ(scene.tissue.vessel.rings, 10);
  EXPECT_EQ(scene.tissue.vessel.around, 8);
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"vessel": {"rings": 10.5}}}})"), "/tissue/mesh/vessel/rings");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"vessel": {"rings": 1e10}}}})"), "/tissue/mesh/vessel/rings");
}

TEST(SceneParseTest, BoundaryValuesAccepted) {
  // duration 0 (build only), a flat pin box, zero ramp time, end == start, max time step.
  EXPECT_NO_THROW(parseScene(R"({"tissue": {"pins": [{"kind": "box", "box_min": [0, 0, 0], "box_max": [1, 1, 0]}]},
                                 "duration": 0, "time_step": 0.1,
                                 "loads": [{"profile": "ramp", "ramp_time": 0, "start": 0.5, "end": 0.5}]})"));
}

// --- Error classes: where() is the JSON pointer ---------------------------

TEST(SceneErrorTest, MalformedJsonReportsBytePosition) {
  const InputError error = parseError(R"({"tissue": {}, })");
  EXPECT_EQ(error.where(), "");
  EXPECT_TRUE(contains(error.what(), "malformed JSON at byte 16: parse error at line 1, column 16")) << error.what();
  EXPECT_EQ(errorAt(""), "");
  EXPECT_EQ(errorAt("{\"tissue\": {"), "");
  EXPECT_EQ(errorAt(R"({"tissue": {}} trailing)"), "");
  EXPECT_EQ(errorAt("{\"name\": \"\xff\", \"tissue\": {}}"), "");  // invalid UTF-8
}

TEST(SceneErrorTest, TopLevelMustBeAnObject) {
  EXPECT_EQ(errorAt("[1, 2]"), "");
  EXPECT_EQ(errorAt("null"), "");
  EXPECT_EQ(errorAt("42"), "");
}

TEST(SceneErrorTest, MissingTissue) {
  const InputError error = parseError(R"({"time_step": 1e-3})");
  EXPECT_EQ(error.where(), "/tissue");
  EXPECT_TRUE(contains(error.what(), "missing")) << error.what();
}

TEST(SceneErrorTest, UnknownFieldsAtEveryDepth) {
  const InputError top = parseError(R"({"tissue": {}, "time_stpe": 1e-3})");
  EXPECT_EQ(top.where(), "/time_stpe");
  EXPECT_TRUE(contains(top.what(), "did you mean \"time_step\"")) << top.what();
  EXPECT_TRUE(contains(top.what(), "allowed: name, tissue, time_step, duration, gravity, loads, outputs"))
      << top.what();
  EXPECT_EQ(errorAt(R"({"tissue": {"materials": {}}})"), "/tissue/materials");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"youngs_modulus": 1e6, "young": 2}}})"), "/tissue/material/young");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"vessel": {"radius": 3e-3, "rings ": 5}}}})"),
            "/tissue/mesh/vessel/rings ");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{}, {"kind": "ends", "extent": 0.001}]}})"), "/tissue/pins/1/extent");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{}, {}, {"forc": 1}]})"), "/loads/2/forc");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "outputs": {"trace": true, "video": true}})"), "/outputs/video");
  EXPECT_EQ(errorAt(R"({"tissue": {"integrator": {"tolerance": 1e-6}}})"), "/tissue/integrator/tolerance");
  // base_dir comes from the file's location, never from the file.
  EXPECT_EQ(errorAt(R"({"tissue": {}, "base_dir": "/tmp"})"), "/base_dir");
}

TEST(SceneErrorTest, UnknownKeyIsEscapedInPointer) {
  EXPECT_EQ(errorAt(R"({"tissue": {}, "a/b~c": 1})"), "/a~1b~0c");
}

TEST(SceneErrorTest, DuplicateKeyIsNotSilentlyOverwritten) {
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"density": 1000, "density": 1}}})"), "/tissue/material/density");
}

TEST(SceneErrorTest, FieldsOfAnotherKindAreRejected) {
  const InputError error = parseError(R"({"tissue": {"pins": [{"kind": "ends", "vertices": [1]}]}})");
  EXPECT_EQ(error.where(), "/tissue/pins/0/vertices");
  EXPECT_TRUE(contains(error.what(), "does not apply")) << error.what();
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"target": "vertex_normal", "count": 3}]})"), "/loads/0/count");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"target": "random_vertices", "vertex": 3}]})"), "/loads/0/vertex");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"ramp_time": 0.1}]})"), "/loads/0/ramp_time");
  // Only implicit Euler iterates a free step, so only it can linearise one.
  const InputError linearize = parseError(
      R"({"tissue": {"integrator": {"kind": "fast_implicit", "linearize_free_motion": true}}})");
  EXPECT_EQ(linearize.where(), "/tissue/integrator/linearize_free_motion");
  EXPECT_TRUE(contains(linearize.what(), "implicit_euler only")) << linearize.what();
  const SceneDef accepted =
      parseScene(R"({"tissue": {"integrator": {"kind": "implicit_euler", "linearize_free_motion": true}}})");
  EXPECT_TRUE(accepted.tissue.integrator.linearize_free_motion);
}

TEST(SceneErrorTest, WrongTypes) {
  const InputError e = parseError(R"({"tissue": {"material": {"youngs_modulus": "1e6"}}})");
  EXPECT_EQ(e.where(), "/tissue/material/youngs_modulus");
  EXPECT_TRUE(contains(e.what(), "expected a number")) << e.what();
  EXPECT_EQ(errorAt(R"({"tissue": []})"), "/tissue");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": null}})"), "/tissue/material");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "time_step": true})"), "/time_step");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "name": 7})"), "/name");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "outputs": {"trace": 1}})"), "/outputs/trace");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "gravity": [0, -9.81]})"), "/gravity");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "gravity": [0, "down", 0]})"), "/gravity/1");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": {}})"), "/loads");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [3]})"), "/loads/0");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"seed": -1}]})"), "/loads/0/seed");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": {}}})"), "/tissue/pins");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "vertices", "vertices": [1, "2"]}]}})"),
            "/tissue/pins/0/vertices/1");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"asset": 5}}})"), "/tissue/mesh/asset");
  EXPECT_EQ(errorAt(R"({"tissue": {"integrator": {"kind": 1}}})"), "/tissue/integrator/kind");
  EXPECT_EQ(errorAt(R"({"tissue": {"integrator": {"linearize_free_motion": 1}}})"),
            "/tissue/integrator/linearize_free_motion");
}

TEST(SceneErrorTest, MeshNeedsExactlyOneSource) {
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {}}})"), "/tissue/mesh");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"asset": "a.obj", "vessel": {}}}})"), "/tissue/mesh");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"asset": ""}}})"), "/tissue/mesh/asset");
}

TEST(SceneErrorTest, NonPositiveStiffnessAndMass) {
  const InputError e = parseError(R"({"tissue": {"material": {"youngs_modulus": -1e6}}})");
  EXPECT_EQ(e.where(), "/tissue/material/youngs_modulus");
  EXPECT_TRUE(contains(e.what(), "got -1e+06 Pa")) << e.what();
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"youngs_modulus": 0}}})"), "/tissue/material/youngs_modulus");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"thickness": 0}}})"), "/tissue/material/thickness");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"thickness": -0.5e-3}}})"), "/tissue/material/thickness");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"density": 0}}})"), "/tissue/material/density");
  EXPECT_EQ(errorAt(R"({"tissue": {"material": {"poisson_ratio": 0.5}}})"), "/tissue/material/poisson_ratio");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"vessel": {"radius": 0}}}})"), "/tissue/mesh/vessel/radius");
  EXPECT_EQ(errorAt(R"({"tissue": {"mesh": {"vessel": {"around": 2}}}})"), "/tissue/mesh/vessel/around");
  EXPECT_EQ(errorAt(R"({"tissue": {"integrator": {"substeps": 0}}})"), "/tissue/integrator/substeps");
}

TEST(SceneErrorTest, BadGrowthTolerance) {
  EXPECT_EQ(errorAt(R"({"tissue": {"localization": {"growth_tolerance": -1e-6}}})"), "/tissue/localization/growth_tolerance");
  EXPECT_EQ(errorAt(R"({"tissue": {"localization": {"growth_tolerance": "50um"}}})"), "/tissue/localization/growth_tolerance");
  const SceneDef ok = parseScene(R"({"tissue": {"localization": {"growth_tolerance": 5e-5}}})");
  EXPECT_EQ(ok.tissue.localization.growth_tolerance, 5e-5);
}

TEST(SceneErrorTest, BadTimeStep) {
  EXPECT_EQ(errorAt(R"({"tissue": {}, "time_step": 0})"), "/time_step");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "time_step": -1e-3})"), "/time_step");
  const InputError huge = parseError(R"({"tissue": {}, "time_step": 1})");
  EXPECT_EQ(huge.where(), "/time_step");
  EXPECT_TRUE(contains(huge.what(), "too large")) << huge.what();
  EXPECT_EQ(errorAt(R"({"tissue": {}, "time_step": 0.1000001})"), "/time_step");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "duration": -0.1})"), "/duration");
  // 10^12 steps would run for days: a unit mistake.
  EXPECT_EQ(errorAt(R"({"tissue": {}, "duration": 1e9, "time_step": 1e-3})"), "/duration");
}

TEST(SceneErrorTest, InfiniteNumberNamesItsPointer) {
  const InputError e = parseError(R"({"tissue": {"material": {"density": 1e999}}})");
  EXPECT_EQ(e.where(), "/tissue/material/density");
  EXPECT_TRUE(contains(e.what(), "1e999")) << e.what();
  EXPECT_EQ(errorAt(R"({"tissue": {}, "gravity": [0, -1e999, 0]})"), "/gravity/1");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{}, {"end": 1e400}]})"), "/loads/1/end");
}

TEST(SceneErrorTest, BadEnumStringListsValidValues) {
  const InputError e = parseError(R"({"tissue": {"model": "Hybrid"}})");
  EXPECT_EQ(e.where(), "/tissue/model");
  EXPECT_TRUE(contains(e.what(), "\"surface\", \"lr\", \"hybrid\"")) << e.what();
  EXPECT_EQ(errorAt(R"({"tissue": {"integrator": {"kind": "rk4"}}})"), "/tissue/integrator/kind");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "ring"}]}})"), "/tissue/pins/0/kind");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"target": "vertex"}]})"), "/loads/0/target");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"profile": "sine"}]})"), "/loads/0/profile");
}

TEST(SceneErrorTest, BadLoads) {
  const InputError zero = parseError(R"({"tissue": {}, "loads": [{"target": "random_vertices", "direction": [0, 0, 0]}]})");
  EXPECT_EQ(zero.where(), "/loads/0/direction");
  EXPECT_TRUE(contains(zero.what(), "non-zero")) << zero.what();
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"target": "random_vertices", "count": 0}]})"), "/loads/0/count");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"vertex": -1}]})"), "/loads/0/vertex");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{}, {}, {"start": 1, "end": 0.5}]})"), "/loads/2/end");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"start": -0.1}]})"), "/loads/0/start");
  EXPECT_EQ(errorAt(R"({"tissue": {}, "loads": [{"profile": "ramp", "ramp_time": -1}]})"), "/loads/0/ramp_time");
}

TEST(SceneErrorTest, BadPins) {
  const InputError box = parseError(
      R"({"tissue": {"pins": [{}, {"kind": "box", "box_min": [0, 0, 0.01], "box_max": [1, 1, 0]}]}})");
  EXPECT_EQ(box.where(), "/tissue/pins/1/box_max");
  EXPECT_TRUE(contains(box.what(), "in z")) << box.what();
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "box", "box_min": [0, 0, 0]}]}})"), "/tissue/pins/0/box_max");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "vertices"}]}})"), "/tissue/pins/0/vertices");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "vertices", "vertices": []}]}})"), "/tissue/pins/0/vertices");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "vertices", "vertices": [3, -2]}]}})"),
            "/tissue/pins/0/vertices/1");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"end_extent": -0.001}]}})"), "/tissue/pins/0/end_extent");
}

std::string validateErrorOf(const SceneDef& def) {
  return expectInputError([&] { validate(def); }).where();
}

TEST(SceneTest, SoftPinsParseOnEveryKind) {
  const SceneDef scene = parseScene(R"({"tissue": {"pins": [
      {"kind": "ends", "end_extent": 0.001, "stiffness": 25},
      {"kind": "vertices", "vertices": [3], "stiffness": 0.5},
      {"kind": "box", "box_min": [0, 0, 0], "box_max": [1, 1, 1], "stiffness": 1e4},
      {"kind": "ends"}]}})");
  ASSERT_EQ(scene.tissue.pins.size(), 4u);
  EXPECT_EQ(scene.tissue.pins[0].stiffness, 25.0);
  EXPECT_EQ(scene.tissue.pins[1].stiffness, 0.5);
  EXPECT_EQ(scene.tissue.pins[2].stiffness, 1e4);
  EXPECT_FALSE(scene.tissue.pins[3].stiffness.has_value());  // absent: a rigid pin
}

TEST(SceneErrorTest, BadSoftPins) {
  for (const char* k : {"0", "-2", "-0.0"}) {
    const InputError e = parseError(std::string(R"({"tissue": {"pins": [{}, {"kind": "ends", "stiffness": )") + k + "}]}}");
    EXPECT_EQ(e.where(), "/tissue/pins/1/stiffness") << k;
    EXPECT_TRUE(contains(e.what(), "must be finite and > 0")) << e.what();
  }
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"stiffness": "soft"}]}})"), "/tissue/pins/0/stiffness");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"stiffness": null}]}})"), "/tissue/pins/0/stiffness");
  EXPECT_EQ(errorAt(R"({"tissue": {"pins": [{"kind": "vertices", "vertices": [1], "stifness": 3}]}})"),
            "/tissue/pins/0/stifness");
  for (const char* model : {"lr", "hybrid"}) {
    const InputError e = parseError(std::string(R"({"tissue": {"model": ")") + model +
                                    R"(", "pins": [{"kind": "ends"}, {"kind": "ends", "end_extent": 0.002, "stiffness": 30}]}})");
    EXPECT_EQ(e.where(), "/tissue/pins/1/stiffness") << model;
    EXPECT_TRUE(contains(e.what(), "supported on the \"surface\" tissue model only")) << e.what();
  }
  // Rigid pins stay valid on every model.
  EXPECT_NO_THROW(parseScene(R"({"tissue": {"model": "lr", "pins": [{"kind": "ends"}]}})"));
}

TEST(SceneValidateTest, SoftPins) {
  SceneDef def;
  PinDef soft;
  soft.stiffness = std::numeric_limits<double>::quiet_NaN();
  def.tissue.pins = {PinDef{}, soft};
  EXPECT_EQ(validateErrorOf(def), "SceneDef::tissue.pins[1].stiffness");
  def.tissue.pins[1].stiffness = std::numeric_limits<double>::infinity();
  EXPECT_EQ(validateErrorOf(def), "SceneDef::tissue.pins[1].stiffness");
  def.tissue.pins[1].stiffness = 10.0;
  EXPECT_NO_THROW(validate(def));
  def.tissue.model = ModelKind::kHybrid;
  EXPECT_EQ(validateErrorOf(def), "SceneDef::tissue.pins[1].stiffness");
}

// A vessel held at both end rings by soft supports of k per vertex, pulled
// sideways: at equilibrium the supports carry the whole load (their reaction is
// the clamp's), and the end rings move (a rigid pin would not).
TEST(SoftPinWorld, SupportsCarryTheLoadAndTheRingsMove) {
  const std::string scene = R"({
    "tissue": {
      "mesh": {"vessel": {"radius": 0.003, "length": 0.03, "rings": 15, "around": 12}},
      "integrator": {"kind": "implicit_euler"},
      "pins": [{"kind": "ends", "stiffness": 40}]
    },
    "time_step": 0.001,
    "loads": [{"target": "random_vertices", "count": 4, "seed": 1, "direction": [0, -1, 0], "force": 0.004}]
  })";
  World world = World::fromSceneJson(scene);
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(world.step());
  const ForceReadout f = world.forces();
  EXPECT_NEAR(f.clamp_reaction_W.y(), 0.004, 1e-7);
  EXPECT_NEAR(f.clamp_reaction_W.x(), 0.0, 1e-7);
  EXPECT_NEAR(f.clamp_reaction_W.z(), 0.0, 1e-7);
  EXPECT_LT(world.kineticEnergy(), 1e-12);
  // 26 supported vertices (two rings of 12, two cap apexes) of 40 N/m under 4 mN: a 3.8 um shift.
  EXPECT_GT(world.maxDisplacement(), 0.004 / (26 * 40.0));
  // The same load on rigid pins: the clamps carry it too, with less displacement.
  std::string rigid = scene;
  rigid.replace(rigid.find(R"(, "stiffness": 40)"), std::string(R"(, "stiffness": 40)").size(), "");
  World pinned = World::fromSceneJson(rigid);
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(pinned.step());
  EXPECT_NEAR(pinned.forces().clamp_reaction_W.y(), 0.004, 1e-7);
  EXPECT_LT(pinned.maxDisplacement(), world.maxDisplacement());
}

TEST(SceneErrorTest, HostileInputNeitherCrashesNorHangs) {
  // Nested far deeper than any scene: rejected, not recursed into.
  const std::string deep = "{\"tissue\": {}, \"loads\": " + std::string(100000, '[') + std::string(100000, ']') + "}";
  // The limit is 64 levels: the root object, then 63 arrays; the 64th is refused.
  std::string expected = "/loads";
  for (int level = 0; level < 63; ++level) expected += "/0";
  EXPECT_EQ(errorAt(deep), expected);
  // A huge string value in an error message is cut short.
  const std::string long_name(1 << 20, 'x');
  const InputError e = parseError("{\"tissue\": {\"model\": \"" + long_name + "\"}}");
  EXPECT_EQ(e.where(), "/tissue/model");
  EXPECT_LT(std::string(e.what()).size(), 512u);
  std::string raw_nul = R"({"tissue": {}, "name": "a)";
  raw_nul += '\0';
  raw_nul += R"(b"})";
  EXPECT_EQ(errorAt(raw_nul), "");  // control characters must be escaped in JSON strings
}

// --- Files -----------------------------------------------------------------

class SceneFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("sutura_test_scene_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const auto path = dir_ / name;
    std::ofstream(path) << text;
    return path.string();
  }
  std::filesystem::path dir_;
};

TEST_F(SceneFileTest, BaseDirIsTheFilesFolder) {
  const std::string path = write("s.json", R"({"tissue": {"mesh": {"asset": "vessel.obj"}}})");
  const SceneDef scene = loadSceneFile(path);
  EXPECT_EQ(scene.base_dir, dir_.string());
  EXPECT_EQ(scene.tissue.mesh_asset, (dir_ / "vessel.obj").string());
}

TEST_F(SceneFileTest, UnreadableFileNamesThePath) {
  const std::string missing = (dir_ / "missing.json").string();
  EXPECT_EQ(expectInputError([&] { loadSceneFile(missing); }).where(), missing);
  EXPECT_EQ(expectInputError([&] { loadSceneFile(dir_.string()); }).where(), dir_.string());
}

TEST_F(SceneFileTest, ErrorsKeepThePointerAndNameTheFile) {
  const std::string path = write("bad.json", R"({"tissue": {"material": {"density": -1}}})");
  const InputError error = expectInputError([&] { loadSceneFile(path); });
  EXPECT_EQ(error.where(), "/tissue/material/density");
  EXPECT_TRUE(contains(error.what(), path)) << error.what();
}

// The shipped default scene is the one the CLI, benchmarks and examples run.
TEST(SceneAssetTest, DefaultVesselSceneLoads) {
  const std::filesystem::path path = std::filesystem::path(SUTURA_SOURCE_DIR) / "assets/scenes/vessel.json";
  const SceneDef scene = loadSceneFile(path.string());
  EXPECT_EQ(scene.base_dir, path.parent_path().string());
  if (!scene.tissue.mesh_asset.empty()) {
    EXPECT_TRUE(std::filesystem::is_regular_file(scene.tissue.mesh_asset)) << scene.tissue.mesh_asset;
  }
}

// The documented full example stays a valid scene.
TEST(SceneAssetTest, DocumentedExampleParses) {
  std::ifstream file(std::filesystem::path(SUTURA_SOURCE_DIR) / "docs/scene-format.md");
  ASSERT_TRUE(file) << "docs/scene-format.md";
  std::stringstream text;
  text << file.rdbuf();
  const std::string doc = text.str();
  const std::string fence = "## Full example";
  const auto section = doc.find(fence);
  ASSERT_NE(section, std::string::npos);
  const auto open = doc.find("```json\n", section);
  ASSERT_NE(open, std::string::npos);
  const auto begin = open + 8;
  const auto close = doc.find("```", begin);
  ASSERT_NE(close, std::string::npos);
  const SceneDef scene = parseScene(doc.substr(begin, close - begin), "/scenes");
  EXPECT_EQ(scene.name, "full");
  EXPECT_EQ(scene.tissue.mesh_asset, "/scenes/meshes/vessel.obj");
  EXPECT_EQ(scene.loads.size(), 2u);
  EXPECT_EQ(scene.tissue.pins.size(), 3u);
}

// --- Defs built in code ----------------------------------------------------

std::string validateError(const SceneDef& def) {
  return expectInputError([&] { validate(def); }).where();
}

TEST(SceneValidateTest, DefaultSceneIsValid) { EXPECT_NO_THROW(validate(SceneDef{})); }

TEST(SceneValidateTest, SceneLevelFields) {
  SceneDef def;
  def.time_step = 0.0;
  EXPECT_EQ(validateError(def), "SceneDef::time_step");
  def.time_step = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validateError(def), "SceneDef::time_step");
  def.time_step = 0.5;
  EXPECT_EQ(validateError(def), "SceneDef::time_step");
  def = {};
  def.duration = std::numeric_limits<double>::infinity();
  EXPECT_EQ(validateError(def), "SceneDef::duration");
  def = {};
  def.gravity = Vec3(0, std::nan(""), 0);
  EXPECT_EQ(validateError(def), "SceneDef::gravity");
}

TEST(SceneValidateTest, TissueFields) {
  SceneDef def;
  def.tissue.material.youngs_modulus = -1.0;
  EXPECT_EQ(validateError(def), "SceneDef::tissue.material.youngs_modulus");
  def = {};
  def.tissue.material.density = 0.0;
  EXPECT_EQ(validateError(def), "SceneDef::tissue.material.density");
  def = {};
  def.tissue.vessel.rings = 1;
  EXPECT_EQ(validateError(def), "SceneDef::tissue.vessel.rings");
  def = {};
  def.tissue.integrator.max_speed = -1.0;
  EXPECT_EQ(validateError(def), "SceneDef::tissue.integrator.max_speed");
  def = {};
  def.tissue.model = static_cast<ModelKind>(9);
  EXPECT_EQ(validateError(def), "SceneDef::tissue.model");
  for (const double bad : {0.0, 2.0, -1.0, std::numeric_limits<double>::quiet_NaN()}) {
    def = {};
    def.tissue.prestretch = bad;
    EXPECT_EQ(validateError(def), "SceneDef::tissue.prestretch") << bad;
  }
  def = {};
  def.tissue.prestretch = 1.05;
  EXPECT_NO_THROW(validate(def));
}

TEST(SceneValidateTest, PrestretchInTheSceneFile) {
  EXPECT_EQ(parseScene(R"({"tissue": {"prestretch": 1.03}})").tissue.prestretch, 1.03);
  EXPECT_EQ(parseScene(R"({"tissue": {}})").tissue.prestretch, 1.0);
  try {
    parseScene(R"({"tissue": {"prestretch": 3}})");
    FAIL() << "prestretch 3 accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.where()), "/tissue/prestretch");
  }
  try {
    parseScene(R"({"tissue": {"prestretch": 1.05, "pins": [{"kind": "ends", "stiffness": 100}]}})");
    FAIL() << "soft pins on a prestretched tissue accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.where()), "/tissue/pins/0/stiffness");
  }
}

TEST(SceneValidateTest, PinsAndLoads) {
  SceneDef def;
  PinDef box;
  box.kind = PinDef::Kind::kBox;
  box.box_min = Vec3(0, 1, 0);
  box.box_max = Vec3(1, 0, 1);
  def.tissue.pins = {PinDef{}, box};
  EXPECT_EQ(validateError(def), "SceneDef::tissue.pins[1].box_max");

  def = {};
  LoadDef load;
  load.target = LoadDef::Target::kRandomVertices;
  load.direction = Vec3(0, std::numeric_limits<double>::infinity(), 0);
  def.loads = {LoadDef{}, LoadDef{}, load};
  EXPECT_EQ(validateError(def), "SceneDef::loads[2].direction");
  def.loads[2].direction = Vec3(1e-200, 0, 0);  // tiny but a direction
  EXPECT_NO_THROW(validate(def));
  def.loads[2].force = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validateError(def), "SceneDef::loads[2].force");
  def.loads[2].force = 1.0;
  def.loads[2].end = -1.0;
  EXPECT_EQ(validateError(def), "SceneDef::loads[2].end");
  def.loads[2].end = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(validateError(def), "SceneDef::loads[2].end");
}

}  // namespace
}  // namespace sutura

namespace sutura {
namespace {

// The region-change budget (tissue::LocalizationDef::change_budget_us): read as given,
// 0 by default, and a negative or non-finite budget named by its pointer.
TEST(SceneParseTest, LocalizationChangeBudget) {
  EXPECT_EQ(parseScene(R"({"tissue": {"model": "hybrid"}})").tissue.localization.change_budget_us, 0.0);
  EXPECT_EQ(parseScene(R"({"tissue": {"model": "hybrid", "localization": {"change_budget_us": 800}}})")
                .tissue.localization.change_budget_us,
            800.0);
  EXPECT_EQ(errorAt(R"({"tissue": {"model": "hybrid", "localization": {"change_budget_us": -1}}})"),
            "/tissue/localization/change_budget_us");
}

TEST(SceneParseTest, CenterlineOvalisation) {
  const SceneDef off = parseScene(R"({"tissue": {"model": "hybrid"}})");
  EXPECT_EQ(off.tissue.centerline.ovalisation_stiffness, 0.0);
  EXPECT_EQ(off.tissue.centerline.ovalisation_coupling, 0.0);
  const SceneDef on = parseScene(
      R"({"tissue": {"model": "hybrid", "centerline": {"ovalisation_stiffness": 14.3, "ovalisation_coupling": 188.9}}})");
  EXPECT_EQ(on.tissue.centerline.ovalisation_stiffness, 14.3);
  EXPECT_EQ(on.tissue.centerline.ovalisation_coupling, 188.9);
  EXPECT_EQ(errorAt(R"({"tissue": {"model": "hybrid", "centerline": {"ovalisation_stiffness": -1}}})"),
            "/tissue/centerline/ovalisation_stiffness");
  EXPECT_EQ(errorAt(R"({"tissue": {"model": "hybrid", "centerline": {"ovalisation_coupling": 5}}})"),
            "/tissue/centerline/ovalisation_coupling");
}

}  // namespace
}  // namespace sutura
