"""Return maps, periodic orbits, classification, bifurcations and cascades."""
