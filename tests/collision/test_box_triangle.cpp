#include <sutura/collision/box_triangle.hpp>

#include "contact_cases.hpp"

#include <limits>

namespace sutura::collision {
namespace {

using namespace testing;

const Vec3 kHalf(0.3e-3, 0.45e-3, 0.35e-3);

Side sideFor(const Vec3& d) { return d.z() < -kSideTolerance ? Side::kBack : Side::kFront; }

Box boxFrom(const Mat3& R, const Vec3& centre, const Vec3& half) {
  Box b;
  b.X_WB.R_WT = Eigen::Quaterniond(R);
  b.X_WB.p_WT = centre;
  b.half_extents = half;
  return b;
}

// Generic orientations for the corner-first cases.
std::vector<Mat3> genericRotations() {
  std::vector<Mat3> out;
  for (const Eigen::Quaterniond& q : {Eigen::Quaterniond(0.3, 0.5, -0.2, 0.7), Eigen::Quaterniond(-0.6, 0.1, 0.4, 0.3),
                                      Eigen::Quaterniond(0.2, -0.7, 0.6, 0.1)})
    out.push_back(q.normalized().toRotationMatrix());
  return out;
}

// Places the box so that its lowest corner along d is at q + rho d: the box lies in
// d . (x - q) >= rho, the triangle in d . (x - q) <= 0, so for rho > 0 the distance is
// rho with the unique pair (q, corner). Returns false if the corner is not unique.
bool cornerFirst(const Mat3& R, const Vec3& q, const Vec3& d, double rho, Box* box, Vec3* corner) {
  const Vec3 dl = R.transpose() * d;
  if (dl.cwiseAbs().minCoeff() < 0.1) return false;
  const Vec3 sigma = -dl.cwiseSign();
  *corner = q + rho * d;
  *box = boxFrom(R, *corner - R * sigma.cwiseProduct(kHalf), kHalf);
  return true;
}

void checkAllPoses(const Box& b0, const Expected& e, const std::string& what) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Pose& X : rigidTransforms()) {
    const TriangleGeom t = transformed(X, t0);
    SCOPED_TRACE(what);
    expectContact(boxTriangle(transformed(X, b0), t), e, X, t);
  }
}

TEST(BoxTriangle, CornerFirstSeparatedInEveryRegion) {
  int cases = 0;
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (const Mat3& R : genericRotations()) {
        for (double rho : {1e-3, 0.1e-3, 1e-6}) {
          Box b;
          Vec3 corner;
          if (!cornerFirst(R, f.q, d, rho, &b, &corner)) continue;
          checkAllPoses(b, {rho, f.q, corner, d, sideFor(d)}, "corner-first " + f.name);
          ++cases;
        }
      }
    }
  }
  EXPECT_GE(cases, 23 * 3);  // at least one rotation per direction qualifies
}

// Touching (rho = 0): the normal is not unique, so check the gap is zero, the
// pair is the touching point and the normal really separates the two.
TEST(BoxTriangle, CornerFirstTouchingInEveryRegion) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (const Mat3& R : genericRotations()) {
        Box b0;
        Vec3 corner;
        if (!cornerFirst(R, f.q, d, 0.0, &b0, &corner)) continue;
        for (const Pose& X : rigidTransforms()) {
          const TriangleGeom t = transformed(X, t0);
          const Box b = transformed(X, b0);
          const TriangleContact c = boxTriangle(b, t);
          SCOPED_TRACE("touching " + f.name);
          EXPECT_NEAR(c.signed_distance, 0.0, kLength);
          EXPECT_TRUE(near(c.p_WT, X.apply(f.q), kLength));
          EXPECT_TRUE(near(c.p_WS, X.apply(corner), kLength));
          const Mat3 Rw = b.X_WB.R_WT.toRotationMatrix();
          const double box_min = c.normal_W.dot(b.X_WB.p_WT) - b.half_extents.dot((Rw.transpose() * c.normal_W).cwiseAbs());
          const double tri_max = std::max({c.normal_W.dot(t.p_WA), c.normal_W.dot(t.p_WB), c.normal_W.dot(t.p_WC)});
          EXPECT_LE(tri_max - box_min, kLength) << "normal does not separate";
        }
      }
    }
  }
}

// A corner pressed delta = 0.05 mm into the face interior (front and back). For any
// direction u = cos(phi) n + sin(phi) m pointing up, the overlap is at least
// sin(phi) * inradius + cos(phi) * delta >= delta; pointing down it is at least the
// box's height above the plane (> 0.3 mm); so the exact depth is delta along n.
TEST(BoxTriangle, CornerPressedIntoTheFace) {
  const Feature face = referenceFeatures()[0];
  const double delta = 0.05e-3;
  int cases = 0;
  for (const Vec3& d : face.directions) {
    for (const Mat3& R : genericRotations()) {
      Box b;
      Vec3 corner;
      if (!cornerFirst(R, face.q, d, -delta, &b, &corner)) continue;
      checkAllPoses(b, {-delta, face.q, corner, d, sideFor(d)}, "corner pressed");
      ++cases;
    }
  }
  EXPECT_GE(cases, 4);
}

// A box much larger than the triangle with its face -d on the plane d . (x - q) = rho.
// For any direction u at angle phi from d the overlap is at least
// delta cos(phi) + 5 mm |sin(phi)| >= delta, so the depth is exact along d.
TEST(BoxTriangle, LargeFaceInEveryRegion) {
  const double H = 5e-3;
  for (const Feature& f : referenceFeatures()) {
    const bool unique = f.region >= TriangleRegion::kVertexA;  // a face touches an edge or the face along a set
    for (const Vec3& d : f.directions) {
      const Vec3 t1 = perpendicular(d, 0.4);
      Mat3 R;
      R.col(0) = t1;
      R.col(1) = d.cross(t1);
      R.col(2) = d;
      for (double rho : {0.5e-3, 0.0, -0.1e-3}) {
        const Box b = boxFrom(R, f.q + (rho + H) * d, Vec3(H, H, H));
        checkAllPoses(b, {rho, f.q, f.q + rho * d, d, sideFor(d), unique},
                      "large face " + f.name + " rho=" + std::to_string(rho));
      }
    }
  }
}

// The centre exactly on the triangle with the thinnest half extent h along a
// direction u of the feature's normal cone: every direction's overlap is at least
// the box's support radius, which is at least h, and u attains it. Depth h along u.
TEST(BoxTriangle, CentreExactlyOnFaceEdgeVertex) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    Vec3 u;
    bool unique = false;
    if (f.region == TriangleRegion::kFace) {
      u = Vec3::UnitZ();
    } else if (f.region <= TriangleRegion::kEdgeCA) {
      u = edgeOutward(t0, static_cast<int>(f.region) - static_cast<int>(TriangleRegion::kEdgeAB));
    } else {
      u = f.directions[0];  // in-plane bisector: touches the vertex only
      unique = true;
    }
    const Vec3 t1 = u.cross(u.z() > 0.5 ? Vec3::UnitX() : Vec3::UnitZ()).normalized();
    Mat3 R;
    R.col(0) = u;
    R.col(1) = t1;
    R.col(2) = u.cross(t1);
    const double h = 0.12e-3;
    const Box b = boxFrom(R, f.q, Vec3(h, 0.4e-3, 0.25e-3));
    checkAllPoses(b, {-h, f.q, f.q - h * u, u, Side::kFront, unique}, "centre on " + f.name);
  }
}

// Same, thin along n at every feature: +n by the tie rule, depth h.
TEST(BoxTriangle, FlatBoxCentredOnEachFeaturePrefersFront) {
  for (const Feature& f : referenceFeatures()) {
    Mat3 R = Eigen::AngleAxisd(0.7, Vec3::UnitZ()).toRotationMatrix();
    const double h = 0.1e-3;
    const Box b = boxFrom(R, f.q, Vec3(0.3e-3, 0.4e-3, h));
    checkAllPoses(b, {-h, {}, {}, Vec3::UnitZ(), Side::kFront, false}, "flat on " + f.name);
  }
}

TEST(BoxTriangle, DegenerateBoxesAreAllowed) {
  const TriangleGeom t = referenceTriangle();
  const Vec3 q = referenceFeatures()[0].q;
  // A point box 0.2 mm above the face is a point query.
  const TriangleContact c = boxTriangle(boxFrom(Mat3::Identity(), q + Vec3(0, 0, 0.2e-3), Vec3::Zero()), t);
  EXPECT_NEAR(c.signed_distance, 0.2e-3, kLength);
  EXPECT_TRUE(near(c.normal_W, Vec3::UnitZ(), kNormal));
  // A plate (zero thickness) lying in the face plane overlaps with zero depth.
  const TriangleContact p = boxTriangle(boxFrom(Mat3::Identity(), q, Vec3(0.2e-3, 0.2e-3, 0)), t);
  EXPECT_NEAR(p.signed_distance, 0.0, kLength);
}

TEST(BoxTriangle, BadInputThrowsNamingTheField) {
  const TriangleGeom t = referenceTriangle();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto where = [&](const Box& b) -> std::string {
    try {
      boxTriangle(b, t);
    } catch (const InputError& e) {
      return e.where();
    }
    return "no throw";
  };
  Box b = boxFrom(Mat3::Identity(), Vec3(0, 0, 1e-3), kHalf);
  EXPECT_EQ(where(b), "no throw");
  Box neg = b;
  neg.half_extents.y() = -1e-4;
  EXPECT_EQ(where(neg), "Box::half_extents");
  Box bad_pose = b;
  bad_pose.X_WB.p_WT.x() = nan;
  EXPECT_EQ(where(bad_pose), "Box::X_WB");
  Box unnormalised = b;
  unnormalised.X_WB.R_WT.coeffs() *= 2.0;
  EXPECT_EQ(where(unnormalised), "Box::X_WB");
  Box nan_half = b;
  nan_half.half_extents.z() = nan;
  EXPECT_EQ(where(nan_half), "Box::half_extents");
  EXPECT_THROW(boxTriangle(b, {t.p_WA, t.p_WA, t.p_WA}), InputError);
}

}  // namespace
}  // namespace sutura::collision
