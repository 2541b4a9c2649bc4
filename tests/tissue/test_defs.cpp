// Validation of the tissue def structs: defaults pass, every limit is exact
// (the boundary value passes or fails as documented), and each error names the
// field and its value.
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/material.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>

namespace sutura::tissue {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
const double kNaN = std::numeric_limits<double>::quiet_NaN();

// Runs `call`, expects an InputError, and returns it for inspection.
InputError expectInputError(const std::function<void()>& call) {
  try {
    call();
  } catch (const InputError& error) {
    return error;
  }
  ADD_FAILURE() << "expected an InputError";
  return InputError("<none>", "no error thrown");
}

std::string whereOf(const MaterialDef& def, const std::string& prefix = "material") {
  return expectInputError([&] { validate(def, prefix); }).where();
}
std::string whereOf(const IntegratorDef& def, const std::string& prefix = "integrator") {
  return expectInputError([&] { validate(def, prefix); }).where();
}
std::string whereOf(const VesselDef& def) {
  return expectInputError([&] { validate(def); }).where();
}

TEST(MaterialDefTest, DefaultsAreValid) { EXPECT_NO_THROW(validate(MaterialDef{})); }

TEST(MaterialDefTest, RejectsNonPositiveYoungsModulus) {
  for (const double e : {0.0, -1.0e6}) {
    MaterialDef def;
    def.youngs_modulus = e;
    EXPECT_EQ(whereOf(def), "material.youngs_modulus") << e;
  }
  MaterialDef def;
  def.youngs_modulus = -5.0;
  const InputError error = expectInputError([&] { validate(def); });
  const std::string what = error.what();
  EXPECT_NE(what.find("-5"), std::string::npos) << what;
  EXPECT_NE(what.find("Pa"), std::string::npos) << what;
}

TEST(MaterialDefTest, RejectsNonFiniteValuesInEveryField) {
  const std::pair<const char*, double MaterialDef::*> fields[] = {
      {"material.youngs_modulus", &MaterialDef::youngs_modulus},
      {"material.poisson_ratio", &MaterialDef::poisson_ratio},
      {"material.thickness", &MaterialDef::thickness},
      {"material.density", &MaterialDef::density},
      {"material.damping_ratio", &MaterialDef::damping_ratio},
      {"material.nodal_drag", &MaterialDef::nodal_drag},
  };
  for (const auto& [name, member] : fields) {
    for (const double bad : {kInf, -kInf, kNaN}) {
      MaterialDef def;
      def.*member = bad;
      EXPECT_EQ(whereOf(def), name) << bad;
    }
  }
}

TEST(MaterialDefTest, RejectsNonPositiveThicknessAndDensity) {
  MaterialDef thin;
  thin.thickness = 0.0;
  EXPECT_EQ(whereOf(thin), "material.thickness");
  MaterialDef light;
  light.density = -1060.0;
  EXPECT_EQ(whereOf(light), "material.density");
}

TEST(MaterialDefTest, PoissonRatioRangeIsHalfOpen) {
  MaterialDef def;
  def.poisson_ratio = 0.0;
  EXPECT_NO_THROW(validate(def));
  def.poisson_ratio = std::nextafter(0.5, 0.0);
  EXPECT_NO_THROW(validate(def));
  def.poisson_ratio = 0.5;
  EXPECT_EQ(whereOf(def), "material.poisson_ratio");
  def.poisson_ratio = -0.1;
  EXPECT_EQ(whereOf(def), "material.poisson_ratio");
}

TEST(MaterialDefTest, DampingAndDragMayBeZeroButNotNegative) {
  MaterialDef def;
  def.damping_ratio = 0.0;
  def.nodal_drag = 0.0;
  EXPECT_NO_THROW(validate(def));
  def.damping_ratio = -0.01;
  EXPECT_EQ(whereOf(def), "material.damping_ratio");
  def.damping_ratio = 0.2;
  def.nodal_drag = -1e-3;
  EXPECT_EQ(whereOf(def), "material.nodal_drag");
}

TEST(MaterialDefTest, JsonPointerPrefixJoinsWithSlash) {
  MaterialDef def;
  def.density = 0.0;
  EXPECT_EQ(whereOf(def, "/tissue/material"), "/tissue/material/density");
  EXPECT_EQ(whereOf(def, "TissueDef::material"), "TissueDef::material.density");
}

TEST(VesselDefTest, DefaultsAreValid) { EXPECT_NO_THROW(validate(VesselDef{})); }

TEST(VesselDefTest, RejectsBadDimensions) {
  VesselDef def;
  def.radius = 0.0;
  EXPECT_EQ(whereOf(def), "vessel.radius");
  def = {};
  def.radius = kNaN;
  EXPECT_EQ(whereOf(def), "vessel.radius");
  def = {};
  def.length = -60e-3;
  EXPECT_EQ(whereOf(def), "vessel.length");
  def = {};
  def.length = kInf;
  EXPECT_EQ(whereOf(def), "vessel.length");
}

TEST(VesselDefTest, RingAndAroundMinimaAreExact) {
  VesselDef def;
  def.rings = 2;
  def.around = 3;
  EXPECT_NO_THROW(validate(def));
  def.rings = 1;
  EXPECT_EQ(whereOf(def), "vessel.rings");
  def.rings = 2;
  def.around = 2;
  EXPECT_EQ(whereOf(def), "vessel.around");
}

TEST(VesselDefTest, RejectsAbsurdVertexCount) {
  VesselDef def;
  def.rings = 100000;
  def.around = 100000;  // 10^10 vertices: a typo, not a mesh
  EXPECT_EQ(whereOf(def), "vessel.rings");
}

TEST(IntegratorDefTest, DefaultsAreValid) { EXPECT_NO_THROW(validate(IntegratorDef{})); }

TEST(IntegratorDefTest, KindNamesRoundTrip) {
  for (const IntegratorKind kind :
       {IntegratorKind::kSymplecticEuler, IntegratorKind::kImplicitEuler, IntegratorKind::kFastImplicit,
        IntegratorKind::kLinearlyImplicit}) {
    EXPECT_EQ(integratorKindFromString(toString(kind), "kind"), kind);
    EXPECT_NO_THROW(validate(IntegratorDef{kind}));
  }
  EXPECT_STREQ(toString(IntegratorKind::kSymplecticEuler), "symplectic_euler");
  EXPECT_STREQ(toString(IntegratorKind::kImplicitEuler), "implicit_euler");
  EXPECT_STREQ(toString(IntegratorKind::kFastImplicit), "fast_implicit");
  EXPECT_STREQ(toString(IntegratorKind::kLinearlyImplicit), "linearly_implicit");
}

TEST(IntegratorDefTest, UnknownKindNameListsTheValidOnes) {
  const InputError error = expectInputError([] { integratorKindFromString("rk4", "/tissue/integrator/kind"); });
  EXPECT_EQ(error.where(), "/tissue/integrator/kind");
  const std::string what = error.what();
  EXPECT_NE(what.find("rk4"), std::string::npos);
  EXPECT_NE(what.find("symplectic_euler"), std::string::npos);
  EXPECT_NE(what.find("fast_implicit"), std::string::npos);
  EXPECT_NE(what.find("linearly_implicit"), std::string::npos);
  // Names are case-sensitive: the format is snake_case.
  EXPECT_THROW(integratorKindFromString("Implicit_Euler", "kind"), InputError);
}

TEST(IntegratorDefTest, SubstepLimitsAreExact) {
  IntegratorDef def;
  def.substeps = 1;
  EXPECT_NO_THROW(validate(def));
  def.substeps = 10000;
  EXPECT_NO_THROW(validate(def));
  def.substeps = 0;
  EXPECT_EQ(whereOf(def), "integrator.substeps");
  def.substeps = 10001;
  EXPECT_EQ(whereOf(def), "integrator.substeps");
}

TEST(IntegratorDefTest, RejectsBadIterationCountsTolerancesAndSpeeds) {
  IntegratorDef def;
  def.max_newton_iterations = 0;
  EXPECT_EQ(whereOf(def), "integrator.max_newton_iterations");
  def = {};
  def.chord_iterations = -1;
  EXPECT_EQ(whereOf(def), "integrator.chord_iterations");
  def = {};
  def.newton_tolerance = 0.0;
  EXPECT_EQ(whereOf(def), "integrator.newton_tolerance");
  def.newton_tolerance = kNaN;
  EXPECT_EQ(whereOf(def), "integrator.newton_tolerance");
  def = {};
  def.max_speed = 0.0;
  EXPECT_EQ(whereOf(def), "integrator.max_speed");
  def.max_speed = kInf;
  EXPECT_EQ(whereOf(def), "integrator.max_speed");
}

TEST(IntegratorDefTest, RejectsOutOfRangeKindValue) {
  IntegratorDef def;
  def.kind = static_cast<IntegratorKind>(42);
  EXPECT_EQ(whereOf(def), "integrator.kind");
  EXPECT_STREQ(toString(static_cast<IntegratorKind>(42)), "unknown");
}

}  // namespace
}  // namespace sutura::tissue
