#include <sutura/collision/contact.hpp>

namespace sutura::collision {

const char* toString(TriangleRegion region) {
  switch (region) {
    case TriangleRegion::kFace: return "face";
    case TriangleRegion::kEdgeAB: return "edge_ab";
    case TriangleRegion::kEdgeBC: return "edge_bc";
    case TriangleRegion::kEdgeCA: return "edge_ca";
    case TriangleRegion::kVertexA: return "vertex_a";
    case TriangleRegion::kVertexB: return "vertex_b";
    case TriangleRegion::kVertexC: return "vertex_c";
  }
  return "unknown";
}

const char* toString(Side side) { return side == Side::kFront ? "front" : "back"; }

}  // namespace sutura::collision
