# engine: top of the ladder. World, scene loading, the step's stages, profile, events.
sutura_module(engine PUBLIC sutura_suture sutura_tools PRIVATE nlohmann_json::nlohmann_json sutura_bullet)
