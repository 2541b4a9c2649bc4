#include <sutura/suture/suture_def.hpp>

#include <cmath>
#include <sstream>

namespace sutura::suture {
namespace {

std::string str(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

void requireFinite(double v, const char* field) {
  if (!std::isfinite(v)) throw InputError(field, "must be finite, got " + str(v));
}

}  // namespace

void validate(const SutureDef& def) {
  if (def.link_count <= 0)
    throw InputError("SutureDef::link_count", "must be positive, got " + std::to_string(def.link_count));
  requireFinite(def.link_length, "SutureDef::link_length");
  requireFinite(def.total_length, "SutureDef::total_length");
  if (def.link_length < 0.0)
    throw InputError("SutureDef::link_length", "must be positive (or 0 to derive it from total_length), got " +
                                                   str(def.link_length));
  if (def.total_length < 0.0)
    throw InputError("SutureDef::total_length", "must be positive (or 0 to derive it from link_length), got " +
                                                    str(def.total_length));
  if (def.link_length == 0.0 && def.total_length == 0.0)
    throw InputError("SutureDef::link_length", "one of link_length and total_length must be positive, both are 0");
  if (def.link_length > 0.0 && def.total_length > 0.0) {
    const double implied = def.link_length * def.link_count;
    if (std::abs(implied - def.total_length) > 1e-12 * def.total_length)
      throw InputError("SutureDef::total_length", "is " + str(def.total_length) + " but link_count * link_length is " +
                                                      str(implied) + "; give only one of them");
  }
  const double length = def.total_length > 0.0 ? def.total_length : def.link_length * def.link_count;
  requireFinite(def.thread_radius, "SutureDef::thread_radius");
  if (def.thread_radius <= 0.0)
    throw InputError("SutureDef::thread_radius", "must be positive, got " + str(def.thread_radius));
  requireFinite(def.knot_size, "SutureDef::knot_size");
  if (def.knot_size <= 2.0 * def.thread_radius)
    throw InputError("SutureDef::knot_size", "must exceed the thread diameter " + str(2.0 * def.thread_radius) +
                                                 " m or the knot slips through its own hole, got " + str(def.knot_size));
  // The knot is tied from the tail of the thread; half its diameter of thread is inside it.
  if (def.knot_size >= length)
    throw InputError("SutureDef::knot_size", "is larger than the thread: " + str(def.knot_size) +
                                                 " m knot on a " + str(length) + " m thread");
  requireFinite(def.sliding_threshold, "SutureDef::sliding_threshold");
  if (def.sliding_threshold < 0.0)
    throw InputError("SutureDef::sliding_threshold", "must be >= 0 N, got " + str(def.sliding_threshold));
  requireFinite(def.tension_rate, "SutureDef::tension_rate");
  if (def.tension_rate <= 0.0)
    throw InputError("SutureDef::tension_rate", "must be positive (N/s), got " + str(def.tension_rate));
  if (!def.gravity.allFinite()) throw InputError("SutureDef::gravity", "must be finite");
  requireFinite(def.tail_relax_time, "SutureDef::tail_relax_time");
  if (def.tail_relax_time <= 0.0)
    throw InputError("SutureDef::tail_relax_time", "must be positive (s), got " + str(def.tail_relax_time));
}

}  // namespace sutura::suture
