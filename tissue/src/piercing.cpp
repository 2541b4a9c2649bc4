#include <sutura/tissue/piercing.hpp>

#include <sutura/tissue/surface_tension.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace sutura::tissue {
namespace {

std::string str(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

void checkNonNegative(double value, const std::string& where, const char* unit) {
  if (!std::isfinite(value) || value < 0.0)
    throw InputError(where, std::string("must be finite and >= 0, got ") + str(value) + " " + unit);
}
void checkPositive(double value, const std::string& where, const char* unit) {
  if (!std::isfinite(value) || !(value > 0.0))
    throw InputError(where, std::string("must be finite and > 0, got ") + str(value) + " " + unit);
}

// Two unit vectors completing t to an orthonormal frame.
void transverseAxes(const Vec3& t, Vec3& a, Vec3& b) {
  const Vec3 seed = std::abs(t.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  a = (seed - seed.dot(t) * t).normalized();
  b = t.cross(a);
}

bool holdsAny(const PiercingState& s, int needle) {
  for (const TissuePuncture& p : s.punctures)
    if (p.needle == needle) return true;
  return false;
}

}  // namespace

void validate(const PiercingDef& def, const std::string& where) {
  checkNonNegative(def.threshold, where + ".threshold", "N");
  checkNonNegative(def.friction, where + ".friction", "N");
  checkPositive(def.friction_speed, where + ".friction_speed", "m/s");
  checkPositive(def.hole_radius, where + ".hole_radius", "m");
  checkNonNegative(def.snap_distance, where + ".snap_distance", "m");
  checkNonNegative(def.hold_stiffness, where + ".hold_stiffness", "N/m");
}

const char* toString(TipPhase phase) {
  switch (phase) {
    case TipPhase::kFree: return "free";
    case TipPhase::kPressing: return "pressing";
  }
  return "unknown";
}

PiercingState makePiercingState(int needle_count) {
  PiercingState s;
  s.phase.assign(needle_count, TipPhase::kFree);
  s.tip_tension.assign(needle_count, 0.0);
  s.friction_on_needle_W.assign(needle_count, Vec3::Zero());
  return s;
}

Vec3 puncturePoint(const TissuePuncture& p, const Points3& x) {
  return p.weights[0] * x.col(p.nodes[0]) + p.weights[1] * x.col(p.nodes[1]) + p.weights[2] * x.col(p.nodes[2]);
}
Vec3 punctureVelocity(const TissuePuncture& p, const Points3& v) { return puncturePoint(p, v); }

ShaftPoint closestShaftPoint(std::span<const Vec3> pts, const Vec3& p) {
  ShaftPoint best;
  double best_d2 = std::numeric_limits<double>::infinity();
  double arc = 0.0;
  for (std::size_t k = 0; k + 1 < pts.size(); ++k) {
    const Vec3 a = pts[k], ab = pts[k + 1] - pts[k];
    const double len2 = ab.squaredNorm(), len = std::sqrt(len2);
    const double u = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const Vec3 q = a + u * ab;
    const double d2 = (p - q).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best.point_W = q;
      best.tangent_W = len > 0.0 ? Vec3(ab / len) : best.tangent_W;
      best.arc = arc + u * len;
    }
    arc += len;
  }
  return best;
}

int dropContactsAtPunctures(const PiercingDef& def, const PiercingState& state, const Points3& x,
                            std::span<const ShaftView> needles, std::vector<collision::Contact>& contacts) {
  const double r2 = def.hole_radius * def.hole_radius;
  const std::size_t before = contacts.size();
  std::erase_if(contacts, [&](const collision::Contact& c) {
    for (const TissuePuncture& p : state.punctures) {
      if (p.needle < 0 || needles[p.needle].tool_feature != c.tool_feature) continue;
      if ((c.point_W - puncturePoint(p, x)).squaredNorm() <= r2) return true;
    }
    return false;
  });
  return static_cast<int>(before - contacts.size());
}

void applyShaftForces(const PiercingDef& def, PiercingState& state, const Points3& x, const Points3& v,
                      std::span<const ShaftView> needles, double dt, Points3& f, std::vector<ContactSpring>& holds,
                      std::vector<int>& hold_feature, std::vector<ContactSpring>* friction) {
  if (friction && !(dt > 0.0 && std::isfinite(dt))) throw InputError("applyShaftForces.dt", "must be positive and finite");
  for (Vec3& fr : state.friction_on_needle_W) fr.setZero();
  state.friction_loads.clear();
  const double u0 = def.friction_speed;
  for (const TissuePuncture& p : state.punctures) {
    if (p.needle < 0) continue;
    const ShaftView& n = needles[p.needle];
    const Vec3 p_W = puncturePoint(p, x);
    const ShaftPoint q = closestShaftPoint(n.points_W, p_W);
    const Vec3& t = q.tangent_W;
    if (!n.stuck && def.friction > 0.0) {
      const Vec3 v_needle = n.v_W + n.omega_W.cross(q.point_W - n.p_WO);
      if (friction) {
        // The shaft drags the hole along its own motion, F u / sqrt(u^2 + u0^2)
        // at the step's end: a saturating spring along t anchored where the
        // needle carries the hole's start over the step (ContactSpring::max_force),
        // gap t . (p - p_start) - dt t . v_needle = -dt u.
        ContactSpring s;
        s.nodes = {p.nodes[0], p.nodes[1], p.nodes[2], -1};
        s.weights = {p.weights[0], p.weights[1], p.weights[2], 0.0};
        s.normal_W = t;
        s.offset = -t.dot(p_W) - dt * t.dot(v_needle);
        s.stiffness = def.friction / (u0 * dt);
        s.max_force = def.friction;
        friction->push_back(s);
        state.friction_loads.push_back({p.needle, q.point_W, Vec3::Zero(), Mat3::Zero()});
      } else {
        const double u = (v_needle - punctureVelocity(p, v)).dot(t);
        // Explicit, from the velocities at the step's start (the lagged contact mode).
        const Vec3 on_tissue = (def.friction * u / std::sqrt(u * u + u0 * u0)) * t;
        for (int k = 0; k < 3; ++k) f.col(p.nodes[k]) += p.weights[k] * on_tissue;
        state.friction_on_needle_W[p.needle] -= on_tissue;
        // d/du of F u / sqrt(u^2 + u0^2) is F u0^2 / (u^2 + u0^2)^(3/2) >= 0, along t.
        const double s2 = u * u + u0 * u0;
        const double slope = def.friction * u0 * u0 / (s2 * std::sqrt(s2));
        state.friction_loads.push_back({p.needle, q.point_W, -on_tissue, slope * (t * t.transpose())});
      }
    }
    if (def.hold_stiffness <= 0.0) continue;
    Vec3 axes[2];
    transverseAxes(t, axes[0], axes[1]);
    for (const Vec3& a : axes) {
      // gap = a . (p - q): a contact spring is two-sided within its step
      // (integrator.hpp), so one per axis pulls the hole onto the shaft along a.
      ContactSpring s;
      s.nodes = {p.nodes[0], p.nodes[1], p.nodes[2], -1};  // the hole's point: the fourth slot unused
      s.weights = {p.weights[0], p.weights[1], p.weights[2], 0.0};
      s.normal_W = a;
      s.offset = -s.normal_W.dot(q.point_W);
      s.stiffness = def.hold_stiffness;
      holds.push_back(s);
      hold_feature.push_back(n.tool_feature);
    }
  }
}

void readShaftFriction(PiercingState& state, std::span<const ContactSpring> friction, const Points3& x, double dt) {
  if (friction.size() != state.friction_loads.size())
    throw InputError("readShaftFriction.friction", "needs the springs applyShaftForces made, one per friction load");
  for (Vec3& fr : state.friction_on_needle_W) fr.setZero();
  for (std::size_t k = 0; k < friction.size(); ++k) {
    const ContactSpring& s = friction[k];
    PiercingState::ShaftFriction& load = state.friction_loads[k];
    // The tissue received -force n; the shaft the reaction. With g = -dt u, the
    // needle's damping -d(force on it)/d v_needle is the spring's slope times dt.
    load.on_needle_W = s.force(x) * s.normal_W;
    load.damping_W = (s.tangentStiffness(x) * dt) * (s.normal_W * s.normal_W.transpose());
    state.friction_on_needle_W[load.needle] += load.on_needle_W;
  }
}

void updatePiercing(const PiercingDef& def, const MassSpringModel& model, const std::vector<Triangle>& triangles,
                    PiercingState& state, const Points3& x, const Points3& v,
                    std::span<const collision::Contact> contacts, std::span<const ShaftView> needles, double time,
                    std::vector<Event>& events) {
  state.released_this_step.clear();
  std::vector<int> nodes;
  for (std::size_t k = 0; k < needles.size(); ++k) {
    const ShaftView& n = needles[k];
    const int needle = static_cast<int>(k);
    const std::size_t last = n.points_W.size() - 1;
    nodes.clear();
    double tip_arc_start = 0.0;
    for (std::size_t j = 0; j + 1 < last; ++j) tip_arc_start += (n.points_W[j + 1] - n.points_W[j]).norm();
    const collision::Contact* deepest = nullptr;
    for (const collision::Contact& c : contacts) {
      if (c.tool_feature != n.tool_feature || c.depth <= 0.0) continue;
      if (c.triangle < 0 || c.triangle >= static_cast<int>(triangles.size()))
        throw InputError("contact " + std::to_string(c.id), "triangle " + std::to_string(c.triangle) + " out of range");
      // Only the tip pierces: the side of the shaft presses like any other body.
      const ShaftPoint q = closestShaftPoint(n.points_W, c.point_shape_W);
      if (q.arc < tip_arc_start) continue;
      for (int node : triangles[c.triangle]) nodes.push_back(node);
      if (!deepest || c.depth > deepest->depth) deepest = &c;
    }
    if (!deepest) {
      state.phase[k] = TipPhase::kFree;
      state.tip_tension[k] = 0.0;
      continue;
    }
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    const SurfaceTension T = surfaceTension(model, x, v, nodes);
    state.phase[k] = TipPhase::kPressing;
    state.tip_tension[k] = T.magnitude;
    if (!(T.magnitude > def.threshold)) continue;

    const Triangle& tri = triangles[deepest->triangle];
    TissuePuncture p;
    p.id = static_cast<int>(state.punctures.size());
    p.triangle = deepest->triangle;
    p.nodes = tri;
    p.time = time;
    p.needle = needle;
    p.normal_W = deepest->normal_W;
    const Vec3& b = deepest->barycentric;
    p.weights = {b[0], b[1], b[2]};
    const Vec3 hit = puncturePoint(p, x);
    int nearest = 0;
    for (int j = 1; j < 3; ++j)
      if ((x.col(tri[j]) - hit).squaredNorm() < (x.col(tri[nearest]) - hit).squaredNorm()) nearest = j;
    if ((x.col(tri[nearest]) - hit).norm() <= def.snap_distance) {
      p.weights = {0.0, 0.0, 0.0};
      p.weights[nearest] = 1.0;
      p.snapped = true;
    }
    state.punctures.push_back(p);
    state.phase[k] = TipPhase::kFree;
    Event e;
    e.time = time;
    e.kind = EventKind::kPiercing;
    e.where = p.id;
    e.point_W = puncturePoint(p, x);
    e.force_W = T.force_W;
    e.detail = "needle " + std::to_string(needle) + " pierced triangle " + std::to_string(p.triangle) + " at T = " +
               str(T.magnitude) + " N (threshold " + str(def.threshold) + " N)" + (p.snapped ? ", snapped to a node" : "");
    events.push_back(std::move(e));
  }

  for (TissuePuncture& p : state.punctures) {
    if (p.needle < 0) continue;
    const ShaftView& n = needles[p.needle];
    const Vec3 p_W = puncturePoint(p, x);
    const Vec3 back = n.points_W[0] - n.points_W[1];
    // Behind the tail: beyond the plane through the tail normal to the last segment.
    if ((p_W - n.points_W[0]).dot(back) <= 0.0) continue;
    const int needle = p.needle;
    p.needle = -1;
    state.released_this_step.push_back(p.id);
    Event e;
    e.time = time;
    e.kind = EventKind::kExit;
    e.where = p.id;
    e.point_W = p_W;
    e.detail = "needle " + std::to_string(needle) + " tail passed puncture " + std::to_string(p.id) +
               (holdsAny(state, needle) ? "" : "; the needle holds no puncture now");
    events.push_back(std::move(e));
  }
}

CarriedMotion carriedMotion(std::span<const Vec3> points_W, std::span<const Vec3> holes_W, int iterations) {
  CarriedMotion out;
  const std::size_t n = std::min(points_W.size(), holes_W.size());
  if (n == 0) return out;
  std::vector<Vec3> p(points_W.begin(), points_W.begin() + static_cast<std::ptrdiff_t>(n));
  for (const Vec3& q : p) out.centre_W += q;
  out.centre_W /= static_cast<double>(n);
  // Rotations in units of the points' spread, so both halves of the unknown are lengths.
  double lever = 0.0;
  for (const Vec3& q : p) lever = std::max(lever, (q - out.centre_W).norm());
  if (!(lever > 0.0)) lever = 1.0e-3;
  Mat3 total = Mat3::Identity();
  for (int it = 0; it < iterations; ++it) {
    // Rows [I, -[r_i]x / lever] against h_i - p_i.
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 r = (p[i] - out.centre_W) / lever;
      Eigen::Matrix<double, 3, 6> J;
      J.leftCols<3>() = Mat3::Identity();
      J.rightCols<3>() << 0.0, r.z(), -r.y(), -r.z(), 0.0, r.x(), r.y(), -r.x(), 0.0;  // -[r]x
      A += J.transpose() * J;
      b += J.transpose() * (holes_W[i] - p[i]);
    }
    A.diagonal().array() += 1e-9 * A.trace();
    const Eigen::Matrix<double, 6, 1> z = A.ldlt().solve(b);
    if (!z.allFinite()) break;
    const Vec3 dt = z.head<3>(), dtheta = z.tail<3>() / lever;
    const double angle = dtheta.norm();
    const Mat3 R = angle > 0.0 ? Eigen::AngleAxisd(angle, dtheta / angle).toRotationMatrix() : Mat3::Identity();
    for (Vec3& q : p) q = out.centre_W + R * (q - out.centre_W) + dt;
    // Composed about the same centre: c + R2 (c + R1 (y - c) + t1 - c) + t2.
    out.translation_W = R * out.translation_W + dt;
    total = R * total;
  }
  const Eigen::AngleAxisd rotation(total);
  out.rotation_W = rotation.angle() * rotation.axis();
  double sum = 0.0;
  for (std::size_t i = 0; i < n; ++i) sum += (p[i] - holes_W[i]).squaredNorm();
  out.residual = std::sqrt(sum / static_cast<double>(n));
  return out;
}

}  // namespace sutura::tissue
