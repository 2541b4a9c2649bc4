# collision: bottom of the ladder. Knows no tissue, tool or suture type.
sutura_module(collision PUBLIC Eigen3::Eigen PRIVATE sutura_bullet fcl ccd)
