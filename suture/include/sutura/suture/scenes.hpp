// Suture scenes written in code, shared by tests/suture and bench/bench_suture.cpp so
// that what is benchmarked is what is tested. Each returns a model, a state that has
// been stepped once (so the thread already passes through its holes) and the input
// that holds it there.
#pragma once

#include <sutura/suture/thread.hpp>

#include <vector>

namespace sutura::suture {

struct SutureScene {
  SutureModel model;
  SutureState state;
  SutureInput input;
};

// The thread lies along +x from the needle at the origin; holes at (s_c, 0, 0) for each
// s_c in `hole_arcs` (ascending), so every span is exactly taut and straight. The
// needle is then pulled along -x by stepping input.needle_point_W.
SutureScene straightStitch(const SutureDef& def, const std::vector<double>& hole_arcs, double dt = 1e-3);

// The benchmark scene: 100 links (100 mm), 4 holes in a zig-zag running stitch through
// a vessel wall 4 mm apart, with slack spans that hang under gravity between them. The
// needle sits on the first hole's far side; pull it by moving input.needle_point_W.
SutureScene runningStitch(double dt = 1e-3);

}  // namespace sutura::suture
