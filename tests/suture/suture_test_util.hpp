// Helpers shared by the suture tests: invariant checks and a pull driver.
#pragma once

#include <sutura/suture/scenes.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace sutura::suture::testing {

// Largest arc-length error over the whole thread: a link is l long, except that one
// through a hole bends there, its two pieces exactly s - j l and (j + 1) l - s long.
inline double worstLinkError(const SutureModel& m, const SutureState& st) {
  double e = 0.0;
  const double l = m.link_length;
  for (int i = 0; i + 1 < st.x_W.cols(); ++i) {
    const Puncture* hole = nullptr;
    for (const Puncture& p : st.punctures)
      if (p.s > i * l && p.s < (i + 1) * l) hole = &p;
    if (hole) {
      e = std::max(e, std::abs((hole->point_W - st.x_W.col(i)).norm() - (hole->s - i * l)));
      e = std::max(e, std::abs((st.x_W.col(i + 1) - hole->point_W).norm() - ((i + 1) * l - hole->s)));
    } else {
      e = std::max(e, std::abs((st.x_W.col(i + 1) - st.x_W.col(i)).norm() - l));
    }
  }
  return e;
}

// Round-off bound for a link length rebuilt from coordinates of size |x|.
inline double linkRoundOff(const SutureState& st) {
  return 64.0 * std::numeric_limits<double>::epsilon() * std::max(1e-3, st.x_W.cwiseAbs().maxCoeff());
}

// Every whole step: links exact, thread through its holes, no span longer than its thread.
inline void expectInvariants(const SutureModel& m, const SutureState& st) {
  ASSERT_TRUE(st.x_W.allFinite());
  EXPECT_LE(worstLinkError(m, st), linkRoundOff(st));
  EXPECT_LE(st.max_constraint_error, 1e-10);
  const auto& P = st.punctures;
  for (size_t c = 0; c < P.size(); ++c) {
    const Vec3 prev = c == 0 ? Vec3(st.x_W.col(0)) : P[c - 1].point_W;
    const double thread = P[c].s - (c == 0 ? 0.0 : P[c - 1].s);
    EXPECT_LE((P[c].point_W - prev).norm(), thread + 1e-12) << "span ending at puncture " << c;
    EXPECT_LE(P[c].s, m.knot_seat_arc);
    if (c > 0) {
      EXPECT_GE(P[c].s - P[c - 1].s, m.min_puncture_spacing - 1e-15);
    }
  }
}

// Moves the needle by `velocity` (m/s) each step; returns the events.
inline std::vector<Event> pullSteps(SutureScene& sc, const Vec3& velocity, int steps) {
  std::vector<Event> events;
  for (int k = 0; k < steps; ++k) {
    sc.input.needle_point_W += velocity * sc.input.dt;
    step(sc.model, sc.state, sc.input, events);
  }
  return events;
}

inline int countEvents(const std::vector<Event>& ev, EventKind kind) {
  return static_cast<int>(std::count_if(ev.begin(), ev.end(), [&](const Event& e) { return e.kind == kind; }));
}

}  // namespace sutura::suture::testing
