#include <sutura/suture/ftl.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <vector>

namespace sutura::suture {
namespace {

// A unit vector perpendicular to `u` (|u| = 1), chosen deterministically.
Vec3 anyPerpendicular(const Vec3& u) {
  const Vec3 t = std::abs(u.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return (t - t.dot(u) * u).normalized();
}

Vec3 unitOr(const Vec3& v, const Vec3& fallback) {
  const double n = v.norm();
  return n > 1e-300 ? Vec3(v / n) : fallback;
}

}  // namespace

void followTheLeader(Points3& x_W, int first, int count, const Vec3& p_start_W, double first_length,
                     double link_length, const Vec3& down_W, double beta) {
  // When a node sits exactly on its predecessor there is no old position to aim at:
  // keep the previous direction so a coincident node never produces a NaN.
  Vec3 fallback = count > 1 ? unitOr(x_W.col(first + 1) - x_W.col(first), Vec3::UnitX()) : Vec3::UnitX();
  // `follow` is the plain FTL chain; the gravity bias then turns each of its links by
  // beta toward down_W. Turning the FTL chain's own links (rather than biasing FTL's aim)
  // lets every link hang at the same rate instead of lagging behind its predecessor.
  Vec3 follow = p_start_W, prev = p_start_W;
  for (int k = 0; k < count; ++k) {
    const int i = first + k;
    const double len = k == 0 ? first_length : link_length;
    const Vec3 d = unitOr(x_W.col(i) - follow, fallback);
    fallback = d;
    follow += len * d;
    Vec3 u = d;
    if (beta > 0.0) {
      const Vec3 mixed = (1.0 - beta) * d + beta * down_W;
      // A link pointing straight up with beta = 1/2 cancels: turn it sideways instead.
      u = mixed.norm() > 1e-12 ? Vec3(mixed.normalized()) : anyPerpendicular(down_W);
    }
    x_W.col(i) = prev + len * u;
    prev = x_W.col(i);
  }
}

namespace {

// Segment lengths of a chain of `count` nodes between two points.
void segmentLengths(int count, double first_length, double link_length, double last_length, std::vector<double>& len) {
  len.assign(count + 1, link_length);
  len.front() = first_length;
  if (count > 0) len.back() = last_length;
}

// Two straight legs from p_a to an apex and on to p_b, splitting the segments in two.
// Exact arc lengths to round-off whenever the thread is at least as long as the chord.
double placeV(Points3& x_W, int first, int count, const Vec3& p_a_W, const Vec3& p_b_W,
              const std::vector<double>& len, const Vec3& down_W) {
  const int segs = static_cast<int>(len.size());
  const int n1 = (segs + 1) / 2;
  double R1 = 0.0, R2 = 0.0;
  for (int i = 0; i < segs; ++i) (i < n1 ? R1 : R2) += len[i];
  const Vec3 r = p_b_W - p_a_W;
  const double rho = r.norm();
  const Vec3 e = unitOr(r, Vec3::UnitX());
  const double along = rho > 1e-300 ? (rho * rho + R1 * R1 - R2 * R2) / (2.0 * rho) : 0.0;
  Vec3 down = down_W - down_W.dot(e) * e;
  down = down.norm() > 1e-9 ? Vec3(down.normalized()) : anyPerpendicular(e);
  // (R1 - along)(R1 + along) rather than R1^2 - along^2: the apex height of a nearly
  // taut span is tiny and the difference of squares would lose it.
  const double height = std::sqrt(std::max(0.0, (R1 - along) * (R1 + along)));
  const Vec3 apex = p_a_W + along * e + height * down;
  const Vec3 d1 = unitOr(apex - p_a_W, e);
  Vec3 end = p_a_W;
  for (int i = 0; i < n1; ++i) {
    end += len[i] * d1;
    if (i < count) x_W.col(first + i) = end;
  }
  const Vec3 d2 = unitOr(p_b_W - end, e);
  for (int i = n1; i < segs; ++i) {
    end += len[i] * d2;
    if (i < count) x_W.col(first + i) = end;
  }
  return (end - p_b_W).norm();
}

}  // namespace

double placeStraightSpan(Points3& x_W, int first, int count, const Vec3& p_a_W, const Vec3& p_b_W,
                         double first_length, double link_length, double last_length) {
  const Vec3 r = p_b_W - p_a_W;
  const double rho = r.norm();
  const Vec3 e = unitOr(r, Vec3::UnitX());
  thread_local std::vector<double> len;
  segmentLengths(count, first_length, link_length, last_length, len);
  double length = 0.0;
  for (double v : len) length += v;
  if (rho < length && count > 0) {
    // Taut to within the caller's tolerance but not to round-off: a very flat V keeps
    // every arc length exact and still ends on p_b.
    placeV(x_W, first, count, p_a_W, p_b_W, len, anyPerpendicular(e));
    return 0.0;
  }
  // Node k lies at its exact arc length from p_a on the line (not accumulated, so the
  // round-off does not grow along the span).
  for (int k = 0; k < count; ++k) x_W.col(first + k) = p_a_W + (first_length + k * link_length) * e;
  return std::max(0.0, rho - length);
}

CatenaryResult placeHangingSpan(Points3& x_W, int first, int count, const Vec3& p_a_W, const Vec3& p_b_W,
                                double first_length, double link_length, double last_length, const Vec3& gravity_W,
                                Vec3& C_W) {
  CatenaryResult result;
  const Vec3 r = p_b_W - p_a_W;
  const double rho = r.norm();
  const int segs = count + 1;
  // Per-thread scratch: the step makes no allocation once these have grown.
  thread_local std::vector<double> len, W;
  segmentLengths(count, first_length, link_length, last_length, len);
  double length = 0.0;
  for (double v : len) length += v;
  // W_i: weight of the nodes before segment i, in units of one link's weight.
  W.assign(segs, 0.0);
  for (int i = 1; i < segs; ++i) W[i] = W[i - 1] + 0.5 * (len[i - 1] + len[i]) / link_length;
  const Vec3 e = unitOr(r, Vec3::UnitX());

  // Sag direction: g_hat. Without gravity (or for a vertical span) keep the side the
  // span already bulges to, read from its old middle node.
  Vec3 side = count > 0 ? Vec3(x_W.col(first + count / 2) - 0.5 * (p_a_W + p_b_W)) : Vec3::Zero();
  side -= side.dot(e) * e;
  side = side.norm() > 1e-9 * length ? Vec3(side.normalized()) : anyPerpendicular(e);
  const double g = gravity_W.norm();
  const Vec3 g_hat = g > 1e-12 ? Vec3(gravity_W / g) : side;
  Vec3 h = e - e.dot(g_hat) * g_hat;  // horizontal direction of the chord
  if (h.norm() < 1e-9) h = side - side.dot(g_hat) * g_hat;
  h = h.norm() > 1e-9 ? Vec3(h.normalized()) : anyPerpendicular(g_hat);

  auto residual = [&](const Vec3& C, Eigen::Matrix3d* J) {
    Vec3 sum = -r;
    if (J) J->setZero();
    for (int i = 0; i < segs; ++i) {
      const Vec3 v = C - W[i] * g_hat;
      const double n = v.norm();
      const Vec3 d = v / n;
      sum += len[i] * d;
      if (J) *J += (len[i] / n) * (Eigen::Matrix3d::Identity() - d * d.transpose());
    }
    return sum;
  };

  if (!C_W.allFinite() || C_W.squaredNorm() == 0.0) {
    // Cold start from the shallow-parabola estimate of the horizontal tension over the
    // weight per length, H/q = sqrt(rho^3 / (24 (L - rho))), in link weights.
    const double kappa =
        std::clamp(std::sqrt(rho * rho * rho / (24.0 * std::max(length - rho, 1e-18))) / link_length, 0.5, 1e8);
    C_W = kappa * h + 0.5 * W.back() * g_hat;
  }
  Vec3 C = C_W;
  Eigen::Matrix3d J;
  Vec3 R = residual(C, &J);
  double rn = R.norm();
  // Iterate to round-off: the hole is a vertex of the thread, so any closure error
  // would show as a wrong arc length in the link through it. Newton converges
  // quadratically; the loop ends when a step no longer reduces the residual.
  const double tol = 1e-15 * length;
  for (int it = 0; it < 60 && rn > tol; ++it) {
    ++result.iterations;
    const Vec3 step = J.fullPivLu().solve(-R);
    if (!step.allFinite()) break;
    // Backtracking keeps Newton from jumping through v_i = 0 (a kink) in deep sags.
    double alpha = 1.0;
    bool improved = false;
    for (int k = 0; k < 40; ++k, alpha *= 0.5) {
      const Vec3 C_try = C + alpha * step;
      const Vec3 R_try = residual(C_try, nullptr);
      if (R_try.allFinite() && R_try.norm() < rn) {
        C = C_try;
        improved = true;
        break;
      }
    }
    if (!improved) break;
    R = residual(C, &J);
    rn = R.norm();
  }
  result.converged = rn <= 1e4 * tol;  // accept a round-off plateau above tol
  Vec3 end = p_a_W;
  if (result.converged) {
    C_W = C;
    for (int i = 0; i < segs; ++i) {
      end += len[i] * (C - W[i] * g_hat).normalized();
      if (i < count) x_W.col(first + i) = end;
    }
  } else {
    // Fallback (reported through `converged`): a V of two straight legs hanging toward
    // g_hat, which still has exact arc lengths and closes on p_b.
    C_W = Vec3::Zero();
    result.closure_error = placeV(x_W, first, count, p_a_W, p_b_W, len, g_hat);
    return result;
  }
  result.closure_error = (end - p_b_W).norm();
  return result;
}

}  // namespace sutura::suture
