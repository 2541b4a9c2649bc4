# tissue: mesh, surface / LR / hybrid models, integrators, cutting and piercing phases.
sutura_module(tissue PUBLIC sutura_collision PRIVATE tinyobjloader::tinyobjloader_double)
