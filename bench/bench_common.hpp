// What Table 1 (bench_table1.cpp) and the region sweep (bench_region_sweep.cpp)
// measure the same way, kept in one place so their figures stay comparable:
// the frame statistics, the in-run unit (a frozen copy of the first force
// pass), the 1% settle and period-2 checks, the static solution of a localized
// body and the motion outside its regions.
//
// Header-only, like softbody_baseline.hpp (bench/CMakeLists.txt compiles only
// bench_*.cpp files). SI units; a "deflection" is bench::loadedDeflection's.
#pragma once

#include "softbody_baseline.hpp"

#include <sutura/engine/scene.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace sutura::bench {

// Table 1's LF vertex: mid-span, ring 28 of the default vessel.
inline constexpr int kLoadVertex = 570;

// The default vessel, both ends clamped, under Table 1's step load from t = 0:
// LF (`local`) on kLoadVertex along its inward normal, GF on 10 vertices drawn
// with seed 1 along -y; 1 ms frames.
inline SceneDef sceneFor(const std::string& name, ModelKind model, bool local, double force, tissue::IntegratorKind kind,
                         const tissue::CenterlineDef& centerline, const tissue::LocalizationDef& localization) {
  SceneDef s;
  s.name = name;
  s.tissue.model = model;
  s.tissue.integrator.kind = kind;
  s.tissue.integrator.chord_iterations = 1;
  s.tissue.pins.push_back(PinDef{});
  s.tissue.centerline = centerline;
  s.tissue.localization = localization;
  LoadDef load;
  if (local) {
    load.target = LoadDef::Target::kVertexNormal;
    load.vertex = kLoadVertex;
  } else {
    load.target = LoadDef::Target::kRandomVertices;
    load.count = 10;
    load.seed = 1;
    load.direction = Vec3(0, -1, 0);
  }
  load.force = force;
  s.loads.push_back(load);
  s.time_step = 1e-3;
  return s;
}

// Table 1's integrator rule: the first of these whose run settles within 1% of
// the model's own static solution, in order of cost per frame: one chord
// iteration on the rest matrix, the same at two substeps (where one circles the
// static state, as for the hybrid's 5 mm regions at LF 50 mN), one Newton
// iteration a step on a lagged tangent (where the rest matrix diverges or
// settles on a period-2 cycle: a deep dent), then Newton to the tolerance.
struct IntegratorChoice {
  tissue::IntegratorKind kind;
  int substeps;
};
inline constexpr IntegratorChoice kIntegratorChoices[] = {{tissue::IntegratorKind::kFastImplicit, 1},
                                                          {tissue::IntegratorKind::kFastImplicit, 2},
                                                          {tissue::IntegratorKind::kLinearlyImplicit, 1},
                                                          {tissue::IntegratorKind::kImplicitEuler, 1}};
// "fast_implicit", "fast_implicit x2", ...: the tables' integrator column.
inline std::string integratorLabel(tissue::IntegratorKind kind, int substeps) {
  return std::string(tissue::toString(kind)) + (substeps > 1 ? " x" + std::to_string(substeps) : std::string());
}

// Per-frame order statistics, µs. The median is the upper one for an even count
// (not softbody_baseline.hpp's summarise, which averages the middle two), kept as
// both tables were first generated.
struct FrameStats {
  double median = 0, p99 = 0, max = 0;
};
inline FrameStats summariseFrames(const std::vector<double>& samples) {
  FrameStats f;
  if (samples.empty()) return f;
  std::vector<double> us(samples);
  std::sort(us.begin(), us.end());
  f.median = us[us.size() / 2];
  f.p99 = us[std::min(us.size() - 1, static_cast<std::size_t>(std::ceil(0.99 * us.size())) - 1)];
  f.max = us.back();
  return f;
}

// The unit: one explicit spring + hinge force pass over the surface model as
// computeForces was first written (kept verbatim, glibc atan2 included). It is
// frozen so that the ratios to it keep their meaning as the library speeds up.
inline void referenceForcePass(const tissue::MassSpringModel& model, const Points3& x, const Points3& v, Points3& f) {
  f.setZero(3, model.nodeCount());
  const tissue::SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.i[e], b = s.j[e];
    const Vec3 d = x.col(a) - x.col(b);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    const double magnitude = s.stiffness[e] * (len - s.rest_length[e]) + s.damping[e] * u.dot(v.col(a) - v.col(b));
    f.col(a) -= magnitude * u;
    f.col(b) += magnitude * u;
  }
  const tissue::BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const Vec3 e0 = x.col(nd[0]), e1 = x.col(nd[1]), o0 = x.col(nd[2]), o1 = x.col(nd[3]);
    const Vec3 edge = e1 - e0;
    const double len = edge.norm();
    const Vec3 n0 = edge.cross(o0 - e0), n1 = (e0 - e1).cross(o1 - e1);
    const Vec3 a0 = n0 / n0.squaredNorm(), a1 = n1 / n1.squaredNorm();
    const Vec3 ehat = edge / len;
    g[2] = -len * a0;
    g[3] = -len * a1;
    g[0] = -((o0 - e1).dot(ehat) * a0 + (o1 - e1).dot(ehat) * a1);
    g[1] = (o0 - e0).dot(ehat) * a0 + (o1 - e0).dot(ehat) * a1;
    const double theta = std::atan2(n0.cross(n1).dot(ehat), n0.dot(n1));
    double rate = 0.0;
    for (int k = 0; k < 4; ++k) rate += g[k].dot(v.col(nd[k]));
    const double magnitude = bs.stiffness[e] * (theta - bs.rest_angle[e]) + bs.damping[e] * rate;
    for (int k = 0; k < 4; ++k) f.col(nd[k]) -= magnitude * g[k];
  }
}

// Median µs of 300 unit passes at rest.
inline double measureUnit(const tissue::MassSpringModel& surface) {
  using Clock = std::chrono::steady_clock;
  Points3 f, x = surface.rest_positions, v = Points3::Zero(3, surface.nodeCount());
  std::vector<double> us;
  for (int k = 0; k < 300; ++k) {
    const auto t0 = Clock::now();
    referenceForcePass(surface, x, v, f);
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  return summariseFrames(us).median;
}

// First frame (1-based) from which the deflection stays within 1% of the
// target to the end of the run; -1 if the last frame is outside.
inline int framesToSettle(const std::vector<double>& d, double target) {
  int settled = -1;
  for (int k = static_cast<int>(d.size()) - 1; k >= 0; --k) {
    if (std::abs(d[k] - target) > 0.01 * std::abs(target)) break;
    settled = k + 1;
  }
  return settled;
}

// Period-2 oscillation: the last 20 frames alternate up/down at least 16 times
// with an amplitude above 1e-4 of the deflection.
inline bool periodTwo(const std::vector<double>& d) {
  if (d.size() < 22) return false;
  int flips = 0;
  double amplitude = 0;
  for (std::size_t k = d.size() - 20; k + 1 < d.size(); ++k) {
    const double a = d[k] - d[k - 1], b = d[k + 1] - d[k];
    if (a * b < 0) ++flips;
    amplitude = std::max(amplitude, std::abs(b));
  }
  return flips >= 16 && amplitude > 1e-4 * std::abs(d.back());
}

// Static equilibrium (converged to 1e-11) of a localized body under the loads,
// with its own region policy, or every vertex simulated if ldef.simulate_all.
struct LocalizedStatic {
  double deflection = 0.0;  // m, loadedDeflection
  Points3 x;                // m, every surface vertex
  std::vector<int> region;  // simulated surface vertices
};
inline LocalizedStatic localizedStatic(tissue::LocalizedKind kind, const tissue::TriangleMesh& mesh,
                                       const tissue::MassSpringModel& surface, const tissue::CenterlineDef& centerline,
                                       const NodeLoads& loads, const tissue::LocalizationDef& ldef) {
  tissue::LocalizedBody body(mesh, surface, kind, centerline, ldef, tissue::IntegratorDef{});
  for (std::size_t k = 0; k < loads.vertices.size(); ++k) body.externalForces().col(loads.vertices[k]) = loads.forces[k];
  body.solveStatic(1e-11);
  return LocalizedStatic{loadedDeflection(body.positions(), surface.rest_positions, loads), body.positions(),
                         body.regionVertices()};
}

// Free vertices outside the static regions: their summed displacement against
// the same vertices' in the fully simulated model (the Hybrid issue's "vertices
// outside every region moving at least 90% of what they move in the fully
// simulated hybrid"). Negative when no free vertex is outside.
inline double outsideMotion(const LocalizedStatic& own, const LocalizedStatic& all,
                            const tissue::MassSpringModel& surface) {
  std::vector<std::uint8_t> in(surface.nodeCount(), 0);
  for (int v : own.region) in[v] = 1;
  double moved = 0.0, reference = 0.0;
  int outside = 0;
  for (int v = 0; v < surface.nodeCount(); ++v) {
    if (in[v] || surface.pinned[v]) continue;
    ++outside;
    moved += (own.x.col(v) - surface.rest_positions.col(v)).norm();
    reference += (all.x.col(v) - surface.rest_positions.col(v)).norm();
  }
  return outside > 0 && reference > 0 ? moved / reference : -1.0;
}

// The mean displacement of the default vessel's mid-span ring (ring 28) along
// the loads' summed direction (the Hybrid issue's GF "mid-span deflection").
inline constexpr int kMidRing = 28;
inline double midSpanDeflection(const Points3& x, const Points3& rest, const NodeLoads& loads) {
  Vec3 direction = Vec3::Zero();
  for (const Vec3& f : loads.forces) direction += f;
  direction.normalize();
  const int around = tissue::VesselDef{}.around;
  double sum = 0.0;
  for (int k = 0; k < around; ++k) sum += (x.col(kMidRing * around + k) - rest.col(kMidRing * around + k)).dot(direction);
  return sum / around;
}

}  // namespace sutura::bench
