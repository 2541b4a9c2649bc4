# tools: scalpel, needle, trajectories, Bullet rigid bodies. Sees collision only.
sutura_module(tools PUBLIC sutura_collision PRIVATE sutura_bullet)
