// Contact characterisation: the same closed-form cases as tests/collision, run
// through our exact kernels, FCL 0.7 (libccd GJK/EPA and FCL's independent GJK/EPA)
// and Bullet's GJK/EPA narrow phase, in double precision. Writes the table to
// docs/results/contact.md. Every number in it is measured here.
#include <sutura/collision/box_triangle.hpp>
#include <sutura/collision/capsule_triangle.hpp>
#include <sutura/collision/sphere_triangle.hpp>

// The shared case library: what is benchmarked is what is tested.
#include "../tests/collision/contact_cases.hpp"

#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>
#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/math/bv/OBBRSS.h>

#include <BulletCollision/CollisionShapes/btBoxShape.h>
#include <BulletCollision/CollisionShapes/btCapsuleShape.h>
#include <BulletCollision/CollisionShapes/btSphereShape.h>
#include <BulletCollision/CollisionShapes/btTriangleShape.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkEpaPenetrationDepthSolver.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkPairDetector.h>
#include <BulletCollision/NarrowPhaseCollision/btPointCollector.h>
#include <BulletCollision/NarrowPhaseCollision/btVoronoiSimplexSolver.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace {

using namespace sutura;
using namespace sutura::collision;
using namespace sutura::collision::testing;

enum class Kind { kSphere, kCapsule, kBox };

struct Case {
  Kind kind;
  Sphere sphere;
  Capsule capsule;
  Box box;
  TriangleGeom triangle;
  double signed_distance;  // closed form
  Vec3 normal_W;           // closed form, unit, triangle -> shape
};

// What a path reports for one query.
struct Answer {
  bool ok = false;
  double signed_distance = 0.0;
  Vec3 normal_W = Vec3::Zero();
};


Box boxFrom(const Mat3& R, const Vec3& c, const Vec3& h) {
  Box b;
  b.X_WB.R_WT = Eigen::Quaterniond(R);
  b.X_WB.p_WT = c;
  b.half_extents = h;
  return b;
}

// The cases of tests/collision with a unique closed-form normal (touching cases,
// whose normal is not unique, are left out), posed under the same 24 transforms.
std::vector<Case> makeCases() {
  std::vector<Case> out;
  const TriangleGeom t0 = referenceTriangle();
  const std::vector<Pose> poses = rigidTransforms();
  auto add = [&](Case c) {
    for (const Pose& X : poses) {
      Case p = c;
      p.triangle = transformed(X, t0);
      p.sphere = transformed(X, c.sphere);
      p.capsule = transformed(X, c.capsule);
      p.box = transformed(X, c.box);
      p.normal_W = X.rotate(c.normal_W);
      out.push_back(p);
    }
  };
  const double r = 0.5e-3;
  const std::vector<Feature> features = referenceFeatures();
  for (const Feature& f : features)
    for (const Vec3& d : f.directions)
      for (double rho : {2 * r, 0.5 * r}) add({Kind::kSphere, {f.q + rho * d, r}, {}, {}, {}, rho - r, d});
  const double rc = 0.4e-3;
  for (const Feature& f : features)
    for (const Vec3& d : f.directions)
      for (double rho : {2 * rc, 0.3 * rc}) {
        const Vec3 p = f.q + rho * d;
        add({Kind::kCapsule, {}, {p, p + 2.5e-3 * d, rc}, {}, {}, rho - rc, d});
      }
  {
    // Core through the face within 1e-6 rad of the normal (see CapsuleTriangle.NearlyAlongTheNormal).
    const Vec3 q = features[0].q;
    const double eps = 1e-6, a = 0.2e-3;
    const Vec3 w = std::cos(eps) * Vec3::UnitZ() + std::sin(eps) * Vec3(0.6, 0.8, 0);
    add({Kind::kCapsule, {}, {q - a * w, q - a * w + 2.5e-3 * w, rc}, {}, {}, -(a * std::cos(eps) + rc), Vec3::UnitZ()});
  }
  const Vec3 half(0.3e-3, 0.45e-3, 0.35e-3);
  const Mat3 R = Eigen::Quaterniond(0.3, 0.5, -0.2, 0.7).normalized().toRotationMatrix();
  for (const Feature& f : features)
    for (const Vec3& d : f.directions) {
      const Vec3 dl = R.transpose() * d;
      if (dl.cwiseAbs().minCoeff() < 0.1) continue;
      const Vec3 sigma = -dl.cwiseSign();
      for (double rho : {1e-3, 0.1e-3}) {
        const Vec3 corner = f.q + rho * d;
        add({Kind::kBox, {}, {}, boxFrom(R, corner - R * sigma.cwiseProduct(half), half), {}, rho, d});
      }
      if (f.region == TriangleRegion::kFace) {
        const Vec3 corner = f.q - 0.05e-3 * d;  // BoxTriangle.CornerPressedIntoTheFace
        add({Kind::kBox, {}, {}, boxFrom(R, corner - R * sigma.cwiseProduct(half), half), {}, -0.05e-3, d});
      }
    }
  for (const Feature& f : features)
    for (const Vec3& d : f.directions) {  // BoxTriangle.LargeFaceInEveryRegion, penetrating
      const Vec3 t1 = perpendicular(d, 0.4);
      Mat3 Rf;
      Rf.col(0) = t1;
      Rf.col(1) = d.cross(t1);
      Rf.col(2) = d;
      add({Kind::kBox, {}, {}, boxFrom(Rf, f.q + (5e-3 - 0.1e-3) * d, Vec3(5e-3, 5e-3, 5e-3)), {}, -0.1e-3, d});
    }
  return out;
}

// ---- paths -------------------------------------------------------------------

Answer ours(const Case& c) {
  TriangleContact r;
  switch (c.kind) {
    case Kind::kSphere: r = sphereTriangle(c.sphere, c.triangle); break;
    case Kind::kCapsule: r = capsuleTriangle(c.capsule, c.triangle); break;
    case Kind::kBox: r = boxTriangle(c.box, c.triangle); break;
  }
  return {true, r.signed_distance, r.normal_W};
}

// Capsule along local z, centred; our capsule is the segment A-B.
fcl::Transform3d capsuleFrame(const Capsule& c) {
  const Vec3 axis = (c.p_WB - c.p_WA).normalized();
  fcl::Transform3d X = fcl::Transform3d::Identity();
  X.linear() = Eigen::Quaterniond::FromTwoVectors(Vec3::UnitZ(), axis).toRotationMatrix();
  X.translation() = 0.5 * (c.p_WA + c.p_WB);
  return X;
}

struct FclPath {
  fcl::GJKSolverType solver;
  double tolerance;
};

Answer viaFcl(const Case& c, const FclPath& path) {
  std::shared_ptr<fcl::CollisionGeometryd> shape;
  fcl::Transform3d X = fcl::Transform3d::Identity();
  switch (c.kind) {
    case Kind::kSphere:
      shape = std::make_shared<fcl::Sphered>(c.sphere.radius);
      X.translation() = c.sphere.p_WC;
      break;
    case Kind::kCapsule:
      shape = std::make_shared<fcl::Capsuled>(c.capsule.radius, (c.capsule.p_WB - c.capsule.p_WA).norm());
      X = capsuleFrame(c.capsule);
      break;
    case Kind::kBox:
      shape = std::make_shared<fcl::Boxd>(2.0 * c.box.half_extents);
      X.linear() = c.box.X_WB.R_WT.toRotationMatrix();
      X.translation() = c.box.X_WB.p_WT;
      break;
  }
  // FCL 0.7's dispatch tables have no entry for TriangleP against a shape (it
  // prints "not supported"), so the triangle goes in as a one-triangle mesh, the
  // way FCL users query tissue meshes; mesh-shape pairs run the same GJK solvers.
  fcl::BVHModel<fcl::OBBRSSd> tri;
  tri.beginModel(1, 3);
  tri.addTriangle(c.triangle.p_WA, c.triangle.p_WB, c.triangle.p_WC);
  tri.endModel();
  const fcl::Transform3d I = fcl::Transform3d::Identity();
  Answer a;
  try {
    if (c.signed_distance > 0) {
      fcl::DistanceRequestd req(true, true, 0.0, 0.0, path.tolerance, path.solver);
      fcl::DistanceResultd res;
      fcl::distance(&tri, I, shape.get(), X, req, res);
      const Vec3 gap = res.nearest_points[1] - res.nearest_points[0];  // triangle -> shape
      a.signed_distance = res.min_distance;
      a.normal_W = gap.normalized();
      a.ok = std::isfinite(res.min_distance) && a.normal_W.allFinite();
    } else {
      fcl::CollisionRequestd req(1, true, 1, false, true, path.solver, path.tolerance);
      fcl::CollisionResultd res;
      fcl::collide(&tri, I, shape.get(), X, req, res);
      if (res.numContacts() > 0) {
        const fcl::Contactd& k = res.getContact(0);
        a.signed_distance = -k.penetration_depth;
        a.normal_W = k.normal;  // documented: from o1 (triangle) to o2 (shape)
        a.ok = std::isfinite(k.penetration_depth) && k.normal.allFinite();
      }
    }
  } catch (const std::exception&) {
    a.ok = false;  // libccd EPA can throw on degenerate polytopes (fcl#319)
  }
  return a;
}

struct BulletPath {
  double triangle_margin;
  double box_margin;
};

btVector3 bt(const Vec3& v) { return btVector3(v.x(), v.y(), v.z()); }

Answer viaBullet(const Case& c, const BulletPath& path) {
  std::unique_ptr<btConvexShape> shape;
  btTransform X;
  X.setIdentity();
  switch (c.kind) {
    case Kind::kSphere:
      shape = std::make_unique<btSphereShape>(c.sphere.radius);  // the radius is the margin
      X.setOrigin(bt(c.sphere.p_WC));
      break;
    case Kind::kCapsule: {
      shape = std::make_unique<btCapsuleShapeZ>(c.capsule.radius, (c.capsule.p_WB - c.capsule.p_WA).norm());
      const fcl::Transform3d F = capsuleFrame(c.capsule);
      const Eigen::Quaterniond q(F.linear());
      X.setRotation(btQuaternion(q.x(), q.y(), q.z(), q.w()));
      X.setOrigin(bt(F.translation()));
      break;
    }
    case Kind::kBox: {
      auto box = std::make_unique<btBoxShape>(bt(c.box.half_extents));
      box->setMargin(path.box_margin);  // keeps the outer extents, rounds the corners by the margin
      shape = std::move(box);
      const Eigen::Quaterniond& q = c.box.X_WB.R_WT;
      X.setRotation(btQuaternion(q.x(), q.y(), q.z(), q.w()));
      X.setOrigin(bt(c.box.X_WB.p_WT));
      break;
    }
  }
  btTriangleShape tri(bt(c.triangle.p_WA), bt(c.triangle.p_WB), bt(c.triangle.p_WC));
  tri.setMargin(path.triangle_margin);
  btVoronoiSimplexSolver simplex;
  btGjkEpaPenetrationDepthSolver epa;
  btGjkPairDetector detector(shape.get(), &tri, &simplex, &epa);
  btGjkPairDetector::ClosestPointInput in;
  in.m_transformA = X;
  in.m_transformB.setIdentity();
  btPointCollector out;
  detector.getClosestPoints(in, out, nullptr);
  Answer a;
  a.ok = out.m_hasResult;
  a.signed_distance = out.m_distance;
  a.normal_W = Vec3(out.m_normalOnBInWorld.x(), out.m_normalOnBInWorld.y(), out.m_normalOnBInWorld.z());
  return a;
}

// ---- measurement -------------------------------------------------------------

struct Row {
  std::string pair, path, settings;
  int cases = 0, failures = 0;
  double max_distance_error = 0, max_depth_error = 0, max_normal_error = 0;
  double median_ns = 0;
};

Row measure(const std::vector<Case>& cases, Kind kind, const std::string& pair, const std::string& path,
            const std::string& settings, const std::function<Answer(const Case&)>& run) {
  Row row{pair, path, settings};
  std::vector<double> times;
  volatile double sink = 0;
  for (const Case& c : cases) {
    if (c.kind != kind) continue;
    ++row.cases;
    const Answer a = run(c);
    if (!a.ok) {
      ++row.failures;
      continue;
    }
    const double err = std::abs(a.signed_distance - c.signed_distance);
    (c.signed_distance > 0 ? row.max_distance_error : row.max_depth_error) =
        std::max(c.signed_distance > 0 ? row.max_distance_error : row.max_depth_error, err);
    row.max_normal_error = std::max(row.max_normal_error, (a.normal_W - c.normal_W).norm());
    // Median of 15 repetitions of a 20-query batch, per query.
    std::vector<double> reps;
    for (int rep = 0; rep < 15; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int i = 0; i < 20; ++i) sink = sink + run(c).signed_distance;
      const auto t1 = std::chrono::steady_clock::now();
      reps.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / 20.0);
    }
    std::nth_element(reps.begin(), reps.begin() + reps.size() / 2, reps.end());
    times.push_back(reps[reps.size() / 2]);
  }
  if (!times.empty()) {
    std::nth_element(times.begin(), times.begin() + times.size() / 2, times.end());
    row.median_ns = times[times.size() / 2];
  }
  return row;
}

std::string sci(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1e", v);
  return buf;
}

std::string cpuModel() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

}  // namespace

int main() {
  const std::vector<Case> cases = makeCases();
  const double fcl_tol = 1e-12;
  const std::vector<BulletPath> bullet_paths = {{0.0, 0.0}, {1e-4, 1e-4}};
  std::vector<Row> rows;
  const std::pair<Kind, const char*> pairs[] = {
      {Kind::kSphere, "sphere-triangle"}, {Kind::kCapsule, "capsule-triangle"}, {Kind::kBox, "box-triangle"}};
  for (const auto& [kind, name] : pairs) {
    rows.push_back(measure(cases, kind, name, "sutura exact", "-", ours));
    for (const auto& [solver, label] : {std::pair{fcl::GST_LIBCCD, "FCL 0.7 libccd"}, std::pair{fcl::GST_INDEP, "FCL 0.7 indep"}}) {
      const FclPath p{solver, fcl_tol};
      rows.push_back(measure(cases, kind, name, label, "distance_tolerance = gjk_tolerance = " + sci(fcl_tol) + " m",
                             [p](const Case& c) { return viaFcl(c, p); }));
    }
    for (const BulletPath& b : bullet_paths) {
      rows.push_back(measure(cases, kind, name, "Bullet 3.24 GJK/EPA",
                             "triangle margin " + sci(b.triangle_margin) + " m, box margin " + sci(b.box_margin) + " m",
                             [b](const Case& c) { return viaBullet(c, b); }));
    }
  }

  std::ostringstream md;
  const std::time_t now = std::time(nullptr);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
  md << "# Contact characterisation\n\n"
     << "Generated by `bench_contact` (bench/bench_contact.cpp) on " << date << ", " << cpuModel()
     << ". Do not edit by hand; rerun the program.\n\n"
     << "Cases: the closed-form cases of tests/collision (every Voronoi region, separated and penetrating, "
     << "capsule end-on and within 1e-6 rad of the normal through the face, box corner-first, corner pressed "
     << "into the face, large box face in every region), each under the same 24 rigid transforms (translations "
     << "up to 0.1 m). Touching cases are left out because their normal is not unique. Millimetre geometry, "
     << "double precision throughout.\n\n"
     << "Errors are against the closed form: distance error over separated cases, depth error over penetrating "
     << "cases (both m), normal error |n - n_exact| over all cases. Failures: no result, an exception or a "
     << "non-finite value. FCL separated cases use `fcl::distance` (signed, nearest points; the normal is the "
     << "nearest-point difference); penetrating cases use `fcl::collide` with contacts. FCL 0.7 has no "
     << "`TriangleP`-shape entry in its dispatch tables, so the triangle is a one-triangle "
     << "`BVHModel<OBBRSS>`. Bullet uses "
     << "`btGjkPairDetector` with `btGjkEpaPenetrationDepthSolver` against a `btTriangleShape`; Bullet counts "
     << "margins as part of the shape, so a nonzero triangle margin shows up as a distance error of that size. "
     << "Time: median over cases of the median of 15 batches of 20 identical queries (ns per query, "
     << "including shape construction for FCL and Bullet, as a per-pair query in a contact loop would).\n\n"
     << "| pair | path | settings | cases | failures | max distance error (m) | max depth error (m) | max normal error | median time (ns) |\n"
     << "|---|---|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    md << "| " << r.pair << " | " << r.path << " | " << r.settings << " | " << r.cases << " | " << r.failures << " | "
       << sci(r.max_distance_error) << " | " << sci(r.max_depth_error) << " | " << sci(r.max_normal_error) << " | "
       << static_cast<long>(r.median_ns + 0.5) << " |\n";
  }
  std::cout << md.str();
  const std::string path = std::string(SUTURA_SOURCE_DIR) + "/docs/results/contact.md";
  std::ofstream f(path);
  f << md.str();
  std::cerr << (f ? "wrote " : "could not write ") << path << "\n";
  return f ? 0 : 1;
}
