# suture: rigid-link thread, constraint nodes, tension, sliding, knot. Sees tissue and collision.
sutura_module(suture PUBLIC sutura_tissue)
