#include <sutura/tissue/mass_spring.hpp>

#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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
      ss.mode_shape.size() != sections || ss.stiffness.size() != sections || ss.damping.size() != sections)
    throw InputError("section springs", "every array must have one entry per section spring");
  for (int e = 0; e < ss.size(); ++e) {
    for (int q = 0; q < 3; ++q) {
      const int k = ss.nodes[e][q];
      if (k < 0 || k >= n) throw InputError(name("section spring", e), "node index out of range");
    }
    const int ma = ss.nodes[e][3], mb = ss.nodes[e][4];
    if ((ma < 0) != (mb < 0) || ma < -1 || mb < -1 || ma >= n || mb >= n)
      throw InputError(name("section spring", e), "mode nodes must both be in range, or both -1");
    if (!ss.mode_shape[e].allFinite()) throw InputError(name("section spring", e), "non-finite mode shape");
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

// The force pass runs springs and hinges two at a time on Lanes: an SSE2
// register of two doubles where there is one (every x86-64), else a pair of
// scalars. GCC does not vectorise these loops itself: std::sqrt may set errno,
// and fastAtan2's selects stay branches. Each lane does the scalar code's
// operations in their order (hingeTerms, fastAtan2, a spring's force) and the
// forces are added into f in element order, so f is the same to the bit.
#if defined(__SSE2__)
struct Lanes {
  __m128d v;
};
struct Mask {
  __m128d m;
};
inline Lanes load(const double* p) { return {_mm_load_pd(p)}; }  // p 16-byte aligned
inline void store(double* p, Lanes a) { _mm_store_pd(p, a.v); }
inline Lanes loadTwo(const double* p0, const double* p1) { return {_mm_loadh_pd(_mm_load_sd(p0), p1)}; }
inline Lanes splat(double a) { return {_mm_set1_pd(a)}; }
inline Lanes operator+(Lanes a, Lanes b) { return {_mm_add_pd(a.v, b.v)}; }
inline Lanes operator-(Lanes a, Lanes b) { return {_mm_sub_pd(a.v, b.v)}; }
inline Lanes operator*(Lanes a, Lanes b) { return {_mm_mul_pd(a.v, b.v)}; }
inline Lanes operator/(Lanes a, Lanes b) { return {_mm_div_pd(a.v, b.v)}; }
inline Lanes operator-(Lanes a) { return {_mm_xor_pd(a.v, _mm_set1_pd(-0.0))}; }
inline Lanes sqrt(Lanes a) { return {_mm_sqrt_pd(a.v)}; }
inline Lanes abs(Lanes a) { return {_mm_andnot_pd(_mm_set1_pd(-0.0), a.v)}; }
inline Lanes copysign(Lanes a, Lanes b) {  // |a| with the sign of b
  const __m128d sign = _mm_set1_pd(-0.0);
  return {_mm_or_pd(_mm_andnot_pd(sign, a.v), _mm_and_pd(sign, b.v))};
}
inline Mask operator<(Lanes a, Lanes b) { return {_mm_cmplt_pd(a.v, b.v)}; }
inline Mask operator>(Lanes a, Lanes b) { return {_mm_cmpgt_pd(a.v, b.v)}; }
inline Mask operator|(Mask a, Mask b) { return {_mm_or_pd(a.m, b.m)}; }
inline Mask notGreater(Lanes a, Lanes b) { return {_mm_cmpngt_pd(a.v, b.v)}; }  // true on NaN
inline Mask notLess(Lanes a, Lanes b) { return {_mm_cmpnlt_pd(a.v, b.v)}; }        // true on NaN
inline bool any(Mask a) { return _mm_movemask_pd(a.m) != 0; }
inline Lanes select(Mask c, Lanes a, Lanes b) { return {_mm_or_pd(_mm_and_pd(c.m, a.v), _mm_andnot_pd(c.m, b.v))}; }
inline Lanes keepIf(Mask c, Lanes a) { return {_mm_and_pd(c.m, a.v)}; }         // a where c, else +0
inline Lanes keepUnless(Mask c, Lanes a) { return {_mm_andnot_pd(c.m, a.v)}; }  // a where not c, else +0
#else
struct Lanes {
  double v[2];
};
struct Mask {
  bool m[2];
};
template <class Op>
inline Lanes each(Op op) {
  return {{op(0), op(1)}};
}
inline Lanes load(const double* p) { return {{p[0], p[1]}}; }
inline void store(double* p, Lanes a) { p[0] = a.v[0], p[1] = a.v[1]; }
inline Lanes loadTwo(const double* p0, const double* p1) { return {{*p0, *p1}}; }
inline Lanes splat(double a) { return {{a, a}}; }
inline Lanes operator+(Lanes a, Lanes b) { return each([&](int i) { return a.v[i] + b.v[i]; }); }
inline Lanes operator-(Lanes a, Lanes b) { return each([&](int i) { return a.v[i] - b.v[i]; }); }
inline Lanes operator*(Lanes a, Lanes b) { return each([&](int i) { return a.v[i] * b.v[i]; }); }
inline Lanes operator/(Lanes a, Lanes b) { return each([&](int i) { return a.v[i] / b.v[i]; }); }
inline Lanes operator-(Lanes a) { return each([&](int i) { return -a.v[i]; }); }
inline Lanes sqrt(Lanes a) { return each([&](int i) { return std::sqrt(a.v[i]); }); }
inline Lanes abs(Lanes a) { return each([&](int i) { return std::abs(a.v[i]); }); }
inline Lanes copysign(Lanes a, Lanes b) { return each([&](int i) { return std::copysign(a.v[i], b.v[i]); }); }
inline Mask operator<(Lanes a, Lanes b) { return {{a.v[0] < b.v[0], a.v[1] < b.v[1]}}; }
inline Mask operator>(Lanes a, Lanes b) { return {{a.v[0] > b.v[0], a.v[1] > b.v[1]}}; }
inline Mask operator|(Mask a, Mask b) { return {{a.m[0] || b.m[0], a.m[1] || b.m[1]}}; }
inline Mask notGreater(Lanes a, Lanes b) { return {{!(a.v[0] > b.v[0]), !(a.v[1] > b.v[1])}}; }
inline Mask notLess(Lanes a, Lanes b) { return {{!(a.v[0] < b.v[0]), !(a.v[1] < b.v[1])}}; }
inline bool any(Mask a) { return a.m[0] || a.m[1]; }
inline Lanes select(Mask c, Lanes a, Lanes b) { return {{c.m[0] ? a.v[0] : b.v[0], c.m[1] ? a.v[1] : b.v[1]}}; }
inline Lanes keepIf(Mask c, Lanes a) { return {{c.m[0] ? a.v[0] : 0.0, c.m[1] ? a.v[1] : 0.0}}; }
inline Lanes keepUnless(Mask c, Lanes a) { return {{c.m[0] ? 0.0 : a.v[0], c.m[1] ? 0.0 : a.v[1]}}; }
#endif

// Coordinate c of the nodes at offsets i0 and i1 (3 x node index) of a 3 x n column-major array.
inline Lanes gather(const double* p, int i0, int i1, int c) { return loadTwo(p + i0 + c, p + i1 + c); }

// fastAtan2 on two lanes, with the same operations (so bit for bit). Zeros,
// infinities and NaN set `special`, for fastAtan2 itself to redo.
inline Lanes fastAtan2(Lanes y, Lanes x, Mask& special) {
  static constexpr double kAT[] = {3.33333333333329318027e-01,  -1.99999999998764832476e-01, 1.42857142725034663711e-01,
                                   -1.11111104054623557880e-01, 9.09088713343650656196e-02,  -7.69187620504482999495e-02,
                                   6.66107313738753120669e-02,  -5.83357013379057348645e-02, 4.97687799461593236017e-02,
                                   -3.65315727442169155270e-02, 1.62858201153657823623e-02};
  const Lanes ax = abs(x), ay = abs(y);
  const Lanes sum = ax + ay;
  special = notGreater(sum, splat(0.0)) | notLess(sum, splat(1e300));
  const Mask low = ay < splat(0.41421356237309503) * ax, high = ay > splat(2.4142135623730949) * ax;
  // The reduction's three cases by masks (low and high exclude each other):
  // num = ay, -ax or ay - ax; den = ax, ay or ax + ay; base = 0, pi/2 or pi/4
  // (pi/2 = pi/4 + pi/4 exactly, head and tail).
  const Lanes num = keepUnless(high, ay) - keepUnless(low, ax);
  const Lanes den = keepUnless(high, ax) + keepUnless(low, ay);
  const Lanes pi4 = splat(7.85398163397448278999e-01), pi4_lo = splat(3.06161699786838301793e-17);
  const Lanes base_hi = keepUnless(low, pi4) + keepIf(high, pi4);
  const Lanes base_lo = keepUnless(low, pi4_lo) + keepIf(high, pi4_lo);
  const Lanes t = num / den;
  const Lanes z = t * t, w = z * z;
  auto c = [](int i) { return splat(kAT[i]); };
  const Lanes s1 = z * (c(0) + w * (c(2) + w * (c(4) + w * (c(6) + w * (c(8) + w * c(10))))));
  const Lanes s2 = w * (c(1) + w * (c(3) + w * (c(5) + w * (c(7) + w * c(9)))));
  const Lanes a = base_hi - ((t * (s1 + s2) - base_lo) - t);
  const Lanes angle = select(splat(0.0) < x, a, splat(3.14159265358979311600e+00) - (a - splat(1.2246467991473531772e-16)));
  return copysign(angle, y);
}

// Hinges go through the force pass in batches: gradients and atan2 arguments
// first, then the angles, then the forces. A batch's division chains are
// independent, so they overlap.
constexpr int kHingeBatch = 32;
static_assert(kHingeBatch % 2 == 0, "lanes come in pairs");

struct HingeBatch {
  // The angle's gradients with respect to x1, o0 and o1; x0's is minus their sum.
  alignas(16) double g1x[kHingeBatch], g1y[kHingeBatch], g1z[kHingeBatch];
  alignas(16) double g2x[kHingeBatch], g2y[kHingeBatch], g2z[kHingeBatch];
  alignas(16) double g3x[kHingeBatch], g3y[kHingeBatch], g3z[kHingeBatch];
  alignas(16) double sine[kHingeBatch], cosine[kHingeBatch], angle[kHingeBatch];
};

// hingeTerms and hingeGradient for hinges nodes[0, count) at positions px.
// Lanes are filled in pairs: an odd count's last lane repeats its hinge.
void hingeLanes(const double* px, const std::array<int, 4>* nodes, int count, HingeBatch& h) {
  for (int k = 0; k < count; k += 2) {
    const std::array<int, 4>& p = nodes[k];
    const std::array<int, 4>& q = nodes[k + 1 < count ? k + 1 : k];
    const int p0 = 3 * p[0], p1 = 3 * p[1], p2 = 3 * p[2], p3 = 3 * p[3];
    const int q0 = 3 * q[0], q1 = 3 * q[1], q2 = 3 * q[2], q3 = 3 * q[3];
    const Lanes x0x = gather(px, p0, q0, 0), x0y = gather(px, p0, q0, 1), x0z = gather(px, p0, q0, 2);
    const Lanes x1x = gather(px, p1, q1, 0), x1y = gather(px, p1, q1, 1), x1z = gather(px, p1, q1, 2);
    const Lanes ex = x1x - x0x, ey = x1y - x0y, ez = x1z - x0z;
    const Lanes d0x = gather(px, p2, q2, 0) - x0x, d0y = gather(px, p2, q2, 1) - x0y, d0z = gather(px, p2, q2, 2) - x0z;
    const Lanes o1x = gather(px, p3, q3, 0), o1y = gather(px, p3, q3, 1), o1z = gather(px, p3, q3, 2);
    const Lanes d1x = o1x - x1x, d1y = o1y - x1y, d1z = o1z - x1z;
    const Lanes len = sqrt(ex * ex + ey * ey + ez * ez);
    // n0 = e x d0, n1 = d1 x e.
    const Lanes n0x = ey * d0z - ez * d0y, n0y = ez * d0x - ex * d0z, n0z = ex * d0y - ey * d0x;
    const Lanes n1x = d1y * ez - d1z * ey, n1y = d1z * ex - d1x * ez, n1z = d1x * ey - d1y * ex;
    const Lanes one = splat(1.0);
    const Lanes r0 = one / (n0x * n0x + n0y * n0y + n0z * n0z), r1 = one / (n1x * n1x + n1y * n1y + n1z * n1z);
    const Lanes a0x = n0x * r0, a0y = n0y * r0, a0z = n0z * r0;
    const Lanes a1x = n1x * r1, a1y = n1y * r1, a1z = n1z * r1;
    // Moving an opposite node along its face normal folds the hinge: d theta / d o = -|e| n / |n|^2.
    const Lanes m = -len;
    store(h.g2x + k, m * a0x), store(h.g2y + k, m * a0y), store(h.g2z + k, m * a0z);
    store(h.g3x + k, m * a1x), store(h.g3y + k, m * a1y), store(h.g3z + k, m * a1z);
    // The hinge nodes share the rest by lever arms along the edge (translation invariance).
    const Lanes inv_len = one / len;
    const Lanes t0 = (d0x * ex + d0y * ey + d0z * ez) * inv_len;
    const Lanes f0x = o1x - x0x, f0y = o1y - x0y, f0z = o1z - x0z;  // o1 - x0
    const Lanes t1 = (f0x * ex + f0y * ey + f0z * ez) * inv_len;
    store(h.g1x + k, t0 * a0x + t1 * a1x), store(h.g1y + k, t0 * a0y + t1 * a1y), store(h.g1z + k, t0 * a0z + t1 * a1z);
    // atan2(len y, len x) = atan2(y, x): the unit edge is not needed.
    const Lanes cx = n0y * n1z - n0z * n1y, cy = n0z * n1x - n0x * n1z, cz = n0x * n1y - n0y * n1x;
    store(h.sine + k, cx * ex + cy * ey + cz * ez);
    store(h.cosine + k, len * (n0x * n1x + n0y * n1y + n0z * n1z));
  }
  // The angles in a loop of their own: short iterations let several of their
  // long chains (a division, then the polynomial) be in flight at once.
  for (int k = 0; k < count; k += 2) {
    Mask special;
    store(h.angle + k, fastAtan2(load(h.sine + k), load(h.cosine + k), special));
    if (any(special)) {
      for (int i = k; i < k + 2; ++i) h.angle[i] = fastAtan2(h.sine[i], h.cosine[i]);
    }
  }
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
  // Column-major 3 x n: node i's coordinates are at 3 i, 3 i + 1, 3 i + 2.
  const double* px = x.data();
  const double* pv = v.data();
  double* pf = f.data();
  const SpringSet& s = model.springs;
  const int* si = s.i.data();
  const int* sj = s.j.data();
  const double* sk = s.stiffness.data();
  const double* sl = s.rest_length.data();
  const double* sc = s.damping.data();
  // Springs two at a time; an odd count's last spring pairs with itself and is applied once.
  for (int e = 0, m = s.size(); e < m; e += 2) {
    const int e1 = e + 1 < m ? e + 1 : e;
    const int a0 = 3 * si[e], b0 = 3 * sj[e], a1 = 3 * si[e1], b1 = 3 * sj[e1];
    const Lanes dx = gather(px, a0, a1, 0) - gather(px, b0, b1, 0);
    const Lanes dy = gather(px, a0, a1, 1) - gather(px, b0, b1, 1);
    const Lanes dz = gather(px, a0, a1, 2) - gather(px, b0, b1, 2);
    const Lanes len = sqrt(dx * dx + dy * dy + dz * dz);
    const Lanes inv = select(splat(0.0) < len, splat(1.0) / len, splat(0.0));  // coincident nodes: u = 0, no force
    const Lanes ux = dx * inv, uy = dy * inv, uz = dz * inv;
    const Lanes rate = ux * (gather(pv, a0, a1, 0) - gather(pv, b0, b1, 0)) + uy * (gather(pv, a0, a1, 1) - gather(pv, b0, b1, 1)) +
                       uz * (gather(pv, a0, a1, 2) - gather(pv, b0, b1, 2));  // u . (va - vb)
    // k (l - l0) + c u . (va - vb) along u = d / l: one square root, one division.
    const Lanes magnitude = loadTwo(sk + e, sk + e1) * (len - loadTwo(sl + e, sl + e1)) + loadTwo(sc + e, sc + e1) * rate;
    alignas(16) double fx[2], fy[2], fz[2];
    store(fx, magnitude * ux), store(fy, magnitude * uy), store(fz, magnitude * uz);
    pf[a0] -= fx[0], pf[a0 + 1] -= fy[0], pf[a0 + 2] -= fz[0];
    pf[b0] += fx[0], pf[b0 + 1] += fy[0], pf[b0 + 2] += fz[0];
    if (e1 != e) {
      pf[a1] -= fx[1], pf[a1 + 1] -= fy[1], pf[a1 + 2] -= fz[1];
      pf[b1] += fx[1], pf[b1 + 1] += fy[1], pf[b1 + 2] += fz[1];
    }
  }
  const BendingSet& bs = model.bending;
  const std::array<int, 4>* nodes = bs.nodes.data();
  const double* bk = bs.stiffness.data();
  const double* b0 = bs.rest_angle.data();
  const double* bc = bs.damping.data();
  HingeBatch h;
  for (int begin = 0, m = bs.size(); begin < m; begin += kHingeBatch) {
    const int count = std::min(kHingeBatch, m - begin);
    hingeLanes(px, nodes + begin, count, h);
    for (int k = 0; k < count; ++k) {
      const int e = begin + k;
      const std::array<int, 4>& nd = nodes[e];
      const double g1x = h.g1x[k], g1y = h.g1y[k], g1z = h.g1z[k];
      const double g2x = h.g2x[k], g2y = h.g2y[k], g2z = h.g2z[k];
      const double g3x = h.g3x[k], g3y = h.g3y[k], g3z = h.g3z[k];
      const double g0x = -(g1x + g2x + g3x), g0y = -(g1y + g2y + g3y), g0z = -(g1z + g2z + g3z);
      const double* v0 = pv + 3 * nd[0];
      const double* v1 = pv + 3 * nd[1];
      const double* v2 = pv + 3 * nd[2];
      const double* v3 = pv + 3 * nd[3];
      const double rate = (g0x * v0[0] + g0y * v0[1] + g0z * v0[2]) + (g1x * v1[0] + g1y * v1[1] + g1z * v1[2]) +
                          (g2x * v2[0] + g2y * v2[1] + g2z * v2[2]) + (g3x * v3[0] + g3y * v3[1] + g3z * v3[2]);
      const double magnitude = bk[e] * (h.angle[k] - b0[e]) + bc[e] * rate;
      double* f0 = pf + 3 * nd[0];
      double* f1 = pf + 3 * nd[1];
      double* f2 = pf + 3 * nd[2];
      double* f3 = pf + 3 * nd[3];
      f0[0] -= magnitude * g0x, f0[1] -= magnitude * g0y, f0[2] -= magnitude * g0z;
      f1[0] -= magnitude * g1x, f1[1] -= magnitude * g1y, f1[2] -= magnitude * g1z;
      f2[0] -= magnitude * g2x, f2[1] -= magnitude * g2y, f2[2] -= magnitude * g2z;
      f3[0] -= magnitude * g3x, f3[1] -= magnitude * g3y, f3[2] -= magnitude * g3z;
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
    const auto J = ss.jacobian(e);
    for (int k = 0, q = ss.nodeCount(e); k < q; ++k) f.col(ss.nodes[e][k]) -= J[k].transpose() * g_e;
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
    const auto J = ss.jacobian(e);
    const int used = ss.nodeCount(e);
    for (int p = 0; p < used; ++p) {
      for (int q = 0; q < used; ++q) appendBlock(out, ss.nodes[e][p], ss.nodes[e][q], c * J[p].transpose() * J[q]);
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
