#include <sutura/tissue/surface_tension.hpp>

#include <cmath>
#include <string>

namespace sutura::tissue {

SurfaceTension surfaceTension(const MassSpringModel& model, const Points3& x, const Points3& v,
                              std::span<const int> contact_nodes) {
  const int n = model.nodeCount();
  if (x.cols() != n) throw InputError("surfaceTension.x", "needs one column per node");
  const bool damped = v.cols() == n;
  std::vector<std::uint8_t> in(n, 0);
  for (int i : contact_nodes) {
    if (i < 0 || i >= n) throw InputError("surfaceTension.contact_nodes", "node " + std::to_string(i) + " out of range");
    in[i] = 1;
  }
  SurfaceTension out;
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.i[e], b = s.j[e];
    if (in[a] == in[b]) continue;
    const Vec3 d = x.col(a) - x.col(b);
    const double len = d.norm();
    if (!(len > 0.0)) continue;
    const Vec3 u = d / len;
    double magnitude = s.stiffness[e] * (len - s.rest_length[e]);
    if (damped) magnitude += s.damping[e] * u.dot(v.col(a) - v.col(b));
    out.force_W += in[a] ? Vec3(-magnitude * u) : Vec3(magnitude * u);
    ++out.leaving_springs;
  }
  const BendingSet& bs = model.bending;
  std::array<Vec3, 4> grad;
  for (int e = 0; e < bs.size(); ++e) {
    const std::array<int, 4>& nd = bs.nodes[e];
    const int inside = in[nd[0]] + in[nd[1]] + in[nd[2]] + in[nd[3]];
    if (inside == 0 || inside == 4) continue;
    const double theta = dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), grad);
    double magnitude = bs.stiffness[e] * (theta - bs.rest_angle[e]);
    if (damped) {
      double rate = 0.0;
      for (int j = 0; j < 4; ++j) rate += grad[j].dot(v.col(nd[j]));
      magnitude += bs.damping[e] * rate;
    }
    for (int j = 0; j < 4; ++j)
      if (in[nd[j]]) out.force_W -= magnitude * grad[j];
  }
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    const auto& nd = ls.nodes[e];
    const auto& c = ls.coefficients[e];
    Vec3 stretch = -ls.offset[e], rate = Vec3::Zero();
    bool any_in = false;
    for (int k = 0; k < 3; ++k) {
      if (nd[k] < 0) continue;
      stretch += c[k] * x.col(nd[k]);
      if (damped) rate += c[k] * v.col(nd[k]);
      any_in = any_in || in[nd[k]];
    }
    if (!any_in) continue;
    const Vec3 f = ls.stiffness[e] * stretch + ls.damping[e] * rate;
    for (int k = 0; k < 3; ++k)
      if (nd[k] >= 0 && in[nd[k]]) out.force_W -= c[k] * f;
  }
  const SectionSpringSet& ss = model.sections;
  for (int e = 0; e < ss.size(); ++e) {
    const auto& nd = ss.nodes[e];
    const int used = ss.nodeCount(e);
    bool any_in = false;
    for (int k = 0; k < used; ++k) any_in = any_in || in[nd[k]];
    if (!any_in) continue;
    Vec3 f = ss.stiffness[e] * ss.stretch(e, x);
    if (damped) f += ss.damping[e] * ss.combine(e, v);
    const auto J = ss.jacobian(e);
    for (int k = 0; k < used; ++k)
      if (in[nd[k]]) out.force_W -= J[k].transpose() * f;
  }
  out.magnitude = out.force_W.norm();
  return out;
}

}  // namespace sutura::tissue
