#include <sutura/tissue/detail/system_matrix.hpp>

#include <algorithm>

namespace sutura::tissue::detail {

SystemMatrix::SystemMatrix(const MassSpringModel& model) : pinned_(model.pinned) {
  const int n = model.nodeCount();
  std::vector<Eigen::Triplet<double>> pattern;
  auto addBlock = [&](int a, int b) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) pattern.emplace_back(3 * a + r, 3 * b + c, 0.0);
    }
  };
  for (int i = 0; i < n; ++i) addBlock(i, i);
  for (int e = 0; e < model.springs.size(); ++e) {
    addBlock(model.springs.i[e], model.springs.j[e]);
    addBlock(model.springs.j[e], model.springs.i[e]);
  }
  for (const auto& nd : model.bending.nodes) {
    for (int p = 0; p < 4; ++p) {
      for (int q = 0; q < 4; ++q) addBlock(nd[p], nd[q]);
    }
  }
  for (const auto& nd : model.linear.nodes) {
    for (int p = 0; p < 3; ++p) {
      for (int q = 0; q < 3; ++q) {
        if (nd[p] >= 0 && nd[q] >= 0) addBlock(nd[p], nd[q]);
      }
    }
  }
  A_.resize(3 * n, 3 * n);
  A_.setFromTriplets(pattern.begin(), pattern.end());
  A_.makeCompressed();

  diagonal_.resize(n);
  for (int i = 0; i < n; ++i) diagonal_[i] = slot(i, i);
  spring_.resize(model.springs.size());
  for (int e = 0; e < model.springs.size(); ++e) {
    const int a = model.springs.i[e], b = model.springs.j[e];
    spring_[e] = {slot(a, a), slot(b, b), slot(a, b), slot(b, a)};
  }
  bending_.resize(model.bending.size());
  for (int e = 0; e < model.bending.size(); ++e) {
    const auto& nd = model.bending.nodes[e];
    for (int p = 0; p < 4; ++p) {
      for (int q = 0; q < 4; ++q) bending_[e][4 * p + q] = slot(nd[p], nd[q]);
    }
  }
  linear_.resize(model.linear.size());
  for (int e = 0; e < model.linear.size(); ++e) {
    const auto& nd = model.linear.nodes[e];
    for (int p = 0; p < 3; ++p) {
      for (int q = 0; q < 3; ++q) linear_[e][3 * p + q] = (nd[p] >= 0 && nd[q] >= 0) ? slot(nd[p], nd[q]) : BlockSlot{-1, -1, -1};
    }
  }
}

SystemMatrix::BlockSlot SystemMatrix::slot(int a, int b) const {
  BlockSlot s;
  for (int c = 0; c < 3; ++c) {
    const int col = 3 * b + c;
    const int* begin = A_.innerIndexPtr() + A_.outerIndexPtr()[col];
    const int* end = A_.innerIndexPtr() + A_.outerIndexPtr()[col + 1];
    const int* found = std::lower_bound(begin, end, 3 * a);
    s[c] = static_cast<int>(found - A_.innerIndexPtr());
  }
  return s;
}

void SystemMatrix::add(const BlockSlot& s, const Mat3& block) {
  double* values = A_.valuePtr();
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) values[s[c] + r] += block(r, c);
  }
}

void SystemMatrix::assemble(const MassSpringModel& model, const Points3& x, double mass_scale, double damping_scale,
                            double stiffness_scale) {
  std::fill(A_.valuePtr(), A_.valuePtr() + A_.nonZeros(), 0.0);
  const int n = model.nodeCount();
  for (int i = 0; i < n; ++i) {
    const double d = pinned_[i] ? 1.0 : mass_scale * model.mass[i] + damping_scale * model.drag[i];
    add(diagonal_[i], d * Mat3::Identity());
  }
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.i[e], b = s.j[e];
    const Vec3 d = x.col(a) - x.col(b);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    const Mat3 uu = u * u.transpose();
    const double geometric = std::max(0.0, 1.0 - s.rest_length[e] / len);
    const Mat3 B = stiffness_scale * s.stiffness[e] * (uu + geometric * (Mat3::Identity() - uu)) +
                   damping_scale * s.damping[e] * uu;
    if (!pinned_[a]) add(spring_[e][0], B);
    if (!pinned_[b]) add(spring_[e][1], B);
    if (!pinned_[a] && !pinned_[b]) {
      add(spring_[e][2], -B);
      add(spring_[e][3], -B);
    }
  }
  const BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const double c = stiffness_scale * bs.stiffness[e] + damping_scale * bs.damping[e];
    if (c == 0.0) continue;
    dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), g);
    for (int p = 0; p < 4; ++p) {
      if (pinned_[nd[p]]) continue;
      for (int q = 0; q < 4; ++q) {
        if (pinned_[nd[q]]) continue;
        add(bending_[e][4 * p + q], c * g[p] * g[q].transpose());
      }
    }
  }
  assembleLinear(model, damping_scale, stiffness_scale);
}

void SystemMatrix::assembleLinear(const MassSpringModel& model, double damping_scale, double stiffness_scale) {
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    const double c = stiffness_scale * ls.stiffness[e] + damping_scale * ls.damping[e];
    if (c == 0.0) continue;
    const auto& nd = ls.nodes[e];
    for (int p = 0; p < 3; ++p) {
      if (nd[p] < 0 || pinned_[nd[p]]) continue;
      for (int q = 0; q < 3; ++q) {
        if (nd[q] < 0 || pinned_[nd[q]]) continue;
        add(linear_[e][3 * p + q], c * ls.coefficients[e][p] * ls.coefficients[e][q] * Mat3::Identity());
      }
    }
  }
}

void SystemMatrix::addToDiagonal(double value) {
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    if (pinned_[i]) continue;
    add(diagonal_[i], value * Mat3::Identity());
  }
}

double SystemMatrix::maxDiagonal() const {
  double m = 0.0;
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    for (int c = 0; c < 3; ++c) m = std::max(m, A_.valuePtr()[diagonal_[i][c] + c]);
  }
  return m;
}

}  // namespace sutura::tissue::detail
