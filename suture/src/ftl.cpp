#include <sutura/suture/ftl.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>

namespace sutura::suture {
namespace {

// A unit vector perpendicular to `u` (|u| = 1), chosen deterministically.
Vec3 anyPerpendicular(const Vec3& u) {
  const Vec3 t = std::abs(u.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return (t - t.dot(u) * u).normalized();
}

}  // namespace

void followTheLeader(Points3& x_W, int first, int last, const Vec3& p_lead_W, double link_length) {
  // Direction used when a node sits exactly on its leader (no "old position" to aim at):
  // keep the previous link's direction, so a coincident node does not produce a NaN.
  Vec3 fallback = Vec3::UnitX();
  if (last > first) {
    const Vec3 d = x_W.col(first + 1) - x_W.col(first);
    if (d.squaredNorm() > 0.0) fallback = d.normalized();
  }
  x_W.col(first) = p_lead_W;
  for (int i = first + 1; i <= last; ++i) {
    Vec3 d = x_W.col(i) - x_W.col(i - 1);
    const double len = d.norm();
    if (len > 1e-300) {
      d /= len;
      fallback = d;
    } else {
      d = fallback;
    }
    x_W.col(i) = x_W.col(i - 1) + link_length * d;
  }
}

void relaxTowardGravity(Points3& x_W, int first, int last, const Vec3& down_W, double beta, double link_length) {
  // Link directions are read before their start node moves, so the tail keeps its shape
  // while it turns; each rebuilt link has exactly link_length.
  Vec3 prev_old = x_W.col(first);
  for (int i = first + 1; i <= last; ++i) {
    const Vec3 old_i = x_W.col(i);
    Vec3 d = old_i - prev_old;
    const double len = d.norm();
    d = len > 1e-300 ? Vec3(d / len) : down_W;
    Vec3 mixed = (1.0 - beta) * d + beta * down_W;
    const double m = mixed.norm();
    // A link pointing straight up with beta = 1/2 cancels: turn it sideways instead.
    mixed = m > 1e-12 ? Vec3(mixed / m) : anyPerpendicular(down_W);
    prev_old = old_i;
    x_W.col(i) = x_W.col(i - 1) + link_length * mixed;
  }
}

double placeStraightSpan(Points3& x_W, int first, int n, const Vec3& p_a_W, const Vec3& p_b_W, double link_length) {
  x_W.col(first) = p_a_W;
  const Vec3 r = p_b_W - p_a_W;
  const double rho = r.norm();
  Vec3 e = rho > 1e-300 ? Vec3(r / rho) : Vec3::UnitX();
  // Each node is rebuilt from its predecessor so every link is link_length to round-off.
  for (int i = 1; i <= n; ++i) x_W.col(first + i) = x_W.col(first + i - 1) + link_length * e;
  return std::max(0.0, rho - n * link_length);
}

CatenaryResult placeHangingSpan(Points3& x_W, int first, int n, const Vec3& p_a_W, const Vec3& p_b_W,
                                double link_length, const Vec3& gravity_W, Vec3& C_W) {
  CatenaryResult result;
  const Vec3 r = p_b_W - p_a_W;
  const double rho = r.norm();
  const double length = n * link_length;
  const Vec3 e = rho > 1e-300 ? Vec3(r / rho) : Vec3::UnitX();

  // Sag direction. Under gravity it is g_hat; with no gravity (or a vertical span) we
  // keep the side the span already bulges to, read from its old middle node.
  Vec3 mid_offset = x_W.col(first + n / 2) - 0.5 * (p_a_W + p_b_W);
  mid_offset -= mid_offset.dot(e) * e;
  const Vec3 side = mid_offset.norm() > 1e-9 * length ? Vec3(mid_offset.normalized()) : anyPerpendicular(e);
  const double g = gravity_W.norm();
  const Vec3 g_hat = g > 1e-12 ? Vec3(gravity_W / g) : side;
  Vec3 h = e - e.dot(g_hat) * g_hat;  // horizontal direction of the chord
  h = h.norm() > 1e-9 ? Vec3(h.normalized()) : (side - side.dot(g_hat) * g_hat).norm() > 1e-9
                                                   ? Vec3((side - side.dot(g_hat) * g_hat).normalized())
                                                   : anyPerpendicular(g_hat);

  auto residual = [&](const Vec3& C, Eigen::Matrix3d* J) {
    Vec3 sum = Vec3::Zero();
    if (J) J->setZero();
    for (int i = 0; i < n; ++i) {
      const Vec3 v = C - static_cast<double>(i) * g_hat;
      const double len = v.norm();
      const Vec3 d = v / len;
      sum += link_length * d;
      if (J) *J += (link_length / len) * (Eigen::Matrix3d::Identity() - d * d.transpose());
    }
    return Vec3(sum - r);
  };

  if (!C_W.allFinite() || C_W.squaredNorm() == 0.0) {
    // Cold start from the shallow-parabola estimate of the horizontal tension over the
    // weight per length: H/q = sqrt(rho^3 / (24 (L - rho))), in node-weight units / l.
    const double kappa = std::clamp(std::sqrt(rho * rho * rho / (24.0 * std::max(length - rho, 1e-18))) / link_length,
                                    0.5, 1e8);
    C_W = kappa * h + 0.5 * (n - 1) * g_hat;
  }
  Vec3 C = C_W;
  Eigen::Matrix3d J;
  Vec3 R = residual(C, &J);
  double rn = R.norm();
  const double tol = 1e-12 * length;
  for (int it = 0; it < 60 && rn > tol; ++it) {
    ++result.iterations;
    Vec3 step = J.fullPivLu().solve(-R);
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
  result.converged = rn <= tol * 1e3;  // accept round-off plateaus just above tol
  x_W.col(first) = p_a_W;
  if (result.converged) {
    C_W = C;
    for (int i = 0; i < n; ++i) {
      const Vec3 v = C - static_cast<double>(i) * g_hat;
      x_W.col(first + i + 1) = x_W.col(first + i) + link_length * v.normalized();
    }
  } else {
    // Fallback (reported through `converged`): a V of two straight legs hanging toward
    // g_hat, which still has exact link lengths and closes on p_b.
    C_W = Vec3::Zero();
    const int n1 = n / 2, n2 = n - n1;
    const double R1 = n1 * link_length, R2 = n2 * link_length;
    const double along = rho > 1e-300 ? (rho * rho + R1 * R1 - R2 * R2) / (2.0 * rho) : 0.0;
    Vec3 down = g_hat - g_hat.dot(e) * e;
    down = down.norm() > 1e-9 ? Vec3(down.normalized()) : side;
    const Vec3 apex = p_a_W + along * e + std::sqrt(std::max(0.0, R1 * R1 - along * along)) * down;
    const Vec3 d1 = (apex - p_a_W).normalized();
    for (int i = 1; i <= n1; ++i) x_W.col(first + i) = x_W.col(first + i - 1) + link_length * d1;
    const Vec3 d2 = (p_b_W - x_W.col(first + n1)).normalized();
    for (int i = n1 + 1; i <= n; ++i) x_W.col(first + i) = x_W.col(first + i - 1) + link_length * d2;
  }
  result.closure_error = (x_W.col(first + n) - p_b_W).norm();
  return result;
}

}  // namespace sutura::suture
