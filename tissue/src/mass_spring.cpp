#include <sutura/tissue/mass_spring.hpp>

#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <string>

namespace sutura::tissue {

double MassSpringModel::totalMass() const {
  double m = 0.0;
  for (double mi : mass) m += mi;
  return m;
}

void validate(const MassSpringModel& model) {
  // Element names are built only on failure: every region rebuild validates
  // its sub-model, and a string per element was most of the check's cost.
  auto name = [](const char* kind, int index) { return std::string(kind) + " " + std::to_string(index); };
  const int n = model.nodeCount();
  if (static_cast<int>(model.drag.size()) != n || static_cast<int>(model.pinned.size()) != n ||
      model.rest_positions.cols() != n) {
    throw InputError("MassSpringModel", "mass, drag, pinned and rest_positions must have one entry per node");
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(model.mass[i]) || model.mass[i] < 0) throw InputError(name("node", i), "mass must be finite and >= 0");
    if (model.mass[i] == 0 && !model.pinned[i] && !model.allow_massless) throw InputError(name("node", i), "a free node needs a positive mass");
    if (!std::isfinite(model.drag[i]) || model.drag[i] < 0) throw InputError(name("node", i), "drag must be finite and >= 0");
    if (!model.rest_positions.col(i).allFinite()) throw InputError(name("node", i), "non-finite rest position");
  }
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    if (s.i[e] < 0 || s.i[e] >= n || s.j[e] < 0 || s.j[e] >= n || s.i[e] == s.j[e]) {
      throw InputError(name("spring", e), "node indices out of range or equal");
    }
    if (!std::isfinite(s.stiffness[e]) || s.stiffness[e] < 0) throw InputError(name("spring", e), "stiffness must be finite and >= 0");
    if (!std::isfinite(s.rest_length[e]) || s.rest_length[e] < 0) throw InputError(name("spring", e), "rest length must be finite and >= 0");
    if (!std::isfinite(s.damping[e]) || s.damping[e] < 0) throw InputError(name("spring", e), "damping must be finite and >= 0");
  }
  const BendingSet& b = model.bending;
  for (int e = 0; e < b.size(); ++e) {
    for (int k : b.nodes[e]) {
      if (k < 0 || k >= n) throw InputError(name("bending spring", e), "node index out of range");
    }
    if (!std::isfinite(b.stiffness[e]) || b.stiffness[e] < 0) throw InputError(name("bending spring", e), "stiffness must be finite and >= 0");
    if (!std::isfinite(b.damping[e]) || b.damping[e] < 0) throw InputError(name("bending spring", e), "damping must be finite and >= 0");
    if (!std::isfinite(b.rest_angle[e])) throw InputError(name("bending spring", e), "non-finite rest angle");
  }
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    for (int k = 0; k < 3; ++k) {
      const int node = ls.nodes[e][k];
      if (node < -1 || node >= n || (node == -1 && ls.coefficients[e][k] != 0.0)) {
        throw InputError(name("linear spring", e), "node index out of range");
      }
    }
    if (!std::isfinite(ls.stiffness[e]) || ls.stiffness[e] < 0) throw InputError(name("linear spring", e), "stiffness must be finite and >= 0");
    if (!std::isfinite(ls.damping[e]) || ls.damping[e] < 0) throw InputError(name("linear spring", e), "damping must be finite and >= 0");
    if (!ls.offset[e].allFinite()) throw InputError(name("linear spring", e), "non-finite offset");
  }
  const SectionSpringSet& ss = model.sections;
  const std::size_t sections = ss.nodes.size();
  if (ss.weight.size() != sections || ss.offset.size() != sections || ss.coupling.size() != sections ||
      ss.stiffness.size() != sections || ss.damping.size() != sections)
    throw InputError("section springs", "every array must have one entry per section spring");
  for (int e = 0; e < ss.size(); ++e) {
    for (int k : ss.nodes[e]) {
      if (k < 0 || k >= n) throw InputError(name("section spring", e), "node index out of range");
    }
    if (!std::isfinite(ss.stiffness[e]) || ss.stiffness[e] < 0) throw InputError(name("section spring", e), "stiffness must be finite and >= 0");
    if (!std::isfinite(ss.damping[e]) || ss.damping[e] < 0) throw InputError(name("section spring", e), "damping must be finite and >= 0");
    if (!(ss.weight[e] >= 0.0 && ss.weight[e] <= 1.0)) throw InputError(name("section spring", e), "weight must be in [0, 1]");
    if (!ss.offset[e].allFinite() || !ss.coupling[e].allFinite())
      throw InputError(name("section spring", e), "non-finite offset or coupling");
  }
  const SupportSet& sup = model.supports;
  if (sup.stiffness.size() != sup.node.size()) throw InputError("supports", "node and stiffness must have one entry per support");
  for (int e = 0; e < sup.size(); ++e) {
    const int node = sup.node[e];
    if (node < 0 || node >= n) throw InputError(name("support", e), "node index out of range");
    if (!std::isfinite(sup.stiffness[e]) || !(sup.stiffness[e] > 0))
      throw InputError(name("support", e), "stiffness must be finite and > 0 N/m, got " + std::to_string(sup.stiffness[e]));
    if (model.pinned[node]) throw InputError(name("support", e), "node " + std::to_string(node) + " is pinned (a rigid pin already holds it)");
  }
  if (!model.gravity.allFinite()) throw InputError("gravity", "non-finite");
}

MassSpringState makeState(const MassSpringModel& model) {
  MassSpringState s;
  s.x = model.rest_positions;
  s.v = Points3::Zero(3, model.nodeCount());
  s.f_ext = Points3::Zero(3, model.nodeCount());
  return s;
}

namespace {

// atan2 within 2 ulp of the correctly rounded value: fdlibm's minimax
// polynomial for atan on |t| < 7/16, after a branch-free reduction by pi/4 or
// pi/2 (one division). glibc's atan2 took ~20 ns here, with mispredicted
// branches between hinge families, and was a third of a force pass.
double fastAtan2(double y, double x) {
  static constexpr double kAT[] = {3.33333333333329318027e-01,  -1.99999999998764832476e-01, 1.42857142725034663711e-01,
                                   -1.11111104054623557880e-01, 9.09088713343650656196e-02,  -7.69187620504482999495e-02,
                                   6.66107313738753120669e-02,  -5.83357013379057348645e-02, 4.97687799461593236017e-02,
                                   -3.65315727442169155270e-02, 1.62858201153657823623e-02};
  static constexpr double kPi = 3.14159265358979311600e+00, kPiLo = 1.2246467991473531772e-16;
  static constexpr double kPi4 = 7.85398163397448278999e-01, kPi4Lo = 3.06161699786838301793e-17;
  static constexpr double kPi2 = 1.57079632679489655800e+00, kPi2Lo = 6.12323399573676603587e-17;
  const double ax = std::abs(x), ay = std::abs(y);
  const double sum = ax + ay;
  if (!(sum > 0.0) || !(sum < 1e300)) return std::atan2(y, x);  // zeros, infinities, NaN
  // |y/x| below tan(pi/8): as is; up to tan(3pi/8): pi/4 + atan((|y| - |x|) / (|y| + |x|)); above: pi/2 - atan(|x/y|).
  const bool low = ay < 0.41421356237309503 * ax, high = ay > 2.4142135623730949 * ax;
  const double num = low ? ay : (high ? -ax : ay - ax);
  const double den = low ? ax : (high ? ay : sum);
  const double base_hi = low ? 0.0 : (high ? kPi2 : kPi4);
  const double base_lo = low ? 0.0 : (high ? kPi2Lo : kPi4Lo);
  const double t = num / den;
  const double z = t * t, w = z * z;
  const double s1 = z * (kAT[0] + w * (kAT[2] + w * (kAT[4] + w * (kAT[6] + w * (kAT[8] + w * kAT[10])))));
  const double s2 = w * (kAT[1] + w * (kAT[3] + w * (kAT[5] + w * (kAT[7] + w * kAT[9]))));
  const double a = base_hi - ((t * (s1 + s2) - base_lo) - t);  // atan(|y / x|)
  const double angle = x > 0.0 ? a : kPi - (a - kPiLo);
  return std::copysign(angle, y);
}

// The hinge's gradient (see dihedralAngleGradient) and the two arguments of
// atan2 that give its signed angle, for the force pass and the system matrix.
inline void hingeTerms(const Vec3& x0, const Vec3& x1, const Vec3& o0, const Vec3& o1, std::array<Vec3, 4>& grad,
                       double& sine, double& cosine) {
  const Vec3 e = x1 - x0;
  const double len = e.norm();
  const Vec3 d0 = o0 - x0, d1 = o1 - x1;
  const Vec3 n0 = e.cross(d0);
  const Vec3 n1 = d1.cross(e);  // (x0 - x1) x (o1 - x1)
  const Vec3 a0 = n0 * (1.0 / n0.squaredNorm()), a1 = n1 * (1.0 / n1.squaredNorm());
  // Moving an opposite node along its face normal folds the hinge: d theta / d o = -|e| n / |n|^2.
  grad[2] = -len * a0;
  grad[3] = -len * a1;
  // The hinge nodes share the rest by lever arms along the edge (translation invariance).
  const double inv_len = 1.0 / len;
  const double t0 = d0.dot(e) * inv_len, t1 = (o1 - x0).dot(e) * inv_len;
  grad[1] = t0 * a0 + t1 * a1;
  grad[0] = -(grad[1] + grad[2] + grad[3]);
  // atan2(len y, len x) = atan2(y, x): the unit edge is not needed.
  sine = n0.cross(n1).dot(e);
  cosine = len * n0.dot(n1);
}

inline double hingeGradient(const Vec3& x0, const Vec3& x1, const Vec3& o0, const Vec3& o1, std::array<Vec3, 4>& grad) {
  double sine, cosine;
  hingeTerms(x0, x1, o0, o1, grad, sine, cosine);
  return fastAtan2(sine, cosine);
}

}  // namespace

double dihedralAngle(const Vec3& e0, const Vec3& e1, const Vec3& o0, const Vec3& o1) {
  const Vec3 e = e1 - e0;
  const Vec3 n0 = e.cross(o0 - e0);
  const Vec3 n1 = (o1 - e1).cross(e);
  return fastAtan2(n0.cross(n1).dot(e), e.norm() * n0.dot(n1));
}

double dihedralAngleGradient(const Vec3& e0, const Vec3& e1, const Vec3& o0, const Vec3& o1,
                             std::array<Vec3, 4>& grad) {
  return hingeGradient(e0, e1, o0, o1, grad);
}

void computeForces(const MassSpringModel& model, const Points3& x, const Points3& v, const Points3& f_ext,
                   Points3& f) {
  const int n = model.nodeCount();
  f.resize(3, n);
  const Vec3 g = model.gravity;
  const double* mass = model.mass.data();
  const double* drag = model.drag.data();
  for (int i = 0; i < n; ++i) f.col(i) = f_ext.col(i) + mass[i] * g - drag[i] * v.col(i);
  const SpringSet& s = model.springs;
  const int* si = s.i.data();
  const int* sj = s.j.data();
  const double* sk = s.stiffness.data();
  const double* sl = s.rest_length.data();
  const double* sc = s.damping.data();
  for (int e = 0, m = s.size(); e < m; ++e) {
    const int a = si[e], b = sj[e];
    const Vec3 d = x.col(a) - x.col(b);
    const double len2 = d.squaredNorm();
    if (len2 <= 0.0) continue;  // coincident nodes: no defined direction, no force
    const double len = std::sqrt(len2);
    const Vec3 u = d * (1.0 / len);
    const double magnitude = sk[e] * (len - sl[e]) + sc[e] * u.dot(v.col(a) - v.col(b));
    const Vec3 fu = magnitude * u;
    f.col(a) -= fu;
    f.col(b) += fu;
  }
  // Hinges in batches: gradients first, then the batch's atan2 calls back to
  // back. Their division chains are independent, so they overlap; one hinge
  // at a time left the core waiting on each chain in turn.
  const BendingSet& bs = model.bending;
  const std::array<int, 4>* nodes = bs.nodes.data();
  const double* bk = bs.stiffness.data();
  const double* b0 = bs.rest_angle.data();
  const double* bc = bs.damping.data();
  constexpr int kBatch = 32;
  std::array<Vec3, 4> grad[kBatch];
  double sine[kBatch], cosine[kBatch];
  for (int begin = 0, m = bs.size(); begin < m; begin += kBatch) {
    const int count = std::min(kBatch, m - begin);
    for (int k = 0; k < count; ++k) {
      const std::array<int, 4>& nd = nodes[begin + k];
      hingeTerms(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), grad[k], sine[k], cosine[k]);
    }
    for (int k = 0; k < count; ++k) sine[k] = fastAtan2(sine[k], cosine[k]);
    for (int k = 0; k < count; ++k) {
      const int e = begin + k;
      const std::array<int, 4>& nd = nodes[e];
      const std::array<Vec3, 4>& g = grad[k];
      const double rate = g[0].dot(v.col(nd[0])) + g[1].dot(v.col(nd[1])) + g[2].dot(v.col(nd[2])) + g[3].dot(v.col(nd[3]));
      const double magnitude = bk[e] * (sine[k] - b0[e]) + bc[e] * rate;
      for (int j = 0; j < 4; ++j) f.col(nd[j]) -= magnitude * g[j];
    }
  }
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    const auto& nd = ls.nodes[e];
    const auto& a = ls.coefficients[e];
    Vec3 stretch = -ls.offset[e], rate = Vec3::Zero();
    for (int k = 0; k < 3; ++k) {
      if (nd[k] < 0) continue;
      stretch += a[k] * x.col(nd[k]);
      rate += a[k] * v.col(nd[k]);
    }
    const Vec3 g_e = ls.stiffness[e] * stretch + ls.damping[e] * rate;
    for (int k = 0; k < 3; ++k) {
      if (nd[k] >= 0) f.col(nd[k]) -= a[k] * g_e;
    }
  }
  const SectionSpringSet& ss = model.sections;
  for (int e = 0, m = ss.size(); e < m; ++e) {
    const Vec3 g_e = ss.stiffness[e] * ss.stretch(e, x) + ss.damping[e] * ss.combine(e, v);
    const std::array<Mat3, 3> J = ss.jacobian(e);
    for (int k = 0; k < 3; ++k) f.col(ss.nodes[e][k]) -= J[k].transpose() * g_e;
  }
  const SupportSet& sup = model.supports;
  for (int e = 0, m = sup.size(); e < m; ++e) {
    const int i = sup.node[e];
    f.col(i) -= sup.stiffness[e] * (x.col(i) - model.rest_positions.col(i));
  }
}

double elasticEnergy(const MassSpringModel& model, const Points3& x) {
  double energy = 0.0;
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const double stretch = (x.col(s.i[e]) - x.col(s.j[e])).norm() - s.rest_length[e];
    energy += 0.5 * s.stiffness[e] * stretch * stretch;
  }
  const BendingSet& bs = model.bending;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const double d = dihedralAngle(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3])) - bs.rest_angle[e];
    energy += 0.5 * bs.stiffness[e] * d * d;
  }
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    Vec3 stretch = -ls.offset[e];
    for (int k = 0; k < 3; ++k) {
      if (ls.nodes[e][k] >= 0) stretch += ls.coefficients[e][k] * x.col(ls.nodes[e][k]);
    }
    energy += 0.5 * ls.stiffness[e] * stretch.squaredNorm();
  }
  const SectionSpringSet& ss = model.sections;
  for (int e = 0; e < ss.size(); ++e) energy += 0.5 * ss.stiffness[e] * ss.stretch(e, x).squaredNorm();
  const SupportSet& sup = model.supports;
  for (int e = 0; e < sup.size(); ++e) {
    const int i = sup.node[e];
    energy += 0.5 * sup.stiffness[e] * (x.col(i) - model.rest_positions.col(i)).squaredNorm();
  }
  return energy;
}

Vec3 supportReaction(const MassSpringModel& model, const Points3& x) {
  Vec3 total = Vec3::Zero();
  const SupportSet& sup = model.supports;
  for (int e = 0; e < sup.size(); ++e) {
    const int i = sup.node[e];
    total -= sup.stiffness[e] * (x.col(i) - model.rest_positions.col(i));
  }
  return total;
}

double kineticEnergy(const MassSpringModel& model, const Points3& v) {
  double energy = 0.0;
  for (int i = 0; i < model.nodeCount(); ++i) energy += 0.5 * model.mass[i] * v.col(i).squaredNorm();
  return energy;
}

namespace {

void appendBlock(std::vector<Eigen::Triplet<double>>& out, int a, int b, const Mat3& block) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.emplace_back(3 * a + r, 3 * b + c, block(r, c));
  }
}

// Adds +B to (a,a), (b,b) and -B to (a,b), (b,a): a two-node spring's Jacobian.
void appendPair(std::vector<Eigen::Triplet<double>>& out, int a, int b, const Mat3& block) {
  appendBlock(out, a, a, block);
  appendBlock(out, b, b, block);
  appendBlock(out, a, b, -block);
  appendBlock(out, b, a, -block);
}

template <class Coefficient>
void appendBendingOuter(const MassSpringModel& model, const Points3& x, double scale, Coefficient coefficient,
                        std::vector<Eigen::Triplet<double>>& out) {
  const BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const double c = scale * coefficient(e);
    if (c == 0.0) continue;
    const auto& nd = bs.nodes[e];
    dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), g);
    for (int p = 0; p < 4; ++p) {
      for (int q = 0; q < 4; ++q) appendBlock(out, nd[p], nd[q], c * g[p] * g[q].transpose());
    }
  }
}

template <class Coefficient>
void appendLinearOuter(const MassSpringModel& model, double scale, Coefficient coefficient,
                       std::vector<Eigen::Triplet<double>>& out) {
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    const double c = scale * coefficient(e);
    if (c == 0.0) continue;
    for (int p = 0; p < 3; ++p) {
      for (int q = 0; q < 3; ++q) {
        if (ls.nodes[e][p] < 0 || ls.nodes[e][q] < 0) continue;
        appendBlock(out, ls.nodes[e][p], ls.nodes[e][q],
                    c * ls.coefficients[e][p] * ls.coefficients[e][q] * Mat3::Identity());
      }
    }
  }
}

template <class Coefficient>
void appendSectionOuter(const MassSpringModel& model, double scale, Coefficient coefficient,
                        std::vector<Eigen::Triplet<double>>& out) {
  const SectionSpringSet& ss = model.sections;
  for (int e = 0; e < ss.size(); ++e) {
    const double c = scale * coefficient(e);
    if (c == 0.0) continue;
    const std::array<Mat3, 3> J = ss.jacobian(e);
    for (int p = 0; p < 3; ++p) {
      for (int q = 0; q < 3; ++q) appendBlock(out, ss.nodes[e][p], ss.nodes[e][q], c * J[p].transpose() * J[q]);
    }
  }
}

}  // namespace

void appendStiffness(const MassSpringModel& model, const Points3& x, double scale,
                     std::vector<Eigen::Triplet<double>>& out) {
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const Vec3 d = x.col(s.i[e]) - x.col(s.j[e]);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    const Mat3 uu = u * u.transpose();
    // Geometric term k (1 - l0/l)(I - uu): kept only in tension, where it is positive.
    const double geometric = std::max(0.0, 1.0 - s.rest_length[e] / len);
    appendPair(out, s.i[e], s.j[e], scale * s.stiffness[e] * (uu + geometric * (Mat3::Identity() - uu)));
  }
  appendBendingOuter(model, x, scale, [&](int e) { return model.bending.stiffness[e]; }, out);
  appendLinearOuter(model, scale, [&](int e) { return model.linear.stiffness[e]; }, out);
  appendSectionOuter(model, scale, [&](int e) { return model.sections.stiffness[e]; }, out);
  const SupportSet& sup = model.supports;
  for (int e = 0; e < sup.size(); ++e) appendBlock(out, sup.node[e], sup.node[e], scale * sup.stiffness[e] * Mat3::Identity());
}

void appendDamping(const MassSpringModel& model, const Points3& x, double scale,
                   std::vector<Eigen::Triplet<double>>& out) {
  for (int i = 0; i < model.nodeCount(); ++i) {
    if (model.drag[i] > 0) appendBlock(out, i, i, scale * model.drag[i] * Mat3::Identity());
  }
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    if (s.damping[e] == 0.0) continue;
    const Vec3 d = x.col(s.i[e]) - x.col(s.j[e]);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    appendPair(out, s.i[e], s.j[e], scale * s.damping[e] * u * u.transpose());
  }
  appendBendingOuter(model, x, scale, [&](int e) { return model.bending.damping[e]; }, out);
  appendLinearOuter(model, scale, [&](int e) { return model.linear.damping[e]; }, out);
  appendSectionOuter(model, scale, [&](int e) { return model.sections.damping[e]; }, out);
}

double maxEigenvalueMinvK(const MassSpringModel& model, const Points3& x, int iterations) {
  const int n = model.nodeCount();
  std::vector<Eigen::Triplet<double>> triplets;
  appendStiffness(model, x, 1.0, triplets);
  Eigen::SparseMatrix<double> K(3 * n, 3 * n);
  K.setFromTriplets(triplets.begin(), triplets.end());
  // Symmetric form M^-1/2 K M^-1/2 over free nodes: same eigenvalues, and the
  // Rayleigh quotient converges monotonically.
  Eigen::VectorXd inv_sqrt_m = Eigen::VectorXd::Zero(3 * n);
  for (int i = 0; i < n; ++i) {
    if (!model.pinned[i] && model.mass[i] > 0) inv_sqrt_m.segment<3>(3 * i).setConstant(1.0 / std::sqrt(model.mass[i]));
  }
  Eigen::VectorXd y(3 * n);
  for (int k = 0; k < 3 * n; ++k) y[k] = ((k * 7919) % 997) / 997.0 - 0.5 + ((k % 2) ? 0.3 : -0.3);
  y = y.cwiseProduct(inv_sqrt_m.cwiseSign());
  double lambda = 0.0;
  for (int it = 0; it < iterations; ++it) {
    y.normalize();
    const Eigen::VectorXd z = inv_sqrt_m.cwiseProduct(K * inv_sqrt_m.cwiseProduct(y));
    lambda = y.dot(z);
    y = z;
    if (y.norm() == 0.0) break;
  }
  return lambda;
}

}  // namespace sutura::tissue
