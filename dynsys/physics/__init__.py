"""Energy input and granular temperature for computed orbits."""
