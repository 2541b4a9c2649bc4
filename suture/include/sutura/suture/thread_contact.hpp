// Thread-tissue contact response. The thread is massless (docs/suture.md), so contact
// with the tissue is a kinematic non-penetration constraint, not a force: after
// placement, the free nodes of slack spans and of the free tail that the tissue
// penetrates are pushed out to the contact surface plus the thread's radius, on the
// side the thread came from, and the link lengths are then restored exactly.
//
// A pass: the penetrating contacts (collision::ThreadContact, from the detector) each
// give a half-space for the free nodes of their link, u . (x - p) >= r (1 + skin): for
// a link whose centre segment stays clear of the triangle, u is the contact normal
// and p its point on the triangle (the triangle lies behind that plane); for a link
// through the surface, u is the triangle's normal turned to the side the link was on
// at the start of the step, and the half-space is also put on the following nodes
// behind it (up to run_links), so a span that sagged through a face is held as a whole.
// Then, per run with a half-space:
// - a free tail: projection_iterations rounds of (half-spaces, link lengths by
//   Gauss-Seidel from its fixed start), then follow-the-leader from its start point,
//   which makes every link exact to round-off, each node's direction turned just enough
//   to keep its half-spaces (a unit direction, so the length stays exact);
// - a slack span between two constraint points: turned rigidly about its chord by the
//   smallest angle (either way, grid of pi/64 then bisection) that satisfies all its
//   half-spaces. Its ends are on the axis, so every link keeps its length to round-off
//   and the span still closes on both points: the span keeps its hanging shape and
//   swings aside until it clears the tissue. (Pushing the nodes out and restoring the
//   lengths, tried first, has nowhere to put the excess thread of a sag lying on a
//   face: the closure failed on every step of the flat-face test.) If no angle in
//   [-pi, pi] clears them the span is left as placed and counted (runs_reverted).
// Then detection again; at most max_passes passes.
//
// Links with no free node (a taut span is a straight line by the model) are never
// moved: a taut span crossing tissue away from the punctures would need a wrap point,
// which is not supported; such contacts are counted, not hidden.
//
// Conventions: metres, world frame W; contacts as collision/thread_contact.hpp.
#pragma once

#include <sutura/collision/thread_contact.hpp>
#include <sutura/core/types.hpp>

#include <functional>
#include <span>
#include <vector>

namespace sutura::suture {

struct ThreadContactResponseDef {
  int max_passes = 4;             // detection + response rounds per step
  int projection_iterations = 8;  // alternating half-space / link-length projections per pass
  double skin = 0.05;       // pushes go to r (1 + skin) off the surface (fraction of r)
  double tolerance = 0.25;  // penetration left at the end, fraction of r, beyond which the step counts as unresolved
  int run_links = 16;       // a crossing's half-space also holds up to this many nodes behind it
};
void validate(const ThreadContactResponseDef& def);  // throws InputError naming the field

// Free nodes first .. first + count - 1 between constraint points. The first is
// first_length from p_start_W, the others link_length apart; a bounded run (a slack
// span) ends last_length before p_end_W, a free tail ends free.
struct FreeRun {
  int first = 0;
  int count = 0;
  Vec3 p_start_W = Vec3::Zero();
  Vec3 p_end_W = Vec3::Zero();
  double first_length = 0.0;  // m
  double last_length = 0.0;   // m, bounded runs only
  bool bounded = false;
};

// The thread's links as capsules at x_W against the tissue; the detector leaves out
// the links the caller excludes (through a puncture hole and its neighbourhood).
using ThreadContactDetector = std::function<void(const Points3& x_W, std::vector<collision::ThreadContact>& out)>;

struct ThreadContactReport {
  int contacts = 0;        // penetrating contacts the first detection found (signed distance < 0)
  int free_contacts = 0;   // of those, on links with a free node
  int taut_contacts = 0;   // penetrating contacts left on links with no free node (last detection): need a wrap point
  int passes = 0;          // response passes run (each followed by a detection)
  int nodes_moved = 0;     // nodes the response moved
  int runs_reverted = 0;   // slack spans no swing about their chord could clear (left as they were), summed over passes
  double max_penetration = 0.0;  // m, deepest penetration left on links with a free node (last detection)
  bool resolved = true;    // max_penetration <= tolerance * radius and no run reverted
};

// x_prev_W: the nodes at the start of the step (which side a crossing link came
// from). `contacts` holds the detection at x_W on entry and the last one on return.
// With no penetrating contact nothing moves and no detection runs.
// @throws InputError on a bad def, x_prev_W of another size, a run outside the thread.
ThreadContactReport respondToContacts(const ThreadContactResponseDef& def, double radius, double link_length,
                                      std::span<const FreeRun> runs, const Points3& x_prev_W, Points3& x_W,
                                      std::vector<collision::ThreadContact>& contacts,
                                      const ThreadContactDetector& detect);

}  // namespace sutura::suture
