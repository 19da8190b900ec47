"""The hybrid system: modes, take-off window, closed-form flight, result records."""
