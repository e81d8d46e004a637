"""The GP's inner parts, shared by the exact and the sparse GP (private: the API is gpdmp.core.gp)."""
