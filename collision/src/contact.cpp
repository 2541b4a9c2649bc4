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

Contact makeContact(const TriangleContact& c, int id, int tool_feature, int triangle) {
  Contact o;
  o.id = id;
  o.tool_feature = tool_feature;
  o.triangle = triangle;
  o.barycentric = c.barycentric;
  o.point_W = c.p_WT;
  o.point_shape_W = c.p_WS;
  o.normal_W = c.normal_W;
  o.depth = c.depth();
  o.region = c.region;
  o.side = c.side;
  return o;
}

}  // namespace sutura::collision
