"""lyapnav pipeline stages: build_world -> train -> evaluate -> report."""
