"""Layer 2, learning: the database of demonstrations, the skill (GP over DMPs) and its workspace."""
