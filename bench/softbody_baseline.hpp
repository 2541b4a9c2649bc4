// The Bullet btSoftBody baseline of Table 1 ("Hybrid" issue): the same vessel mesh,
// the same pins and the same loads as the engine, run through double-precision
// Bullet's position-based soft body, with timing, settling and accuracy measured
// against our surface model's static solution and the thin-walled tube beam.
//
// Header-only so that any bench/bench_*.cpp can include it (bench/CMakeLists.txt
// compiles only bench_*.cpp files). Links against sutura and sutura_bullet.
//
// Conventions: SI units (m, kg, s, N). Node i of the soft body is vertex i of the
// mesh (CreateFromTriMesh keeps the vertex order). A "deflection" is always the mean
// displacement of the loaded vertices along their own load directions, in metres,
// positive along the load: for a point load the indentation along the inward
// normal, for a ring load the centroid deflection along the load.
//
// How btSoftBody works here (Bullet 3.24, default Positions solver preset): each
// frame predicts x += dt (v + dt F / m), then runs `piterations` Gauss-Seidel sweeps
// over the links, each sweep moving both ends of a link by a fraction kLST of its
// length error (weighted by inverse mass), and finally sets v = (x - x_old)/dt (1 - kDP).
// There is no force-displacement law: a link's stiffness is the fraction kLST, so its
// static response to a force F is set by F dt^2 / m, kLST and the iteration count.
// Consequence for the fit: unlike in a force-based model, node mass is not a
// dynamics-only parameter; scaling every mass by s is the same as scaling every load
// by 1/s. fitToReference first fits kLST at the wall mass and, only if kLST = 1 is
// still too soft, raises the mass at kLST = 1.
#pragma once

#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/mesh.hpp>

#include <BulletCollision/BroadphaseCollision/btDbvtBroadphase.h>
#include <BulletCollision/CollisionDispatch/btCollisionDispatcher.h>
#include <BulletDynamics/ConstraintSolver/btSequentialImpulseConstraintSolver.h>
#include <BulletSoftBody/btSoftBody.h>
#include <BulletSoftBody/btSoftBodyHelpers.h>
#include <BulletSoftBody/btSoftBodyRigidBodyCollisionConfiguration.h>
#include <BulletSoftBody/btSoftRigidDynamicsWorld.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <stdexcept>

#include <sys/resource.h>
#include <string>
#include <vector>

namespace sutura::bench {

// ---------------------------------------------------------------------------
// Pins and loads, resolved exactly as the engine resolves them.

// The clamped vessel: every vertex on the end planes (end rings and cap apexes).
inline std::vector<std::uint8_t> clampedEnds(const tissue::TriangleMesh& mesh) {
  const double z_lo = mesh.vertices.row(2).minCoeff(), z_hi = mesh.vertices.row(2).maxCoeff();
  const double slack = 1e-9 * std::max(1.0, z_hi - z_lo);  // generated end vertices can sit ulps off
  std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
  for (int i = 0; i < mesh.vertexCount(); ++i) {
    const double z = mesh.vertices(2, i);
    pinned[i] = (z <= z_lo + slack || z >= z_hi - slack) ? 1 : 0;
  }
  return pinned;
}

// The engine's group-load draw, the same function the engine calls.
using tissue::drawFreeVertices;

// Constant (dead) nodal forces, N, in the world frame.
struct NodeLoads {
  std::vector<int> vertices;
  std::vector<Vec3> forces;

  double totalMagnitude() const {
    double s = 0.0;
    for (const Vec3& f : forces) s += f.norm();
    return s;
  }
};

// LF: force F on one vertex along its inward rest normal (the engine's
// "vertex_normal" load).
inline NodeLoads pointLoad(const tissue::TriangleMesh& mesh, int vertex, double force) {
  const Points3 normals = tissue::vertexNormals(mesh.vertices, mesh.triangles);
  return NodeLoads{{vertex}, {-force * normals.col(vertex)}};
}

// GF: F in total split evenly over `count` free vertices drawn with `seed`, along
// `direction` (normalised here).
inline NodeLoads groupLoad(const std::vector<std::uint8_t>& pinned, int count, std::uint64_t seed, double force,
                           const Vec3& direction) {
  NodeLoads loads;
  loads.vertices = drawFreeVertices(count, seed, pinned);
  loads.forces.assign(loads.vertices.size(), (force / count) * direction.normalized());
  return loads;
}

// The beam case: F in total on the `around` vertices of one ring of the vessel
// (vertex index ring * around + k), each F / around along `direction`.
inline NodeLoads ringLoad(int ring, int around, double force, const Vec3& direction) {
  NodeLoads loads;
  for (int k = 0; k < around; ++k) {
    loads.vertices.push_back(ring * around + k);
    loads.forces.push_back((force / around) * direction.normalized());
  }
  return loads;
}

// Mean displacement of the loaded vertices along their load directions, m.
// NaN if any involved coordinate is non-finite (callers report it, never print it).
inline double loadedDeflection(const Points3& x, const Points3& rest, const NodeLoads& loads) {
  double sum = 0.0;
  for (std::size_t k = 0; k < loads.vertices.size(); ++k) {
    const int i = loads.vertices[k];
    sum += (x.col(i) - rest.col(i)).dot(loads.forces[k].normalized());
  }
  return sum / static_cast<double>(loads.vertices.size());
}

// ---------------------------------------------------------------------------
// References.

struct ReferenceSolution {
  double deflection = 0.0;  // m, loadedDeflection of the static equilibrium
  double residual = 0.0;    // relative force residual returned by solveStatic
  bool converged = false;   // residual below 1e-9 and every position finite
};

// Our surface model's static equilibrium under the same loads (solveStatic to 1e-11).
inline ReferenceSolution referenceStatic(const tissue::MassSpringModel& model, const NodeLoads& loads) {
  tissue::MassSpringState state = tissue::makeState(model);
  state.f_ext.setZero();
  for (std::size_t k = 0; k < loads.vertices.size(); ++k) state.f_ext.col(loads.vertices[k]) += loads.forces[k];
  ReferenceSolution ref;
  ref.residual = tissue::solveStatic(model, state, 1e-11);
  ref.deflection = loadedDeflection(state.x, model.rest_positions, loads);
  ref.converged = std::isfinite(ref.residual) && ref.residual < 1e-9 && state.x.allFinite();
  return ref;
}

// Clamped-clamped thin-walled tube under a mid-span point load P, m:
// Timoshenko  delta = P L^3 / (192 E I) + P L / (4 kappa G A), I = pi r^3 t, A = 2 pi r t,
// kappa = 1/2 (thin tube), G = E / (2 (1 + 1/3)) (the edge network's effective nu = 1/3).
inline double timoshenkoMidSpan(double P, double E, double t, double r, double L) {
  const double I = std::numbers::pi * r * r * r * t;
  const double A = 2 * std::numbers::pi * r * t;
  const double G = E / (2 * (1 + 1.0 / 3.0));
  return P * L * L * L / (192 * E * I) + P * L / (4 * 0.5 * G * A);
}

// ---------------------------------------------------------------------------
// The baseline soft body.

struct SoftBodyBaselineDef {
  double total_mass = 0.0;           // kg over all nodes (pinned included), spread by area (rho t A_T / 3 per corner)
  double link_stiffness = 1.0;       // kLST of m_materials[0], a fraction in (0, 1], not N/m
  double damping = 0.0;              // kDP in [0, 1]: v *= (1 - kDP) every frame
  int iterations = 10;               // piterations (and viterations, unused by the Positions preset)
  bool bending_constraints = true;   // generateBendingConstraints(2): links to 2-ring neighbours, same material
  bool randomize_constraints = true;  // CreateFromTriMesh's default: shuffle the link order (deterministic seed)
  double time_step = 1e-3;           // s per frame, one internal step
};

inline void validate(const SoftBodyBaselineDef& def) {
  auto fail = [](const std::string& field, double value, const std::string& want) {
    throw std::invalid_argument("SoftBodyBaselineDef." + field + " = " + std::to_string(value) + ": must be " + want);
  };
  if (!(def.total_mass > 0.0) || !std::isfinite(def.total_mass)) fail("total_mass", def.total_mass, "positive and finite");
  if (!(def.link_stiffness > 0.0 && def.link_stiffness <= 1.0)) fail("link_stiffness", def.link_stiffness, "in (0, 1]");
  if (!(def.damping >= 0.0 && def.damping <= 1.0)) fail("damping", def.damping, "in [0, 1]");
  if (def.iterations < 1) fail("iterations", def.iterations, ">= 1");
  if (!(def.time_step > 0.0) || !std::isfinite(def.time_step)) fail("time_step", def.time_step, "positive and finite");
}

// One btSoftBody of the mesh in its own btSoftRigidDynamicsWorld: no gravity, no
// collisions (collision flags 0, filter mask 0), never deactivated. Pinned nodes
// have mass 0 (infinite inertia), which is how btSoftBody fixes a node.
class SoftBodyBaseline {
 public:
  SoftBodyBaseline(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned,
                   const SoftBodyBaselineDef& def)
      : def_((validate(def), def)), rest_(mesh.vertices) {
    if (static_cast<int>(pinned.size()) != mesh.vertexCount()) {
      throw std::invalid_argument("SoftBodyBaseline: pinned has " + std::to_string(pinned.size()) +
                                  " entries for " + std::to_string(mesh.vertexCount()) + " vertices");
    }
    config_ = std::make_unique<btSoftBodyRigidBodyCollisionConfiguration>();
    dispatcher_ = std::make_unique<btCollisionDispatcher>(config_.get());
    broadphase_ = std::make_unique<btDbvtBroadphase>();
    solver_ = std::make_unique<btSequentialImpulseConstraintSolver>();
    world_ = std::make_unique<btSoftRigidDynamicsWorld>(dispatcher_.get(), broadphase_.get(), solver_.get(),
                                                        config_.get());
    world_->setGravity(btVector3(0, 0, 0));
    btSoftBodyWorldInfo& info = world_->getWorldInfo();
    info.m_gravity.setValue(0, 0, 0);  // the world's setGravity does not reach the soft-body info
    info.air_density = 0;
    info.water_density = 0;
    info.m_broadphase = broadphase_.get();
    info.m_dispatcher = dispatcher_.get();
    info.m_sparsesdf.Initialize();

    std::vector<btScalar> xyz(3 * static_cast<std::size_t>(mesh.vertexCount()));
    for (int i = 0; i < mesh.vertexCount(); ++i) {
      for (int c = 0; c < 3; ++c) xyz[3 * i + c] = mesh.vertices(c, i);
    }
    std::vector<int> tri(3 * mesh.triangles.size());
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      for (int c = 0; c < 3; ++c) tri[3 * t + c] = mesh.triangles[t][c];
    }
    body_ = btSoftBodyHelpers::CreateFromTriMesh(info, xyz.data(), tri.data(), mesh.triangleCount(),
                                                 def_.randomize_constraints);
    if (body_->m_nodes.size() != mesh.vertexCount()) {
      throw std::runtime_error("SoftBodyBaseline: CreateFromTriMesh made " + std::to_string(body_->m_nodes.size()) +
                               " nodes for " + std::to_string(mesh.vertexCount()) + " vertices");
    }
    edge_links_ = body_->m_links.size();
    btSoftBody::Material* material = body_->m_materials[0];
    material->m_kLST = def_.link_stiffness;
    material->m_kAST = 0;  // unused without faces' area constraints; kept explicit
    material->m_kVST = 0;
    if (def_.bending_constraints) {
      body_->generateBendingConstraints(2, material);
      if (def_.randomize_constraints) body_->randomizeConstraints();
    }

    btSoftBody::Config& cfg = body_->m_cfg;
    cfg.piterations = def_.iterations;
    cfg.viterations = def_.iterations;
    cfg.diterations = 0;
    cfg.citerations = 0;
    cfg.kDP = def_.damping;
    cfg.kDG = 0;
    cfg.kLF = 0;
    cfg.kPR = 0;
    cfg.kVC = 0;
    cfg.kMT = 0;
    cfg.collisions = 0;

    // Lumped masses as the surface model: a third of each triangle's area to each corner.
    std::vector<double> area(mesh.vertexCount(), 0.0);
    double total_area = 0.0;
    for (const Triangle& t : mesh.triangles) {
      const Vec3 a = mesh.vertices.col(t[0]), b = mesh.vertices.col(t[1]), c = mesh.vertices.col(t[2]);
      const double A = 0.5 * (b - a).cross(c - a).norm();
      for (int v : t) area[v] += A / 3.0;
      total_area += A;
    }
    for (int i = 0; i < mesh.vertexCount(); ++i) {
      body_->setMass(i, pinned[i] ? 0.0 : def_.total_mass * area[i] / total_area);
    }

    body_->setActivationState(DISABLE_DEACTIVATION);
    world_->addSoftBody(body_, btBroadphaseProxy::DefaultFilter, 0);
  }

  ~SoftBodyBaseline() {
    if (world_ && body_) world_->removeSoftBody(body_);
    delete body_;
  }
  SoftBodyBaseline(const SoftBodyBaseline&) = delete;
  SoftBodyBaseline& operator=(const SoftBodyBaseline&) = delete;

  // Loads held constant and re-applied before every frame (btSoftBody clears its
  // forces in solveConstraints). Forces on pinned nodes are dropped by Bullet.
  void setLoads(const NodeLoads& loads) {
    for (int v : loads.vertices) {
      if (v < 0 || v >= nodeCount()) throw std::invalid_argument("SoftBodyBaseline::setLoads: vertex " + std::to_string(v));
    }
    loads_ = loads;
  }

  // One frame: apply the loads, one internal step of time_step (maxSubSteps = 0).
  void step() {
    for (std::size_t k = 0; k < loads_.vertices.size(); ++k) {
      const Vec3& f = loads_.forces[k];
      body_->addForce(btVector3(f.x(), f.y(), f.z()), loads_.vertices[k]);
    }
    world_->stepSimulation(def_.time_step, 0);
  }

  int nodeCount() const { return body_->m_nodes.size(); }
  int edgeLinkCount() const { return edge_links_; }            // links CreateFromTriMesh made (mesh edges)
  int linkCount() const { return body_->m_links.size(); }      // with bending constraints
  double totalMass() const { return body_->getTotalMass(); }   // free nodes only (pinned have mass 0)
  double nodeMass(int i) const { return body_->getMass(i); }
  const SoftBodyBaselineDef& def() const { return def_; }
  const Points3& restPositions() const { return rest_; }

  Vec3 position(int i) const {
    const btVector3& p = body_->m_nodes[i].m_x;
    return Vec3(p.x(), p.y(), p.z());
  }
  Points3 positions() const {
    Points3 x(3, nodeCount());
    for (int i = 0; i < nodeCount(); ++i) x.col(i) = position(i);
    return x;
  }
  bool allFinite() const {
    for (int i = 0; i < nodeCount(); ++i) {
      const btVector3& p = body_->m_nodes[i].m_x;
      if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z())) return false;
    }
    return true;
  }
  double deflection(const NodeLoads& loads) const {
    double sum = 0.0;
    for (std::size_t k = 0; k < loads.vertices.size(); ++k) {
      const int i = loads.vertices[k];
      sum += (position(i) - rest_.col(i)).dot(loads.forces[k].normalized());
    }
    return sum / static_cast<double>(loads.vertices.size());
  }

 private:
  SoftBodyBaselineDef def_;
  Points3 rest_;
  NodeLoads loads_;
  int edge_links_ = 0;
  std::unique_ptr<btSoftBodyRigidBodyCollisionConfiguration> config_;
  std::unique_ptr<btCollisionDispatcher> dispatcher_;
  std::unique_ptr<btDbvtBroadphase> broadphase_;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver_;
  std::unique_ptr<btSoftRigidDynamicsWorld> world_;
  btSoftBody* body_ = nullptr;  // owned; removed from the world before deletion
};

// ---------------------------------------------------------------------------
// Measurement.

struct FrameTimes {
  double median_us = 0.0, p99_us = 0.0, max_us = 0.0;
};

inline FrameTimes summarise(std::vector<double> us) {
  FrameTimes t;
  if (us.empty()) return t;
  std::sort(us.begin(), us.end());
  auto at = [&](double q) { return us[std::min(us.size() - 1, static_cast<std::size_t>(std::ceil(q * us.size())) - 1)]; };
  t.median_us = us.size() % 2 ? us[us.size() / 2] : 0.5 * (us[us.size() / 2 - 1] + us[us.size() / 2]);
  t.p99_us = at(0.99);
  t.max_us = us.back();
  return t;
}

enum class Settling { kSettled, kOscillates, kDrifts, kNonFinite };

inline const char* toString(Settling s) {
  switch (s) {
    case Settling::kSettled: return "settles";
    case Settling::kOscillates: return "does not settle (oscillates)";
    case Settling::kDrifts: return "does not settle (drifts)";
    case Settling::kNonFinite: return "non-finite";
  }
  return "?";
}

struct CaseResult {
  FrameTimes times;
  Settling settling = Settling::kSettled;
  double deflection = 0.0;      // m, mean over the settling window (valid unless non-finite)
  double window_spread = 0.0;   // m, max - min of the deflection over the window
  int nonfinite_frame = -1;     // first frame with a non-finite node, or -1
  int frames = 0;
  int preempted_frames = 0;     // frames during which the OS switched this thread out (shared machine)
};

// Settled: over the last `window` frames the deflection varies by less than
// rel_tol of its mean (plus 1 nm for near-zero loads). Otherwise it oscillates if
// its frame-to-frame change flips sign more than twice in the window, else drifts.
inline Settling classify(const std::vector<double>& d, int window, double rel_tol, double& mean, double& spread) {
  const int n = static_cast<int>(d.size());
  const int w0 = std::max(0, n - window);
  double lo = std::numeric_limits<double>::infinity(), hi = -lo, sum = 0.0;
  int flips = 0;
  for (int k = w0; k < n; ++k) {
    lo = std::min(lo, d[k]);
    hi = std::max(hi, d[k]);
    sum += d[k];
    if (k >= w0 + 2 && (d[k] - d[k - 1]) * (d[k - 1] - d[k - 2]) < 0) ++flips;
  }
  mean = sum / (n - w0);
  spread = hi - lo;
  if (spread <= rel_tol * std::abs(mean) + 1e-9) return Settling::kSettled;
  return flips > 2 ? Settling::kOscillates : Settling::kDrifts;
}

// Runs `frames` frames from rest under the step load and times each frame
// (load application plus stepSimulation) with steady_clock.
inline CaseResult runCase(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned,
                          const SoftBodyBaselineDef& def, const NodeLoads& loads, int frames,
                          double settle_tol = 1e-3) {
  SoftBodyBaseline body(mesh, pinned, def);
  body.setLoads(loads);
  CaseResult r;
  r.frames = frames;
  std::vector<double> us, d;
  us.reserve(frames);
  d.reserve(frames);
  using Clock = std::chrono::steady_clock;
  // Involuntary context switches, read outside the timed region: they explain the
  // p99/max of a frame on a loaded machine (the scheduler's ~4 ms slices).
  auto switches = [] {
    rusage u{};
    getrusage(RUSAGE_THREAD, &u);
    return u.ru_nivcsw;
  };
  for (int f = 0; f < frames; ++f) {
    const long before = switches();
    const auto t0 = Clock::now();
    body.step();
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    r.preempted_frames += switches() != before;
    const double defl = body.deflection(loads);
    if (!std::isfinite(defl) || (f % 50 == 49 && !body.allFinite())) {
      r.nonfinite_frame = f;
      break;
    }
    d.push_back(defl);
  }
  r.times = summarise(us);
  if (r.nonfinite_frame < 0 && !body.allFinite()) r.nonfinite_frame = frames - 1;
  if (r.nonfinite_frame >= 0) {
    r.settling = Settling::kNonFinite;
    return r;
  }
  r.settling = classify(d, std::max(1, frames / 5), settle_tol, r.deflection, r.window_spread);
  return r;
}

// The fixed point of btSoftBody's frame map under a constant load. With kDP = 1
// every frame starts from rest, x <- P(x + dt^2 F / m), and the fixed point is the
// same as for any kDP < 1 (at a fixed point v = 0, so kDP never acts); this only
// reaches it without the dynamics. Iterates until the deflection changes by less
// than rel_tol over 100 frames, at most max_frames.
struct StaticResult {
  double deflection = 0.0;
  int frames = 0;
  bool converged = false;
};

inline StaticResult staticDeflection(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned,
                                     SoftBodyBaselineDef def, const NodeLoads& loads, int max_frames = 40000,
                                     double rel_tol = 1e-7) {
  def.damping = 1.0;
  SoftBodyBaseline body(mesh, pinned, def);
  body.setLoads(loads);
  StaticResult s;
  double last = 0.0;
  for (int f = 1; f <= max_frames; ++f) {
    body.step();
    if (f % 100 != 0) continue;
    const double d = body.deflection(loads);
    s.frames = f;
    if (!std::isfinite(d)) {
      s.deflection = std::numeric_limits<double>::quiet_NaN();
      return s;
    }
    if (std::abs(d - last) <= rel_tol * std::abs(d)) {
      s.deflection = d;
      s.converged = true;
      return s;
    }
    last = d;
  }
  s.deflection = last;
  return s;
}

// ---------------------------------------------------------------------------
// The fit.

struct FitResult {
  double link_stiffness = 0.0;      // kLST fitted
  double total_mass = 0.0;          // kg, fitted (equals the given mass unless stage 2 ran)
  double mass_ratio = 1.0;          // total_mass / the given (wall) mass
  bool mass_fitted = false;         // stage 2 ran: even kLST = 1 was too soft at the given mass
  double soft_at_given_mass = 0.0;  // m, fixed point at kLST = 1 and the given mass (stage 1's stiff end)
  double static_deflection = 0.0;   // m, btSoftBody fixed point at the fitted parameters
  double reference = 0.0;           // m
  double residual_relative = 0.0;   // (static_deflection - reference) / reference
  int evaluations = 0;
  bool static_converged = false;
};

// Fits btSoftBody's static response to `reference` under `loads` at def.iterations.
// Stage 1: at the given masses (def.total_mass, normally the wall mass) bisect
// log(kLST) over [1e-6, 1]; the fixed-point deflection falls monotonically with kLST.
// Stage 2, only if kLST = 1 is still too soft: hold kLST = 1 and bisect log(total
// mass) over [m, 1e6 m]. Scaling every mass by s is exactly scaling every load by
// 1/s (btSoftBody's frame map sees only F dt^2 / m), so the heavier body is the
// stiffer one and its frame dynamics in time are unchanged; kLST = 1 is the choice
// that needs the least extra mass. Both bisections stop at 1e-5 in the log of the
// parameter (about 21 evaluations).
inline FitResult fitToReference(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned,
                                SoftBodyBaselineDef def, const NodeLoads& loads, double reference) {
  FitResult fit;
  fit.reference = reference;
  const double given_mass = def.total_mass;
  auto eval = [&](double k, double mass) {
    def.link_stiffness = k;
    def.total_mass = mass;
    ++fit.evaluations;
    return staticDeflection(mesh, pinned, def, loads);
  };
  // Generic bisection on log(p) in [lo, hi] where deflection(lo) > reference >= deflection(hi).
  auto bisect = [&](double lo, double hi, StaticResult at_hi, auto&& deflection_at) {
    StaticResult best = at_hi;
    while (std::log(hi / lo) > 1e-5) {
      const double mid = std::sqrt(lo * hi);
      const StaticResult s = deflection_at(mid);
      if (!std::isfinite(s.deflection) || s.deflection > reference) {
        lo = mid;  // too soft (or unstable): go stiffer
      } else {
        hi = mid;
        best = s;
      }
    }
    return std::pair<double, StaticResult>(hi, best);
  };

  const StaticResult stiff = eval(1.0, given_mass);
  fit.soft_at_given_mass = stiff.deflection;
  StaticResult best;
  if (std::isfinite(stiff.deflection) && stiff.deflection <= reference) {
    const StaticResult soft = eval(1e-6, given_mass);
    if (std::isfinite(soft.deflection) && soft.deflection <= reference) {
      fit.link_stiffness = 1e-6;  // stiff even at the bound: report it, the residual shows it
      best = soft;
    } else {
      auto [k, s] = bisect(1e-6, 1.0, stiff, [&](double k) { return eval(k, given_mass); });
      fit.link_stiffness = k;
      best = s;
    }
    fit.total_mass = given_mass;
  } else {
    fit.mass_fitted = true;
    fit.link_stiffness = 1.0;
    const double top = 1e6 * given_mass;
    const StaticResult heavy = eval(1.0, top);
    if (!std::isfinite(heavy.deflection) || heavy.deflection > reference) {
      fit.total_mass = top;  // too soft even at 1e6 x: report it
      best = heavy;
    } else {
      auto [m, s] = bisect(given_mass, top, heavy, [&](double m) { return eval(1.0, m); });
      fit.total_mass = m;
      best = s;
    }
  }
  fit.mass_ratio = fit.total_mass / given_mass;
  fit.static_deflection = best.deflection;
  fit.static_converged = best.converged;
  fit.residual_relative = (best.deflection - reference) / reference;
  return fit;
}

}  // namespace sutura::bench
