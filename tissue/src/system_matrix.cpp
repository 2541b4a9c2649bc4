#include <sutura/tissue/detail/system_matrix.hpp>

#include <algorithm>

namespace sutura::tissue::detail {

SystemMatrix::SystemMatrix(const MassSpringModel& model) : pinned_(model.pinned) {
  const int n = model.nodeCount();
  // The block pattern straight from the elements, one sorted neighbour list per
  // block column (counting sort, then sort + unique per column). Going through
  // ~600k scalar triplets and setFromTriplets took ~100 ms on the vessel, and
  // every region rebuild pays for a new pattern.
  // Blocks coupling a pinned node stay zero (its row and column are identity),
  // so they are left out: as explicit zeros the factorisation would still fill
  // in behind them (the LR boundary layer is pinned).
  const LinearSpringSet& ls = model.linear;
  std::vector<int> count(n + 1, 0);
  auto forEachCoupling = [&](auto&& visit) {
    for (int i = 0; i < n; ++i) visit(i, i);
    for (int e = 0; e < model.springs.size(); ++e) {
      visit(model.springs.i[e], model.springs.j[e]);
      visit(model.springs.j[e], model.springs.i[e]);
    }
    for (const auto& nd : model.bending.nodes) {
      for (int p = 0; p < 4; ++p) {
        for (int q = 0; q < 4; ++q) {
          if (p != q) visit(nd[p], nd[q]);
        }
      }
    }
    for (const auto& nd : ls.nodes) {
      for (int p = 0; p < 3; ++p) {
        for (int q = 0; q < 3; ++q) {
          if (p != q && nd[p] >= 0 && nd[q] >= 0) visit(nd[p], nd[q]);
        }
      }
    }
  };
  auto forEachBlock = [&](auto&& visit) {
    forEachCoupling([&](int a, int b) {
      if (a == b || (!pinned_[a] && !pinned_[b])) visit(a, b);
    });
  };
  forEachBlock([&](int, int b) { ++count[b + 1]; });
  for (int b = 0; b < n; ++b) count[b + 1] += count[b];
  std::vector<int> rows(count[n]);
  {
    std::vector<int> fill(count.begin(), count.end() - 1);
    forEachBlock([&](int a, int b) { rows[fill[b]++] = a; });
  }
  neighbour_begin_.assign(n + 1, 0);
  neighbours_.clear();
  neighbours_.reserve(rows.size() / 2);
  for (int b = 0; b < n; ++b) {
    auto first = rows.begin() + count[b], last = rows.begin() + count[b + 1];
    std::sort(first, last);
    last = std::unique(first, last);
    neighbours_.insert(neighbours_.end(), first, last);
    neighbour_begin_[b + 1] = static_cast<int>(neighbours_.size());
  }

  // Scalar CSC, written in place: node b's three columns each hold rows 3a,
  // 3a+1, 3a+2 of every neighbour a. (Fresh pages cost ~5 us each on this
  // machine, so the pattern is not built in a temporary and copied.)
  stride_.resize(n);
  const Eigen::Index nnz = 9 * static_cast<Eigen::Index>(neighbours_.size());
  A_.resize(3 * n, 3 * n);
  A_.resizeNonZeros(nnz);
  int* outer = A_.outerIndexPtr();
  int* inner = A_.innerIndexPtr();
  int next = 0;
  outer[0] = 0;
  for (int b = 0; b < n; ++b) {
    stride_[b] = 3 * (neighbour_begin_[b + 1] - neighbour_begin_[b]);
    for (int c = 0; c < 3; ++c) {
      for (int k = neighbour_begin_[b]; k < neighbour_begin_[b + 1]; ++k) {
        for (int r = 0; r < 3; ++r) inner[next++] = 3 * neighbours_[k] + r;
      }
      outer[3 * b + c + 1] = next;
    }
  }
  std::fill(A_.valuePtr(), A_.valuePtr() + nnz, 0.0);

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
  linear_.resize(ls.size());
  for (int e = 0; e < ls.size(); ++e) {
    const auto& nd = ls.nodes[e];
    for (int p = 0; p < 3; ++p) {
      for (int q = 0; q < 3; ++q) linear_[e][3 * p + q] = (nd[p] >= 0 && nd[q] >= 0) ? slot(nd[p], nd[q]) : -1;
    }
  }
}

SystemMatrix::BlockSlot SystemMatrix::slot(int a, int b) const {
  const int* first = neighbours_.data() + neighbour_begin_[b];
  const int* last = neighbours_.data() + neighbour_begin_[b + 1];
  const int* found = std::lower_bound(first, last, a);
  if (found == last || *found != a) return -1;  // a coupling to a pinned node: not stored
  return A_.outerIndexPtr()[3 * b] + 3 * static_cast<int>(found - first);
}

void SystemMatrix::add(BlockSlot s, int b, const Mat3& block) {
  double* column = A_.valuePtr() + s;
  const int stride = stride_[b];
  for (int c = 0; c < 3; ++c, column += stride) {
    for (int r = 0; r < 3; ++r) column[r] += block(r, c);
  }
}

void SystemMatrix::addScaledIdentity(BlockSlot s, int b, double value) {
  double* values = A_.valuePtr() + s;
  const int stride = stride_[b];
  for (int c = 0; c < 3; ++c) values[c * stride + c] += value;
}

void SystemMatrix::assemble(const MassSpringModel& model, const Points3& x, double mass_scale, double damping_scale,
                            double stiffness_scale) {
  std::fill(A_.valuePtr(), A_.valuePtr() + A_.nonZeros(), 0.0);
  const int n = model.nodeCount();
  for (int i = 0; i < n; ++i) {
    const double d = pinned_[i] ? 1.0 : mass_scale * model.mass[i] + damping_scale * model.drag[i];
    addScaledIdentity(diagonal_[i], i, d);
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
    if (!pinned_[a]) add(spring_[e][0], a, B);
    if (!pinned_[b]) add(spring_[e][1], b, B);
    if (!pinned_[a] && !pinned_[b]) {
      add(spring_[e][2], b, -B);
      add(spring_[e][3], a, -B);
    }
  }
  const BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const double c = stiffness_scale * bs.stiffness[e] + damping_scale * bs.damping[e];
    if (c == 0.0) continue;
    dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), g);
    // c g_p g_q^T is the transpose of c g_q g_p^T: each off-diagonal pair is formed once.
    for (int p = 0; p < 4; ++p) {
      if (pinned_[nd[p]]) continue;
      const Vec3 cg = c * g[p];
      add(bending_[e][5 * p], nd[p], cg * g[p].transpose());
      for (int q = p + 1; q < 4; ++q) {
        if (pinned_[nd[q]]) continue;
        const Mat3 block = cg * g[q].transpose();
        add(bending_[e][4 * p + q], nd[q], block);
        add(bending_[e][4 * q + p], nd[p], block.transpose());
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
        addScaledIdentity(linear_[e][3 * p + q], nd[q], c * ls.coefficients[e][p] * ls.coefficients[e][q]);
      }
    }
  }
}

void SystemMatrix::addToDiagonal(double value) {
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    if (pinned_[i]) continue;
    addScaledIdentity(diagonal_[i], static_cast<int>(i), value);
  }
}

double SystemMatrix::maxDiagonal() const {
  double m = 0.0;
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    for (int c = 0; c < 3; ++c) m = std::max(m, A_.valuePtr()[diagonal_[i] + c * stride_[i] + c]);
  }
  return m;
}

}  // namespace sutura::tissue::detail
